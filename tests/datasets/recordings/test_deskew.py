"""Per-point times and de-skewing of sweeps."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.datasets.recordings.deskew import (
    deskew_sweep,
    point_times_from_azimuth,
    point_times_s,
    time_field_name,
)
from lidarcam.datasets.recordings.motion import ConstantVelocity, PoseTrajectory
from lidarcam.errors import DataError
from lidarcam.geometry import invert_transform, make_transform, rotation_from_rpy


@pytest.mark.parametrize(
    ("fields", "stamp", "expected"),
    [
        ({"time": np.array([0.0, 0.05], np.float32)}, 100.0, [100.0, 100.05]),  # Velodyne
        ({"t": np.array([0, 50_000_000], np.uint32)}, 100.0, [100.0, 100.05]),  # Ouster
        ({"offset_ns": np.array([0, 50_000_000], np.int32)}, 100.0, [100.0, 100.05]),  # AV2
        ({"timestamp": np.array([1.6e9, 1.6e9 + 0.05])}, None, [1.6e9, 1.6e9 + 0.05]),  # Hesai
        ({"timestamp": np.array([1.6e18, 1.6e18 + 5e7])}, None, [1.6e9, 1.6e9 + 0.05]),  # ns
        (
            {"time_sec": np.array([1600, 1600], np.uint32), "time_nsec": np.array([0, 5e7])},
            None,
            [1600.0, 1600.05],
        ),
    ],
)
def test_point_times_from_every_field(fields, stamp, expected):
    assert np.allclose(point_times_s(fields, stamp), expected, rtol=0, atol=1e-6)


def test_point_time_field_errors():
    assert time_field_name({"intensity": np.zeros(2)}) is None
    with pytest.raises(DataError, match="no per-point time field"):
        point_times_s({"intensity": np.zeros(2)}, 0.0)
    with pytest.raises(DataError, match="relative to the stamp: stamp_s is needed"):
        point_times_s({"time": np.zeros(2, np.float32)})
    with pytest.raises(DataError, match="holds relative times: stamp_s is needed"):
        point_times_s({"timestamp": np.zeros(2)})
    with pytest.raises(DataError, match="NaN/inf times"):
        point_times_s({"time": np.array([0.0, np.nan])}, 1.0)
    with pytest.raises(DataError, match="not a known time field"):
        point_times_s({"time": np.zeros(2)}, 1.0, field="stamp")


def test_times_from_azimuth_clockwise_from_the_rear():
    pts = np.array([[-1.0, 1e-9, 0.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    t = point_times_from_azimuth(pts, 10.0, 10.1)
    assert np.allclose(t, [10.0, 10.075, 10.05, 10.025], atol=1e-7)  # left at 1/4, right 3/4
    ccw = point_times_from_azimuth(pts, 10.0, 10.1, start_azimuth_rad=0.0, clockwise=False)
    assert np.allclose(ccw, [10.05, 10.075, 10.0, 10.025], atol=1e-7)
    with pytest.raises(DataError, match="expected t_start_s < t_end_s"):
        point_times_from_azimuth(pts, 1.0, 1.0)


def _skewed_sweep(rng, motion, T_body_lidar=np.eye(4), n=2000):
    """World points seen from a moving LiDAR, each in the LiDAR frame at its firing time."""
    world = rng.uniform(-30, 30, (n, 3))
    times = np.sort(rng.uniform(0.0, 0.1, n))
    T_world_lidar = motion(times) @ T_body_lidar
    T_lidar_world = np.linalg.inv(T_world_lidar)
    raw = np.einsum("nij,nj->ni", T_lidar_world[:, :3, :3], world) + T_lidar_world[:, :3, 3]
    return world, times, raw


def test_deskew_recovers_the_frame_at_the_reference_time(rng):
    motion = ConstantVelocity((15.0, 0.3, 0.0), (0.0, 0.0, np.radians(30.0)))
    world, times, raw = _skewed_sweep(rng, motion)
    t_ref = 0.05
    truth = (world - motion([t_ref])[0, :3, 3]) @ motion([t_ref])[0, :3, :3]
    exact = deskew_sweep(raw, times, motion, t_ref, time_step_s=0.0)
    assert np.abs(exact - truth).max() < 1e-9
    binned = deskew_sweep(raw, times, motion, t_ref)  # 0.1 ms bins: < 1.5 mm at 15 m/s
    assert np.abs(binned - truth).max() < 3e-3
    assert np.abs(raw - truth).max() > 0.5  # the sweep was skewed


def test_deskew_with_a_body_frame_pose_stream(rng):
    body = ConstantVelocity((8.0, 0.0, 0.0), (0.0, 0.0, 0.5))
    t = np.arange(-0.01, 0.2, 0.005)
    stream = PoseTrajectory(t, body(t))  # e.g. an odometry topic at 200 Hz
    T_body_lidar = make_transform(rotation_from_rpy(0.0, 0.02, 0.1), [1.2, 0.0, 1.6])
    world, times, raw = _skewed_sweep(rng, body, T_body_lidar)
    T_lidar_world = invert_transform(body([0.07])[0] @ T_body_lidar)
    truth = world @ T_lidar_world[:3, :3].T + T_lidar_world[:3, 3]
    out = deskew_sweep(raw, times, stream, 0.07, T_body_lidar=T_body_lidar, time_step_s=0.0)
    assert np.abs(out - truth).max() < 2e-3  # SLERP + linear between 5 ms stamps


def test_deskew_validation():
    motion = ConstantVelocity()
    pts = np.zeros((3, 3))
    with pytest.raises(DataError, match=r"expected one time per point \(3\)"):
        deskew_sweep(pts, np.zeros(2), motion, 0.0)
    with pytest.raises(DataError, match="times must be finite"):
        deskew_sweep(pts, np.array([0.0, np.inf, 0.0]), motion, 0.0)
    with pytest.raises(DataError, match="time_step_s must be >= 0"):
        deskew_sweep(pts, np.zeros(3), motion, 0.0, time_step_s=-1.0)
    with pytest.raises(DataError, match="motion model: expected"):
        deskew_sweep(pts, np.zeros(3), lambda t: np.eye(4)[None], 1.0)
    with pytest.raises(DataError, match="expected an \\(N, 3\\) array"):
        deskew_sweep(np.zeros(3), np.zeros(3), motion, 0.0)
    assert deskew_sweep(np.zeros((0, 3)), np.zeros(0), motion, 0.0).shape == (0, 3)
