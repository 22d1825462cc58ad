"""Synthetic checkerboard captures with known ground truth (``lidarcam simulate``).

The scene, in the LiDAR frame (x forward, y left, z up, metres; the LiDAR is level at
``lidar_height_m`` above a flat ground): a room of walls, a few boxes off to the sides and
behind, and per pose one checkerboard on a thin stand. A camera on the same plate looks
forward (``T_cam_lidar``: the usual axis swap plus a few degrees and 10-30 cm of offset).

Per pose the simulator

- ray-casts one LiDAR sweep (beam elevations and azimuth step from the data sheet, see
  :mod:`lidarcam.datasets.sim.lidar_models`) with gaussian range noise of ``range_noise_m``
  (1 sigma, metres, along the ray) and intensities (board brighter than the clutter, white
  squares brighter than black ones, ground darkest), and records which points hit the board;
- renders the camera image through the camera's distortion (``supersample`` x
  ``supersample`` rays per pixel on the board), then blur, vignetting and pixel noise.

Board poses are drawn at ``distance_m`` (range of the pattern centre from the camera) with
yaw/pitch/roll up to ``max_tilt_deg`` about the board axes, kept only when the whole board
is in the image (with a margin), inside the LiDAR's vertical field of view, above the
ground, crossed by at least ``min_rings`` scan lines, and its normal differs from the
normals already drawn by ``min_normal_separation_deg``. With ``pose_fov="common"`` the
vertical window and ring test use the field of view shared by every model in
:data:`LIDAR_MODELS` (-15..+2 deg) and the VLP-16's rings, so one seed gives the *same*
board poses for every LiDAR model: use it to compare models.

Common random numbers: every part draws from its own stream of ``seed`` (extrinsic, scene,
poses, beams, and per capture index the sweep and the image), so runs that differ in one
setting differ only there. In particular the first N poses of an M-pose run (N < M) are the
N-pose run, capture for capture, and changing ``range_noise_m`` scales the same standard
normal draws: a 40-pose folder also holds the 5-, 10- and 20-pose experiments.

Board frame and corner order: the true ``T_cam_board`` is always the *canonical* board frame
of :mod:`lidarcam.calibration.image_board` (board +z away from the camera, board x closest
to the image's right, y closest to down), and ``ground_truth/poseN_corners_px.npy`` holds
:meth:`Board.inner_corner_points` (x fastest) projected in that frame. The 5 x 7 pattern
(6 x 8 squares) looks the same after a 180 degree turn, so OpenCV's
``findChessboardCornersSB(gray, (5, 7))`` returns these corners either in that order or
reversed (mostly reversed: 56 of 60 default poses in one run); compare with both orders, or pass
the detection through ``canonical_board_pose`` first. Detection measured on 30 + 30 default
pinhole and fisheye poses: found in all, median error 0.05 px with ``CALIB_CB_ACCURACY``
(max 0.66 px, at the most oblique views), max 0.27 px after ``cv2.cornerSubPix``.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from lidarcam.board import Board
from lidarcam.camera import CameraModel
from lidarcam.clouds import PointCloud, write_pcd
from lidarcam.datasets.sim.lidar_models import (
    LIDAR_MODELS,
    LidarModel,
    get_lidar_model,
    scan_directions,
)
from lidarcam.datasets.sim.render import (
    BOARD,
    BOX,
    GROUND_HIT,
    NO_HIT,
    STAND,
    WALL,
    Ground,
    PixelRays,
    Planes,
    Texture,
    cast_rays,
    default_camera,
    finish_image,
    is_black_square,
    projected_box,
    rectangle,
    render_objects,
    render_static,
    vignetting_gain,
)
from lidarcam.errors import ConfigError, DataError
from lidarcam.geometry import invert_transform, make_transform, transform_points

log = logging.getLogger(__name__)

ACFR_BOARD = Board((5, 7), 0.095, (0.610, 0.850), (0.002, 0.0))

# LiDAR axis swap: LiDAR x forward -> camera z, y left -> camera -x, z up -> camera -y.
R_CAM_LIDAR_AXES = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])

# LiDAR intensities (0-255) per material before the incidence-angle factor.
INTENSITY = {"white": 100.0, "black": 60.0, STAND: 22.0, WALL: 30.0, BOX: 40.0, "ground": 8.0}

GROUND_TRUTH_FILE = "ground_truth.yaml"
CORNER_ORDER = (
    "corners_px[k] is Board.inner_corner_points()[k] (x fastest) projected with T_cam_board, "
    "the canonical board frame of lidarcam.calibration.image_board (x to the image right, y "
    "down, z away from the camera); findChessboardCornersSB returns this order or its reverse"
)
SETTINGS_FILE = "simulation.yaml"


@dataclass(frozen=True)
class SimSettings:
    """Everything a simulation run depends on (defaults in one place).

    Attributes:
        lidar: LiDAR model name (``vlp16``, ``rs16``, ``hdl32``, ``hdl64``, ``os1-64``).
        camera: ``pinhole`` (1280x960 plumb_bob) or ``fisheye`` (1920x1208, the ACFR camera).
        camera_file: a ``camera.yaml`` to use instead of the named default camera.
        n_poses: number of captures.
        range_noise_m: 1-sigma gaussian range noise (metres) along each ray; None = the
            model's data-sheet accuracy (e.g. 0.03 for the VLP-16).
        seed: seeds everything (extrinsic jitter, scene, poses, noise).
        board: the checkerboard (default: the ACFR one, 5x7 inner corners, 95 mm squares on
            a 610 x 850 mm board, pattern 2 mm off centre along the width).
        distance_m: (min, max) camera-to-pattern-centre range of the board poses (metres).
        max_tilt_deg: limit of the board's yaw, pitch and roll about its own axes.
        min_rings: scan lines that must cross the board (each with >= 3 points).
        pose_fov: ``"lidar"``: the simulated LiDAR's vertical field of view and rings decide
            which poses are kept; ``"common"``: the field of view shared by all models and
            the VLP-16's rings, so poses do not depend on the model.
        min_normal_separation_deg: least angle between the board normals of two poses.
        image_margin_px: the board must project this far inside the image borders.
        max_view_angle_deg: largest angle between the board normal and the line of sight.
        lidar_height_m: LiDAR above the ground plane.
        lidar_in_cam_m: nominal LiDAR origin in the camera frame (x right, y down, z fwd).
        lidar_rpy_deg: nominal small rotation (roll, pitch, yaw about the LiDAR axes) on top
            of the axis swap.
        extrinsic_jitter_m, extrinsic_jitter_deg: per-seed gaussian jitter (1 sigma per axis)
            of the nominal extrinsic.
        T_cam_lidar: an explicit extrinsic (4 rows of 4) instead of nominal + jitter.
        beam_elevation_sigma_deg: per-beam elevation offsets (1 sigma), drawn once per run,
            as an imperfect factory calibration would leave them.
        beam_range_bias_sigma_m: per-beam constant range offsets (1 sigma, metres), drawn once
            per run (recorded in the ground truth as ``lidar.range_bias_m``).
        intensity_noise: 1-sigma noise of the LiDAR intensity (0-255 scale).
        board_stand: put each board on a thin post down to the ground (clutter next to it).
        n_boxes: boxes scattered beside and behind the plate.
        render_images: False skips the camera (LiDAR-only runs, much faster).
        supersample: rays per pixel along each axis on the board (anti-aliasing).
        blur_sigma_px: gaussian blur (pixels) of the image.
        pixel_noise: 1-sigma gaussian pixel noise (grey levels).
        vignetting: relative darkening at the image corners.
        exposure_jitter: per-image brightness factor drawn from 1 +- this (uniform).
    """

    lidar: str = "vlp16"
    camera: str = "pinhole"
    camera_file: str | None = None
    n_poses: int = 10
    range_noise_m: float | None = None
    seed: int = 0
    board: Board = ACFR_BOARD
    distance_m: tuple[float, float] = (2.0, 6.0)
    max_tilt_deg: float = 40.0
    min_rings: int = 4
    pose_fov: str = "lidar"
    min_normal_separation_deg: float = 4.0
    image_margin_px: int = 20
    max_view_angle_deg: float = 65.0
    lidar_height_m: float = 1.3
    lidar_in_cam_m: tuple[float, float, float] = (0.10, -0.14, -0.05)
    lidar_rpy_deg: tuple[float, float, float] = (1.0, -2.0, 1.5)
    extrinsic_jitter_m: float = 0.02
    extrinsic_jitter_deg: float = 1.0
    T_cam_lidar: tuple[tuple[float, ...], ...] | None = None
    beam_elevation_sigma_deg: float = 0.0
    beam_range_bias_sigma_m: float = 0.0
    intensity_noise: float = 3.0
    board_stand: bool = True
    n_boxes: int = 4
    render_images: bool = True
    supersample: int = 3
    blur_sigma_px: float = 0.8
    pixel_noise: float = 2.0
    vignetting: float = 0.25
    exposure_jitter: float = 0.08

    def __post_init__(self):
        get_lidar_model(self.lidar)
        if self.camera_file is None and self.camera not in ("pinhole", "fisheye"):
            raise ConfigError(f"camera must be 'pinhole' or 'fisheye', got {self.camera!r}")
        if self.n_poses < 1:
            raise ConfigError(f"n_poses must be >= 1, got {self.n_poses}")
        if self.range_noise_m is not None and not 0 <= self.range_noise_m < 1.0:
            raise ConfigError(
                f"range_noise_m is a standard deviation in metres (e.g. 0.02), got "
                f"{self.range_noise_m}"
            )
        lo, hi = self.distance_m
        if not 0.5 <= lo <= hi:
            raise ConfigError(f"distance_m must be (min, max) with 0.5 <= min <= max, got {lo, hi}")
        if not 0 <= self.max_tilt_deg < 80:
            raise ConfigError(f"max_tilt_deg must be in [0, 80), got {self.max_tilt_deg}")
        if self.pose_fov not in ("lidar", "common"):
            raise ConfigError(f"pose_fov must be 'lidar' or 'common', got {self.pose_fov!r}")
        if self.min_rings < 0:
            raise ConfigError(f"min_rings must be >= 0, got {self.min_rings}")
        if not 0 <= self.beam_range_bias_sigma_m < 0.5:
            raise ConfigError(
                f"beam_range_bias_sigma_m must be in [0, 0.5) m, got {self.beam_range_bias_sigma_m}"
            )
        if self.supersample < 1:
            raise ConfigError(f"supersample must be >= 1, got {self.supersample}")
        if not 0 <= self.exposure_jitter < 0.5:
            raise ConfigError(f"exposure_jitter must be in [0, 0.5), got {self.exposure_jitter}")
        if self.lidar_height_m <= 0:
            raise ConfigError(f"lidar_height_m must be positive, got {self.lidar_height_m}")
        if self.T_cam_lidar is not None:
            T = np.asarray(self.T_cam_lidar, float)
            if T.shape != (4, 4):
                raise ConfigError(f"T_cam_lidar must be 4 rows of 4, got shape {T.shape}")
            try:
                from lidarcam.geometry import check_transform

                check_transform(T, "T_cam_lidar", tol=1e-5)
            except DataError as exc:
                raise ConfigError(str(exc)) from exc

    @property
    def lidar_model(self) -> LidarModel:
        return get_lidar_model(self.lidar)

    @property
    def noise_m(self) -> float:
        """The range noise in effect (metres, 1 sigma)."""
        if self.range_noise_m is None:
            return self.lidar_model.range_accuracy_m
        return float(self.range_noise_m)

    def to_dict(self) -> dict:
        data = dataclasses.asdict(self)
        data["board"] = self.board.to_dict()
        return data

    @classmethod
    def from_dict(cls, data: dict) -> SimSettings:
        """Settings from :meth:`to_dict` output (e.g. a ``simulation.yaml``)."""
        data = dict(data)
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown simulation settings {unknown}")
        if isinstance(data.get("board"), dict):
            data["board"] = Board.from_dict(data["board"])
        for key in ("distance_m", "lidar_in_cam_m", "lidar_rpy_deg"):
            if key in data:
                data[key] = tuple(float(v) for v in data[key])
        if data.get("T_cam_lidar") is not None:
            data["T_cam_lidar"] = tuple(tuple(float(v) for v in row) for row in data["T_cam_lidar"])
        return cls(**data)


# ---------------------------------------------------------------- randomness


def _rng(seed: int, *stream: int) -> np.random.Generator:
    """An independent generator per (seed, stream...): changing one part of the simulation
    does not shift the random numbers of another."""
    return np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, *stream]))


_EXTRINSIC, _SCENE, _POSES, _BEAMS, _SWEEP, _IMAGE, _RANGE_BIAS = range(7)


# ---------------------------------------------------------------- extrinsic and scene


def nominal_extrinsic(settings: SimSettings) -> np.ndarray:
    """T_cam_lidar (4, 4) of the run: explicit, or nominal plus the seed's jitter."""
    if settings.T_cam_lidar is not None:
        return np.asarray(settings.T_cam_lidar, float)
    rng = _rng(settings.seed, _EXTRINSIC)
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
    rng = _rng(settings.seed, _SCENE)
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


