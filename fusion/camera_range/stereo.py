"""Stereo range per box: OpenCV SGBM disparity of a rectified pair, then a robust
per-box depth.

Depth ``z = f B / d`` with the baseline from P2/P3. Per box, the disparities of the box
core are clustered in log-depth (:func:`foreground_cluster`); the cluster chosen by
``StereoSettings.cluster_rule`` is the object, the rest (background through windows, road,
sky) is rejected. ``distance_m`` is a near percentile of the cluster's ranges from the
``cam0_rect`` origin, ``depth_m`` its median depth.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import cv2
import numpy as np

from lidarcam.errors import ConfigError, DataError
from lidarcam.fusion.camera_range.common import (
    DEFAULT_CLASS_SIZES,
    Cam2Rect,
    CameraRangeEstimate,
    ClassSize,
    cam2_rect,
    check_boxes,
    check_image,
    class_size,
    face_to_centre_m,
    no_estimate,
)

log = logging.getLogger(__name__)

SGBM_MODES = {
    "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
    "hh": cv2.STEREO_SGBM_MODE_HH,
    "sgbm_3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "hh4": cv2.STEREO_SGBM_MODE_HH4,
}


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
    left = check_image(left_bgr, "left image")
    right = check_image(right_bgr, "right image")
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


def _column_near_points(cam: Cam2Rect, u_px, v_px, depth_m, min_pixels: int) -> np.ndarray:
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
    boxes, labels = check_boxes(boxes_xyxy, labels)
    height, width = disparity.shape
    cam = cam2_rect(calib, width, height)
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
                no_estimate(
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
            push = face_to_centre_m(size, median_pt[0], median_pt[2], settings.extent_prior)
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
