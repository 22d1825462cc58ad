"""LiDAR odometry (open3d registration) on the moving-plate simulator and on real sweeps."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_path

from lidarcam.datasets.recordings.deskew import deskew_sweep
from lidarcam.datasets.recordings.motion import PoseTrajectory, relative_motion, se3_exp
from lidarcam.datasets.recordings.odometry import (
    OdometrySettings,
    lidar_odometry,
    register_pair,
    register_sweeps,
)
from lidarcam.datasets.sim.moving import MovingSettings, simulate_moving_scene
from lidarcam.errors import ConfigError, DataError
from lidarcam.geometry import transform_points

# Light settings for the real sweeps (the suite must stay fast): coarser voxels, one
# de-skew round. scripts/bench_motion.py measures with the defaults.
LIGHT = OdometrySettings(voxel_m=0.4, max_correspondence_m=(1.5, 0.6, 0.3), deskew_iterations=1)

AV2_LOG = (
    "data/recordings/av2_sensor_7fab2350/tests/unit/test_data/sensor/val/"
    "7fab2350-7eaf-3b7e-a39d-6937a4c1bede"
)


@pytest.fixture(scope="module")
def moving_scene():
    return simulate_moving_scene(MovingSettings(n_sweeps=2, seed=11, render_images=False, n_cars=4))


def test_register_recovers_a_known_motion(moving_scene):
    sweep = moving_scene.sweeps[0].static_xyz
    sweep = sweep[np.isfinite(sweep).all(axis=1)]
    T_true = se3_exp(np.array([1.2, 0.1, 0.0, 0.0, 0.0, 0.04]))
    moved = transform_points(np.linalg.inv(T_true), sweep)  # the sweep seen from pose T_true
    reg = register_sweeps(moved, sweep, se3_exp(np.array([1.0, 0, 0, 0, 0, 0])))
    assert np.abs(reg.T_target_source[:3, 3] - T_true[:3, 3]).max() < 0.01
    assert reg.fitness > 0.9


def test_odometry_ego_motion_within_two_percent(moving_scene):
    s = moving_scene.settings
    sweeps = moving_scene.sweeps
    odo = lidar_odometry(
        [w.cloud.xyz for w in sweeps],
        [w.times_s for w in sweeps],
        [w.camera_time_s for w in sweeps],
    )
    v = odo.velocities[1]
    assert abs(np.linalg.norm(v.linear_mps) - s.speed_mps) < 0.02 * s.speed_mps
    assert abs(v.angular_radps[2] - np.radians(s.yaw_rate_dps)) < 0.02 * np.radians(s.yaw_rate_dps)
    T_true = relative_motion(*s.motion([w.camera_time_s for w in sweeps]))
    assert np.linalg.norm(odo.T_prev_cur[0][:3, 3] - T_true[:3, 3]) < 0.02 * 1.5
    assert np.allclose(odo.trajectory.T_world_body[1], odo.T_prev_cur[0])
    assert set(odo.to_dict()) >= {"times_s", "linear_mps", "registrations"}


def test_register_pair_streaming_step(moving_scene):
    """The streaming form: the previous sweep, times relative to each reference time."""
    a, b = moving_scene.sweeps
    s = moving_scene.settings
    reg, velocity = register_pair(
        a.cloud.xyz,
        a.times_s - a.camera_time_s,
        b.cloud.xyz,
        b.times_s - b.camera_time_s,
        b.camera_time_s - a.camera_time_s,
    )
    assert abs(velocity.linear_mps[0] - s.speed_mps) < 0.02 * s.speed_mps
    assert np.allclose(reg.T_target_source, velocity.relative(0.1)[0], atol=1e-9)
    with pytest.raises(DataError, match="dt_s: the time between two sweeps must be > 0"):
        register_pair(a.cloud.xyz, None, b.cloud.xyz, None, 0.0)


def test_odometry_validation(moving_scene):
    pts = moving_scene.sweeps[0].cloud.xyz
    with pytest.raises(DataError, match="needs >= 2 sweeps"):
        lidar_odometry([pts], None, [0.0])
    with pytest.raises(DataError, match="give ref_times_s, or point_times"):
        lidar_odometry([pts, pts])
    with pytest.raises(DataError, match="sweep times must increase"):
        lidar_odometry([pts, pts], None, [1.0, 1.0])
    with pytest.raises(DataError, match=r"point_times\[1\]: 3 times"):
        lidar_odometry([pts, pts], [np.zeros(len(pts)), np.zeros(3)])
    with pytest.raises(DataError, match=">= 20 points per sweep"):
        register_sweeps(pts[:5], pts)
    with pytest.raises(ConfigError, match="'point_to_plane' or 'gicp'"):
        OdometrySettings(method="ndt")


def test_gicp_method_runs(moving_scene):
    sweep = moving_scene.sweeps[0].static_xyz
    sweep = sweep[np.isfinite(sweep).all(axis=1)]
    reg = register_sweeps(sweep, sweep, None, OdometrySettings(method="gicp"))
    assert np.abs(reg.T_target_source - np.eye(4)).max() < 1e-3


def _read_av2(log):
    feather = pytest.importorskip("pyarrow.feather")
    poses = feather.read_table(log / "city_SE3_egovehicle.feather")
    t0 = 315966265.0
    traj = PoseTrajectory.from_xyz_quat(
        np.asarray(poses["timestamp_ns"], np.int64) * 1e-9 - t0,
        np.stack([np.asarray(poses[k]) for k in ("tx_m", "ty_m", "tz_m")], 1),
        np.stack([np.asarray(poses[k]) for k in ("qx", "qy", "qz", "qw")], 1),
    )
    out = []
    for path in sorted((log / "sensors" / "lidar").glob("*.feather")):
        t = feather.read_table(path)
        stamp = int(path.stem) * 1e-9 - t0
        xyz = np.stack([np.asarray(t[k]).astype(np.float64) for k in "xyz"], 1)
        out.append((xyz, stamp + np.asarray(t["offset_ns"], np.float64) * 1e-9, stamp))
    return traj, out


def test_av2_real_sweeps_odometry_and_deskew():
    """Argoverse 2 ships its sweeps motion-compensated to the file stamp with the real firing
    times: rebuild the raw sweeps from the true 200 Hz poses, then odometry must find the
    true motion and de-skewing with it must give back AV2's own compensation."""
    traj, sweeps = _read_av2(shared_path(AV2_LOG))
    raw, times, stamps = [], [], []
    for comp, t, stamp in sweeps:
        T = np.linalg.inv(traj(t)) @ traj(stamp)[0]
        raw.append(np.einsum("nij,nj->ni", T[:, :3, :3], comp) + T[:, :3, 3])
        times.append(t)
        stamps.append(stamp)
    mid = [float(np.median(t)) for t in times]
    odo = lidar_odometry(raw, times, mid, LIGHT)
    T_true = relative_motion(*traj(mid))
    assert np.linalg.norm(odo.T_prev_cur[0][:3, 3] - T_true[:3, 3]) < 0.01  # of 7.8 cm
    deskewed = deskew_sweep(raw[1], times[1], odo.velocities[1], stamps[1])
    gap = np.linalg.norm(deskewed - sweeps[1][0], axis=1)
    skew = np.linalg.norm(raw[1] - sweeps[1][0], axis=1)
    assert np.median(gap) < 0.02 and np.median(gap) < 0.25 * np.median(skew)