def _board_outline(board: Board, per_edge: int = 24) -> np.ndarray:
    """(4 * per_edge, 3) points along the backing board's edges, board frame."""
    corners = board.outer_corner_points()
    f = np.linspace(0.0, 1.0, per_edge, endpoint=False)[:, None]
    return np.concatenate([a + f * (b - a) for a, b in zip(corners, np.roll(corners, -1, 0))])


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
    rng = _rng(settings.seed, _POSES)
    board = settings.board
    T_lidar_cam = invert_transform(T_cam_lidar)
    outline = _board_outline(board)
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


# ---------------------------------------------------------------- one LiDAR sweep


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


# ---------------------------------------------------------------- runs


@dataclass
class SimCapture:
    """One simulated capture.

    Attributes:
        name: ``poseN`` (N from 1).
        image: (H, W, 3) uint8 BGR, or None when images are not rendered.
        cloud: the LiDAR sweep (LiDAR frame).
        board_indices: (K,) int64 cloud indices of the board points.
        T_cam_board, T_lidar_board: (4, 4) true board poses.
        corners_px: (nx*ny, 2) float64 true inner corners projected (OpenCV order).
        n_board_rings: rings with >= 3 points on the board.
    """

    name: str
    image: np.ndarray | None
    cloud: PointCloud
    board_indices: np.ndarray
    T_cam_board: np.ndarray
    T_lidar_board: np.ndarray
    corners_px: np.ndarray
    n_board_rings: int

    def summary(self) -> dict:
        centre = self.T_cam_board[:3, 3]
        line_of_sight = centre / np.linalg.norm(centre)
        view_angle = np.degrees(np.arccos(np.clip(self.T_cam_board[:3, 2] @ line_of_sight, -1, 1)))
        return {
            "name": self.name,
            "n_points": len(self.cloud),
            "n_board_points": int(self.board_indices.size),
            "n_board_rings": self.n_board_rings,
            "board_distance_m": round(float(np.linalg.norm(centre)), 4),
            "board_view_angle_deg": round(float(view_angle), 3),
        }


