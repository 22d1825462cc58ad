"""A board tilted towards the sensor on the simulator's stand: the post crosses the board's
plane just below it, and those few returns (a stub on the next ring down) must not join the
board (they used to stretch its rectangle and move its centre by ~5 cm)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from lidarcam.calibration.lidar_board import detect_lidar_board
from lidarcam.calibration.lidar_stubs import board_explains_stub, stub_rings
from lidarcam.datasets.sim import SimSettings, Simulation
from lidarcam.geometry import make_transform


def _rot(axis: int, deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    i, j = [k for k in range(3) if k != axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def _pose(board, tilt_deg: float, yaw_deg: float, roll_deg: float, t_cam) -> np.ndarray:
    """T_cam_board (simulator frame): the board centre at ``t_cam``, turned ``yaw_deg`` about
    the camera's vertical, tilted ``tilt_deg`` about its horizontal (top edge towards the
    camera for > 0) and turned ``roll_deg`` in its own plane."""
    R = _rot(1, yaw_deg) @ _rot(0, tilt_deg) @ _rot(2, roll_deg)
    return make_transform(R, np.asarray(t_cam, float) - R @ board.board_center)


@pytest.mark.parametrize(
    "tilt_deg, yaw_deg, roll_deg, t_cam",
    [
        (40.0, 20.0, 0.0, (-0.7, -0.4, 2.0)),  # top edge towards the camera: the post pierces
        (35.0, -15.0, 0.0, (0.6, -0.3, 2.2)),  # the plane just below the board
        (40.0, 20.0, 25.0, (-0.7, -0.4, 2.0)),  # the same, turned: short corner rings stay
    ],
)
def test_tilted_board_on_its_stand_leaves_the_post_out(tilt_deg, yaw_deg, roll_deg, t_cam):
    sim = Simulation.prepare(
        SimSettings(lidar="vlp16", n_poses=1, seed=0, range_noise_m=0.02, render_images=False)
    )
    sim = replace(sim, poses_T_cam_board=[_pose(sim.board, tilt_deg, yaw_deg, roll_deg, t_cam)])
    cap = sim.capture(0)
    R, t = cap.T_lidar_board[:3, :3], cap.T_lidar_board[:3, 3]
    centre = R @ sim.board.board_center + t
    found = detect_lidar_board(cap.cloud, sim.board, board_hint_lidar=centre)
    err = found.center_lidar - centre
    free = found.free_directions_lidar  # rings parallel to an edge leave it to +/- a spacing
    err_determined = err - free.T @ (free @ err)
    assert np.linalg.norm(err_determined) < 0.01
    sigma_free = found.free_sigma_m if len(free) else 0.0
    assert np.linalg.norm(err) < 0.01 + 3 * sigma_free
    assert np.isin(cap.board_indices, found.indices).mean() > 0.98  # no board ring lost
    stand = ~np.isin(found.indices, cap.board_indices)
    assert stand.sum() <= 0.01 * len(found.indices)  # the post, if any, only where the board is


def _rings_on_rectangle(half, centre, theta_deg, spacing, step, rng):
    """Points of horizontal scan lines (spaced ``spacing``, samples ``step`` apart) inside a
    rectangle turned by ``theta_deg``, at distance 3 m in front of a sensor at the origin
    (plane x = 3, in-plane axes y and z)."""
    c, s = np.cos(np.radians(theta_deg)), np.sin(np.radians(theta_deg))
    ys, zs = np.meshgrid(np.arange(-1, 1, step), np.arange(-1, 1, spacing))
    q = np.stack([ys.ravel(), zs.ravel()], 1) + rng.uniform(0, step, (1, 2))
    local = (q - centre) @ np.array([[c, -s], [s, c]])
    keep = np.all(np.abs(local) <= half, axis=1)
    ring = np.round((q[:, 1] + 1) / spacing).astype(int)
    return q[keep], ring[keep]


def test_a_stub_beyond_the_board_is_found_and_a_corner_ring_is_explained():
    rng = np.random.default_rng(1)
    half = np.array([0.305, 0.425])
    q, ring = _rings_on_rectangle(half, np.zeros(2), 0.0, 0.08, 0.01, rng)
    post = np.stack([np.arange(-0.02, 0.025, 0.01), np.full(5, q[:, 1].min() - 0.08)], 1)
    q = np.vstack([q, post])
    ring = np.r_[ring, np.full(len(post), ring.min() - 1)]
    pts = np.stack([np.full(len(q), 3.0), q[:, 0], q[:, 1]], 1)
    basis = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    low, high, directions, gap = stub_rings(pts, q, ring, np.array([-1.0, 0, 0]), basis)
    assert low + high == [ring.min()]
    kept = q[ring != ring.min()]
    u = directions[ring.min()]
    assert not board_explains_stub(kept, post, u, half, gap)  # a post: no board ends there
    # a board turned 30 deg in its plane: its corner rings are short, and the board's own
    q, ring = _rings_on_rectangle(half, np.zeros(2), 30.0, 0.08, 0.01, rng)
    pts = np.stack([np.full(len(q), 3.0), q[:, 0], q[:, 1]], 1)
    low, high, directions, gap = stub_rings(pts, q, ring, np.array([-1.0, 0, 0]), basis)
    assert low and high  # the corners look like stubs ...
    c, s = np.cos(np.radians(30.0)), np.sin(np.radians(30.0))
    to_board = np.array([[c, s], [-s, c]])  # ... that the board, at its angle, explains
    for r in (low[0], high[0]):
        kept, stub = q[ring != r] @ to_board.T, q[ring == r] @ to_board.T
        assert board_explains_stub(kept, stub, to_board @ directions[r], half, gap)
