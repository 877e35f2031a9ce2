#!/usr/bin/env python3
"""Reads an MCAP file written by transsc-rs with the official readers, as Foxglove and ROS 2 do.

An independent check of our MCAP output (not part of `cargo test`: it needs Python packages):

    pip install mcap mcap-protobuf-support mcap-ros2-support
    python3 tools/check_mcap.py datasets/demo/demo.mcap     # the demo's recording
    python3 tools/check_mcap.py full.mcap                   # `cargo xtask complete ... --output full.mcap`

Every message is decoded with the schema stored in the file: Foxglove's protobuf schemas
(`foxglove.PointCloud`, `foxglove.SceneUpdate`, `foxglove.FrameTransforms`) through
mcap-protobuf-support, and `ros2msg` schemas (`sensor_msgs/msg/PointCloud2`) through
mcap-ros2-support's own CDR decoder. It prints each channel, the primitives and frames used,
and exits non-zero when a message does not decode, a cloud's byte length disagrees with its
stride, or a frame is neither a transform's parent nor its child.
"""

import collections
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoders
from mcap_ros2.decoder import DecoderFactory as Ros2Decoders


def main(path):
    failures = []
    counts = collections.Counter()
    primitives = collections.Counter()
    frames = collections.Counter()
    tf_frames = set()
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[ProtobufDecoders(), Ros2Decoders()])
        header = reader.get_header()
        summary = reader.get_summary()
        print(f"{path}: profile {header.profile!r}, written by {header.library!r}")
        for cid, ch in sorted(summary.channels.items()):
            schema = summary.schemas[ch.schema_id]
            n = summary.statistics.channel_message_counts.get(cid, 0)
            print(f"  {ch.topic:42s} {schema.name:30s} {schema.encoding:9s} {n:6d} messages")
        for schema, channel, _, msg in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            name = schema.name
            if name == "foxglove.PointCloud":
                if msg.point_stride == 0 or len(msg.data) % msg.point_stride:
                    failures.append(f"{channel.topic}: {len(msg.data)} bytes, stride {msg.point_stride}")
                primitives["foxglove points"] += len(msg.data) // max(msg.point_stride, 1)
                frames[msg.frame_id] += 1
            elif name == "foxglove.SceneUpdate":
                for e in msg.entities:
                    frames[e.frame_id] += 1
                    for kind in ("models", "triangles", "lines", "cubes", "arrows", "spheres"):
                        primitives[kind] += len(getattr(e, kind))
            elif name == "foxglove.FrameTransforms":
                for t in msg.transforms:
                    tf_frames.update([t.parent_frame_id, t.child_frame_id])
            elif name in ("sensor_msgs/msg/PointCloud2", "sensor_msgs/PointCloud2"):
                expected = msg.row_step * msg.height
                if len(msg.data) != expected or msg.row_step < msg.width * msg.point_step:
                    failures.append(
                        f"{channel.topic}: {len(msg.data)} data bytes, row_step {msg.row_step} × "
                        f"height {msg.height}, width {msg.width} × point_step {msg.point_step}"
                    )
                fields = [f.name for f in msg.fields]
                if fields[:3] != ["x", "y", "z"]:
                    failures.append(f"{channel.topic}: fields {fields}")
                primitives["PointCloud2 points"] += msg.width * msg.height
                print(
                    f"  {channel.topic}: {msg.width}×{msg.height} points, fields {fields}, "
                    f"frame {msg.header.frame_id!r}, stamp {msg.header.stamp.sec}.{msg.header.stamp.nanosec:09d}"
                )
    if tf_frames:
        loose = [f for f in frames if f and f not in tf_frames]
        if loose:
            failures.append(f"frames without a transform: {loose}")
    print("decoded:", sum(counts.values()), "messages;", dict(primitives))
    if frames:
        print("frames:", dict(frames))
    for f in failures:
        print("FAIL:", f, file=sys.stderr)
    return 1 if failures else 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1]))
