"""Per-capture calibration errors as MATLAB's Lidar Camera Calibrator defines them (the same
errors on captures left out of the fit: :mod:`.uncertainty`).

For one capture and an extrinsic ``T_cam_lidar``:

- translation error (m): distance between the centroid of the LiDAR board corners moved into
  the camera frame and the centroid of the camera's board corners (from PnP);
- rotation error (deg): angle between the two board normals (both towards the sensors), the
  LiDAR one rotated into the camera frame;
- reprojection error (px): mean over the 4 corners of the pixel distance between the
  projected LiDAR corners and the projected camera corners.

The LiDAR's corner order is only geometric, so corners are matched to the camera's by the
cyclic order (either direction) that brings them closest.

A board whose rings leave an in-plane direction free (``LidarBoard.free_directions_lidar``:
the vertical of an upright board crossed only by level rings) has its LiDAR corners there
from the board's known size, not from data: the LiDAR rectangle is first slid along those
directions onto the camera's (translation and reprojection errors then measure only what
the capture determines), so a capture is never found inconsistent along a direction it
does not determine.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lidarcam.camera import CameraModel
from lidarcam.geometry import transform_points

from .features import ImageBoard, LidarBoard

# the 8 orderings of a quadrilateral's corners that keep their cyclic order (4 starts x 2 ways)
CORNER_ORDERS = np.array(
    [np.roll(np.arange(4), -k) for k in range(4)]
    + [np.roll(np.arange(4)[::-1], -k) for k in range(4)]
)


@dataclass(frozen=True)
class CaptureError:
    """MATLAB-style errors of one capture (NaN when not computable, e.g. behind the camera)."""

    translation_error_m: float
    rotation_error_deg: float
    reprojection_error_px: float
    plane_rms_m: float  # RMS distance of the LiDAR board points to the image's board plane


def match_corners(corners_a: np.ndarray, corners_b: np.ndarray) -> np.ndarray:
    """Reorder ``corners_a`` (4, 3) to best match ``corners_b`` (4, 3) in the same frame,
    keeping their cyclic order. Returns the reordered (4, 3) copy."""
    dists = [np.linalg.norm(corners_a[o] - corners_b, axis=1).sum() for o in CORNER_ORDERS]
    return corners_a[CORNER_ORDERS[int(np.argmin(dists))]]


def capture_error(
    T_cam_lidar: np.ndarray, image: ImageBoard, lidar: LidarBoard, camera: CameraModel
) -> CaptureError:
    """The MATLAB errors of one capture under ``T_cam_lidar`` (4, 4)."""
    corners_l_cam = transform_points(T_cam_lidar, lidar.corners_lidar)
    corners_l_cam = match_corners(corners_l_cam, image.corners_cam)
    corners_l_cam = _slide_free(corners_l_cam, image.corners_cam, T_cam_lidar, lidar)
    translation = float(np.linalg.norm(corners_l_cam.mean(0) - image.corners_cam.mean(0)))
    n_l = T_cam_lidar[:3, :3] @ lidar.normal_lidar
    cos = float(np.clip(n_l @ image.normal_cam, -1.0, 1.0))
    rotation = float(np.degrees(np.arccos(cos)))
    uv_l, ok_l = camera.project(corners_l_cam)
    uv_c, ok_c = camera.project(image.corners_cam)
    ok = ok_l & ok_c
    reproj = float(np.linalg.norm(uv_l - uv_c, axis=1)[ok].mean()) if ok.all() else float("nan")
    pts_cam = transform_points(T_cam_lidar, lidar.points) if len(lidar.points) else corners_l_cam
    plane = pts_cam @ image.normal_cam - image.plane_offset_m
    return CaptureError(translation, rotation, reproj, float(np.sqrt(np.mean(plane**2))))


def _slide_free(corners_l_cam, corners_cam, T_cam_lidar, lidar: LidarBoard) -> np.ndarray:
    """The LiDAR corners (4, 3) moved along the board's free in-plane directions (camera
    frame) so that their centroid matches the camera corners' along them."""
    free = np.asarray(lidar.free_directions_lidar, dtype=np.float64).reshape(-1, 3)
    if free.shape[0] == 0:
        return corners_l_cam
    basis = np.linalg.qr(T_cam_lidar[:3, :3] @ free.T)[0]  # (3, k) orthonormal
    gap = corners_cam.mean(axis=0) - corners_l_cam.mean(axis=0)
    return corners_l_cam + basis @ (basis.T @ gap)


def capture_errors(
    T_cam_lidar: np.ndarray,
    images: Sequence[ImageBoard],
    lidars: Sequence[LidarBoard],
    camera: CameraModel,
) -> list[CaptureError]:
    return [capture_error(T_cam_lidar, i, li, camera) for i, li in zip(images, lidars)]


def mean_errors(errors: Sequence[CaptureError]) -> dict[str, float | None]:
    """Means over captures of each error (NaNs skipped; None when there is none)."""
    out: dict[str, float | None] = {}
    for key in ("translation_error_m", "rotation_error_deg", "reprojection_error_px"):
        vals = np.array([getattr(e, key) for e in errors], dtype=np.float64)
        vals = vals[np.isfinite(vals)]
        out[key] = float(vals.mean()) if vals.size else None
    return out
