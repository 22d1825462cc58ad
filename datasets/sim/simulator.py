"""Synthetic checkerboard captures with known ground truth (``lidarcam simulate``).

:class:`Simulation` fixes what stays put over a run (camera, board, LiDAR, extrinsic, scene,
board poses: :mod:`lidarcam.datasets.sim.scene`); per pose it

- casts one LiDAR sweep (:func:`lidarcam.datasets.sim.sweep.simulate_sweep`) with gaussian
  range noise of ``range_noise_m`` (1 sigma, metres, along the ray) and records which points
  hit the board;
- renders the camera image through the camera's distortion
  (:mod:`lidarcam.datasets.sim.render`: ``supersample`` x ``supersample`` rays per pixel on
  the board, then blur, vignetting and pixel noise).

:func:`simulate_captures` writes the run as a capture folder plus its ground truth;
:func:`read_ground_truth` reads it back. Every part draws from its own random stream of the
seed (:mod:`lidarcam.datasets.sim.settings`), so runs that differ in one setting differ only
there.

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

import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lidarcam.board import Board
from lidarcam.camera import CameraModel
from lidarcam.clouds import PointCloud, write_pcd
from lidarcam.datasets.sim.lidar_models import LidarModel
from lidarcam.datasets.sim.raycast import Planes, edge_points
from lidarcam.datasets.sim.render import (
    PixelRays,
    default_camera,
    finish_image,
    projected_box,
    render_objects,
    render_static,
    vignetting_gain,
)
from lidarcam.datasets.sim.scene import (
    R_CAM_LIDAR_AXES,
    StaticScene,
    board_planes,
    build_static_scene,
    count_board_rings,
    nominal_extrinsic,
    sample_board_poses,
)
from lidarcam.datasets.sim.settings import (
    ACFR_BOARD,
    BEAMS_STREAM,
    IMAGE_STREAM,
    RANGE_BIAS_STREAM,
    SWEEP_STREAM,
    SimSettings,
    stream_rng,
)
from lidarcam.datasets.sim.sweep import simulate_sweep
from lidarcam.errors import ConfigError, DataError
from lidarcam.geometry import invert_transform, transform_points

__all__ = [
    "ACFR_BOARD",
    "CORNER_ORDER",
    "GROUND_TRUTH_FILE",
    "R_CAM_LIDAR_AXES",
    "SETTINGS_FILE",
    "SimCapture",
    "SimResult",
    "SimScene",
    "SimSettings",
    "Simulation",
    "board_features",
    "count_board_rings",
    "holds_simulation",
    "read_ground_truth",
    "simulate_captures",
    "simulate_scene",
]

log = logging.getLogger(__name__)

GROUND_TRUTH_FILE = "ground_truth.yaml"
CORNER_ORDER = (
    "corners_px[k] is Board.inner_corner_points()[k] (x fastest) projected with T_cam_board, "
    "the canonical board frame of lidarcam.calibration.image_board (x to the image right, y "
    "down, z away from the camera); findChessboardCornersSB returns this order or its reverse"
)
SETTINGS_FILE = "simulation.yaml"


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
            beams_rng = stream_rng(settings.seed, BEAMS_STREAM)
            elevations = elevations + beams_rng.normal(
                0.0, settings.beam_elevation_sigma_deg, elevations.shape
            )
        range_bias = np.zeros(model.n_beams)
        if settings.beam_range_bias_sigma_m > 0:
            bias_rng = stream_rng(settings.seed, RANGE_BIAS_STREAM)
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
            stream_rng(s.seed, SWEEP_STREAM, index),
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
            outline = edge_points(corners)
            box = projected_box(self.camera, outline[outline[:, 2] > 0.05])
            if box is not None:
                render_objects(grey, rays, objects_cam, self.board, box, s.supersample)
        if self._gain is None and s.vignetting > 0:
            self._gain = vignetting_gain(self.camera, s.vignetting)
        rng = stream_rng(s.seed, IMAGE_STREAM, index)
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


def holds_simulation(out_dir: str | os.PathLike) -> bool:
    """True when ``out_dir`` already holds captures (a ground truth or an ``images/``)."""
    out = Path(out_dir)
    return (out / GROUND_TRUTH_FILE).exists() or (out / "images").exists()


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
    if holds_simulation(out):
        if not overwrite:
            raise ConfigError(f"{out}: already holds captures (set overwrite to replace them)")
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
