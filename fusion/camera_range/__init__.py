"""Camera-only range to objects on KITTI: stereo disparity and monocular geometry.

Every estimate is in the KITTI label frame ``cam0_rect`` (rectified reference camera: origin at
its optical centre, x right, y down, z forward, metres), so it compares one to one with the
LiDAR fusion output and with ``KittiLabel.nearest_surface_distance_m()`` / ``center_m``.
Boxes are pixels of ``image_2`` (the rectified left colour camera, ``cam2_rect``); its rays are
mapped into ``cam0_rect`` with ``T_cam0rect_cam2`` (a ~6 cm translation along x).

Methods (``CameraRangeEstimate.method``):

- ``"stereo"``: OpenCV SGBM disparity of ``image_2``/``image_3``, depth ``z = f B / d`` with
  the baseline from P2/P3. Per box, the disparities of the box core are clustered in
  log-depth; the nearest cluster holding a fair share of the pixels is the object, the rest
  (background through windows, road, sky) is rejected. ``distance_m`` is a near percentile of
  the cluster's ranges, ``depth_m`` its median depth.
- ``"ground"``: the box's bottom edge touches the ground plane, ``camera_height_m`` below the
  camera along "up". "Up" comes from the calibration (the Velodyne's z axis mapped into
  ``cam0_rect``: KITTI's LiDAR is mounted level, so this gives the camera's pitch and roll and
  hence the horizon) or is the camera's own -y axis (``ground_up="level"``: horizon at row cy).
- ``"height"``: pinhole similar triangles, ``z = f H / (v2 - v1)`` with the class's typical
  height ``H``.
- ``"auto"``: the inverse-variance mean of ``ground`` and ``height`` (see
  :func:`mono_ranges` for the error model), falling back to whichever is usable when the box
  is cut by the image border.

Both monocular methods yield the depth of the object's front face; the box back-projected to
that depth is the visible face, its point nearest to the ``cam0_rect`` origin gives
``distance_m``, and the centre is that face pushed back by the class's typical half-extent
along the viewing direction.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from lidarcam.errors import ConfigError, DataError
from lidarcam.fusion.priors import CLASS_PRIORS, ClassPrior, find_prior

log = logging.getLogger(__name__)

METHODS = ("stereo", "mono", "ground", "height", "auto")
MONO_METHODS = ("ground", "height", "auto")
SGBM_MODES = {
    "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
    "hh": cv2.STEREO_SGBM_MODE_HH,
    "sgbm_3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "hh4": cv2.STEREO_SGBM_MODE_HH4,
}


# ---------------------------------------------------------------- class sizes


# One class-size table for the LiDAR fusion and the camera (fusion/priors.py).
ClassSize = ClassPrior
DEFAULT_CLASS_SIZES: tuple[tuple[str, ClassSize], ...] = CLASS_PRIORS


def class_size(label: str, table: tuple[tuple[str, ClassSize], ...]) -> ClassSize | None:
    """The size of a class name (case-insensitive, spaces = underscores), or None."""
    return find_prior(label, table)


# ---------------------------------------------------------------- settings and result


@dataclass(frozen=True)
class MonoSettings:
    """Monocular range settings.

    Attributes:
        method: ``"ground"``, ``"height"`` or ``"auto"`` (inverse-variance combination).
        camera_height_m: height of the cam0_rect origin above the road (KITTI: 1.65).
        ground_up: ``"velo"`` (up = the LiDAR's z axis from ``Tr_velo_to_cam``: gives the
            camera's pitch/roll, hence the horizon) or ``"level"`` (up = -y of cam0_rect).
        class_sizes: (name, ClassSize) pairs, KITTI and COCO names (lower case).
        extent_prior: how far the centre lies behind the visible face along the viewing ray:
            ``"road"`` (object's length along the camera's z axis: l/2 |cos a| + w/2 |sin a|
            for a ray at angle a from z) or ``"uniform"`` (mean over all yaws, (l + w) / pi).
        edge_margin_px: a box edge within this of the image border counts as cut there.
        pixel_sd_px: noise of a box edge (pixels), for the combination's error model.
        pitch_sd_deg: uncertainty of the horizon (road slope, vehicle pitch), degrees.
        camera_height_sd_m: uncertainty of the camera height.
        max_ground_range_m: a ground hit farther than this (rays near the horizon) is dropped.
        max_relative_sd: an estimate whose modelled depth spread exceeds this fraction of the
            depth is marked unreliable.
        max_disagreement_sd: ``auto`` marks the estimate unreliable when ground and height
            differ by more than this many combined standard deviations.
    """

    method: str = "auto"
    camera_height_m: float = 1.65
    ground_up: str = "velo"
    class_sizes: tuple[tuple[str, ClassSize], ...] = DEFAULT_CLASS_SIZES
    extent_prior: str = "road"
    edge_margin_px: float = 2.0
    pixel_sd_px: float = 1.0
    pitch_sd_deg: float = 0.3
    camera_height_sd_m: float = 0.05
    max_ground_range_m: float = 100.0
    max_relative_sd: float = 0.15
    max_disagreement_sd: float = 3.0

    def __post_init__(self):
        if self.method not in MONO_METHODS:
            raise ConfigError(
                f"MonoSettings.method must be one of {MONO_METHODS}, got {self.method!r}"
            )
        if self.ground_up not in ("velo", "level"):
            raise ConfigError(
                f"MonoSettings.ground_up must be 'velo' or 'level', got {self.ground_up!r}"
            )
        if self.extent_prior not in ("road", "uniform"):
            raise ConfigError(
                f"MonoSettings.extent_prior must be 'road' or 'uniform', got {self.extent_prior!r}"
            )
        if not self.camera_height_m > 0:
            raise ConfigError(
                f"MonoSettings.camera_height_m must be > 0, got {self.camera_height_m}"
            )


@dataclass(frozen=True)
class StereoSettings:
    """Stereo settings: OpenCV SGBM parameters (names as in ``cv2.StereoSGBM.create``) and the
    per-box depth rule.

    Attributes:
        min_disparity, num_disparities (multiple of 16), block_size (odd), disp12_max_diff,
        uniqueness_ratio, speckle_window_size, speckle_range, pre_filter_cap: SGBM parameters.
        p1_factor, p2_factor: ``P1 = p1_factor * channels * block_size**2`` (same for P2).
        mode: ``"sgbm"``, ``"hh"``, ``"sgbm_3way"`` or ``"hh4"``.
        grayscale: match on grey images instead of BGR.
        wls: post-filter with the ximgproc WLS filter (left-right consistency + edge-aware
            fill; uses a second, right-to-left match).
        wls_lambda, wls_sigma_color: WLS smoothness and colour sensitivity.
        disparity_offset_px: added to every valid disparity (a rig's constant disparity
            bias, e.g. measured against LiDAR; 0 = none).
        core_fraction: (x, y) central fraction of the box used (rejects the box's rim,
            where background shows).
        min_pixels: fewer valid core pixels than this: no estimate.
        min_valid_share: fewer valid core pixels than this share of the core: unreliable.
        log_bin: histogram bin width in log-depth (0.04 = 4 % of the depth).
        min_cluster_share: depth clusters with at least this share of the valid core pixels
            are candidates for the object (none: the largest cluster).
        cluster_rule: which candidate is the object: ``"prior"`` (the one whose depth is
            closest to the class-height depth ``f H / box height``: tells an occluded car from
            the occluder filling part of its box; falls back to nearest for unknown classes or
            boxes cut at the top/bottom border; can pick the background when an occluder hides
            the object's bottom so the box is too short), ``"largest"`` (the depth mode), or
            ``"nearest"``. On the KITTI stereo frame, "prior" agreed best with the LiDAR
            fusion estimate (see ``scripts/bench_camera_range.py``).
        near_percentile: ``distance_m`` is this percentile of the ranges of the object's
            per-column nearest points (each column at its median depth, which averages the
            disparity noise): the nearest visible surface, robust to stray pixels.
        min_column_pixels: columns with fewer object pixels are ignored for ``distance_m``.
        min_reliable_disparity_px: smaller disparities (far objects) are marked unreliable.
        class_sizes, extent_prior: as in :class:`MonoSettings` (centre behind the surface).
    """

    min_disparity: int = 0
    num_disparities: int = 128
    block_size: int = 5
    p1_factor: int = 8
    p2_factor: int = 32
    disp12_max_diff: int = 1
    uniqueness_ratio: int = 10
    speckle_window_size: int = 100
    speckle_range: int = 2
    pre_filter_cap: int = 63
    mode: str = "sgbm_3way"
    grayscale: bool = False
    wls: bool = False
    wls_lambda: float = 8000.0
    wls_sigma_color: float = 1.5
    disparity_offset_px: float = 0.0
    core_fraction: tuple[float, float] = (0.6, 0.6)
    min_pixels: int = 20
    min_valid_share: float = 0.2
    log_bin: float = 0.04
    min_cluster_share: float = 0.2
    cluster_rule: str = "prior"
    near_percentile: float = 10.0
    min_column_pixels: int = 3
    min_reliable_disparity_px: float = 4.0
    class_sizes: tuple[tuple[str, ClassSize], ...] = DEFAULT_CLASS_SIZES
    extent_prior: str = "road"

    def __post_init__(self):
        if self.mode not in SGBM_MODES:
            raise ConfigError(
                f"StereoSettings.mode must be one of {tuple(SGBM_MODES)}, got {self.mode!r}"
            )
        if self.num_disparities <= 0 or self.num_disparities % 16:
            raise ConfigError(
                f"StereoSettings.num_disparities must be a positive multiple "
                f"of 16, got {self.num_disparities}"
            )
        if self.block_size < 1 or self.block_size % 2 == 0:
            raise ConfigError(
                f"StereoSettings.block_size must be odd and >= 1, got {self.block_size}"
            )
        fx, fy = self.core_fraction
        if not (0 < fx <= 1 and 0 < fy <= 1):
            raise ConfigError(
                f"StereoSettings.core_fraction must be in (0, 1], got {self.core_fraction}"
            )
        if self.extent_prior not in ("road", "uniform"):
            raise ConfigError(
                f"StereoSettings.extent_prior must be 'road' or 'uniform', got "
                f"{self.extent_prior!r}"
            )
        if self.cluster_rule not in ("prior", "nearest", "largest"):
            raise ConfigError(
                f"StereoSettings.cluster_rule must be 'prior', 'nearest' or "
                f"'largest', got {self.cluster_rule!r}"
            )
        if not 0 <= self.near_percentile <= 100:
            raise ConfigError(
                f"StereoSettings.near_percentile must be in [0, 100], got {self.near_percentile}"
            )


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


def _none(method: str, note: str, n_pixels: int = 0) -> CameraRangeEstimate:
    return CameraRangeEstimate(None, None, method, n_pixels, False, note=note)


# ---------------------------------------------------------------- geometry helpers


@dataclass(frozen=True)
class _Cam2:
    """cam2_rect pinhole and its pose in cam0_rect."""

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


def _cam2(calib, width: int, height: int) -> _Cam2:
    camera, T_cam2_cam0rect = calib.camera(2, int(width), int(height))
    if not np.allclose(T_cam2_cam0rect[:3, :3], np.eye(3), atol=1e-9):
        raise DataError(
            f"{getattr(calib, 'source', 'calib')}: cam2 is not a translation of "
            "cam0_rect (P2 not rectified)"
        )
    return _Cam2(camera.K.copy(), T_cam2_cam0rect[:3, 3].copy(), int(width), int(height))


def ground_up_cam0(calib, mode: str = "velo") -> np.ndarray:
    """(3,) unit "up" direction in cam0_rect.

    ``"velo"``: the LiDAR's z axis mapped with ``R0_rect . Tr_velo_to_cam`` (KITTI mounts the
    Velodyne level, so this is the road normal in the camera frame: it carries the camera's
    pitch and roll, i.e. the horizon). ``"level"``: ``(0, -1, 0)``.
    """
    if mode == "level":
        return np.array([0.0, -1.0, 0.0])
    if mode != "velo":
        raise ConfigError(f"ground_up must be 'velo' or 'level', got {mode!r}")
    up = np.asarray(calib.T_cam0rect_velo, np.float64)[:3, :3] @ np.array([0.0, 0.0, 1.0])
    up /= np.linalg.norm(up)
    if up[1] > -0.9:
        raise DataError(
            f"{getattr(calib, 'source', 'calib')}: LiDAR z axis maps to {up.round(3)}"
            " in cam0_rect, not near -y: cannot use it as the road normal"
        )
    return up


def horizon_row_px(
    calib,
    width: int,
    height: int,
    settings: MonoSettings = MonoSettings(),
    u_px: float | None = None,
) -> float:
    """Image row of the horizon (where ground-plane rays go to infinity) at column ``u_px``
    (default: the principal point's column)."""
    cam = _cam2(calib, width, height)
    up = ground_up_cam0(calib, settings.ground_up)
    u = cam.K[0, 2] if u_px is None else float(u_px)
    xn, _ = cam.normalised(np.array([u]), np.array([cam.K[1, 2]]))
    # up . (xn, yn, 1) = 0  ->  yn = -(up_x xn + up_z) / up_y
    yn = -(up[0] * xn[0] + up[2]) / up[1]
    return float(cam.K[1, 1] * yn + cam.K[1, 2])


def _support_m(size: ClassSize, ray_x: float, ray_z: float, prior: str) -> float:
    """Distance from the visible face to the centre along the viewing ray (metres)."""
    if prior == "uniform":
        return (size.length_m + size.width_m) / np.pi
    a = np.arctan2(abs(ray_x), max(ray_z, 1e-6))
    return 0.5 * size.length_m * abs(np.cos(a)) + 0.5 * size.width_m * abs(np.sin(a))


def _face_estimate(
    cam: _Cam2,
    box: np.ndarray,
    depth_cam2_m: float,
    size: ClassSize | None,
    prior: str,
) -> tuple[float, np.ndarray, float]:
    """Nearest-surface range, centre (cam0_rect) and cam0_rect depth of a box whose visible
    face lies at cam2 depth ``depth_cam2_m``."""
    x1, y1, x2, y2 = box
    z = float(depth_cam2_m)
    xn, yn = cam.normalised(
        np.array([x1, x2, 0.5 * (x1 + x2)]), np.array([y1, y2, 0.5 * (y1 + y2)])
    )
    # the visible face: the box back-projected to depth z (cam2_rect); nearest point to the
    # cam0_rect origin = that origin clamped into the rectangle
    o = cam.t_cam0_in_cam2
    nx = float(np.clip(o[0], xn[0] * z, xn[1] * z))
    ny = float(np.clip(o[1], yn[0] * z, yn[1] * z))
    near_cam2 = np.array([nx, ny, z])
    distance = float(np.linalg.norm(near_cam2 - o))
    face_centre = np.array([xn[2] * z, yn[2] * z, z])
    centre_cam0 = cam.to_cam0(face_centre[None])[0]
    if size is not None:
        horiz = np.array([centre_cam0[0], 0.0, centre_cam0[2]])
        norm = np.linalg.norm(horiz)
        if norm > 1e-9:
            push = _support_m(size, centre_cam0[0], centre_cam0[2], prior)
            centre_cam0 = centre_cam0 + horiz / norm * push
    depth_cam0 = float(z - o[2])
    return distance, centre_cam0, depth_cam0


# ---------------------------------------------------------------- validation


def _check_boxes(boxes_xyxy, labels, source: str = "boxes") -> tuple[np.ndarray, list[str]]:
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


def _check_image(image, name: str) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] not in (1, 3)):
        raise DataError(f"{name}: expected an (H, W) or (H, W, 3) image, got {image.shape}")
    if image.dtype != np.uint8:
        raise DataError(f"{name}: expected uint8 pixels, got {image.dtype}")
    return image


