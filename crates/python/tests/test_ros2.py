"""`cargo xtask grasps --output grasps.mcap`: the ranked grasps as ROS 2 messages, read back
with the official MCAP reader and ROS 2 decoder (mcap-ros2-support) and by
tools/check_mcap.py, equal to the grasps transsc.propose_grasps plans."""

import subprocess
import sys

import numpy as np
import pytest

import transsc

from conftest import ROOT

mcap_reader = pytest.importorskip("mcap.reader")
ros2_decoder = pytest.importorskip("mcap_ros2.decoder")


def test_grasps_mcap_decodes_with_ros2s_decoder(tmp_path, scan_mesh, xtask):
    cloud = transsc.voxel_down_sample(transsc.read_cloud(scan_mesh), 0.004)
    src = tmp_path / "object.npy"
    np.save(src, cloud)
    out = tmp_path / "grasps.mcap"
    xtask(
        "grasps", "--input", src, "--top", 6, "--samples", 60, "--seed", 4,
        "--output", out, "--frame-id", "camera_depth_optical_frame",
    )
    planned = transsc.propose_grasps(cloud, top=6, samples=60, seed=4)

    messages = {}
    with open(out, "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[ros2_decoder.DecoderFactory()])
        for schema, channel, _, msg in reader.iter_decoded_messages():
            messages[channel.topic] = (schema.name, msg)
    assert messages["/transsc/cloud"][0] == "sensor_msgs/msg/PointCloud2"
    name, poses = messages["/transsc/grasps/poses"]
    assert name == "geometry_msgs/msg/PoseArray"
    assert poses.header.frame_id == "camera_depth_optical_frame"
    assert len(poses.poses) == len(planned) > 0
    for i, pose in enumerate(poses.poses):
        p, q = pose.position, pose.orientation
        np.testing.assert_allclose([p.x, p.y, p.z], planned.positions[i], atol=1e-6)
        # ROS orders a quaternion (x, y, z, w); transsc's arrays (w, x, y, z).
        np.testing.assert_allclose([q.w, q.x, q.y, q.z], planned.quaternions[i], atol=1e-6)
    name, grasps = messages["/transsc/grasps/grasp_array"]
    assert name == "transsc_msgs/msg/GraspArray"
    np.testing.assert_allclose(grasps.widths, planned.widths, atol=1e-7)
    np.testing.assert_allclose(grasps.scores, planned.scores, atol=1e-7)

    check = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "check_mcap.py"), str(out)],
        capture_output=True, text=True,
    )
    assert check.returncode == 0, check.stdout + check.stderr
    assert "PoseArray poses" in check.stdout
