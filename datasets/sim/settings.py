"""Settings of the capture simulator, and its independent random streams.

:class:`SimSettings` holds everything a run depends on (defaults in one place; dumped as
``simulation.yaml`` next to every output so a run can be repeated).

Common random numbers: every part of a run draws from its own stream of ``seed``
(:func:`stream_rng` with one of the ``*_STREAM`` ids: extrinsic, scene, poses, beams, range
bias, and per capture index the sweep and the image), so runs that differ in one setting
differ only there. In particular the first N poses of an M-pose run (N < M) are the N-pose
run, capture for capture, and changing ``range_noise_m`` scales the same standard normal
draws: a 40-pose folder also holds the 5-, 10- and 20-pose experiments.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from lidarcam.board import Board
from lidarcam.datasets.sim.lidar_models import LidarModel, get_lidar_model
from lidarcam.errors import ConfigError, DataError
from lidarcam.geometry import check_transform

ACFR_BOARD = Board((5, 7), 0.095, (0.610, 0.850), (0.002, 0.0))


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

(
    EXTRINSIC_STREAM,
    SCENE_STREAM,
    POSES_STREAM,
    BEAMS_STREAM,
    SWEEP_STREAM,
    IMAGE_STREAM,
    RANGE_BIAS_STREAM,
) = range(7)


def stream_rng(seed: int, *stream: int) -> np.random.Generator:
    """An independent generator per (seed, stream...): changing one part of the simulation
    does not shift the random numbers of another. ``stream`` is a ``*_STREAM`` id, followed
    by the capture index for the per-capture streams."""
    return np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, *stream]))