# ---------------------------------------------------------------- monocular


def _ground_depth(cam: _Cam2, up: np.ndarray, box: np.ndarray, settings: MonoSettings):
    """cam2 depth of the bottom edge's ground hit (front face), or None."""
    x1, _, x2, y2 = box
    xn, yn = cam.normalised(np.array([0.5 * (x1 + x2)]), np.array([y2]))
    ray = np.array([xn[0], yn[0], 1.0])  # cam2 direction, z = 1 (same in cam0_rect)
    origin = -cam.t_cam0_in_cam2  # cam2 centre in cam0_rect
    down = -float(up @ ray)
    if down <= 1e-6:
        return None, "bottom edge at or above the horizon"
    s = (settings.camera_height_m + float(up @ origin)) / down
    if s <= 0 or s > settings.max_ground_range_m:
        return None, f"ground hit beyond {settings.max_ground_range_m:g} m"
    return float(s), ""


def _ground_sd(z: float, f: float, settings: MonoSettings) -> float:
    h = settings.camera_height_m
    dzdv = z * z / (f * h)
    pitch_px = f * np.radians(settings.pitch_sd_deg)
    return float(
        np.hypot(
            dzdv * np.hypot(settings.pixel_sd_px, pitch_px), z * settings.camera_height_sd_m / h
        )
    )


