"""Monocular range per box from geometry alone: ground contact and class height.

Methods (``MonoSettings.method``):

- ``"ground"``: the box's bottom edge touches the ground plane, ``camera_height_m`` below the
  camera along "up". "Up" comes from the calibration (the Velodyne's z axis mapped into
  ``cam0_rect``: KITTI's LiDAR is mounted level, so this gives the camera's pitch and roll and
  hence the horizon) or is the camera's own -y axis (``ground_up="level"``: horizon at row cy).
- ``"height"``: pinhole similar triangles, ``z = f H / (v2 - v1)`` with the class's typical
  height ``H``.
- ``"auto"``: the inverse-variance mean of ``ground`` and ``height`` (see
  :func:`mono_ranges` for the error model), falling back to whichever is usable when the box
  is cut by the image border.

Both methods yield the depth of the object's front face; the box back-projected to that
depth is the visible face, its point nearest to the ``cam0_rect`` origin gives
``distance_m``, and the centre is that face pushed back by the class's typical half-extent
along the viewing direction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidarcam.errors import ConfigError, DataError
from lidarcam.fusion.camera_range.common import (
    DEFAULT_CLASS_SIZES,
    MONO_METHODS,
    Cam2Rect,
    CameraRangeEstimate,
    ClassSize,
    cam2_rect,
    check_boxes,
    class_size,
    face_to_centre_m,
    no_estimate,
)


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
    cam = cam2_rect(calib, width, height)
    up = ground_up_cam0(calib, settings.ground_up)
    u = cam.K[0, 2] if u_px is None else float(u_px)
    xn, _ = cam.normalised(np.array([u]), np.array([cam.K[1, 2]]))
    # up . (xn, yn, 1) = 0  ->  yn = -(up_x xn + up_z) / up_y
    yn = -(up[0] * xn[0] + up[2]) / up[1]
    return float(cam.K[1, 1] * yn + cam.K[1, 2])


def _face_estimate(
    cam: Cam2Rect,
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
            push = face_to_centre_m(size, centre_cam0[0], centre_cam0[2], prior)
            centre_cam0 = centre_cam0 + horiz / norm * push
    depth_cam0 = float(z - o[2])
    return distance, centre_cam0, depth_cam0


# ---------------------------------------------------------------- monocular


def _ground_depth(cam: Cam2Rect, up: np.ndarray, box: np.ndarray, settings: MonoSettings):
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
    boxes, labels = check_boxes(boxes_xyxy, labels)
    cam = cam2_rect(calib, width, height)
    up = ground_up_cam0(calib, settings.ground_up)
    margin = settings.edge_margin_px
    out: list[CameraRangeEstimate] = []
    for box, label in zip(boxes, labels):
        size = class_size(label, settings.class_sizes)
        if size is None:
            out.append(no_estimate(settings.method, f"no typical size for class {label!r}"))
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
            return no_estimate(method, note)
        reliable = not note and sd <= settings.max_relative_sd * z
        if not note and not reliable:
            note = f"modelled sd {sd:.1f} m > {settings.max_relative_sd:.0%} of the depth"
        return _estimate(cam, box, size, z, sd, method, reliable, note, settings)
    usable = {k: v for k, v in parts.items() if np.isfinite(v[0]) and not v[2]}
    if not usable:
        # neither is clean: report the less bad one as unreliable
        finite = {k: v for k, v in parts.items() if np.isfinite(v[0])}
        if not finite:
            return no_estimate("auto", "; ".join(v[2] for v in parts.values() if v[2]))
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
