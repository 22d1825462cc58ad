"""The simulated scene: the sensor plate's extrinsic, the room, the boards and their poses.

Frame: the LiDAR's (x forward, y left, z up, metres; the LiDAR is level at
``lidar_height_m`` above a flat ground). The room: four walls, a few boxes off to the sides
and behind (:func:`build_static_scene`), and per pose one checkerboard on a thin stand
(:func:`board_planes`). A camera on the same plate looks forward (:func:`nominal_extrinsic`:
the usual axis swap plus a few degrees and 10-30 cm of offset).

Board poses (:func:`sample_board_poses`) are drawn at ``distance_m`` (range of the pattern
centre from the camera) with yaw/pitch/roll up to ``max_tilt_deg`` about the board axes, kept
only when the whole board is in the image (with a margin), inside the LiDAR's vertical field
of view, above the ground, crossed by at least ``min_rings`` scan lines, and its normal
differs from the normals already drawn by ``min_normal_separation_deg``. With
``pose_fov="common"`` the vertical window and ring test use the field of view shared by every
model in :data:`LIDAR_MODELS` (-15..+2 deg) and the VLP-16's rings, so one seed gives the
*same* board poses for every LiDAR model: use it to compare models.
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from lidarcam.board import Board
from lidarcam.camera import CameraModel
from lidarcam.datasets.sim.lidar_models import (
    LIDAR_MODELS,
    LidarModel,
    get_lidar_model,
    scan_directions,
)
from lidarcam.datasets.sim.raycast import (
    BOARD,
    BOX,
    STAND,
    WALL,
    Ground,
    Planes,
    cast_rays,
    edge_points,
    rectangle,
)
from lidarcam.datasets.sim.render import Texture
from lidarcam.datasets.sim.settings import (
    EXTRINSIC_STREAM,
    POSES_STREAM,
    SCENE_STREAM,
    SimSettings,
    stream_rng,
)
from lidarcam.errors import ConfigError
from lidarcam.geometry import invert_transform, make_transform, transform_points

log = logging.getLogger(__name__)

# LiDAR axis swap: LiDAR x forward -> camera z, y left -> camera -x, z up -> camera -y.
R_CAM_LIDAR_AXES = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])

# ---------------------------------------------------------------- extrinsic and scene


def nominal_extrinsic(settings: SimSettings) -> np.ndarray:
    """T_cam_lidar (4, 4) of the run: explicit, or nominal plus the seed's jitter."""
    if settings.T_cam_lidar is not None:
        return np.asarray(settings.T_cam_lidar, float)
    rng = stream_rng(settings.seed, EXTRINSIC_STREAM)
    rpy = np.radians(np.asarray(settings.lidar_rpy_deg, float))
    rpy = rpy + np.radians(settings.extrinsic_jitter_deg) * rng.normal(size=3)
    R_small = Rotation.from_euler("ZYX", rpy[::-1]).as_matrix()  # Rz(yaw) Ry(pitch) Rx(roll)
    t = np.asarray(settings.lidar_in_cam_m, float) + settings.extrinsic_jitter_m * rng.normal(
        size=3
    )
    return make_transform(R_CAM_LIDAR_AXES @ R_small, t)


@dataclass(frozen=True)
class StaticScene:
    """The scene parts that stay put over a run, LiDAR frame.

    Attributes:
        planes: walls and box faces.
        ground: the ground plane (z = -lidar_height_m).
        texture: grey texture of the clutter in the images.
    """

    planes: Planes
    ground: Ground
    texture: Texture


def _box_faces(centre_xy, size, yaw: float, ground_z: float) -> Planes:
    w, d, h = size
    c = np.array([centre_xy[0], centre_xy[1], ground_z + h / 2])
    fwd = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    side = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    faces = [
        rectangle(c + fwd * d / 2, side, up, w / 2, h / 2, BOX),
        rectangle(c - fwd * d / 2, side, up, w / 2, h / 2, BOX),
        rectangle(c + side * w / 2, fwd, up, d / 2, h / 2, BOX),
        rectangle(c - side * w / 2, fwd, up, d / 2, h / 2, BOX),
        rectangle(c + up * h / 2, fwd, side, d / 2, w / 2, BOX),
    ]
    return Planes.concat(*faces)