def board_features(board: Board, T_sensor_board: np.ndarray, frame: str) -> dict:
    """The true board as a sensor's feature extractor should find it (cf.
    :class:`lidarcam.calibration.features.ImageBoard` / ``LidarBoard``), ``frame`` names the
    keys: ``board_center_<frame>`` (3,) backing-board centre, ``board_normal_<frame>`` (3,)
    unit normal pointing towards the sensor, ``board_corners_<frame>`` (4, 3) backing-board
    corners in :meth:`Board.outer_corner_points` order (metres)."""
    R, t = T_sensor_board[:3, :3], T_sensor_board[:3, 3]
    return {
        f"board_center_{frame}": R @ board.board_center + t,
        f"board_normal_{frame}": -R[:, 2],
        f"board_corners_{frame}": board.outer_corner_points() @ R.T + t,
    }


@dataclass
class Simulation:
    """What stays fixed over a run (camera, board, LiDAR, extrinsic, scene, poses)."""

    settings: SimSettings
    camera: CameraModel
    board: Board
    lidar: LidarModel
    elevations_deg: np.ndarray
    T_cam_lidar: np.ndarray
    scene: StaticScene
    poses_T_cam_board: list[np.ndarray]
    range_bias_m: np.ndarray
    _pixel_rays: PixelRays | None = field(default=None, repr=False)
    _background: np.ndarray | None = field(default=None, repr=False)
    _gain: np.ndarray | None = field(default=None, repr=False)

    @classmethod
    def prepare(cls, settings: SimSettings) -> Simulation:
        if settings.camera_file is not None:
            camera = CameraModel.from_file(settings.camera_file)
        else:
            camera = default_camera(settings.camera)
        model = settings.lidar_model
        elevations = np.asarray(model.elevations_deg, float)
        if settings.beam_elevation_sigma_deg > 0:
            beams_rng = _rng(settings.seed, _BEAMS)
            elevations = elevations + beams_rng.normal(
                0.0, settings.beam_elevation_sigma_deg, elevations.shape
            )
        range_bias = np.zeros(model.n_beams)
        if settings.beam_range_bias_sigma_m > 0:
            bias_rng = _rng(settings.seed, _RANGE_BIAS)
            range_bias = bias_rng.normal(0.0, settings.beam_range_bias_sigma_m, model.n_beams)
        T_cam_lidar = nominal_extrinsic(settings)
        scene = build_static_scene(settings)
        poses = sample_board_poses(settings, camera, T_cam_lidar)
        return cls(
            settings,
            camera,
            settings.board,
            model,
            elevations,
            T_cam_lidar,
            scene,
            poses,
            range_bias,
        )

    @property
    def T_lidar_cam(self) -> np.ndarray:
        return invert_transform(self.T_cam_lidar)

    def background(self) -> tuple[PixelRays, np.ndarray]:
        """Pixel rays and the static background image (computed once per run)."""
        if self._background is None:
            self._pixel_rays = PixelRays(self.camera)
            self._background = render_static(
                self._pixel_rays,
                self.T_lidar_cam,
                self.scene.planes,
                self.scene.ground,
                self.scene.texture,
            )
        return self._pixel_rays, self._background

    def capture(self, index: int) -> SimCapture:
        """Simulate capture ``index`` (0-based; named ``pose{index + 1}``)."""
        s = self.settings
        T_cam_board = self.poses_T_cam_board[index]
        T_lidar_board = self.T_lidar_cam @ T_cam_board
        objects = board_planes(self.board, T_lidar_board, s.lidar_height_m, s.board_stand)
        planes = Planes.concat(objects, self.scene.planes)
        cloud, board_idx = simulate_sweep(
            self.lidar,
            planes,
            self.scene.ground,
            self.board,
            s.noise_m,
            _rng(s.seed, _SWEEP, index),
            self.elevations_deg,
            s.intensity_noise,
            self.range_bias_m if s.beam_range_bias_sigma_m > 0 else None,
        )
        n_rings = int((np.bincount(cloud.fields["ring"][board_idx], minlength=1) >= 3).sum())
        corners_px, _ = self.camera.project(
            transform_points(T_cam_board, self.board.inner_corner_points())
        )
        image = self.render_image(objects, T_cam_board, index) if s.render_images else None
        return SimCapture(
            f"pose{index + 1}",
            image,
            cloud,
            board_idx,
            T_cam_board,
            T_lidar_board,
            corners_px,
            n_rings,
        )

    def render_image(
        self, objects_lidar: Planes, T_cam_board: np.ndarray, index: int
    ) -> np.ndarray:
        s = self.settings
        rays, background = self.background()
        grey = background.copy()
        objects_cam = objects_lidar.transformed(self.T_cam_lidar)
        # Stand first, then the board (each box re-casts both, the board stays in front).
        for i in range(len(objects_cam) - 1, -1, -1):
            c, u, v = objects_cam.centre[i], objects_cam.axis_u[i], objects_cam.axis_v[i]
            hu, hv = objects_cam.half_size[i]
            corners = np.array(
                [c - hu * u - hv * v, c + hu * u - hv * v, c + hu * u + hv * v, c - hu * u + hv * v]
            )
            f = np.linspace(0, 1, 24, endpoint=False)[:, None]
            outline = np.concatenate(
                [a + f * (b - a) for a, b in zip(corners, np.roll(corners, -1, 0))]
            )
            box = projected_box(self.camera, outline[outline[:, 2] > 0.05])
            if box is not None:
                render_objects(grey, rays, objects_cam, self.board, box, s.supersample)
        if self._gain is None and s.vignetting > 0:
            self._gain = vignetting_gain(self.camera, s.vignetting)
        rng = _rng(s.seed, _IMAGE, index)
        exposure = 1.0 + rng.uniform(-s.exposure_jitter, s.exposure_jitter)
        gain = exposure if self._gain is None else self._gain * np.float32(exposure)
        return finish_image(grey, rng, s.blur_sigma_px, s.pixel_noise, gain)

    def ground_truth(self, captures: list[dict]) -> dict:
        s = self.settings
        lidar = self.lidar.to_dict()
        lidar["elevations_deg"] = [round(float(e), 5) for e in self.elevations_deg]
        lidar["range_bias_m"] = [round(float(b), 6) for b in self.range_bias_m]
        return {
            "T_cam_lidar": self.T_cam_lidar,
            "T_lidar_cam": self.T_lidar_cam,
            "lidar": lidar,
            "camera": s.camera if s.camera_file is None else str(s.camera_file),
            "range_noise_m": s.noise_m,
            "seed": s.seed,
            "lidar_height_m": s.lidar_height_m,
            "ground_plane_lidar": {"normal": [0.0, 0.0, 1.0], "offset_m": -s.lidar_height_m},
            "corner_order": CORNER_ORDER,
            "poses": captures,
        }