def _height_sd(z: float, f: float, size: ClassSize, settings: MonoSettings) -> float:
    dzdh = z * z / (f * size.height_m)
    return float(
        np.hypot(z * size.height_sd_m / size.height_m, dzdh * np.sqrt(2.0) * settings.pixel_sd_px)
    )


def mono_ranges(
    calib,
    image_size: tuple[int, int],
    boxes_xyxy,
    labels,
    settings: MonoSettings = MonoSettings(),
) -> list[CameraRangeEstimate]:
    """Monocular range per box from geometry alone (no pixels needed).

    Args:
        calib: a ``KittiCalib`` (P2, and ``T_cam0rect_velo`` for ``ground_up="velo"``).
        image_size: (width, height) of image_2 in pixels.
        boxes_xyxy: (N, 4) float pixels of image_2, x1 y1 x2 y2.
        labels: N class names (KITTI or COCO); unknown classes get no estimate.
        settings: method and priors.
    Returns:
        N estimates, in box order.

    ``ground``: the bottom-centre pixel's ray meets the road plane (``camera_height_m`` below
    the cam0_rect origin along "up"); a box whose bottom touches the image border is cut, so
    its bottom is not the ground contact: unreliable (a value is still given).
    ``height``: ``z = f H / (v2 - v1)``; unreliable when the box touches the top or bottom
    border. Modelled spreads (1 sigma, depth): ground ``(z^2 / (f h)) * hypot(pixel_sd,
    f * pitch_sd)`` (+ camera-height term ``z * h_sd / h``); height ``z * H_sd / H`` (+ box-height
    noise ``z^2 / (f H) * sqrt(2) * pixel_sd``).
    ``auto``: the inverse-variance mean of the usable methods (a cut method is not usable);
    unreliable when the two differ by more than ``max_disagreement_sd`` combined sigmas or the
    result's sigma exceeds ``max_relative_sd`` of the depth.
    """
    try:
        width, height = (int(v) for v in image_size)
    except (TypeError, ValueError):
        raise DataError(f"image_size must be (width, height), got {image_size!r}") from None
    if width <= 0 or height <= 0:
        raise DataError(f"image_size must be positive, got {image_size!r}")
    boxes, labels = _check_boxes(boxes_xyxy, labels)
    cam = _cam2(calib, width, height)
    up = ground_up_cam0(calib, settings.ground_up)
    margin = settings.edge_margin_px
    out: list[CameraRangeEstimate] = []
    for box, label in zip(boxes, labels):
        size = class_size(label, settings.class_sizes)
        if size is None:
            out.append(_none(settings.method, f"no typical size for class {label!r}"))
            continue
        bottom_cut = box[3] >= height - 1 - margin
        top_cut = box[1] <= margin
        parts: dict[str, tuple[float, float, str]] = {}  # method -> (z_cam2, sd, note)
        if settings.method in ("ground", "auto"):
            z, why = _ground_depth(cam, up, box, settings)
            if z is not None:
                note = (
                    "box cut by the image bottom: bottom edge is not the ground contact"
                    if bottom_cut
                    else ""
                )
                parts["ground"] = (z, _ground_sd(z, cam.f, settings), note)
            else:
                parts["ground"] = (np.nan, np.inf, why)
        if settings.method in ("height", "auto"):
            z = cam.f * size.height_m / (box[3] - box[1])
            note = (
                "box cut by the image border: its height is not the object's"
                if (top_cut or bottom_cut)
                else ""
            )
            parts["height"] = (z, _height_sd(z, cam.f, size, settings), note)
        out.append(_combine(cam, box, size, parts, settings))
    return out