def build_static_scene(settings: SimSettings) -> StaticScene:
    """Walls of a room around the plate and ``n_boxes`` boxes outside the front sector
    (they never hide the board from either sensor)."""
    rng = stream_rng(settings.seed, SCENE_STREAM)
    z0 = -settings.lidar_height_m
    wall_h = 3.0
    x_front = rng.uniform(10.0, 14.0)
    x_back = -rng.uniform(4.0, 7.0)
    y_left, y_right = rng.uniform(5.0, 8.0), -rng.uniform(5.0, 8.0)
    up = np.array([0.0, 0.0, 1.0])
    xs = (x_front + x_back) / 2
    ys = (y_left + y_right) / 2
    zc = z0 + wall_h / 2
    length_x = (x_front - x_back) / 2
    length_y = (y_left - y_right) / 2
    parts = [
        rectangle([x_front, ys, zc], [0, 1, 0], up, length_y, wall_h / 2, WALL),
        rectangle([x_back, ys, zc], [0, 1, 0], up, length_y, wall_h / 2, WALL),
        rectangle([xs, y_left, zc], [1, 0, 0], up, length_x, wall_h / 2, WALL),
        rectangle([xs, y_right, zc], [1, 0, 0], up, length_x, wall_h / 2, WALL),
    ]
    placed = 0
    for _ in range(200 * max(settings.n_boxes, 1)):
        if placed >= settings.n_boxes:
            break
        size = rng.uniform(0.4, 1.2, 3)
        azimuth = np.radians(rng.uniform(60.0, 300.0))
        r = rng.uniform(2.5, 7.0)
        x, y = r * np.cos(azimuth), r * np.sin(azimuth)
        half_extent = np.degrees(np.arctan(0.5 * np.hypot(size[0], size[1]) / r))
        off_front = abs((np.degrees(azimuth) + 180.0) % 360.0 - 180.0)
        margin = 0.75 * max(size[0], size[1])
        inside = (x_back + margin < x < x_front - margin) and (
            y_right + margin < y < y_left - margin
        )
        if off_front - half_extent < 55.0 or not inside:
            continue
        parts.append(_box_faces((x, y), size, rng.uniform(0, np.pi), z0))
        placed += 1
    ground = Ground(np.array([0.0, 0.0, 1.0]), z0)
    return StaticScene(Planes.concat(*parts), ground, Texture.random(rng))


def board_planes(
    board: Board, T_lidar_board: np.ndarray, lidar_height_m: float, stand: bool
) -> Planes:
    """The board (index 0, axes = board x and y, centre = backing-board centre) and its
    stand, LiDAR frame. The stand is a 5 cm post from the ground up to the board's height,
    far enough behind the board that it never pierces it."""
    R, t = T_lidar_board[:3, :3], T_lidar_board[:3, 3]
    centre = R @ board.board_center + t
    w, h = board.board_size_m
    parts = [rectangle(centre, R[:, 0], R[:, 1], w / 2, h / 2, BOARD)]
    if stand:
        n = R[:, 2]  # away from the sensors
        up_component = max(0.0, float(n[2]))
        top = centre + (0.05 + 0.6 * up_component + 0.02) * n
        bottom_z = -lidar_height_m
        if top[2] > bottom_z + 0.05:
            towards = -top / np.linalg.norm(top)
            side = np.cross([0.0, 0.0, 1.0], towards)
            side /= np.linalg.norm(side)
            mid = np.array([top[0], top[1], (top[2] + bottom_z) / 2])
            parts.append(rectangle(mid, side, [0, 0, 1], 0.025, (top[2] - bottom_z) / 2, STAND))
    return Planes.concat(*parts)


# ---------------------------------------------------------------- board poses


def _pose_window(settings: SimSettings) -> tuple[tuple[float, float], LidarModel]:
    """Vertical window (deg) the board must lie in, and the model whose rings are counted."""
    if settings.pose_fov == "common":
        lo = max(m.elevation_range_deg[0] for m in LIDAR_MODELS.values())
        hi = min(m.elevation_range_deg[1] for m in LIDAR_MODELS.values())
        return (lo, hi), LIDAR_MODELS["vlp16"]
    model = settings.lidar_model
    return model.elevation_range_deg, model


@functools.lru_cache(maxsize=8)
def _nominal_scan(name: str) -> tuple[np.ndarray, np.ndarray]:
    dirs, ring, _ = scan_directions(get_lidar_model(name))
    return dirs.astype(np.float32), ring


