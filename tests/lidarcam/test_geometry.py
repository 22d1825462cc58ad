"""Transforms and rotations: round trips, conversions, validation."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.errors import DataError
from lidarcam.geometry import (
    check_transform,
    invert_transform,
    make_transform,
    quat_xyzw_from_rotation,
    rotation_from_quat_xyzw,
    rotation_from_rotvec,
    rotation_from_rpy,
    rpy_from_rotation,
    transform_points,
)


def random_transform(rng) -> np.ndarray:
    return make_transform(rotation_from_rotvec(rng.normal(size=3)), rng.normal(size=3))


def test_transform_inverse_round_trip(rng):
    T = random_transform(rng)
    np.testing.assert_allclose(T @ invert_transform(T), np.eye(4), atol=1e-12)
    pts = rng.normal(size=(20, 3))
    back = transform_points(invert_transform(T), transform_points(T, pts))
    np.testing.assert_allclose(back, pts, atol=1e-12)


def test_rotation_conversions_round_trip(rng):
    R = rotation_from_rotvec(rng.normal(size=3) * 0.5)
    np.testing.assert_allclose(rotation_from_rpy(*rpy_from_rotation(R)), R, atol=1e-12)
    np.testing.assert_allclose(rotation_from_quat_xyzw(quat_xyzw_from_rotation(R)), R, atol=1e-12)
    # R = Rz(yaw) Ry(pitch) Rx(roll)
    roll, pitch, yaw = 0.1, -0.2, 0.3
    cz, sz, cy, sy, cx, sx = (
        np.cos(yaw),
        np.sin(yaw),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(roll),
        np.sin(roll),
    )
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    np.testing.assert_allclose(rotation_from_rpy(roll, pitch, yaw), Rz @ Ry @ Rx, atol=1e-12)


def test_check_transform_branches():
    with pytest.raises(DataError, match=r"expected a 4x4 transform, got shape \(3, 4\)"):
        check_transform(np.zeros((3, 4)))
    bad = np.eye(4)
    bad[3, 0] = 1
    with pytest.raises(DataError, match="last row must be"):
        check_transform(bad)
    scaled = np.eye(4) * 2
    scaled[3, 3] = 1
    with pytest.raises(DataError, match="not a rotation"):
        check_transform(scaled)
    nan = np.eye(4)
    nan[0, 3] = np.nan
    with pytest.raises(DataError, match="NaN/inf"):
        check_transform(nan)


def test_check_transform_remembers_only_what_passed_with_that_tolerance():
    """A transform checked once is not checked again, but only for the tolerance it passed
    with: nearly orthonormal passes at 1e-4 and still fails at 1e-6, before and after."""
    near = make_transform(rotation_from_rpy(0.1, 0.2, 0.3) * (1 + 2e-5), [1.0, 2.0, 3.0])
    for _ in range(2):
        assert check_transform(near, tol=1e-4) is not None
        with pytest.raises(DataError, match="not a rotation"):
            check_transform(near, tol=1e-6)
    moved = near.copy()
    moved[0, 0] = 5.0  # another matrix: checked again
    with pytest.raises(DataError, match="not a rotation"):
        check_transform(moved, tol=1e-4)
