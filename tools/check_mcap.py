#!/usr/bin/env python3
"""Reads an MCAP file written by transsc-rs with the official readers, as Foxglove and ROS 2 do.

An independent check of our MCAP output (not part of `cargo test`: it needs Python packages):

    pip install mcap mcap-protobuf-support mcap-ros2-support
    python3 tools/check_mcap.py datasets/demo/demo.mcap     # the demo's recording
    python3 tools/check_mcap.py full.mcap                   # `cargo xtask complete ... --output full.mcap`
    python3 tools/check_mcap.py grasps.mcap                 # `cargo xtask grasps ... --output grasps.mcap`

Every message is decoded with the schema stored in the file: Foxglove's protobuf schemas
(`foxglove.PointCloud`, `foxglove.SceneUpdate`, `foxglove.FrameTransforms`) through
mcap-protobuf-support, and `ros2msg` schemas (`sensor_msgs/msg/PointCloud2`,
`geometry_msgs/msg/PoseArray`, our `transsc_msgs/msg/GraspArray`) through mcap-ros2-support's
own CDR decoder, from the definitions stored in the file. It prints each channel, the
primitives and frames used, and exits non-zero when a message does not decode, a cloud's byte
length disagrees with its stride, a frame is neither a transform's parent nor its child, or
grasps are inconsistent: a quaternion not of unit norm, a GraspArray whose poses, widths and
scores (or no scores) do not count alike, or whose poses differ from the PoseArray beside it
(`BASE/poses` and `BASE/grasp_array`), a width or finger length not positive, or a grasp
frame that is not the frame of a cloud in the file.
"""

import collections
import math
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoders
from mcap_ros2.decoder import DecoderFactory as Ros2Decoders


def pose_tuple(topic, i, pose, failures):
    """The pose as (px, py, pz, qx, qy, qz, qw); a failure unless the quaternion is unit."""
    p, q = pose.position, pose.orientation
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if not abs(norm - 1.0) <= 1e-6:
        failures.append(f"{topic}: poses[{i}] quaternion norm {norm}")
    return (p.x, p.y, p.z, q.x, q.y, q.z, q.w)


def main(path):
    failures = []
    counts = collections.Counter()
    primitives = collections.Counter()
    frames = collections.Counter()
    tf_frames = set()
    cloud_frames = set()
    grasp_frames = collections.Counter()
    pose_arrays = {}  # topic -> list of poses as tuples, per message
    grasp_arrays = {}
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
                cloud_frames.add(msg.frame_id)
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
                cloud_frames.add(msg.header.frame_id)
                print(
                    f"  {channel.topic}: {msg.width}×{msg.height} points, fields {fields}, "
                    f"frame {msg.header.frame_id!r}, stamp {msg.header.stamp.sec}.{msg.header.stamp.nanosec:09d}"
                )
            elif name in ("geometry_msgs/msg/PoseArray", "geometry_msgs/PoseArray"):
                poses = [pose_tuple(channel.topic, i, p, failures) for i, p in enumerate(msg.poses)]
                pose_arrays.setdefault(channel.topic, []).append(poses)
                grasp_frames[msg.header.frame_id] += 1
                primitives["PoseArray poses"] += len(poses)
            elif name == "transsc_msgs/msg/GraspArray":
                poses = [pose_tuple(channel.topic, i, p, failures) for i, p in enumerate(msg.poses)]
                n = len(poses)
                if len(msg.widths) != n or len(msg.scores) not in (0, n):
                    failures.append(
                        f"{channel.topic}: {n} poses, {len(msg.widths)} widths, "
                        f"{len(msg.scores)} scores (expected {n}, {n} and {n} or 0)"
                    )
                if not all(math.isfinite(w) and w > 0 for w in msg.widths):
                    failures.append(f"{channel.topic}: widths {list(msg.widths)} not all > 0")
                if not (math.isfinite(msg.finger_length) and msg.finger_length > 0):
                    failures.append(f"{channel.topic}: finger_length {msg.finger_length}")
                grasp_arrays.setdefault(channel.topic, []).append(poses)
                grasp_frames[msg.header.frame_id] += 1
                primitives["GraspArray grasps"] += n
                scores = ", ".join(f"{s:.3f}" for s in list(msg.scores)[:3])
                widths = ", ".join(f"{w:.4f}" for w in list(msg.widths)[:3])
                print(
                    f"  {channel.topic}: {n} grasps, frame {msg.header.frame_id!r}, widths "
                    f"[{widths}{', ...' if n > 3 else ''}] m, scores [{scores}"
                    f"{', ...' if len(msg.scores) > 3 else ''}], finger_length "
                    f"{msg.finger_length:.4f} m"
                )
    for topic, messages in grasp_arrays.items():
        base = topic[: -len("/grasp_array")] if topic.endswith("/grasp_array") else None
        twin = pose_arrays.get(f"{base}/poses") if base is not None else None
        if twin is None:
            failures.append(f"{topic}: no PoseArray on {base}/poses beside it")
        elif [len(m) for m in twin] != [len(m) for m in messages] or any(
            max((abs(a - b) for pa, pb in zip(ma, mb) for a, b in zip(pa, pb)), default=0) > 1e-12
            for ma, mb in zip(twin, messages)
        ):
            failures.append(f"{topic}: poses differ from those on {base}/poses")
    loose = sorted(f for f in grasp_frames if f not in cloud_frames)
    if loose:
        failures.append(f"grasp frames {loose} are not the frame of any cloud {sorted(cloud_frames)}")
    if grasp_frames:
        print("grasp frames:", dict(grasp_frames), "cloud frames:", sorted(cloud_frames))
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
