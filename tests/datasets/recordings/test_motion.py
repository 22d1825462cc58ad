"""Ego-motion models: SE(3) exp/log, constant velocity, interpolated pose streams."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.datasets.recordings.motion import (
    ConstantVelocity,
    PoseTrajectory,
    relative_motion,
    se3_exp,
    se3_log,
)
from lidarcam.errors import DataError
from lidarcam.geometry import make_transform, rotation_from_rpy


def test_exp_log_round_trip(rng):
    twists = rng.normal(size=(20, 6))
    twists[:3, 3:] *= 1e-10  # near-zero rotation branch
    T = se3_exp(twists)
    assert T.shape == (20, 4, 4)
    for xi, Ti in zip(twists, T):
        assert np.allclose(Ti[:3, :3] @ Ti[:3, :3].T, np.eye(3), atol=1e-12)
        assert np.allclose(se3_log(Ti), xi, atol=1e-9)
    assert se3_exp(np.zeros(6)).shape == (4, 4)


def test_constant_velocity_is_a_circular_arc():
    v, w = 15.0, np.radians(30.0)
    model = ConstantVelocity((v, 0.0, 0.0), (0.0, 0.0, w))
    t = np.array([0.0, 0.05, 0.1, 1.0])
    T = model(t)
    expected = np.stack([v / w * np.sin(w * t), v / w * (1 - np.cos(w * t))], axis=1)
    assert np.allclose(T[:, :2, 3], expected, atol=1e-9)
    assert np.allclose(np.arctan2(T[:, 1, 0], T[:, 0, 0]), w * t)
    # The relative pose over a step is the same anywhere on the arc.
    assert np.allclose(relative_motion(T[1], T[2]), model.relative(0.05)[0], atol=1e-12)


def test_constant_velocity_from_relative_pose_and_anchor():
    T_a_b = make_transform(rotation_from_rpy(0.01, -0.02, 0.05), [1.5, 0.1, -0.02])
    T_w0 = make_transform(rotation_from_rpy(0, 0, 1.0), [10.0, 5.0, 0.0])
    model = ConstantVelocity.from_relative_pose(T_a_b, 0.1, t0_s=2.0, T_world_body0=T_w0)
    T = model([2.0, 2.1])
    assert np.allclose(T[0], T_w0, atol=1e-12)
    assert np.allclose(relative_motion(T[0], T[1]), T_a_b, atol=1e-9)


def test_constant_velocity_validation():
    with pytest.raises(DataError, match="linear_mps: expected 3 finite numbers"):
        ConstantVelocity((1.0, np.nan, 0.0))
    with pytest.raises(DataError, match="dt_s: the time between two poses must be > 0"):
        ConstantVelocity.from_relative_pose(np.eye(4), 0.0)


def _yaw_pose(yaw, xyz):
    return make_transform(rotation_from_rpy(0.0, 0.0, yaw), xyz)


def test_trajectory_slerp_and_linear():
    traj = PoseTrajectory(
        np.array([0.0, 1.0]), np.stack([_yaw_pose(0.0, [0, 0, 0]), _yaw_pose(0.8, [2, 4, 0])])
    )
    T = traj([0.0, 0.25, 1.0])
    assert np.allclose(T[0], traj.T_world_body[0]) and np.allclose(T[2], traj.T_world_body[1])
    assert np.isclose(np.arctan2(T[1, 1, 0], T[1, 0, 0]), 0.2)
    assert np.allclose(T[1, :3, 3], [0.5, 1.0, 0.0])


def test_trajectory_extrapolation_limit():
    traj = PoseTrajectory(
        np.array([0.0, 1.0]),
        np.stack([_yaw_pose(0.0, [0, 0, 0]), _yaw_pose(0.0, [1, 0, 0])]),
        max_extrapolation_s=0.5,
    )
    assert np.allclose(traj([1.5])[0, :3, 3], [1.5, 0, 0])
    with pytest.raises(DataError, match="outside the trajectory"):
        traj([1.6])


def test_trajectory_validation():
    poses = np.stack([np.eye(4)] * 2)
    with pytest.raises(DataError, match="stamps must increase strictly"):
        PoseTrajectory(np.array([1.0, 1.0]), poses)
    with pytest.raises(DataError, match=r"expected \(3, 4, 4\) poses for 3 stamps"):
        PoseTrajectory(np.array([0.0, 1.0, 2.0]), poses)
    with pytest.raises(DataError, match="expected \\(K,\\) stamps with K >= 1"):
        PoseTrajectory(np.zeros(0), np.zeros((0, 4, 4)))
    with pytest.raises(DataError, match="times are NaN/inf"):
        PoseTrajectory(np.array([0.0, np.nan]), poses)


def test_from_xyz_quat_sorts_and_drops_repeated_stamps():
    q = np.array([[0, 0, 0, 1.0], [0, 0, np.sin(0.25), np.cos(0.25)], [0, 0, 0, 1.0]])
    traj = PoseTrajectory.from_xyz_quat([1.0, 0.0, 1.0], [[1, 0, 0], [0, 0, 0], [9, 9, 9]], q)
    assert traj.times_s.tolist() == [0.0, 1.0]
    assert np.allclose(traj.T_world_body[1, :3, 3], [1, 0, 0])  # the first row of stamp 1
    with pytest.raises(DataError, match="zero-length quaternion"):
        PoseTrajectory.from_xyz_quat([0.0], [[0, 0, 0]], [[0, 0, 0, 0]])
    with pytest.raises(DataError, match="one position and quaternion per stamp"):
        PoseTrajectory.from_xyz_quat([0.0, 1.0], [[0, 0, 0]], q[:2])


def test_velocity_at_recovers_a_sampled_twist():
    truth = ConstantVelocity((10.0, 0.5, 0.0), (0.0, 0.02, 0.4))
    t = np.arange(0.0, 1.0, 0.005)  # a 200 Hz pose stream
    traj = PoseTrajectory(t, truth(t))
    model = traj.velocity_at(0.5)
    assert np.allclose(model.twist, truth.twist, atol=1e-6)
    assert np.allclose(model([0.6])[0], truth([0.6])[0], atol=1e-6)