def _combine(cam, box, size, parts, settings: MonoSettings) -> CameraRangeEstimate:
    method = settings.method
    if method != "auto":
        z, sd, note = parts[method]
        if not np.isfinite(z):
            return _none(method, note)
        reliable = not note and sd <= settings.max_relative_sd * z
        if not note and not reliable:
            note = f"modelled sd {sd:.1f} m > {settings.max_relative_sd:.0%} of the depth"
        return _estimate(cam, box, size, z, sd, method, reliable, note, settings)
    usable = {k: v for k, v in parts.items() if np.isfinite(v[0]) and not v[2]}
    if not usable:
        # neither is clean: report the less bad one as unreliable
        finite = {k: v for k, v in parts.items() if np.isfinite(v[0])}
        if not finite:
            return _none("auto", "; ".join(v[2] for v in parts.values() if v[2]))
        k = min(finite, key=lambda m: finite[m][1])
        z, sd, note = finite[k]
        return _estimate(cam, box, size, z, sd, f"auto:{k}", False, note, settings)
    if len(usable) == 1:
        ((k, (z, sd, _)),) = usable.items()
        reliable = sd <= settings.max_relative_sd * z
        note = "" if reliable else f"only {k} usable, sd {sd:.1f} m"
        return _estimate(cam, box, size, z, sd, f"auto:{k}", reliable, note, settings)
    (zg, sg, _), (zh, sh, _) = usable["ground"], usable["height"]
    wg, wh = 1.0 / sg**2, 1.0 / sh**2
    z = (wg * zg + wh * zh) / (wg + wh)
    sd = float(np.sqrt(1.0 / (wg + wh)))
    gap_sd = abs(zg - zh) / np.hypot(sg, sh)
    note = ""
    if gap_sd > settings.max_disagreement_sd:
        note = f"ground {zg:.1f} m and height {zh:.1f} m disagree ({gap_sd:.1f} sd)"
    elif sd > settings.max_relative_sd * z:
        note = f"modelled sd {sd:.1f} m > {settings.max_relative_sd:.0%} of the depth"
    return _estimate(cam, box, size, z, sd, "auto", not note, note, settings)


