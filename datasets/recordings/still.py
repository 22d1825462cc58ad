"""Still periods of a calibration recording: the board held still in front of the sensors.

Pure array logic (the board corners come from the caller, e.g. the calibration package's
detector): consecutive images whose board corners move less than ``max_corner_motion_px``
form a still run; a run lasting at least ``min_still_s`` with ``min_frames`` images is a
still period when the LiDAR is stable through it too: between consecutive sweeps, few
cells of a (ring x azimuth) range grid change by more than ``lidar_change_m``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidarcam.errors import ConfigError


@dataclass(frozen=True)
class StillSettings:
    """Attributes:
    max_corner_motion_px: largest corner displacement between consecutive images (px).
    min_still_s, min_frames: shortest still run (seconds of stamps, images).
    lidar_change_m: a range-grid cell changed by more than this (m) counts as moved.
    max_lidar_changed_fraction: largest fraction of the grid cells seen in both sweeps
        that may change between consecutive sweeps of a still period.
    azimuth_bins: range-grid columns (one row per ring, or per 1 deg of elevation).
    lidar_board: also detect the board in the LiDAR (first and last sweep of the period,
        the middle one when either fails) and require its plane to be stable
        (``lidarcam.calibration.recordings_board``).
    max_board_angle_deg, max_board_offset_m: largest change of the LiDAR board's normal
        (deg) and of its plane (distance of one board centre from the other's plane, m)
        within a still period. A plane fitted to a few hundred board points with ~1-2 cm
        range noise is known to ~0.1-0.3 deg and ~1-2 mm, so these are far above the fit's
        noise, yet a board turned 1 deg moves its edges (0.3-0.5 m from the centre) by
        ~0.5-1 cm and a 2 cm shift is the calibration's point sigma (point_sigma_m): more
        would bias the extrinsic. Motions below the range grid's ``lidar_change_m`` (5 cm)
        are caught here.
    """

    max_corner_motion_px: float = 1.0
    min_still_s: float = 0.5
    min_frames: int = 3
    lidar_change_m: float = 0.05
    max_lidar_changed_fraction: float = 0.002
    azimuth_bins: int = 1800
    lidar_board: bool = True
    max_board_angle_deg: float = 1.0
    max_board_offset_m: float = 0.02

    def __post_init__(self):
        if self.max_board_angle_deg <= 0 or self.max_board_offset_m <= 0:
            raise ConfigError(
                "StillSettings: max_board_angle_deg and max_board_offset_m must be > 0 (got "
                f"{self.max_board_angle_deg}, {self.max_board_offset_m})"
            )
        if self.max_corner_motion_px <= 0 or self.min_frames < 1 or self.azimuth_bins < 8:
            raise ConfigError(
                "StillSettings: max_corner_motion_px must be > 0, min_frames >= 1, "
                f"azimuth_bins >= 8 (got {self.max_corner_motion_px}, {self.min_frames}, "
                f"{self.azimuth_bins})"
            )


def corner_motion_px(a: np.ndarray | None, b: np.ndarray | None) -> float:
    """Largest displacement (px) between two detections of the same board's corners (either
    corner order: detectors may start from the opposite corner); inf when one is missing."""
    if a is None or b is None or a.shape != b.shape:
        return float("inf")
    d1 = np.linalg.norm(a - b, axis=1).max()
    d2 = np.linalg.norm(a - b[::-1], axis=1).max()
    return float(min(d1, d2))


@dataclass(frozen=True)
class StillRun:
    """Images ``first``..``last`` (indices into the stamp-sorted image list)."""

    first: int
    last: int
    start_ns: int
    end_ns: int

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) * 1e-9


def still_runs(
    stamps_ns: np.ndarray, corners: list[np.ndarray | None], settings: StillSettings
) -> tuple[list[StillRun], dict[int, str], np.ndarray]:
    """Still runs of images (sorted by stamp), a reason category for each image outside
    them (``board not found``, ``moving``, ``still too short``) and the (N,) corner motion
    (px) from each image's predecessor (inf for the first / a missing board)."""
    n = len(corners)
    stamps = np.asarray(stamps_ns, dtype=np.int64)
    motion = np.array(
        [np.inf] + [corner_motion_px(corners[i - 1], corners[i]) for i in range(1, n)]
    )
    runs, reasons = [], {}
    i = 0
    while i < n:
        if corners[i] is None:
            reasons[i] = "board not found"
            i += 1
            continue
        j = i
        while j + 1 < n and motion[j + 1] < settings.max_corner_motion_px:
            j += 1
        dur = (stamps[j] - stamps[i]) * 1e-9
        if j - i + 1 >= settings.min_frames and dur >= settings.min_still_s - 1e-9:
            runs.append(StillRun(i, j, int(stamps[i]), int(stamps[j])))
        else:
            for k in range(i, j + 1):
                reasons[k] = "moving" if i == j else "still too short"
        i = j + 1
    return runs, reasons, motion


def range_grid(xyz: np.ndarray, ring: np.ndarray | None, azimuth_bins: int) -> np.ndarray:
    """(rows, azimuth_bins) float32 nearest range per cell (NaN = empty); rows = rings, or
    1-degree elevation bins without a ring field."""
    xyz = np.asarray(xyz, dtype=np.float64)
    r = np.linalg.norm(xyz, axis=1)
    az = np.arctan2(xyz[:, 1], xyz[:, 0])
    col = np.clip(((az + np.pi) / (2 * np.pi) * azimuth_bins).astype(np.int64), 0, azimuth_bins - 1)
    if ring is not None:
        row = np.asarray(ring).astype(np.int64)
        row = row - row.min(initial=0)
    else:
        el = np.degrees(np.arctan2(xyz[:, 2], np.hypot(xyz[:, 0], xyz[:, 1])))
        row = np.clip(np.floor(el + 90).astype(np.int64), 0, 179)
    rows = int(row.max(initial=0)) + 1
    grid = np.full(rows * azimuth_bins, np.inf, dtype=np.float64)
    ok = r > 0
    np.minimum.at(grid, row[ok] * azimuth_bins + col[ok], r[ok])
    grid[~np.isfinite(grid)] = np.nan
    return grid.reshape(rows, azimuth_bins).astype(np.float32)


def grid_change_fraction(a: np.ndarray, b: np.ndarray, change_m: float) -> float:
    """Fraction of the cells seen in both grids whose range changed by more than
    ``change_m``, plus the cells seen in only one (a moved object uncovers or covers)."""
    rows = min(a.shape[0], b.shape[0])
    a, b = a[:rows], b[:rows]
    fa, fb = np.isfinite(a), np.isfinite(b)
    both = fa & fb
    seen = fa | fb
    if not seen.any():
        return 0.0
    changed = (both & (np.abs(np.where(both, a - b, 0)) > change_m)) | (fa ^ fb)
    return float(changed.sum()) / float(seen.sum())
