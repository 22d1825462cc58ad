"""Shared parts of camera-only ranging: the result type, class sizes, the rectified left
camera (``cam2_rect``) in the label frame (``cam0_rect``), input checks.

Frames: ``cam0_rect`` (the KITTI label frame: rectified reference camera, origin at its
optical centre, x right, y down, z forward, metres) and ``cam2_rect`` (the rectified left
colour camera whose pixels the boxes are in; a ~6 cm translation along x from cam0_rect).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidarcam.errors import DataError
from lidarcam.fusion.priors import CLASS_PRIORS, ClassPrior, find_prior

METHODS = ("stereo", "mono", "ground", "height", "auto")
MONO_METHODS = ("ground", "height", "auto")

# ---------------------------------------------------------------- class sizes


# One class-size table for the LiDAR fusion and the camera (fusion/priors.py).
ClassSize = ClassPrior
DEFAULT_CLASS_SIZES: tuple[tuple[str, ClassSize], ...] = CLASS_PRIORS


def class_size(label: str, table: tuple[tuple[str, ClassSize], ...]) -> ClassSize | None:
    """The size of a class name (case-insensitive, spaces = underscores), or None."""
    return find_prior(label, table)


@dataclass(frozen=True)
class CameraRangeEstimate:
    """One box's camera-only range estimate (cam0_rect, metres).

    Attributes:
        distance_m: range from the cam0_rect origin to the nearest visible surface, or None.
        center_m: (3,) float64 estimated 3-D centre of the object, or None.
        method: ``"stereo"``, ``"ground"``, ``"height"`` or ``"auto"`` (``"auto:ground"`` /
            ``"auto:height"`` when only one part was usable).
        n_pixels: pixels behind the estimate (stereo: object-cluster pixels; mono: 0).
        reliable: False when the estimate is flagged (cut box, few pixels, far, disagreement).
        depth_m: z of the object's visible surface in cam0_rect (stereo: median of the
            cluster; mono: the front face), or None.
        sd_m: modelled standard deviation of ``depth_m`` (mono only), or None.
        note: why there is no estimate, or why it is unreliable ("" when fine).
    """

    distance_m: float | None
    center_m: np.ndarray | None
    method: str
    n_pixels: int
    reliable: bool
    depth_m: float | None = None
    sd_m: float | None = None
    note: str = ""

    def to_dict(self) -> dict:
        """Plain JSON-ready mapping."""
        return {
            "distance_m": self.distance_m,
            "center_m": None if self.center_m is None else [float(v) for v in self.center_m],
            "method": self.method,
            "n_pixels": int(self.n_pixels),
            "reliable": bool(self.reliable),
            "depth_m": self.depth_m,
            "sd_m": self.sd_m,
            "note": self.note,
        }


def no_estimate(method: str, note: str, n_pixels: int = 0) -> CameraRangeEstimate:
    """An estimate without a value (unreliable), with the reason in ``note``."""
    return CameraRangeEstimate(None, None, method, n_pixels, False, note=note)


# ---------------------------------------------------------------- geometry helpers


@dataclass(frozen=True)
class Cam2Rect:
    """The cam2_rect pinhole and its pose in cam0_rect (:func:`cam2_rect`)."""

    K: np.ndarray  # (3, 3)
    t_cam0_in_cam2: np.ndarray  # (3,) cam0_rect origin in cam2_rect coordinates
    width: int
    height: int

    @property
    def f(self) -> float:
        return float(self.K[0, 0])

    def normalised(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = self.K
        yn = (np.asarray(v, np.float64) - k[1, 2]) / k[1, 1]
        xn = (np.asarray(u, np.float64) - k[0, 2] - k[0, 1] * yn) / k[0, 0]
        return xn, yn

    def to_cam0(self, points_cam2: np.ndarray) -> np.ndarray:
        """(N, 3) cam2_rect -> cam0_rect (a pure translation for rectified KITTI)."""
        return np.asarray(points_cam2, np.float64) - self.t_cam0_in_cam2


def cam2_rect(calib, width: int, height: int) -> Cam2Rect:
    """cam2_rect of a ``KittiCalib`` for an image of ``width`` x ``height`` pixels.

    Raises:
        DataError: P2 is not a pure translation of cam0_rect (not rectified).
    """
    camera, T_cam2_cam0rect = calib.camera(2, int(width), int(height))
    if not np.allclose(T_cam2_cam0rect[:3, :3], np.eye(3), atol=1e-9):
        raise DataError(
            f"{getattr(calib, 'source', 'calib')}: cam2 is not a translation of "
            "cam0_rect (P2 not rectified)"
        )
    return Cam2Rect(camera.K.copy(), T_cam2_cam0rect[:3, 3].copy(), int(width), int(height))


def face_to_centre_m(size: ClassSize, ray_x: float, ray_z: float, prior: str) -> float:
    """Distance (metres) from an object's visible face to its centre along the viewing ray
    ``(ray_x, ., ray_z)`` (cam0_rect): ``prior="road"`` the object's extent along the ray for
    a road-aligned object, ``"uniform"`` the mean over all yaws, ``(l + w) / pi``."""
    if prior == "uniform":
        return (size.length_m + size.width_m) / np.pi
    a = np.arctan2(abs(ray_x), max(ray_z, 1e-6))
    return 0.5 * size.length_m * abs(np.cos(a)) + 0.5 * size.width_m * abs(np.sin(a))


# ---------------------------------------------------------------- validation


def check_boxes(boxes_xyxy, labels, source: str = "boxes") -> tuple[np.ndarray, list[str]]:
    """(N, 4) float64 boxes x1 y1 x2 y2 (pixels) and N label strings, checked.

    Raises:
        DataError: wrong shape, non-finite or empty boxes, or a label count that differs.
    """
    boxes = np.asarray(boxes_xyxy, dtype=np.float64)
    if boxes.size == 0:
        boxes = boxes.reshape(0, 4)
    if boxes.ndim != 2 or boxes.shape[1] != 4:
        raise DataError(f"{source}: boxes_xyxy must have shape (N, 4), got {boxes.shape}")
    if not np.isfinite(boxes).all():
        raise DataError(f"{source}: boxes_xyxy holds non-finite values")
    bad = np.flatnonzero((boxes[:, 2] <= boxes[:, 0]) | (boxes[:, 3] <= boxes[:, 1]))
    if bad.size:
        raise DataError(
            f"{source}: box {int(bad[0])} {boxes[bad[0]].tolist()} is empty "
            "(need x2 > x1 and y2 > y1)"
        )
    labels = [str(x) for x in labels]
    if len(labels) != boxes.shape[0]:
        raise DataError(f"{source}: {boxes.shape[0]} boxes but {len(labels)} labels")
    return boxes, labels


def check_image(image, name: str) -> np.ndarray:
    """The image as an array, checked to be (H, W) or (H, W, 1 | 3) uint8 (DataError if not)."""
    image = np.asarray(image)
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] not in (1, 3)):
        raise DataError(f"{name}: expected an (H, W) or (H, W, 3) image, got {image.shape}")
    if image.dtype != np.uint8:
        raise DataError(f"{name}: expected uint8 pixels, got {image.dtype}")
    return image
