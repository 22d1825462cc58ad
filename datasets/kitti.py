"""KITTI readers: 3-D object benchmark folders and raw-data calibration/frame folders.

Frames: ``velo`` = Velodyne (x forward, y left, z up); ``cam0_rect`` = rectified reference
camera (the frame of the object labels); ``cam2_rect`` = rectified left colour camera.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lidarcam.camera import MAX_IMAGE_SIDE, CameraModel
from lidarcam.clouds import read_cloud
from lidarcam.errors import DataError
from lidarcam.geometry import check_rotation, check_transform, make_transform
from lidarcam.io import read_image
from lidarcam.projection import camera_from_projection_matrix
from lidarcam.text_io import read_key_values, read_text

LABEL_FIELDS = 15  # 16 with a trailing score (detections)
LABEL_NAMES = (
    "truncated", "occluded", "alpha", "box x1", "box y1", "box x2", "box y2",
    "height", "width", "length", "location x", "location y", "location z", "rotation_y",
    "score",
)  # fmt: skip
MAX_BOX_PX = 1e5  # |box coordinate|: far beyond any image, still drawable
MAX_LOCATION_M = 1e4  # |location| and dimensions of a labelled object
VEHICLE_CLASSES = ("Car", "Van", "Truck")
PEOPLE_CLASSES = ("Pedestrian", "Person_sitting", "Cyclist")


def read_velodyne(path: str | os.PathLike) -> np.ndarray:
    """A KITTI sweep as stored: (N, 4) float32 x y z reflectance, checked like
    :func:`lidarcam.clouds.read_cloud` (size a multiple of 16 bytes, finite, not empty)."""
    cloud = read_cloud(path)
    return np.column_stack([cloud.xyz, cloud.fields["intensity"]]).astype(np.float32)


def _read_key_values(path: Path) -> tuple[dict[str, np.ndarray], dict[str, int]]:
    return read_key_values(path, what="calibration file")


def _need(v, path: Path, key: str, size: int, alt: str | None = None) -> np.ndarray:
    values, lines = v
    for k in (key, alt):
        if k and k in values:
            if values[k].size != size:
                raise DataError(
                    f"{path}:{lines[k]}: {k} has {values[k].size} numbers, expected {size}"
                )
            return values[k]
    raise DataError(f"{path}: missing key {key!r}" + (f" (or {alt!r})" if alt else ""))


def _where(v, path: Path, *keys: str) -> str:
    line = next((v[1][k] for k in keys if k in v[1]), None)
    return f"{path}:{line}" if line else str(path)


def _projection(v, path: Path, key: str) -> np.ndarray:
    """A rectified 3x4 projection matrix ``K [I | t]``: K = [[fx, s, cx], [0, fy, cy],
    [0, 0, 1]] with fx, fy > 0 (so it can be inverted and gives a pinhole camera)."""
    P = _need(v, path, key, 12).reshape(3, 4)
    K = P[:, :3]
    if (
        K[0, 0] <= 0
        or K[1, 1] <= 0
        or abs(K[2, 2] - 1) > 1e-9
        or max(abs(K[1, 0]), abs(K[2, 0]), abs(K[2, 1])) > 1e-9
    ):
        raise DataError(
            f"{_where(v, path, key)}: {key} is not a rectified projection matrix K [I | t] "
            f"(K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]], fx, fy > 0): {P.tolist()}"
        )
    return P


def _rotation(v, path: Path, key: str, alt: str | None = None) -> np.ndarray:
    R = _need(v, path, key, 9, alt).reshape(3, 3)
    check_rotation(R, f"{_where(v, path, key, alt or key)}: {key}", tol=1e-4)
    return R


def _rigid(v, path: Path, key: str, alt: str | None = None) -> np.ndarray:
    T = np.vstack([_need(v, path, key, 12, alt).reshape(3, 4), [0, 0, 0, 1]])
    check_transform(T, f"{_where(v, path, key, alt or key)}: {key}", tol=1e-4)
    return T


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
        P = {i: _projection(v, path, f"P{i}") for i in range(4)}
        R0 = _rotation(v, path, "R0_rect", "R_rect")
        Tr = _rigid(v, path, "Tr_velo_to_cam", "Tr_velo_cam")
        T_imu = np.eye(4)
        if "Tr_imu_to_velo" in v[0] or "Tr_imu_velo" in v[0]:
            T_imu = _rigid(v, path, "Tr_imu_to_velo", "Tr_imu_velo")
        return cls(P, R0, Tr, T_imu, str(path))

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
    """One label (or detection) line, checked (:func:`check_label_values`).

    Raises:
        DataError: ``source:line_no: ...`` for a wrong field count, a non-numeric,
            non-finite or out-of-range field.
    """
    parts = line.split()
    where = f"{source}:{line_no}"
    if len(parts) not in (LABEL_FIELDS, LABEL_FIELDS + 1):
        raise DataError(f"{where}: {len(parts)} fields, expected 15 (or 16 with a score)")
    try:
        nums = [float(x) for x in parts[1:]]
    except ValueError as exc:
        raise DataError(f"{where}: non-numeric field ({exc})") from None
    check_label_values(nums, where)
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


def check_label_values(nums: list[float], where: str) -> None:
    """Validate the 14 (15 with a score) numbers of a label line.

    KITTI's "not set" values (DontCare lines, 2-D-only detections) are accepted: truncated
    and occluded -1, alpha and rotation_y -10, dimensions -1 -1 -1, location -1000 x3.
    Otherwise: all finite; truncated in [0, 1]; occluded 0, 1, 2 or 3; alpha and rotation_y
    within +-2 pi; the box ordered (x1 <= x2, y1 <= y2) within +-:data:`MAX_BOX_PX` pixels;
    dimensions >= 0 and location within +-:data:`MAX_LOCATION_M` metres.
    """
    bad = next((k for k, x in enumerate(nums) if not np.isfinite(x)), None)
    if bad is not None:
        raise DataError(f"{where}: {LABEL_NAMES[bad]} is {nums[bad]}, expected a finite number")
    truncated, occluded, alpha = nums[0], nums[1], nums[2]
    x1, y1, x2, y2 = nums[3:7]
    dims, loc, rot = nums[7:10], nums[10:13], nums[13]
    if truncated != -1 and not 0 <= truncated <= 1:
        raise DataError(f"{where}: truncated {truncated:g}, expected 0..1 (or -1: not set)")
    if occluded not in (-1, 0, 1, 2, 3):
        raise DataError(f"{where}: occluded {occluded:g}, expected 0, 1, 2, 3 (or -1: not set)")
    for name, angle in (("alpha", alpha), ("rotation_y", rot)):
        if angle != -10 and abs(angle) > 2 * np.pi:
            raise DataError(f"{where}: {name} {angle:g} rad, expected -pi..pi (or -10: not set)")
    if max(abs(x1), abs(y1), abs(x2), abs(y2)) > MAX_BOX_PX:
        raise DataError(f"{where}: box {[x1, y1, x2, y2]} beyond +-{MAX_BOX_PX:g} pixels")
    if x2 < x1 or y2 < y1:
        raise DataError(f"{where}: box {[x1, y1, x2, y2]} is not x1 <= x2, y1 <= y2")
    if dims != [-1.0, -1.0, -1.0] and min(dims) < 0:
        raise DataError(
            f"{where}: dimensions {dims} (height, width, length) negative (-1 -1 -1: not set)"
        )
    if max(dims) > MAX_LOCATION_M or max(abs(c) for c in loc) > MAX_LOCATION_M:
        raise DataError(f"{where}: dimensions {dims} or location {loc} beyond {MAX_LOCATION_M:g} m")


def read_labels(path: str | os.PathLike) -> list[KittiLabel]:
    """All label lines of a KITTI ``label_2`` file (DontCare kept), each checked by
    :func:`parse_label_line`; the file by :func:`lidarcam.text_io.read_text` (UTF-8, size,
    ``max_text_lines``)."""
    path = Path(path)
    text = read_text(path, "label file")
    return [
        parse_label_line(line, str(path), n)
        for n, line in enumerate(text.splitlines(), 1)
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
        P = {i: _projection(cam, cam_path, f"P_rect_0{i}") for i in range(4)}
        sizes = {}
        for i in range(4):
            size = _need(cam, cam_path, f"S_rect_0{i}", 2)
            if (size != np.round(size)).any() or size.min() < 1 or size.max() > MAX_IMAGE_SIDE:
                raise DataError(
                    f"{_where(cam, cam_path, f'S_rect_0{i}')}: S_rect_0{i} must be a width and "
                    f"height in whole pixels (1..{MAX_IMAGE_SIDE}), got {size.tolist()}"
                )
            sizes[i] = (int(size[0]), int(size[1]))
        R = _rotation(velo, velo_path, "R")
        T = _need(velo, velo_path, "T", 3)
        return cls(P, _rotation(cam, cam_path, "R_rect_00"), make_transform(R, T), sizes)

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
