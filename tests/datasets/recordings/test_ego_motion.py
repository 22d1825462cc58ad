"""Ego motion from an odometry / IMU topic: recordings of the moving-plate simulator written
with rosbags, de-skewed by extract --mode frames, compared with the true-motion de-skew."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.clouds import PointCloud, read_cloud
from lidarcam.datasets.recordings import PairingSettings, RecordingWriter, Topics, extract_frames
from lidarcam.datasets.recordings.deskew import deskew_sweep
from lidarcam.datasets.recordings.ego_motion import (
    ego_motion_deskew,
    integrate_gyro,
    write_odometry,
)
from lidarcam.datasets.recordings.motion import ConstantVelocity
from lidarcam.datasets.sim.moving import MovingSettings, simulate_moving_scene
from lidarcam.errors import DataError
from lidarcam.geometry import invert_transform, make_transform

T0 = 1_700_000_000_000_000_000
TOPICS = Topics("/cam/image", "/lidar")
PAIRING = PairingSettings()  # the camera fires 30 ms after the sweep starts
# the odometry's body (base_link) is not the LiDAR: 1.2 m behind and below it, yawed 10 deg
c, s = np.cos(np.radians(10)), np.sin(np.radians(10))
T_BASE_LIDAR = make_transform(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]), [1.2, 0.1, 1.5])
# the IMU is mounted rolled 90 deg about the LiDAR's x axis
T_LIDAR_IMU = make_transform(np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]), [0.0, 0.2, -0.1])


def ns(t_s: float) -> int:
    return T0 + int(round(t_s * 1e9))


@pytest.fixture(scope="module")
def scene():
    return simulate_moving_scene(
        MovingSettings(n_sweeps=3, seed=4, render_images=False, n_cars=3, camera_phase=0.3)
    )


def write_scene(path, scene, odom=True, imu=True, tf=True, storage="mcap"):
    motion = scene.settings.motion
    yaw = np.radians(scene.settings.yaw_rate_dps)
    end = scene.sweeps[-1].stamp_end_s + 0.05
    with RecordingWriter(path, storage) as w:
        if tf:
            w.tf_static(T0, {("base_link", "lidar"): T_BASE_LIDAR, ("lidar", "imu"): T_LIDAR_IMU})
        for t in np.arange(-0.05, end, 0.01):  # 100 Hz odometry of base_link, 200 Hz IMU
            if odom:
                T_world_base = motion(t)[0] @ invert_transform(T_BASE_LIDAR)
                write_odometry(w, "/odom", ns(t), T_world_base)
            if imu:
                for dt in (0.0, 0.005):
                    omega_imu = T_LIDAR_IMU[:3, :3].T @ np.array([0.0, 0.0, yaw])
                    w.imu("/imu", ns(t + dt), omega_imu, [0.0, 0.0, 9.81], frame_id="imu")
        for sw in scene.sweeps:
            w.image("/cam/image", ns(sw.camera_time_s), np.zeros((24, 32, 3), np.uint8))
            w.cloud("/lidar", ns(sw.stamp_start_s), sw.cloud, frame_id="lidar")
    return path


def true_deskew(sweep, motion):
    return deskew_sweep(sweep.cloud.xyz, sweep.times_s, motion, sweep.camera_time_s)


def gaps_m(out, sweeps, motion):
    """Per frame: distances (m) between the written points and the true-motion de-skew."""
    return [
        np.linalg.norm(
            read_cloud(out / "clouds" / f"frame_{k:06d}.pcd").xyz - true_deskew(sw, motion), axis=1
        )
        for k, sw in enumerate(sweeps)
    ]


def test_odometry_topic_deskew_matches_the_true_motion(scene, tmp_path):
    bag = write_scene(tmp_path / "odom_mcap", scene, imu=False)
    hook = ego_motion_deskew(bag, odom_topic="/odom")
    rep = extract_frames(bag, TOPICS, tmp_path / "f", PAIRING, hook, figures=False)
    assert all(f["written"] and f["deskewed"] for f in rep["frames"])
    assert hook.notes == []  # T_base_lidar came from /tf_static
    np.testing.assert_allclose(hook.T_body_lidar, T_BASE_LIDAR, atol=1e-9)
    motion = scene.settings.motion
    for gap, sw in zip(gaps_m(tmp_path / "f", scene.sweeps, motion), scene.sweeps):
        raw = np.linalg.norm(sw.cloud.xyz - true_deskew(sw, motion), axis=1)
        assert gap.max() < 0.003 and np.median(raw) > 0.1  # raw sweeps are decimetres off


def test_odometry_of_the_lidar_frame_without_tf_static(scene, tmp_path):
    """No /tf_static linking the body: identity with a note (here wrong by T_base_lidar)."""
    bag = write_scene(tmp_path / "odom_notf_mcap", scene, imu=False, tf=False)
    hook = ego_motion_deskew(bag, odom_topic="/odom")
    extract_frames(bag, TOPICS, tmp_path / "f", PAIRING, hook, figures=False)
    assert "LiDAR taken at the body origin" in hook.notes[0] and len(hook.notes) == 1
    np.testing.assert_array_equal(hook.T_body_lidar, np.eye(4))


def test_imu_gyro_with_lidar_odometry_velocity(scene, tmp_path):
    bag = write_scene(tmp_path / "imu_mcap", scene, odom=False)
    hook = ego_motion_deskew(bag, imu_topic="/imu")
    rep = extract_frames(bag, TOPICS, tmp_path / "f", PAIRING, hook, figures=False)
    assert all(f["written"] for f in rep["frames"])
    assert len(hook.notes) == 1  # the first sweep: no previous one for LiDAR odometry
    assert "no previous sweep" in hook.notes[0] and "rotation-only" in hook.notes[0]
    gaps = gaps_m(tmp_path / "f", scene.sweeps, scene.settings.motion)
    for gap in gaps[1:]:  # gyro rotation + LiDAR odometry velocity
        assert np.median(gap) < 0.005 and gap.max() < 0.02
    # the first sweep, rotation only, is the true rotation-only de-skew
    yaw = np.radians(scene.settings.yaw_rate_dps)
    rot_only = true_deskew(scene.sweeps[0], ConstantVelocity((0, 0, 0), (0, 0, yaw)))
    first = read_cloud(tmp_path / "f" / "clouds" / "frame_000000.pcd").xyz
    assert np.linalg.norm(first - rot_only, axis=1).max() < 0.003


def test_integrate_gyro_and_errors(tmp_path, scene):
    t = np.linspace(0, 1, 101)
    R = integrate_gyro(t, np.tile([0.0, 0.0, 0.5], (101, 1)))
    np.testing.assert_allclose(np.arctan2(R[-1][1, 0], R[-1][0, 0]), 0.5, atol=1e-9)
    with pytest.raises(DataError, match="increasing times"):
        integrate_gyro(t[::-1], np.zeros((101, 3)))
    bag = tmp_path / "few.bag"
    with RecordingWriter(bag) as w:
        w.imu("/imu", T0, [0, 0, 1], [0, 0, 9.8])
        w.cloud("/lidar", T0, PointCloud(np.ones((4, 3))))
    with pytest.raises(DataError, match="1 usable IMU samples, need >= 2"):
        ego_motion_deskew(bag, imu_topic="/imu")
    with pytest.raises(DataError, match="expected odometry"):
        ego_motion_deskew(bag, odom_topic="/imu")
    with pytest.raises(DataError, match="no topic /odom"):
        ego_motion_deskew(bag, odom_topic="/odom")


def test_extract_cli_with_a_pose_stamped_topic_in_a_ros1_bag(scene, tmp_path, capsys):
    """geometry_msgs/PoseStamped of the LiDAR itself (no child frame: the LiDAR's axes)."""
    from scipy.spatial.transform import Rotation

    from lidarcam.cli import main

    bag = tmp_path / "pose.bag"
    motion = scene.settings.motion
    with RecordingWriter(bag) as w:
        g = "geometry_msgs/msg/"
        for t in np.arange(-0.05, scene.sweeps[-1].stamp_end_s + 0.05, 0.01):
            T = motion(t)[0]
            q = Rotation.from_matrix(T[:3, :3]).as_quat()
            pose = w.types(g + "Pose")(
                position=w.types(g + "Point")(x=T[0, 3], y=T[1, 3], z=T[2, 3]),
                orientation=w.types(g + "Quaternion")(x=q[0], y=q[1], z=q[2], w=q[3]),
            )
            msg = w.types(g + "PoseStamped")(header=w.header(ns(t), "odom"), pose=pose)
            w.write("/pose", msg, ns(t))
        for sw in scene.sweeps[:2]:
            w.image("/cam/image", ns(sw.camera_time_s), np.zeros((24, 32, 3), np.uint8))
            w.cloud("/lidar", ns(sw.stamp_start_s), sw.cloud, frame_id="lidar")
    args = ["extract", str(bag), "--image-topic", "/cam/image", "--cloud-topic", "/lidar"]
    code = main(args + ["--mode", "frames", "--odom-topic", "/pose", "--out", str(tmp_path / "f")])
    assert code == 0 and "de-skewed with poses of" in capsys.readouterr().out
    gaps = gaps_m(tmp_path / "f", scene.sweeps[:2], motion)
    assert len(gaps) == 2 and max(g.max() for g in gaps) < 0.003
