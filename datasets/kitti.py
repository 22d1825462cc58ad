"""KITTI readers: 3-D object benchmark folders and raw-data calibration/frame folders.

Frames: ``velo`` = Velodyne (x forward, y left, z up); ``cam0_rect`` = rectified reference
camera (the frame of the object labels); ``cam2_rect`` = rectified left colour camera.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lidarcam.camera import CameraModel
from lidarcam.clouds import read_cloud
from lidarcam.errors import DataError
from lidarcam.geometry import make_transform
from lidarcam.io import read_image
from lidarcam.projection import camera_from_projection_matrix

LABEL_FIELDS = 15  # 16 with a trailing score (detections)
VEHICLE_CLASSES = ("Car", "Van", "Truck")
PEOPLE_CLASSES = ("Pedestrian", "Person_sitting", "Cyclist")


def read_velodyne(path: str | os.PathLike) -> np.ndarray:
    """A KITTI sweep as stored: (N, 4) float32 x y z reflectance, checked like
    :func:`lidarcam.clouds.read_cloud` (size a multiple of 16 bytes, finite, not empty)."""
    cloud = read_cloud(path)
    return np.column_stack([cloud.xyz, cloud.fields["intensity"]]).astype(np.float32)


def _read_key_values(path: Path) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise DataError(f"{path}: calibration file not found")
    values: dict[str, np.ndarray] = {}
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if ":" not in line:
            continue
        key, rest = line.split(":", 1)
        try:
            values[key.strip()] = np.array([float(x) for x in rest.split()], dtype=np.float64)
        except ValueError:
            if key.strip() in ("calib_time",):
                continue
            raise DataError(f"{path}:{n}: non-numeric value for {key.strip()!r}") from None
    return values


def _need(values: dict, path: Path, key: str, size: int, alt: str | None = None) -> np.ndarray:
    for k in (key, alt):
        if k and k in values:
            if values[k].size != size:
                raise DataError(f"{path}: {k} has {values[k].size} numbers, expected {size}")
            return values[k]
    raise DataError(f"{path}: missing key {key!r}" + (f" (or {alt!r})" if alt else ""))


@dataclass(frozen=True)
class KittiCalib:
    """A KITTI object-benchmark calibration file.

    Attributes:
        P: dict camera index (0..3) -> (3, 4) rectified projection matrix (cam0_rect -> pixels).
        R0_rect: (3, 3) rectifying rotation (cam0 -> cam0_rect).
        T_cam0_velo: (4, 4) ``Tr_velo_to_cam`` (velo -> unrectified cam0).
        T_velo_imu: (4, 4) ``Tr_imu_to_velo`` (identity when absent).
    """

    P: dict[int, np.ndarray]
    R0_rect: np.ndarray
    T_cam0_velo: np.ndarray
    T_velo_imu: np.ndarray
    source: str = ""

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> KittiCalib:
        path = Path(path)
        v = _read_key_values(path)
        P = {i: _need(v, path, f"P{i}", 12).reshape(3, 4) for i in range(4)}
        R0 = _need(v, path, "R0_rect", 9, "R_rect").reshape(3, 3)
        Tr = _need(v, path, "Tr_velo_to_cam", 12, "Tr_velo_cam").reshape(3, 4)
        T_imu = np.eye(4)
        if "Tr_imu_to_velo" in v or "Tr_imu_velo" in v:
            T_imu = np.vstack(
                [_need(v, path, "Tr_imu_to_velo", 12, "Tr_imu_velo").reshape(3, 4), [0, 0, 0, 1]]
            )
        return cls(P, R0, np.vstack([Tr, [0, 0, 0, 1]]), T_imu, str(path))

    @property
    def T_cam0rect_velo(self) -> np.ndarray:
        """velo -> cam0_rect (R0_rect . Tr_velo_to_cam)."""
        return make_transform(self.R0_rect, np.zeros(3)) @ self.T_cam0_velo

    def camera(self, index: int, width: int, height: int) -> tuple[CameraModel, np.ndarray]:
        """(pinhole camera of P<index>, T_camX_cam0rect) for images of the given size."""
        return camera_from_projection_matrix(self.P[index], width, height)

    def T_cam_velo(self, index: int) -> np.ndarray:
        """velo -> rectified camera ``index`` frame (for use with ``camera(index, ...)``)."""
        _, T_camx_cam0rect = camera_from_projection_matrix(self.P[index], 1, 1)
        return T_camx_cam0rect @ self.T_cam0rect_velo

    @property
    def stereo_baseline_m(self) -> float:
        """Baseline between the rectified colour cameras 2 and 3 (metres)."""
        t2 = self.P[2][0, 3] / self.P[2][0, 0]
        t3 = self.P[3][0, 3] / self.P[3][0, 0]
        return float(abs(t2 - t3))


@dataclass(frozen=True)
class KittiLabel:
    """One line of a KITTI ``label_2`` file. 3-D values in cam0_rect (metres, radians)."""

    type: str
    truncated: float
    occluded: int
    alpha: float
    box_xyxy: tuple[float, float, float, float]
    dimensions_hwl: tuple[float, float, float]
    location: tuple[float, float, float]  # bottom centre of the 3-D box, cam0_rect
    rotation_y: float
    score: float | None = None

    @property
    def is_dontcare(self) -> bool:
        return self.type == "DontCare"

    @property
    def center_m(self) -> np.ndarray:
        """Centre of the 3-D box in cam0_rect (the location is its bottom centre)."""
        h = self.dimensions_hwl[0]
        x, y, z = self.location
        return np.array([x, y - h / 2.0, z])

    def corners_m(self) -> np.ndarray:
        """(8, 3) corners of the 3-D box in cam0_rect."""
        h, w, l = self.dimensions_hwl
        x = np.array([1, 1, -1, -1, 1, 1, -1, -1]) * l / 2
        y = np.array([0, 0, 0, 0, -1, -1, -1, -1]) * h
        z = np.array([1, -1, -1, 1, 1, -1, -1, 1]) * w / 2
        c, s = np.cos(self.rotation_y), np.sin(self.rotation_y)
        R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        return (R @ np.vstack([x, y, z])).T + np.asarray(self.location)

    def nearest_surface_distance_m(self) -> float:
        """Range from the cam0_rect origin to the nearest point of the 3-D box."""
        c, s = np.cos(self.rotation_y), np.sin(self.rotation_y)
        R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        origin_box = R.T @ (-self.center_m)  # camera origin in the box's own axes
        h, w, l = self.dimensions_hwl
        half = np.array([l, h, w]) / 2
        gap = np.maximum(np.abs(origin_box) - half, 0.0)
        return float(np.linalg.norm(gap))


def parse_label_line(line: str, source: str = "label", line_no: int = 0) -> KittiLabel:
    parts = line.split()
    if len(parts) not in (LABEL_FIELDS, LABEL_FIELDS + 1):
        raise DataError(
            f"{source}:{line_no}: {len(parts)} fields, expected 15 (or 16 with a score)"
        )
    try:
        nums = [float(x) for x in parts[1:]]
    except ValueError as exc:
        raise DataError(f"{source}:{line_no}: non-numeric field ({exc})") from None
    return KittiLabel(
        type=parts[0],
        truncated=nums[0],
        occluded=int(nums[1]),
        alpha=nums[2],
        box_xyxy=tuple(nums[3:7]),
        dimensions_hwl=tuple(nums[7:10]),
        location=tuple(nums[10:13]),
        rotation_y=nums[13],
        score=nums[14] if len(nums) > 14 else None,
    )


def read_labels(path: str | os.PathLike) -> list[KittiLabel]:
    """All label lines of a KITTI ``label_2`` file (DontCare kept)."""
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: label file not found")
    return [
        parse_label_line(line, str(path), n)
        for n, line in enumerate(path.read_text().splitlines(), 1)
        if line.strip()
    ]


class KittiObject:
    """A KITTI 3-D object benchmark folder (``training/`` or ``testing/``)."""

    def __init__(self, root: str | os.PathLike):
        root = Path(root)
        if (root / "training").is_dir() and not (root / "calib").is_dir():
            root = root / "training"
        if not (root / "calib").is_dir():
            raise DataError(f"{root}: not a KITTI object folder (no calib/ directory)")
        self.root = root

    def frames(self) -> list[str]:
        """Frame ids (file stems) that have a calibration file, sorted."""
        return sorted(p.stem for p in (self.root / "calib").glob("*.txt"))

    def path(self, kind: str, frame: str) -> Path:
        suffix = {"calib": ".txt", "label_2": ".txt", "velodyne": ".bin"}.get(kind, ".png")
        return self.root / kind / f"{frame}{suffix}"

    def calib(self, frame: str) -> KittiCalib:
        return KittiCalib.from_file(self.path("calib", frame))

    def labels(self, frame: str) -> list[KittiLabel]:
        return read_labels(self.path("label_2", frame))

    def velodyne(self, frame: str) -> np.ndarray:
        """(N, 4) float32 as stored: x y z (velo frame, metres) and reflectance."""
        return read_velodyne(self.path("velodyne", frame))

    def image(self, frame: str, camera: int = 2) -> np.ndarray:
        return read_image(self.path(f"image_{camera}", frame))

    def has(self, kind: str, frame: str) -> bool:
        return self.path(kind, frame).is_file()


# ---------------------------------------------------------------- KITTI raw


@dataclass(frozen=True)
class KittiRawCalib:
    """The day's ``calib_cam_to_cam.txt`` + ``calib_velo_to_cam.txt`` of KITTI raw."""

    P_rect: dict[int, np.ndarray]
    R_rect_00: np.ndarray
    T_cam0_velo: np.ndarray
    image_size: dict[int, tuple[int, int]]

    @classmethod
    def from_dir(cls, day_dir: str | os.PathLike) -> KittiRawCalib:
        day_dir = Path(day_dir)
        cam_path, velo_path = day_dir / "calib_cam_to_cam.txt", day_dir / "calib_velo_to_cam.txt"
        cam, velo = _read_key_values(cam_path), _read_key_values(velo_path)
        P = {i: _need(cam, cam_path, f"P_rect_0{i}", 12).reshape(3, 4) for i in range(4)}
        sizes = {
            i: tuple(int(s) for s in _need(cam, cam_path, f"S_rect_0{i}", 2)) for i in range(4)
        }
        R = _need(velo, velo_path, "R", 9).reshape(3, 3)
        T = _need(velo, velo_path, "T", 3)
        return cls(
            P, _need(cam, cam_path, "R_rect_00", 9).reshape(3, 3), make_transform(R, T), sizes
        )

    @property
    def T_cam0rect_velo(self) -> np.ndarray:
        return make_transform(self.R_rect_00, np.zeros(3)) @ self.T_cam0_velo

    def camera(self, index: int) -> tuple[CameraModel, np.ndarray]:
        w, h = self.image_size[index]
        return camera_from_projection_matrix(self.P_rect[index], w, h)

    def T_cam_velo(self, index: int) -> np.ndarray:
        return self.camera(index)[1] @ self.T_cam0rect_velo