def _estimate(cam, box, size, z, sd, method, reliable, note, settings) -> CameraRangeEstimate:
    distance, centre, depth = _face_estimate(cam, box, z, size, settings.extent_prior)
    return CameraRangeEstimate(distance, centre, method, 0, bool(reliable), depth, float(sd), note)


# ---------------------------------------------------------------- stereo


def stereo_disparity(
    left_bgr: np.ndarray, right_bgr: np.ndarray, settings: StereoSettings = StereoSettings()
) -> np.ndarray:
    """Dense disparity of a rectified pair with OpenCV SGBM (optionally WLS-filtered).

    Args:
        left_bgr, right_bgr: (H, W, 3) uint8 BGR (or (H, W) grey) rectified images, same size.
        settings: SGBM parameters.
    Returns:
        (H, W) float32 disparity of the left image in pixels, NaN where invalid (no match,
        speckle, occlusion; the leftmost ``min_disparity + num_disparities`` columns have no
        match by construction).
    """
    left = _check_image(left_bgr, "left image")
    right = _check_image(right_bgr, "right image")
    if left.shape != right.shape:
        raise DataError(f"stereo pair: left image is {left.shape}, right is {right.shape}")
    if settings.grayscale and left.ndim == 3:
        left = cv2.cvtColor(left, cv2.COLOR_BGR2GRAY)
        right = cv2.cvtColor(right, cv2.COLOR_BGR2GRAY)
    channels = 1 if left.ndim == 2 else left.shape[2]
    area = channels * settings.block_size**2
    matcher = cv2.StereoSGBM.create(
        minDisparity=settings.min_disparity,
        numDisparities=settings.num_disparities,
        blockSize=settings.block_size,
        P1=settings.p1_factor * area,
        P2=settings.p2_factor * area,
        disp12MaxDiff=settings.disp12_max_diff,
        preFilterCap=settings.pre_filter_cap,
        uniquenessRatio=settings.uniqueness_ratio,
        speckleWindowSize=settings.speckle_window_size,
        speckleRange=settings.speckle_range,
        mode=SGBM_MODES[settings.mode],
    )
    start = time.perf_counter()
    raw = matcher.compute(left, right)
    if settings.wls:
        right_matcher = cv2.ximgproc.createRightMatcher(matcher)
        raw_right = right_matcher.compute(right, left)
        wls = cv2.ximgproc.createDisparityWLSFilter(matcher)
        wls.setLambda(settings.wls_lambda)
        wls.setSigmaColor(settings.wls_sigma_color)
        raw = wls.filter(raw, left, disparity_map_right=raw_right)
    log.debug("SGBM %s on %s: %.3f s", settings.mode, left.shape, time.perf_counter() - start)
    disparity = raw.astype(np.float32) / 16.0
    invalid = raw < (settings.min_disparity * 16 + 1)  # OpenCV marks misses as min_disp - 1
    if settings.min_disparity <= 0:
        invalid |= raw <= 0
    disparity[invalid] = np.nan
    if settings.disparity_offset_px:
        disparity += np.float32(settings.disparity_offset_px)
        disparity[disparity <= 0] = np.nan
    return disparity


