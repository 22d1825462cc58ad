"""From an object's visible points to its range and centre: the nearest-surface range, the
ground basis, the L-shape completion by the class's size."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.errors import DataError
from lidarcam.fusion.priors import class_prior
from lidarcam.fusion.shape import (
    TORSO_DEPTH_M,
    ground_basis,
    heading_spread,
    nearest_range_m,
    object_box,
)

UP = np.array([0.0, 0.0, 1.0])  # a LiDAR-like reference frame: x forward, y left, z up
GROUND_Z = -1.7


def car_surface(rng, lo, hi, n=600):
    """Points on the faces of an axis-aligned box (lo, hi) that a sensor at the origin sees
    (the rear face x = lo[0] and the side facing y = 0), with 1 cm noise."""
    rear = np.column_stack(
        [np.full(n, lo[0]), rng.uniform(lo[1], hi[1], n), rng.uniform(lo[2], hi[2], n)]
    )
    side_y = lo[1] if lo[1] > 0 else hi[1]
    side = np.column_stack(
        [rng.uniform(lo[0], hi[0], n), np.full(n, side_y), rng.uniform(lo[2], hi[2], n)]
    )
    return np.vstack([rear, side]) + rng.normal(0, 0.01, (2 * n, 3))


@pytest.mark.parametrize("up", [UP, np.array([0.0, -1.0, 0.0]), np.array([0.3, 0.1, 0.9])])
def test_ground_basis_is_orthonormal_with_up_last(up):
    basis = ground_basis(up)
    np.testing.assert_allclose(basis @ basis.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(basis[2], up / np.linalg.norm(up))
    assert np.linalg.det(basis) == pytest.approx(1.0)


def test_nearest_range_ignores_a_stray_return(rng):
    points = np.column_stack([rng.uniform(10, 12, 500), np.zeros(500), np.zeros(500)])
    points[0] = (2.0, 0.0, 0.0)  # one stray return close to the sensor
    assert 10.0 <= nearest_range_m(points, 0.02) < 10.2
    assert nearest_range_m(points[:2]) == pytest.approx(2.0)  # too few to drop any


def test_car_seen_from_behind_and_aside_is_completed_to_its_size(rng):
    prior = class_prior("Car")  # 1.53 high, 1.63 wide, 3.88 long
    lo = np.array([15.0, 2.0, GROUND_Z])
    hi = lo + [prior.length_m, prior.width_m, prior.height_m]
    points = car_surface(rng, lo, hi)
    # Only the near 1.5 m of the side is visible (the rest is occluded).
    points = points[points[:, 0] < lo[0] + 1.5]
    centre, distance = object_box(points, prior, ground_basis(UP), GROUND_Z)
    np.testing.assert_allclose(centre, (lo + hi) / 2, atol=0.1)
    assert distance == pytest.approx(np.linalg.norm([lo[0], lo[1], 0.0]), abs=0.05)


def test_small_object_faces_the_sensor(rng):
    prior = class_prior("Pedestrian")
    points = np.column_stack(
        [np.full(80, 8.0), rng.uniform(-0.3, 0.3, 80), rng.uniform(GROUND_Z, 0.0, 80)]
    )
    centre, distance = object_box(points, prior, ground_basis(UP), GROUND_Z)
    # A person's box is centred on the body the LiDAR sees, and reaches ahead of it by half
    # of what the box holds beyond the torso (swinging arms and legs).
    assert centre[0] == pytest.approx(8.0, abs=0.05)
    assert centre[2] == pytest.approx((GROUND_Z + 0.0) / 2, abs=0.05)
    assert distance == pytest.approx(8.0 - (prior.width_m - TORSO_DEPTH_M) / 2, abs=0.05)


def test_unknown_ground_uses_the_class_height(rng):
    prior = class_prior("Car")
    top = GROUND_Z + prior.height_m
    points = np.column_stack(
        [np.full(100, 10.0), rng.uniform(-0.8, 0.8, 100), rng.uniform(top - 0.3, top, 100)]
    )
    centre, _ = object_box(points, prior, ground_basis(UP), None)
    assert centre[2] == pytest.approx(top - prior.height_m / 2, abs=0.05)


# ---------------------------------------------------------------- heading spread
CAR = class_prior("Car")
PERSON = class_prior("Pedestrian")


def _segment(a, b, n):
    return np.asarray(a, float) + np.linspace(0.0, 1.0, n)[:, None] * np.subtract(b, a)


GROUND_XY = np.eye(3)  # x, y horizontal, z up


def test_a_clean_l_shape_supports_one_heading():
    """A car's rear face and side, seen diagonally: one heading fits, the distance is fixed."""
    rng = np.random.default_rng(3)
    corner = np.array([12.0, 3.0, 0.5])
    points = np.vstack(
        [_segment(corner, corner + [0, 1.8, 0], 40), _segment(corner, corner + [4.0, 0, 0], 80)]
    )
    points[:, :2] += rng.normal(0.0, 0.01, (len(points), 2))
    assert heading_spread(points, GROUND_XY, CAR) < 0.02


def test_points_that_fit_every_heading_leave_the_distance_open():
    """A ring fits every heading alike; the nearest point of the rectangle spanning it moves
    between a face (15 - r) and a corner (15 - r * sqrt 2) as the heading turns: from any
    best heading, at least half that change and at most all of it."""
    a = np.radians(np.arange(0.0, 360.0, 2.0))
    ring = np.c_[15 + 0.9 * np.cos(a), 0.9 * np.sin(a), np.zeros_like(a)]
    change = 0.9 * (np.sqrt(2) - 1)
    assert change / 2 - 0.01 <= heading_spread(ring, GROUND_XY, CAR) <= change + 0.01
    # people have no rectangle (they face the sensor), nor have two points one
    assert heading_spread(ring, GROUND_XY, PERSON) == 0.0
    assert heading_spread(ring[:2], GROUND_XY, CAR) == 0.0


def test_heading_spread_checks_its_points():
    with pytest.raises(DataError, match=r"expected an \(N, 3\) array, got shape \(5, 2\)"):
        heading_spread(np.zeros((5, 2)), GROUND_XY, CAR)