class KittiRawFrames:
    """Frames of a raw-data folder holding ``image_02/data`` and ``velodyne_points/data``."""

    def __init__(self, sequence_dir: str | os.PathLike, camera: int = 2):
        self.root = Path(sequence_dir)
        self.image_dir = self.root / f"image_0{camera}" / "data"
        self.velo_dir = self.root / "velodyne_points" / "data"
        for d in (self.image_dir, self.velo_dir):
            if not d.is_dir():
                raise DataError(f"{d}: folder not found (expected a KITTI raw sequence)")

    def frames(self) -> list[str]:
        images = {p.stem for p in self.image_dir.glob("*.png")}
        clouds = {p.stem for p in self.velo_dir.glob("*.bin")}
        return sorted(images & clouds)

    def velodyne(self, frame: str) -> np.ndarray:
        """(N, 4) float32 as stored: x y z (velo frame, metres) and reflectance."""
        return read_velodyne(self.velo_dir / f"{frame}.bin")

    def image(self, frame: str) -> np.ndarray:
        return read_image(self.image_dir / f"{frame}.png")


def load_raw_drive(base_dir: str | os.PathLike, date: str, drive: str, frames=None):
    """A full KITTI raw drive through pykitti (``base/date/date_drive_XXXX_sync``)."""
    import pykitti

    drive_dir = Path(base_dir) / date / f"{date}_drive_{drive}_sync"
    if not drive_dir.is_dir():
        raise DataError(f"{drive_dir}: KITTI raw drive folder not found")
    return pykitti.raw(str(base_dir), date, drive, frames=frames)