def _core_window(box: np.ndarray, fraction: tuple[float, float], width: int, height: int):
    x1, y1, x2, y2 = box
    cx, cy = 0.5 * (x1 + x2), 0.5 * (y1 + y2)
    hw, hh = 0.5 * (x2 - x1) * fraction[0], 0.5 * (y2 - y1) * fraction[1]
    u0 = int(np.clip(np.floor(cx - hw), 0, width - 1))
    u1 = int(np.clip(np.ceil(cx + hw), u0 + 1, width))
    v0 = int(np.clip(np.floor(cy - hh), 0, height - 1))
    v1 = int(np.clip(np.ceil(cy + hh), v0 + 1, height))
    return u0, u1, v0, v1


def foreground_cluster(
    depth_m: np.ndarray,
    log_bin: float,
    min_share: float,
    prior_depth_m: float | None = None,
    rule: str = "nearest",
) -> np.ndarray:
    """Boolean mask of the object's pixels among box depths.

    Args:
        depth_m: (N,) float positive depths (metres).
        log_bin: histogram bin width in log-depth.
        min_share: a cluster must hold this share of the pixels to be a candidate.
        prior_depth_m: expected depth of the object (e.g. class height / box height), for
            ``rule="prior"``.
        rule: among the candidates, ``"nearest"``, ``"largest"``, or ``"prior"`` (the one
            whose median depth is closest to ``prior_depth_m`` in ratio; nearest without one).
    Returns:
        (N,) bool. The log-depth histogram (3-bin smoothed) is cut into clusters at empty
        bins (smoothed count < 1 % of N) and at valleys (a bin lower than half of the peaks on
        both sides); the candidate chosen by ``rule``, or the largest cluster when no cluster
        holds ``min_share`` of the pixels.
    """
    d = np.log(np.asarray(depth_m, np.float64))
    n = d.size
    if n == 0:
        return np.zeros(0, bool)
    idx = np.floor((d - d.min()) / log_bin).astype(np.int64)
    counts = np.bincount(idx).astype(np.float64)
    smooth = np.convolve(np.pad(counts, 1), [0.25, 0.5, 0.25], mode="valid")
    floor = max(0.01 * n, 1.0)
    labels = np.full(smooth.size, -1, np.int64)
    occupied = smooth >= floor
    edges = np.diff(np.concatenate([[0], occupied.astype(np.int8), [0]]))
    k = 0
    for s0, e0 in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
        cut = s0
        for m in range(s0 + 1, e0 - 1):
            if not (smooth[m] <= smooth[m - 1] and smooth[m] < smooth[m + 1]):
                continue
            left, right = smooth[cut:m].max(), smooth[m + 1 : e0].max()
            if smooth[m] < 0.5 * min(left, right):
                labels[cut:m] = k
                k, cut = k + 1, m
        labels[cut:e0] = k
        k += 1
    if labels.max() < 0:
        return np.ones(n, bool)
    masses = np.bincount(labels[labels >= 0], weights=counts[labels >= 0])
    big = np.flatnonzero(masses >= min_share * n)
    if not big.size:
        k = int(np.argmax(masses))
    elif rule == "largest":
        k = int(big[np.argmax(masses[big])])
    elif rule == "prior" and prior_depth_m is not None and prior_depth_m > 0:
        pixel_labels = labels[idx]
        medians = np.array([np.median(d[pixel_labels == c]) for c in big])
        k = int(big[np.argmin(np.abs(medians - np.log(prior_depth_m)))])
    else:
        k = int(big[0])
    return labels[idx] == k


