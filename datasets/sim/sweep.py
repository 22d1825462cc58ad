"""One simulated LiDAR sweep through the scene: ranges with noise, rings, times, intensities.

Beam elevations and the azimuth step come from the data sheet
(:mod:`lidarcam.datasets.sim.lidar_models`); ranges get gaussian noise along the ray and an
optional per-beam constant offset; intensities follow the material (board brighter than the
clutter, white squares brighter than black ones, ground darkest) times an incidence-angle
factor, plus noise.
"""

from __future__ import annotations

import numpy as np

from lidarcam.board import Board
from lidarcam.clouds import PointCloud
from lidarcam.datasets.sim.lidar_models import LidarModel, scan_directions
from lidarcam.datasets.sim.raycast import (
    BOARD,
    BOX,
    GROUND_HIT,
    NO_HIT,
    STAND,
    WALL,
    Ground,
    Planes,
    cast_rays,
)
from lidarcam.datasets.sim.render import is_black_square

# LiDAR intensities (0-255) per material before the incidence-angle factor.
INTENSITY = {"white": 100.0, "black": 60.0, STAND: 22.0, WALL: 30.0, BOX: 40.0, "ground": 8.0}


def simulate_sweep(
    model: LidarModel,
    planes_lidar: Planes,
    ground: Ground | None,
    board: Board,
    range_noise_m: float,
    rng: np.random.Generator,
    elevations_deg: np.ndarray | None = None,
    intensity_noise: float = 3.0,
    range_bias_m: np.ndarray | None = None,
) -> tuple[PointCloud, np.ndarray]:
    """One sweep of ``model`` through a scene whose plane 0 is the board.

    ``range_bias_m`` ((B,) metres, ring order) is added to every range of that beam.

    Returns:
        cloud: PointCloud with xyz (N, 3) metres (LiDAR frame) and fields ``intensity``
            (float32, 0-255), ``ring`` (uint16, 0 = lowest beam), ``time`` (float32 s from
            the start of the sweep), in firing order; rays without a return are absent;
        board_indices: (K,) int64 indices of the points that hit the board.
    """
    step = model.azimuth_step_deg
    dirs, ring, time_s = scan_directions(model, elevations_deg, rng.uniform(0.0, step))
    hits = cast_rays(
        np.zeros(3), dirs, planes_lidar, ground, t_min=model.min_range_m, t_max=model.max_range_m
    )
    keep = hits.plane != NO_HIT
    dirs, ring, time_s = dirs[keep], ring[keep], time_s[keep]
    plane = hits.plane[keep]
    distance = hits.t[keep] + rng.normal(0.0, range_noise_m, plane.shape)
    if range_bias_m is not None:
        distance += np.asarray(range_bias_m, float)[ring]
    xyz = dirs * distance[:, None]
    material = np.full(plane.shape, -1, np.int64)
    on_plane = plane >= 0
    material[on_plane] = planes_lidar.material[plane[on_plane]]
    reflect = np.full(plane.shape, INTENSITY["ground"])
    for code in (STAND, WALL, BOX):
        reflect[material == code] = INTENSITY[code]
    on_board = material == BOARD
    if on_board.any():
        c = board.board_center
        black = is_black_square(hits.a[keep][on_board] + c[0], hits.b[keep][on_board] + c[1], board)
        reflect[on_board] = np.where(black, INTENSITY["black"], INTENSITY["white"])
    normals = np.zeros_like(dirs)
    normals[on_plane] = planes_lidar.normal[plane[on_plane]]
    normals[plane == GROUND_HIT] = ground.normal if ground is not None else 0.0
    cos_inc = np.abs((normals * dirs).sum(axis=1))
    intensity = reflect * (0.6 + 0.4 * cos_inc) + rng.normal(0.0, intensity_noise, plane.shape)
    fields = {
        "intensity": np.clip(intensity, 0, 255).astype(np.float32),
        "ring": ring.astype(np.uint16),
        "time": time_s.astype(np.float32),
    }
    return PointCloud(xyz, fields), np.flatnonzero(on_board).astype(np.int64)