def test_luminar_bag_odometry_is_consistent():
    """5 real 10 Hz sweeps of a forward-facing Luminar (+y forward) on a moving truck: no
    ground truth, so the check is that consecutive pairs agree."""
    from rosbags.highlevel import AnyReader

    bag = shared_path("data/recordings/embag_luminar/test/test.bag")
    types = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
    sweeps, times = [], []
    with AnyReader([bag]) as reader:
        cons = [c for c in reader.connections if c.topic == "/luminar_pointcloud"]
        for con, _, data in reader.messages(connections=cons):
            msg = reader.deserialize(data, con.msgtype)
            order = ">" if msg.is_bigendian else "<"
            dtype = np.dtype(
                {
                    "names": [f.name for f in msg.fields],
                    "formats": [order + types[f.datatype] for f in msg.fields],
                    "offsets": [f.offset for f in msg.fields],
                    "itemsize": msg.point_step,
                }
            )
            a = np.frombuffer(msg.data, dtype, count=msg.width * msg.height)
            sweeps.append(np.stack([a["x"], a["y"], a["z"]], 1).astype(np.float64))
            times.append(a["time_sec"] + a["time_nsec"] * 1e-9)
            if len(sweeps) == 3:
                break
    t0 = min(t.min() for t in times)
    odo = lidar_odometry(sweeps, [t - t0 for t in times], None, LIGHT)
    v = np.array([w.linear_mps for w in odo.velocities[1:]])
    speed = np.linalg.norm(v, axis=1)
    assert (speed > 10).all() and (speed < 40).all()
    assert np.abs(v[:, 1]).min() > 0.95 * speed.max()  # along +y
    assert np.ptp(speed) < 0.02 * speed.mean()
    assert min(r.fitness for r in odo.registrations) > 0.5