def _column_near_points(cam: _Cam2, u_px, v_px, depth_m, min_pixels: int) -> np.ndarray:
    """Per image column of an object's pixels: the column's median depth (averaging the
    disparity noise over the rows) and, at that depth, the column's point nearest to the
    cam0_rect origin (its y clamped into the column's vertical extent). (C, 3) cam0_rect."""
    order = np.lexsort((depth_m, u_px))  # by column, then depth within the column
    u, v, z = u_px[order], v_px[order], depth_m[order]
    cols, first, count = np.unique(u, return_index=True, return_counts=True)
    keep = count >= min_pixels
    if not keep.any():
        return np.zeros((0, 3))
    lo, hi = first + (count - 1) // 2, first + count // 2  # middle element(s): the median
    zc = (0.5 * (z[lo] + z[hi]))[keep]
    v_lo, v_hi = np.minimum.reduceat(v, first)[keep], np.maximum.reduceat(v, first)[keep]
    xn, yn_lo = cam.normalised(cols[keep], v_lo)
    _, yn_hi = cam.normalised(cols[keep], v_hi)
    y = np.clip(cam.t_cam0_in_cam2[1], yn_lo * zc, yn_hi * zc)
    return cam.to_cam0(np.column_stack([xn * zc, y, zc]))


def stereo_ranges(
    disparity: np.ndarray,
    calib,
    boxes_xyxy,
    labels,
    settings: StereoSettings = StereoSettings(),
) -> list[CameraRangeEstimate]:
    """Robust stereo range per box.

    Args:
        disparity: (H, W) float32 disparity of image_2 in pixels, NaN invalid
            (from :func:`stereo_disparity`).
        calib: a ``KittiCalib`` (P2, P3: focal length, principal point, baseline).
        boxes_xyxy: (N, 4) float pixels of image_2.
        labels: N class names (only used for the centre's extent; unknown = no push back).
        settings: per-box rule (core window, clustering, percentile).
    Returns:
        N estimates: ``distance_m`` = ``near_percentile`` of the object cluster's ranges from
        the cam0_rect origin; ``depth_m`` = the cluster's median cam0_rect z; ``center_m`` =
        the cluster's median point pushed back by the class's half-extent along the
        horizontal viewing ray; ``n_pixels`` = cluster size.
    """
    disparity = np.asarray(disparity)
    if disparity.ndim != 2:
        raise DataError(f"disparity: expected shape (H, W), got {disparity.shape}")
    boxes, labels = _check_boxes(boxes_xyxy, labels)
    height, width = disparity.shape
    cam = _cam2(calib, width, height)
    fb = cam.f * float(calib.stereo_baseline_m)
    if not fb > 0:
        raise DataError(f"{getattr(calib, 'source', 'calib')}: zero stereo baseline from P2/P3")
    out: list[CameraRangeEstimate] = []
    for box, label in zip(boxes, labels):
        u0, u1, v0, v1 = _core_window(box, settings.core_fraction, width, height)
        window = disparity[v0:v1, u0:u1].astype(np.float64)
        vv, uu = np.mgrid[v0:v1, u0:u1]
        valid = np.isfinite(window) & (window > 0)
        n_valid, n_core = int(valid.sum()), window.size
        if n_valid < settings.min_pixels:
            out.append(
                _none(
                    "stereo",
                    f"{n_valid} valid disparities in the box core (< {settings.min_pixels})",
                    n_valid,
                )
            )
            continue
        d = window[valid]
        z = fb / d
        size = class_size(label, settings.class_sizes)
        prior = None
        cut = box[1] <= 1 or box[3] >= height - 2
        if size is not None and not cut:
            prior = cam.f * size.height_m / (box[3] - box[1])
        mask = foreground_cluster(
            z, settings.log_bin, settings.min_cluster_share, prior, settings.cluster_rule
        )
        z, d = z[mask], d[mask]
        u_fg, v_fg = uu[valid][mask], vv[valid][mask]
        xn, yn = cam.normalised(u_fg, v_fg)
        pts = cam.to_cam0(np.column_stack([xn * z, yn * z, z]))
        near = _column_near_points(cam, u_fg, v_fg, z, settings.min_column_pixels)
        if near.shape[0] < 3:  # too few columns: per-pixel points instead
            near = pts
        distance = float(np.percentile(np.linalg.norm(near, axis=1), settings.near_percentile))
        median_pt = np.median(pts, axis=0)
        centre = median_pt.copy()
        horiz = np.array([median_pt[0], 0.0, median_pt[2]])
        norm = float(np.linalg.norm(horiz))
        if size is not None and norm > 1e-9:
            near_h = float(
                np.percentile(np.hypot(near[:, 0], near[:, 2]), settings.near_percentile)
            )
            push = _support_m(size, median_pt[0], median_pt[2], settings.extent_prior)
            centre = horiz / norm * (near_h + push)
            centre[1] = median_pt[1]
        notes = []
        if n_valid < settings.min_valid_share * n_core:
            notes.append(f"only {n_valid / n_core:.0%} of the core has a disparity")
        if float(np.median(d)) < settings.min_reliable_disparity_px:
            notes.append(
                f"disparity {np.median(d):.1f} px < {settings.min_reliable_disparity_px:g} px"
            )
        if mask.sum() < settings.min_pixels:
            notes.append(f"object cluster has {int(mask.sum())} pixels")
        out.append(
            CameraRangeEstimate(
                distance,
                centre,
                "stereo",
                int(mask.sum()),
                not notes,
                float(np.median(pts[:, 2])),
                None,
                "; ".join(notes),
            )
        )
    return out