@dataclass
class SimScene:
    """An in-memory simulation (:func:`simulate_scene`)."""

    simulation: Simulation
    captures: list[SimCapture]

    @property
    def T_cam_lidar(self) -> np.ndarray:
        return self.simulation.T_cam_lidar

    @property
    def camera(self) -> CameraModel:
        return self.simulation.camera

    @property
    def board(self) -> Board:
        return self.simulation.board


def simulate_scene(settings: SimSettings) -> SimScene:
    """Simulate every capture in memory (images, clouds, board indices, true poses)."""
    sim = Simulation.prepare(settings)
    return SimScene(sim, [sim.capture(i) for i in range(settings.n_poses)])


@dataclass
class SimResult:
    """What :func:`simulate_captures` wrote."""

    out_dir: Path
    T_cam_lidar: np.ndarray
    poses: list[dict]
    seconds: float

    def to_dict(self) -> dict:
        return {
            "out_dir": str(self.out_dir),
            "n_poses": len(self.poses),
            "T_cam_lidar": self.T_cam_lidar,
            "poses": self.poses,
            "seconds": round(self.seconds, 3),
        }


_OUR_FILES = (
    ("images", "pose*.png"),
    ("clouds", "pose*.pcd"),
    ("ground_truth", "pose*_board_indices.npy"),
    ("ground_truth", "pose*_corners_px.npy"),
)


