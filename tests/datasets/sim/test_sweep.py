"""One LiDAR sweep: board points exactly on the board, noise along the ray, intensities,
rings and times, returns outside the range limits dropped."""

from __future__ import annotations

import numpy as np

from lidarcam.datasets.sim.lidar_models import get_lidar_model
from lidarcam.datasets.sim.raycast import WALL, Ground, Planes, rectangle
from lidarcam.datasets.sim.settings import SimSettings
from lidarcam.datasets.sim.simulator import simulate_scene
from lidarcam.datasets.sim.sweep import simulate_sweep
from lidarcam.geometry import invert_transform, transform_points


def test_board_indices_are_exactly_the_points_on_the_board():
    scene = simulate_scene(SimSettings(n_poses=3, seed=2, range_noise_m=0.0, render_images=False))
    board = scene.board
    half = np.asarray(board.board_size_m) / 2
    for cap in scene.captures:
        local = transform_points(invert_transform(cap.T_lidar_board), cap.cloud.xyz)
        local[:, :2] -= board.board_center[:2]
        on_rect = (np.abs(local[:, 0]) <= half[0] + 1e-6) & (np.abs(local[:, 1]) <= half[1] + 1e-6)
        on_plane = np.abs(local[:, 2]) < 1e-6
        expected = np.flatnonzero(on_rect & on_plane)
        np.testing.assert_array_equal(cap.board_indices, expected)
        assert cap.board_indices.dtype == np.int64 and cap.board_indices.size > 50


def test_board_points_scatter_by_the_range_noise(vlp16_scene):
    sigma = vlp16_scene.simulation.settings.noise_m  # data sheet: 3 cm
    residuals = []
    for cap in vlp16_scene.captures:
        local = transform_points(invert_transform(cap.T_lidar_board), cap.cloud.xyz)
        residuals.append(local[cap.board_indices, 2])
    residuals = np.concatenate(residuals)
    # Noise is along the ray; the board is seen within ~65 deg of face-on.
    assert 0.4 * sigma < residuals.std() < 1.05 * sigma
    assert abs(residuals.mean()) < 0.2 * sigma


def test_board_is_brighter_than_clutter_and_ground_darkest(vlp16_scene):
    cap = vlp16_scene.captures[0]
    intensity = cap.cloud.fields["intensity"]
    board = np.zeros(len(cap.cloud), bool)
    board[cap.board_indices] = True
    below = cap.cloud.xyz[:, 2] < -vlp16_scene.simulation.settings.lidar_height_m + 0.1
    assert np.median(intensity[board]) > 2 * np.median(intensity[~board & ~below])
    assert np.median(intensity[below]) < np.median(intensity[~board & ~below])


def test_sweep_of_a_wall_and_the_ground():
    model = get_lidar_model("vlp16")
    wall = rectangle([5.0, 0.0, 0.0], [0, 1, 0], [0, 0, 1], 3.0, 2.0, WALL)
    ground = Ground(np.array([0.0, 0.0, 1.0]), -1.0)
    rng = np.random.default_rng(0)
    cloud, board = simulate_sweep(model, wall, ground, SimSettings().board, 0.0, rng)
    assert board.size == 0 and board.dtype == np.int64  # no plane 0 board in this scene
    assert set(cloud.fields) == {"intensity", "ring", "time"}
    assert cloud.fields["ring"].dtype == np.uint16 and cloud.fields["time"].dtype == np.float32
    on_wall = np.abs(cloud.xyz[:, 0] - 5.0) < 1e-9
    on_ground = np.abs(cloud.xyz[:, 2] + 1.0) < 1e-9
    assert on_wall.sum() > 100 and on_ground.sum() > 100
    assert (on_wall | on_ground).all()
    distance = np.linalg.norm(cloud.xyz, axis=1)
    assert distance.min() >= model.min_range_m and distance.max() <= model.max_range_m
    assert np.median(cloud.fields["intensity"][on_wall]) > np.median(
        cloud.fields["intensity"][on_ground]
    )
    empty, _ = simulate_sweep(model, Planes.empty(), None, SimSettings().board, 0.0, rng)
    assert len(empty) == 0