def count_board_rings(
    model: LidarModel, board: Board, T_lidar_board: np.ndarray, min_points: int = 3
) -> int:
    """Scan lines of ``model`` with at least ``min_points`` returns on the board (no noise,
    nothing in front of the board)."""
    planes = board_planes(board, T_lidar_board, 1.0, stand=False)
    dirs, ring = _nominal_scan(model.name)
    hits = cast_rays(np.zeros(3), dirs, planes, t_max=model.max_range_m)
    counts = np.bincount(ring[hits.plane == 0], minlength=model.n_beams)
    return int((counts >= min_points).sum())


def sample_board_poses(
    settings: SimSettings, camera: CameraModel, T_cam_lidar: np.ndarray
) -> list[np.ndarray]:
    """``n_poses`` board poses T_cam_board (4, 4) meeting the constraints of
    :class:`SimSettings` (see the module docstring). Deterministic in ``seed``; with
    ``pose_fov="common"`` independent of the LiDAR model."""
    rng = stream_rng(settings.seed, POSES_STREAM)
    board = settings.board
    T_lidar_cam = invert_transform(T_cam_lidar)
    outline = edge_points(board.outer_corner_points())
    (el_lo, el_hi), ring_model = _pose_window(settings)
    margin_deg = 0.3
    m = settings.image_margin_px
    min_sep = settings.min_normal_separation_deg
    cos_view = np.cos(np.radians(settings.max_view_angle_deg))
    poses: list[np.ndarray] = []
    normals: list[np.ndarray] = []
    failures, attempts = 0, 0
    max_attempts = 4000 * settings.n_poses
    while len(poses) < settings.n_poses:
        attempts += 1
        if attempts > max_attempts:
            raise ConfigError(
                f"could only place {len(poses)} of {settings.n_poses} board poses after "
                f"{max_attempts} tries: relax distance_m, min_rings, pose_fov or image margin"
            )
        if failures > 400:  # crowded: allow closer normals rather than give up
            min_sep *= 0.8
            failures = 0
        uv = rng.uniform(
            [0.1 * camera.width, 0.1 * camera.height], [0.9 * camera.width, 0.9 * camera.height]
        )
        ray = camera.unproject(uv[None])[0]
        origin = ray * rng.uniform(*settings.distance_m)
        tilt = np.radians(rng.uniform(-settings.max_tilt_deg, settings.max_tilt_deg, 3))
        R_cam_board = Rotation.from_euler("XYZ", tilt).as_matrix()
        T_cam_board = make_transform(R_cam_board, origin)
        failures += 1
        if R_cam_board[0, 0] + R_cam_board[1, 1] <= 0.2:
            continue  # keep the canonical board frame (x to the image right, y down)
        normal = R_cam_board[:, 2]
        centre_cam = transform_points(T_cam_board, board.board_center[None])[0]
        if normal @ centre_cam / np.linalg.norm(centre_cam) < cos_view:
            continue
        outline_cam = transform_points(T_cam_board, outline)
        proj, ok = camera.project(outline_cam)
        if not ok.all():
            continue
        if (
            proj[:, 0].min() < m
            or proj[:, 1].min() < m
            or proj[:, 0].max() > camera.width - 1 - m
            or proj[:, 1].max() > camera.height - 1 - m
        ):
            continue
        outline_lidar = transform_points(T_lidar_cam, outline_cam)
        if outline_lidar[:, 2].min() < -settings.lidar_height_m + 0.25:
            continue
        elevation = np.degrees(
            np.arctan2(outline_lidar[:, 2], np.hypot(outline_lidar[:, 0], outline_lidar[:, 1]))
        )
        if elevation.min() < el_lo + margin_deg or elevation.max() > el_hi - margin_deg:
            continue
        if (
            normals
            and min(np.degrees(np.arccos(np.clip(np.array(normals) @ normal, -1, 1)))) < min_sep
        ):
            continue
        T_lidar_board = T_lidar_cam @ T_cam_board
        if (
            settings.min_rings
            and count_board_rings(ring_model, board, T_lidar_board) < settings.min_rings
        ):
            continue
        poses.append(T_cam_board)
        normals.append(normal)
        failures = 0
    log.debug("placed %d board poses in %d tries", len(poses), attempts)
    return poses