def simulate_captures(
    settings: SimSettings,
    out_dir: str | os.PathLike,
    overwrite: bool = False,
    progress: bool = True,
) -> SimResult:
    """Simulate ``settings.n_poses`` captures and write them as a capture folder.

    Layout: ``images/poseN.png``, ``clouds/poseN.pcd`` (binary; x y z intensity ring time),
    ``camera.yaml``, ``board.yaml``, ``ground_truth.yaml``, ``ground_truth/poseN_board_indices.npy``
    (int64), ``ground_truth/poseN_corners_px.npy`` ((nx*ny, 2) float64), ``simulation.yaml``
    (the settings). Every file is written atomically; ``ground_truth.yaml`` comes last.

    Raises:
        ConfigError: ``out_dir`` already holds a simulation and ``overwrite`` is False.
    """
    from tqdm import tqdm

    from lidarcam.io import atomic_path, write_image, write_yaml

    t0 = time.perf_counter()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: exists and is not a folder")
    if (out / GROUND_TRUTH_FILE).exists() or (out / "images").exists():
        if not overwrite:
            raise ConfigError(f"{out}: already holds captures (pass overwrite=True / --overwrite)")
        for sub, pattern in _OUR_FILES:  # only files this simulator writes
            for stale in (out / sub).glob(pattern):
                stale.unlink()
        (out / GROUND_TRUTH_FILE).unlink(missing_ok=True)
    sim = Simulation.prepare(settings)
    out.mkdir(parents=True, exist_ok=True)
    write_yaml(out / "camera.yaml", sim.camera.to_dict())
    write_yaml(out / "board.yaml", sim.board.to_dict())
    write_yaml(
        out / SETTINGS_FILE, {"simulator": "lidarcam simulate", "settings": settings.to_dict()}
    )
    poses = []
    for i in tqdm(range(settings.n_poses), desc="simulate", unit="pose", disable=not progress):
        cap = sim.capture(i)
        if cap.image is not None:
            write_image(out / "images" / f"{cap.name}.png", cap.image[:, :, 0])  # monochrome
        write_pcd(out / "clouds" / f"{cap.name}.pcd", cap.cloud, data="binary")
        for suffix, array in (("board_indices", cap.board_indices), ("corners_px", cap.corners_px)):
            with atomic_path(out / "ground_truth" / f"{cap.name}_{suffix}.npy") as tmp:
                with open(tmp, "wb") as fh:
                    np.save(fh, array)
        entry = {
            **cap.summary(),
            "image": f"images/{cap.name}.png" if cap.image is not None else None,
            "cloud": f"clouds/{cap.name}.pcd",
            "board_indices": f"ground_truth/{cap.name}_board_indices.npy",
            "corners_px": f"ground_truth/{cap.name}_corners_px.npy",
            "T_cam_board": cap.T_cam_board,
            "T_lidar_board": cap.T_lidar_board,
            **board_features(sim.board, cap.T_cam_board, "cam"),
            **board_features(sim.board, cap.T_lidar_board, "lidar"),
        }
        poses.append(entry)
    write_yaml(out / GROUND_TRUTH_FILE, sim.ground_truth(poses))
    seconds = time.perf_counter() - t0
    log.info("simulated %d captures into %s in %.1f s", len(poses), out, seconds)
    return SimResult(out, sim.T_cam_lidar, poses, seconds)