def stereo_depth_m(disparity: np.ndarray, calib) -> np.ndarray:
    """(H, W) float32 cam2_rect depth z = f B / d (metres), NaN where the disparity is."""
    disparity = np.asarray(disparity, np.float32)
    if disparity.ndim != 2:
        raise DataError(f"disparity: expected shape (H, W), got {disparity.shape}")
    fb = float(calib.P[2][0, 0]) * float(calib.stereo_baseline_m)
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(disparity > 0, fb / disparity, np.nan)
    return depth.astype(np.float32)


# ---------------------------------------------------------------- entry point


@dataclass(frozen=True)
class CameraRangeSettings:
    """Both settings, as dumped next to a run."""

    mono: MonoSettings = field(default_factory=MonoSettings)
    stereo: StereoSettings = field(default_factory=StereoSettings)


def camera_ranges(
    method: str,
    calib,
    image_left: np.ndarray,
    image_right: np.ndarray | None = None,
    *,
    boxes_xyxy,
    labels,
    mono_settings: MonoSettings | None = None,
    stereo_settings: StereoSettings | None = None,
    disparity: np.ndarray | None = None,
) -> list[CameraRangeEstimate]:
    """Camera-only range per box, one entry point.

    Args:
        method: ``"stereo"``, ``"mono"`` (``mono_settings.method``), or a monocular method
            by name: ``"ground"``, ``"height"``, ``"auto"``.
        calib: ``KittiCalib`` of the frame.
        image_left: (H, W, 3) uint8 image_2 (mono uses only its size).
        image_right: (H, W, 3) uint8 image_3, needed for stereo unless ``disparity`` is given.
        boxes_xyxy: (N, 4) pixels of image_2; labels: N class names.
        disparity: a precomputed :func:`stereo_disparity` result to reuse.
    Returns:
        N :class:`CameraRangeEstimate` in box order (cam0_rect).
    """
    if method not in METHODS:
        raise ConfigError(f"camera range method must be one of {METHODS}, got {method!r}")
    image_left = _check_image(image_left, "left image")
    height, width = image_left.shape[:2]
    if method == "stereo":
        settings = stereo_settings or StereoSettings()
        if disparity is None:
            if image_right is None:
                raise ConfigError("stereo camera range needs the right image (image_3)")
            disparity = stereo_disparity(image_left, image_right, settings)
        elif np.asarray(disparity).shape != (height, width):
            raise DataError(
                f"disparity is {np.asarray(disparity).shape}, image is {(height, width)}"
            )
        return stereo_ranges(disparity, calib, boxes_xyxy, labels, settings)
    settings = mono_settings or MonoSettings()
    if method != "mono" and method != settings.method:
        settings = MonoSettings(**{**_fields(settings), "method": method})
    return mono_ranges(calib, (width, height), boxes_xyxy, labels, settings)


def _fields(obj) -> dict:
    return {k: getattr(obj, k) for k in obj.__dataclass_fields__}


def kitti_camera_range_source(
    kind: str,
    mono_settings: MonoSettings | None = None,
    stereo_settings: StereoSettings | None = None,
):
    """A callable for ``run_kitti_bench(camera_range=...)``.

    ``kind`` is ``"mono"`` (``mono_settings.method``, default ``"auto"``), ``"ground"``,
    ``"height"``, ``"auto"`` or ``"stereo"``. The callable takes ``(dataset, frame, calib,
    image, objects, labels)`` (``objects[i]`` has ``box_xyxy`` and ``label``, or is None when
    the box was not found) and returns one estimate (or None) per object. For stereo it reads
    ``image_3`` of the frame; a frame without it gets estimates without a value and a note,
    so the LiDAR rows of that frame are still scored.
    """
    if kind not in METHODS:
        raise ConfigError(f"camera range must be one of {METHODS}, got {kind!r}")

    def source(dataset, frame, calib, image, objects, labels=None):
        present = [i for i, obj in enumerate(objects) if obj is not None]
        out: list[CameraRangeEstimate | None] = [None] * len(objects)
        if not present:
            return out
        boxes = [objects[i].box_xyxy for i in present]
        names = [str(getattr(objects[i], "label", "")) for i in present]
        right = None
        if kind == "stereo":
            if not dataset.has("image_3", frame):
                note = f"{dataset.path('image_3', frame)}: no right image for stereo"
                log.warning("frame %s: %s", frame, note)
                for i in present:
                    out[i] = _none("stereo", note)
                return out
            right = dataset.image(frame, 3)
        estimates = camera_ranges(
            kind,
            calib,
            image,
            right,
            boxes_xyxy=boxes,
            labels=names,
            mono_settings=mono_settings,
            stereo_settings=stereo_settings,
        )
        for i, est in zip(present, estimates):
            out[i] = est
        return out

    return source
