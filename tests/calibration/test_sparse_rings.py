"""Upright boards with sparse rings: only the edges the rings cross count, the solvers drop
the corners the board's size alone placed, and the consistency check ignores the direction
a capture does not determine."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from synthetic_features import BOARD, CAMERA, T_TRUE, make_capture
from test_lidar_board import board_rect, room, sweep

from lidarcam.calibration import SolverSettings, capture_error, detect_lidar_board
from lidarcam.calibration.rectangle import determined_edges
from lidarcam.calibration.residuals import build_problem
from lidarcam.geometry import invert_transform, make_transform, rotation_from_rpy

HALF = np.array([0.30, 0.40])


def rings_across(theta_deg: float, spacing_m: float = 0.08) -> np.ndarray:
    """End points of level rings (every ``spacing_m``) across a 0.6 x 0.8 rectangle turned
    by ``theta_deg`` in the plane (2-D, rectangle centred at the origin)."""
    t = np.radians(theta_deg)
    R = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
    ends = []
    for y in np.arange(-0.6, 0.6, spacing_m) + 0.013:
        xs = np.linspace(-1, 1, 4001)
        local = np.stack([xs, np.full_like(xs, y)], 1) @ R  # world line in rectangle axes
        inside = np.all(np.abs(local) <= HALF, axis=1)
        if inside.sum() >= 2:
            idx = np.flatnonzero(inside)
            ends += [[xs[idx[0]], y], [xs[idx[-1]], y]]
    return np.array(ends)


def test_level_rings_determine_only_the_side_edges():
    ok = determined_edges(rings_across(0.0), np.zeros(2), 0.0, (0.6, 0.8), 0.03)
    assert ok.tolist() == [False, True, False, True]  # edges y = -h/2, x = w/2, y = h/2, x = -w/2


def test_rings_at_45_degrees_determine_every_edge():
    edges = rings_across(45.0)
    assert determined_edges(edges, np.zeros(2), np.radians(45.0), (0.6, 0.8), 0.03).all()


def test_end_points_at_the_corners_count_for_no_edge():
    corners = np.array([[0.3, 0.39], [-0.3, 0.39], [0.3, -0.39], [-0.3, -0.39]])
    assert not determined_edges(corners, np.zeros(2), 0.0, (0.6, 0.8), 0.03).any()
    assert not determined_edges(np.zeros((0, 2)), np.zeros(2), 0.0, (0.6, 0.8), 0.03).any()


@pytest.mark.parametrize(
    "centre, roll_deg, determined",
    [((2.5, 0.3, -0.1), 0.0, False), ((3.0, -0.8, 0.0), 45.0, True)],
)
def test_lidar_board_says_which_corners_the_rings_determine(centre, roll_deg, determined):
    true = board_rect(centre, 0.0, roll_deg)
    cloud, _ = sweep([true, *room()], np.random.default_rng(7))
    found = detect_lidar_board(cloud, BOARD)
    assert found.corners_determined.tolist() == [determined] * 4
    assert found.extent_determined is determined
    if not determined:  # the free direction is the board's vertical (its height axis)
        (free,) = found.free_directions_lidar
        assert abs(free @ true.v) > 0.99


def upright_capture(rng, shift_m: float, cid: str):
    """A capture of an upright board whose LiDAR corners sit ``shift_m`` too high (placed by
    the board's size, not by data) and are marked as such."""
    yaw = rng.uniform(-0.5, 0.5)
    R_yaw = np.array([[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]])
    t = [rng.uniform(-0.5, 0.5), rng.uniform(-0.2, 0.2), rng.uniform(2.0, 4.0)]
    T_cam_board = make_transform(R_yaw, t)  # turned about the camera's vertical only
    cap = make_capture(rng, T_cam_board, cid=cid)
    up_lidar = invert_transform(T_TRUE)[:3, :3] @ T_cam_board[:3, 1]  # board y, in the LiDAR
    lidar = dataclasses.replace(
        cap.lidar,
        corners_lidar=cap.lidar.corners_lidar + shift_m * up_lidar,
        corners_determined=np.zeros(4, bool),
        free_directions_lidar=up_lidar[None],
    )
    return dataclasses.replace(cap, lidar=lidar)


def test_capture_error_ignores_the_direction_the_capture_does_not_determine():
    cap = upright_capture(np.random.default_rng(1), 0.06, "c")
    err = capture_error(T_TRUE, cap.image, cap.lidar, CAMERA)
    assert err.translation_error_m < 1e-9 and err.reprojection_error_px < 1e-6
    pinned = dataclasses.replace(cap.lidar, free_directions_lidar=np.zeros((0, 3)))
    assert capture_error(T_TRUE, cap.image, pinned, CAMERA).translation_error_m == pytest.approx(
        0.06, abs=1e-6
    )


def test_solvers_weight_only_what_the_rings_determine():
    rng = np.random.default_rng(2)
    upright = [upright_capture(rng, 0.0, f"u{k}") for k in range(2)]
    upright = [
        dataclasses.replace(c, lidar=dataclasses.replace(c.lidar, free_sigma_m=0.01))
        for c in upright
    ]
    part = make_capture(rng, make_transform(rotation_from_rpy(0.3, 0.0, 0.2), [0, 0, 3.0]))
    part = dataclasses.replace(  # two corners of edges no ring reached, nothing free
        part, lidar=dataclasses.replace(part.lidar, corners_determined=np.r_[True, True, 0, 0])
    )
    tilted = make_capture(rng, make_transform(rotation_from_rpy(0.0, 0.0, 0.7), [0, 0, 3.0]))
    s = SolverSettings()
    prob = build_problem([*upright, part, tilted], T_TRUE, BOARD, CAMERA, s)
    assert prob.capture_of["corner"].tolist() == [0] * 4 + [1] * 4 + [2] * 2 + [3] * 4
    # upright: the vertical component weighted as the centre's real uncertainty (4 corners
    # share it: 2 x 1 cm each) relative to the corner sigma's floor; the rest in full
    scale = s.sigma_floor_fraction * s.corner_sigma_m / 0.02
    up = upright[0].image.T_cam_board[:3, 1]
    side = upright[0].image.T_cam_board[:3, 0]
    W = prob.corner_W[0]
    np.testing.assert_allclose(W @ up, scale * up, atol=0.02)
    np.testing.assert_allclose(W @ side, side, atol=0.02)
    np.testing.assert_allclose(prob.corner_W[8:], np.tile(np.eye(3), (6, 1, 1)))
    # the joint solver sees the same weights in each board's frame (board y: its vertical)
    from lidarcam.calibration.joint import refine_joint

    T, info = refine_joint([*upright, part, tilted], T_TRUE, CAMERA, BOARD, s)
    assert np.linalg.norm(T[:3, 3] - T_TRUE[:3, 3]) < 1e-3


def test_a_capture_with_a_wrong_free_direction_is_not_rejected():
    """Upright boards whose corners sit up to 8 cm off vertically (as when the rings fall
    unevenly between the top and bottom edges): the solve keeps them all, unbiased."""
    from lidarcam.calibration import solve_extrinsic

    rng = np.random.default_rng(4)
    shifts = [0.0, 0.01, -0.01, 0.0, 0.08, -0.08, 0.0, 0.01]
    caps = [upright_capture(rng, s, f"u{k}") for k, s in enumerate(shifts)]
    # two tilted boards fix the vertical (planes whose normals are not level)
    for k, rpy in enumerate([(0.5, 0.0, 0.3), (-0.5, 0.2, -0.3)]):
        T = make_transform(rotation_from_rpy(*rpy), [0.2 * k, 0.1, 3.0])
        caps.append(make_capture(rng, T, cid=f"t{k}"))
    res = solve_extrinsic(caps, CAMERA, BOARD, SolverSettings())
    assert not res.rejected
    assert np.linalg.norm(res.T_cam_lidar[:3, 3] - T_TRUE[:3, 3]) < 0.005
