"""Ray casting: rectangles and the ground, nearest hits, in-plane coordinates, frames."""

from __future__ import annotations

import numpy as np

from lidarcam.datasets.sim.raycast import (
    BOARD,
    GROUND_HIT,
    NO_HIT,
    WALL,
    Ground,
    Planes,
    cast_rays,
    edge_points,
    rectangle,
)
from lidarcam.geometry import make_transform


def test_rectangle_normalises_its_axes():
    r = rectangle([1.0, 2.0, 3.0], [0, 2, 0], [0, 0, 5], 0.5, 0.25, WALL)
    assert len(r) == 1 and r.material.tolist() == [WALL]
    np.testing.assert_allclose(r.axis_u, [[0, 1, 0]])
    np.testing.assert_allclose(r.normal, [[1, 0, 0]])
    assert len(Planes.empty()) == 0 and len(Planes.concat(r, r, Planes.empty())) == 2


def test_nearest_rectangle_wins_and_hit_coordinates():
    near = rectangle([2.0, 0.0, 0.0], [0, 1, 0], [0, 0, 1], 0.5, 0.5, BOARD)
    far = rectangle([5.0, 0.0, 0.0], [0, 1, 0], [0, 0, 1], 3.0, 3.0, WALL)
    planes = Planes.concat(near, far)
    dirs = np.array([[1.0, 0.0, 0.0], [1.0, 0.2, 0.1], [1.0, 0.5, 0.0], [-1.0, 0.0, 0.0]])
    hits = cast_rays(np.zeros(3), dirs, planes)
    assert hits.plane.tolist() == [0, 0, 1, NO_HIT]
    np.testing.assert_allclose(hits.t[:3], [2.0, 2.0, 5.0])  # ray parameter, not distance
    np.testing.assert_allclose([hits.a[1], hits.b[1]], [0.4, 0.2])
    assert np.isinf(hits.t[3])
    limited = cast_rays(np.zeros(3), dirs, planes, t_max=4.0)
    assert limited.plane.tolist() == [0, 0, NO_HIT, NO_HIT]


def test_ground_is_hit_only_from_above():
    ground = Ground(np.array([0.0, 0.0, 1.0]), -1.0)
    dirs = np.array([[1.0, 0.0, -0.5], [1.0, 0.0, 0.5], [0.0, 0.0, -1.0]], np.float32)
    hits = cast_rays(np.zeros(3), dirs, Planes.empty(), ground)
    assert hits.plane.tolist() == [GROUND_HIT, NO_HIT, GROUND_HIT]
    np.testing.assert_allclose(hits.t[[0, 2]], [2.0, 1.0])
    assert hits.t.dtype == np.float32  # float32 rays stay float32
    below = cast_rays(np.array([0.0, 0.0, -2.0]), dirs[2:], Planes.empty(), ground)
    assert below.plane.tolist() == [NO_HIT]


def test_planes_and_ground_in_another_frame(rng):
    planes = rectangle([2.0, 0.5, 0.0], [0, 1, 0], [0, 0, 1], 0.5, 0.5, BOARD)
    ground = Ground(np.array([0.0, 0.0, 1.0]), -1.3)
    T = make_transform(
        np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]), rng.normal(size=3)
    )
    moved, moved_ground = planes.transformed(T), ground.transformed(T)
    dirs = rng.normal(size=(200, 3)) + [3.0, 0.0, 0.0]
    origin = np.zeros(3)
    a = cast_rays(origin, dirs, planes, ground)
    b = cast_rays(T[:3, :3] @ origin + T[:3, 3], dirs @ T[:3, :3].T, moved, moved_ground)
    assert (a.plane == b.plane).all() and (a.plane == 0).any() and (a.plane == GROUND_HIT).any()
    np.testing.assert_allclose(a.t[a.plane != NO_HIT], b.t[b.plane != NO_HIT])
    np.testing.assert_allclose(moved.half_size, planes.half_size)


def test_edge_points_walk_the_outline():
    corners = np.array([[0.0, 0, 0], [1, 0, 0], [1, 2, 0], [0, 2, 0]])
    pts = edge_points(corners, per_edge=4)
    assert pts.shape == (16, 3)
    np.testing.assert_allclose(pts[[0, 4, 8, 12]], corners)  # each edge starts at its corner
    np.testing.assert_allclose(pts[1], [0.25, 0.0, 0.0])
    np.testing.assert_allclose(pts[-1], [0.0, 0.5, 0.0])  # the last edge runs back to corner 0
    assert edge_points(corners).shape == (96, 3)