def read_ground_truth(folder: str | os.PathLike) -> dict:
    """Read ``ground_truth.yaml`` of a simulated capture folder, with the transforms and board
    features as float64 arrays and each pose's ``board_indices`` / ``corners_px`` loaded.

    Raises:
        DataError: no or malformed ground truth.
    """
    from lidarcam.io import read_yaml

    folder = Path(folder)
    path = folder / GROUND_TRUTH_FILE
    data = read_yaml(path)
    if not isinstance(data, dict) or "T_cam_lidar" not in data or "poses" not in data:
        raise DataError(f"{path}: expected a mapping with T_cam_lidar and poses")
    try:
        data["T_cam_lidar"] = np.asarray(data["T_cam_lidar"], float).reshape(4, 4)
        data["T_lidar_cam"] = np.asarray(data["T_lidar_cam"], float).reshape(4, 4)
        for pose in data["poses"]:
            for key in ("T_cam_board", "T_lidar_board"):
                pose[key] = np.asarray(pose[key], float).reshape(4, 4)
            for frame in ("cam", "lidar"):
                for key, shape in (("center", (3,)), ("normal", (3,)), ("corners", (4, 3))):
                    key = f"board_{key}_{frame}"
                    if key in pose:  # absent in folders of earlier simulator versions
                        pose[key] = np.asarray(pose[key], float).reshape(shape)
            pose["board_indices"] = np.load(folder / pose["board_indices"])
            pose["corners_px"] = np.load(folder / pose["corners_px"])
    except (KeyError, ValueError, TypeError, OSError) as exc:
        raise DataError(f"{path}: malformed ground truth ({exc})") from exc
    return data
