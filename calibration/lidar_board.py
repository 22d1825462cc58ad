"""Find the calibration board in a full LiDAR sweep, without a hand-cropped region.

Pipeline (:func:`detect_lidar_board`):

1. **Pre-selection**: range window ``[min_range_m, max_range_m]``, optional axis-aligned
   ``region_lidar`` box.
2. **Ground removal**: the lowest points of each ``ground_cell_m`` x-y cell that lie below
   the sensor vote in a RANSAC fit of a near-horizontal plane (normal within
   ``ground_max_tilt_deg`` of ``up_lidar``); points within ``ground_threshold_m`` of it, or
   below it, are removed.
3. **Clustering**: range-adaptive Euclidean clustering in (azimuth, elevation, range)
   (:func:`~lidarcam.calibration.plane.scan_clusters`; with a ``ring`` field, the faster
   scan-line graph), so the board stays one cluster even when its scan lines are 15 cm
   apart, yet separates from the wall behind it.
4. **Planes**: in each cluster of plausible extent crossed by 2+ rings, up to
   ``max_planes_per_cluster`` planes by sequential RANSAC (then least squares); each
   plane's inliers are split again into connected pieces: these pieces are the candidates.
5. **Board fit** per candidate: points are moved onto the plane along their own rays (range
   noise is along the beam); rings (the ``ring`` field, or elevation clustering); the two
   end points of each ring's run (left and right edge, moved outward by half an azimuth
   step, see :func:`ring_edge_points`); and a w x h rectangle fitted in the plane's 2-D
   coordinates (:func:`fit_rectangle_2d`): centre + in-plane angle, robust, with all points
   inside. The board's up direction is not assumed: every in-plane angle is tried. A piece
   larger than the board but at most ``max_trim_diameter_m`` across (a board on its stand,
   or held) is cut to its densest w x h window, unless that cut runs along the board's own
   rings (a wall cut into pieces).
6. **Checks**: board size (with ``size_tolerance_m``; the deficit allowed grows by two ring
   spacings, which sparse rings cannot resolve), rectangle shape (edge RMS), number of
   rings and of points. A cheap screening fit (grid angles only) runs on every piece, the
   full fit on the ``max_refined_candidates`` most promising. The best passing candidate
   (edge RMS, rings, isolation in its cluster, clearance from the ground; or the one nearest
   the optional hint) is refined once more on all its cluster's points inside the rectangle.

Accuracy limit: an upright (axis-aligned) board's vertical position is only known to +/- half
a ring spacing (the top and bottom edges fall between rings); a board turned ~45 deg has every
edge crossed by rings and is located to a few millimetres.

Failures raise :class:`~lidarcam.calibration.features.CaptureRejected` with the reason:
``no plane of the board's size ...``, ``too few rings on the board ...``,
``too few points on the board ...``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares

from lidarcam.board import Board, box_sdf, box_sdf_gradient
from lidarcam.calibration.features import CaptureRejected, LidarBoard
from lidarcam.calibration.plane import (
    azimuth_rad,
    fit_plane_lsq,
    fit_plane_ransac,
    orient_normal,
    plane_basis,
    rings_from_elevation,
    scan_clusters,
)
from lidarcam.clouds import PointCloud
from lidarcam.errors import ConfigError, DataError
from lidarcam.geometry import as_points, check_transform

log = logging.getLogger(__name__)

REASON_NO_BOARD = "no plane of the board's size"
REASON_FEW_RINGS = "too few rings on the board"
REASON_FEW_POINTS = "too few points on the board"
MAX_TRIM_SHARED_RINGS = 0.25  # trimmed-off points on the kept rings, per kept point
GROUND_CLEARANCE_M = 0.2  # a candidate whose rectangle comes closer to the ground ranks lower


@dataclass(frozen=True)
class LidarBoardSettings:
    """Settings of :func:`detect_lidar_board` (defaults tuned on VLP-16 sweeps).

    Attributes:
        region_lidar: optional ((xmin, ymin, zmin), (xmax, ymax, zmax)) box in the LiDAR
            frame (metres); only points inside are considered.
        min_range_m, max_range_m: range window (metres from the sensor origin).
        remove_ground: remove the ground plane before clustering.
        up_lidar: the "up" direction in the LiDAR frame (ground normal, plane vertical).
        ground_cell_m: x-y cell size for the ground candidates (lowest points per cell).
        ground_max_tilt_deg: largest angle between the ground normal and ``up_lidar``.
        ground_threshold_m: points this close to the ground plane (or below it) are ground.
        ground_min_depth_m: the ground must lie at least this far below the sensor.
        ground_min_spread_m: the ground inliers' smaller horizontal standard deviation must
            reach this (an area, not one level scan line).
        cluster_azimuth_tolerance_deg, cluster_elevation_tolerance_deg,
        cluster_range_tolerance_m: link distances of the clustering; the elevation one must
            exceed the ring spacing (2 deg on a VLP-16).
        min_cluster_points: smaller clusters and plane pieces are ignored.
        max_cluster_extent_m: clusters with a larger bounding-box diagonal are ignored
            (walls, floors); the board plus a person holding it stays below.
        plane_threshold_m: RANSAC inlier distance for the board plane.
        ransac_iterations: hypotheses per RANSAC fit.
        max_planes_per_cluster: planes extracted per cluster by sequential RANSAC.
        size_tolerance_m: allowed excess of the measured extent over the board size, and
            allowed deficit on top of the ring-sampling allowance (two ring spacings).
        max_edge_rms_m: largest RMS distance of the edge points to the fitted rectangle.
        min_rings: fewest rings crossing the board.
        min_points: fewest points on the board.
        ring_gap_deg: elevation gap that separates rings when the cloud has no ``ring``
            field.
        edge_compensation: end points are moved outward by this fraction of the local
            azimuth step (0.5 = the mean offset of the true edge, see ring_edge_points).
        beam_divergence_rad: full horizontal beam divergence (radians). A real beam has a
            footprint: it still returns from the board when only part of its spot hits it,
            so the last return lies up to half a footprint *outside* the edge; end points are
            moved inward by half the footprint (divergence x in-plane length per radian of
            azimuth / 2). 0 = ideal thin rays (as the simulator draws them); a VLP-16's
            datasheet gives 3.0 mrad, about its 10 Hz azimuth step (3.5 mrad), so the two
            corrections nearly cancel there.
        rectangle_loss_scale_m: soft-L1 scale of the rectangle fit residuals.
        inside_margin_m: how far outside the fitted rectangle a point may lie when points
            are re-selected for the final fit.
        max_refined_candidates: how many candidates that pass the screening fit (grid
            angles only) get the full rectangle fit.
        max_trim_diameter_m: a planar piece too large for the board but at most this
            across (a board on its stand, or held) is cut to its densest w x h window.
        hint_max_angle_deg: with ``T_lidar_cam_hint``, candidates further than this from
            the camera's optical axis are ignored.
        seed: RANSAC seed (results are deterministic).
    """

    region_lidar: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    min_range_m: float = 0.5
    max_range_m: float = 15.0
    remove_ground: bool = True
    up_lidar: tuple[float, float, float] = (0.0, 0.0, 1.0)
    ground_cell_m: float = 0.5
    ground_max_tilt_deg: float = 10.0
    ground_threshold_m: float = 0.08
    ground_min_depth_m: float = 0.3
    ground_min_spread_m: float = 0.3
    cluster_azimuth_tolerance_deg: float = 1.0
    cluster_elevation_tolerance_deg: float = 2.5
    cluster_range_tolerance_m: float = 0.15
    min_cluster_points: int = 15
    max_cluster_extent_m: float = 6.0
    plane_threshold_m: float = 0.05
    ransac_iterations: int = 100
    max_planes_per_cluster: int = 3
    size_tolerance_m: float = 0.08
    max_edge_rms_m: float = 0.05
    min_rings: int = 3
    min_points: int = 30
    ring_gap_deg: float = 0.3
    edge_compensation: float = 0.5
    beam_divergence_rad: float = 0.0
    rectangle_loss_scale_m: float = 0.01
    inside_margin_m: float = 0.04
    max_refined_candidates: int = 6
    max_trim_diameter_m: float = 3.0
    hint_max_angle_deg: float = 80.0
    seed: int = 0

    def __post_init__(self):
        if not 0 <= self.min_range_m < self.max_range_m:
            raise ConfigError(
                f"lidar board: need 0 <= min_range_m < max_range_m, got "
                f"{self.min_range_m}, {self.max_range_m}"
            )
        positive = (
            "ground_cell_m",
            "ground_threshold_m",
            "cluster_azimuth_tolerance_deg",
            "cluster_elevation_tolerance_deg",
            "cluster_range_tolerance_m",
            "max_cluster_extent_m",
            "plane_threshold_m",
            "size_tolerance_m",
            "max_edge_rms_m",
            "ring_gap_deg",
            "rectangle_loss_scale_m",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(f"lidar board: {name} must be > 0, got {getattr(self, name)}")
        for name in (
            "min_rings",
            "min_points",
            "min_cluster_points",
            "ransac_iterations",
            "max_refined_candidates",
        ):
            if getattr(self, name) < 1:
                raise ConfigError(f"lidar board: {name} must be >= 1, got {getattr(self, name)}")
        if self.max_planes_per_cluster < 1:
            raise ConfigError("lidar board: max_planes_per_cluster must be >= 1")
        if not 0 <= self.edge_compensation <= 1:
            raise ConfigError(
                f"lidar board: edge_compensation must be in [0, 1], got {self.edge_compensation}"
            )
        if not 0 <= self.beam_divergence_rad < 0.05:
            raise ConfigError(
                "lidar board: beam_divergence_rad must be in [0, 0.05) rad, got "
                f"{self.beam_divergence_rad}"
            )
        if np.linalg.norm(self.up_lidar) < 1e-9:
            raise ConfigError("lidar board: up_lidar must be a non-zero vector")
        if self.region_lidar is not None:
            lo, hi = np.asarray(self.region_lidar, dtype=np.float64)
            if lo.shape != (3,) or not np.all(lo < hi):
                raise ConfigError(
                    f"lidar board: region_lidar must be ((xmin, ymin, zmin), (xmax, ymax, "
                    f"zmax)) with min < max, got {self.region_lidar}"
                )

    @classmethod
    def from_dict(cls, data: dict) -> LidarBoardSettings:
        """Settings from a mapping (e.g. a YAML section); unknown keys raise ConfigError."""
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"lidar board: unknown settings {unknown}")
        values = dict(data)
        if values.get("region_lidar") is not None:
            lo, hi = values["region_lidar"]
            values["region_lidar"] = (tuple(map(float, lo)), tuple(map(float, hi)))
        if "up_lidar" in values:
            values["up_lidar"] = tuple(map(float, values["up_lidar"]))
        return cls(**values)

    def to_dict(self) -> dict:
        from dataclasses import asdict

        return asdict(self)


# ---------------------------------------------------------------- rectangle fit


def rectangle_sdf(q: np.ndarray, centre: np.ndarray, theta: float, half: np.ndarray) -> np.ndarray:
    """Signed distance (metres, > 0 outside) of 2-D points (N, 2) to a rectangle.

    The rectangle has centre (2,), half sizes ``half`` (2,) along its own axes, and its
    first axis at angle ``theta`` (radians) from the 2-D x axis.
    """
    return box_sdf(_rotate(q - centre, theta), half)


def _sdf_jacobian(q, centre, theta, half, outside_only: bool) -> np.ndarray:
    """(N, 3) derivatives of :func:`rectangle_sdf` w.r.t. (cx, cy, theta).

    With outside_only, the derivatives of max(sdf, 0) (zero for points inside).
    """
    c, s = np.cos(theta), np.sin(theta)
    local = _rotate(q - centre, theta)
    x, y = local.T
    gx, gy = box_sdf_gradient(local, half).T
    if outside_only:
        outside = box_sdf(local, half) > 0
        gx, gy = gx * outside, gy * outside
    # x = dx c + dy s, y = -dx s + dy c, (dx, dy) = q - centre
    return np.stack([-gx * c + gy * s, -gx * s - gy * c, gx * y - gy * x], axis=1)


def _rotate(q: np.ndarray, theta: float) -> np.ndarray:
    """2-D points (N, 2) expressed in axes rotated by theta."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([q[:, 0] * c + q[:, 1] * s, -q[:, 0] * s + q[:, 1] * c], axis=1)


def _grid_starts(edges_q, points_q, half, loss_scale_m, inside_weight, angle_step_deg):
    """Robust cost of the rectangle at every grid angle, centred on the edges' extent.

    Returns a list of (cost, theta, centre (2,)) sorted by cost. Vectorised over angles.
    """
    thetas = np.radians(np.arange(0.0, 180.0, angle_step_deg))
    c, s = np.cos(thetas)[:, None], np.sin(thetas)[:, None]  # (A, 1)

    def local(q):  # (A, N) x and y in each rotated frame
        return q[:, 0] * c + q[:, 1] * s, -q[:, 0] * s + q[:, 1] * c

    ex, ey = local(edges_q)
    mx = (ex.min(axis=1) + ex.max(axis=1)) / 2.0
    my = (ey.min(axis=1) + ey.max(axis=1)) / 2.0

    def sdf(x, y):
        ax = np.abs(x - mx[:, None]) - half[0]
        ay = np.abs(y - my[:, None]) - half[1]
        out = np.hypot(np.maximum(ax, 0.0), np.maximum(ay, 0.0))
        return out + np.minimum(np.maximum(ax, ay), 0.0)

    r_edge = sdf(ex, ey)
    px, py = local(points_q)
    r_in = inside_weight * np.maximum(sdf(px, py), 0.0)
    res = np.concatenate([r_edge, r_in], axis=1)
    cost = np.sum(2.0 * (np.sqrt(1.0 + (res / loss_scale_m) ** 2) - 1.0), axis=1)
    centres = np.stack([mx * c[:, 0] - my * s[:, 0], mx * s[:, 0] + my * c[:, 0]], axis=1)
    order = np.argsort(cost, kind="stable")
    return [(float(cost[i]), float(thetas[i]), centres[i]) for i in order]


@dataclass(frozen=True)
class RectangleFit:
    """A w x h rectangle fitted in a plane's 2-D coordinates.

    Attributes:
        centre: (2,) centre (metres, plane coordinates).
        theta_rad: angle of the rectangle's width axis from the plane's first axis.
        edge_rms_m: RMS distance of the edge points to the rectangle boundary.
        extent_m: (2,) extent of the edge points along the width and height axes.
        outside_max_m: largest distance of a board point outside the rectangle.
    """

    centre: np.ndarray
    theta_rad: float
    edge_rms_m: float
    extent_m: np.ndarray
    outside_max_m: float


def fit_rectangle_2d(
    edges_q: np.ndarray,
    points_q: np.ndarray,
    size_wh_m: tuple[float, float],
    loss_scale_m: float = 0.01,
    inside_weight: float = 1.0,
    prior_weight: float = 0.02,
    angle_step_deg: float = 5.0,
    n_refine: int = 2,
) -> RectangleFit:
    """Fit a rectangle of known size (pose = centre + in-plane angle) to 2-D edge points.

    Minimises, with a soft-L1 loss of scale ``loss_scale_m``: the signed distances of the
    edge points (E, 2) to the rectangle boundary, plus ``inside_weight`` times how far each
    board point (K, 2) lies outside the rectangle, plus a weak pull (``prior_weight``)
    of the centre towards the middle of the points' extent (it only decides along
    directions the edges leave free, e.g. the vertical of an upright board between its top
    and bottom rings). All angles are tried on a ``angle_step_deg`` grid (the board's up
    direction is not known), then the best ``n_refine`` are refined with ``least_squares``
    (``n_refine=0``: the best grid pose, a cheap screening fit).

    Returns:
        RectangleFit (theta in [0, pi): a rectangle is symmetric under a half turn).
    """
    half = np.asarray(size_wh_m, dtype=np.float64) / 2.0

    def residuals(params: np.ndarray, prior: np.ndarray) -> np.ndarray:
        centre, theta = params[:2], params[2]
        r_edge = rectangle_sdf(edges_q, centre, theta, half)
        r_in = inside_weight * np.maximum(rectangle_sdf(points_q, centre, theta, half), 0.0)
        r_prior = prior_weight * (centre - prior)
        return np.concatenate([r_edge, r_in, r_prior])

    def jacobian(params: np.ndarray, prior: np.ndarray) -> np.ndarray:
        centre, theta = params[:2], params[2]
        j_edge = _sdf_jacobian(edges_q, centre, theta, half, outside_only=False)
        j_in = inside_weight * _sdf_jacobian(points_q, centre, theta, half, outside_only=True)
        j_prior = np.array([[prior_weight, 0.0, 0.0], [0.0, prior_weight, 0.0]])
        return np.vstack([j_edge, j_in, j_prior])

    starts = _grid_starts(edges_q, points_q, half, loss_scale_m, inside_weight, angle_step_deg)
    if n_refine <= 0:
        best = (0.0, np.r_[starts[0][2], starts[0][1]])
    else:
        best = None
        for _, theta0, c0 in starts[:n_refine]:
            sol = least_squares(
                residuals,
                np.r_[c0, theta0],
                jac=jacobian,
                args=(c0,),
                loss="soft_l1",
                f_scale=loss_scale_m,
            )
            if best is None or sol.cost < best[0]:
                best = (sol.cost, sol.x)
    centre, theta = best[1][:2], float(best[1][2]) % np.pi
    r_edge = rectangle_sdf(edges_q, centre, theta, half)
    local = _rotate(edges_q - centre, theta)
    outside = rectangle_sdf(points_q, centre, theta, half)
    return RectangleFit(
        centre=centre,
        theta_rad=theta,
        edge_rms_m=float(np.sqrt(np.mean(r_edge**2))),
        extent_m=local.max(axis=0) - local.min(axis=0),
        outside_max_m=float(max(outside.max(), 0.0)),
    )


# ---------------------------------------------------------------- edges


def ring_edge_points(
    points_q: np.ndarray,
    azimuth: np.ndarray,
    rings: np.ndarray,
    compensation: float = 0.5,
    beam_divergence_rad: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Left and right end points of each ring's run of points on the board (2-D).

    Each ring crosses the board once; its first and last point (by azimuth) lie *inside* the
    true edge: the edge is somewhere between the last point on the board and the next
    sample, which missed it, i.e. uniformly within one azimuth step beyond the end point.
    Each end point is therefore moved outward, along the ring's direction in the plane, by
    ``compensation`` (0.5 = the mean offset) times the ring's mean in-plane point spacing;
    the remaining error is uniform in +/- half a step (std step / sqrt(12)). With a beam
    footprint (``beam_divergence_rad`` > 0) the last return lies up to half a footprint
    outside the edge instead; each end point is also moved inward by
    ``beam_divergence_rad / 2`` times the ring's in-plane length per radian of azimuth.

    Args:
        points_q: (K, 2) float64 in-plane coordinates (metres).
        azimuth: (K,) float64 azimuth (radians, unwrapped around the board).
        rings: (K,) int ring labels.
        compensation: fraction of the azimuth step to move each end point outward.
        beam_divergence_rad: full horizontal beam divergence (radians); 0 = thin rays.

    Returns:
        ``(edges_q (E, 2), edge_index (E,) index into points_q of each raw end point,
        ring_spacing_m)`` where ring_spacing_m is the median in-plane distance between
        consecutive rings (nan with fewer than 2 rings).
    """
    order = np.lexsort((azimuth, rings))
    r_sorted = rings[order]
    first = np.flatnonzero(np.r_[True, r_sorted[1:] != r_sorted[:-1]])
    last = np.r_[first[1:] - 1, len(order) - 1]
    count = last - first + 1
    keep = count >= 2
    first, last, count = first[keep], last[keep], count[keep]
    q_first, q_last = points_q[order[first]], points_q[order[last]]
    direction = q_last - q_first
    length = np.linalg.norm(direction, axis=1)
    ok = length > 1e-9
    first, last, count = first[ok], last[ok], count[ok]
    q_first, q_last, direction, length = q_first[ok], q_last[ok], direction[ok], length[ok]
    if len(first) == 0:
        return np.zeros((0, 2)), np.zeros(0, np.int64), float("nan")
    direction = direction / length[:, None]
    # Mean in-plane spacing of the ring's samples (run length / gaps): the azimuth step.
    shift_m = compensation * length / (count - 1)
    if beam_divergence_rad > 0:  # half the beam footprint, in-plane along the ring
        span_rad = np.abs(azimuth[order[last]] - azimuth[order[first]])
        shift_m = shift_m - 0.5 * beam_divergence_rad * length / np.maximum(span_rad, 1e-9)
    shift = shift_m[:, None] * direction
    edges = np.empty((2 * len(first), 2))
    edges[0::2] = q_first - shift
    edges[1::2] = q_last + shift
    index = np.empty(2 * len(first), np.int64)
    index[0::2], index[1::2] = order[first], order[last]
    spacing = float("nan")
    if len(first) >= 2:
        ref = direction[0]
        signs = np.where(direction @ ref >= 0, 1.0, -1.0)
        mean_dir = (direction * signs[:, None]).mean(axis=0)
        across = np.array([-mean_dir[1], mean_dir[0]]) / np.linalg.norm(mean_dir)
        centres = (q_first + q_last) / 2.0
        offsets = np.sort(centres @ across)
        spacing = float(np.median(np.diff(offsets)))
    return edges, index, spacing


# ---------------------------------------------------------------- candidates


@dataclass
class _Candidate:
    """One planar piece evaluated as a board (internal)."""

    index: np.ndarray  # into the working (pre-selected, ground-free) points
    cluster: int
    normal: np.ndarray
    d: float
    basis: np.ndarray
    origin: np.ndarray
    rect: RectangleFit | None
    edges_q: np.ndarray
    n_rings: int
    ring_spacing_m: float
    fit_rms_m: float
    size_ok: bool
    size_reason: str
    centre: np.ndarray
    hull_q: np.ndarray | None = None
    refined: bool = False
    cluster_size: int = 0

    @property
    def n_points(self) -> int:
        return len(self.index)


def _convex_hull(q: np.ndarray) -> np.ndarray:
    """(H, 2) float64 convex-hull vertices of 2-D points (all points when fewer than 3)."""
    if len(q) < 3:
        return q
    hull = cv2.convexHull(q.astype(np.float32)).reshape(-1, 2).astype(np.float64)
    return hull if len(hull) >= 3 else q


def _diameter_width(hull_q: np.ndarray) -> tuple[float, float]:
    """Diameter and minimal width (rotating calipers) of a 2-D convex polygon (H, 2)."""
    diff = hull_q[:, None] - hull_q[None]
    diameter = float(np.sqrt(np.max(np.einsum("ijk,ijk->ij", diff, diff))))
    edge = np.roll(hull_q, -1, axis=0) - hull_q
    length = np.linalg.norm(edge, axis=1)
    ok = length > 1e-12
    if not ok.any():
        return diameter, 0.0
    normal = np.stack([-edge[ok, 1], edge[ok, 0]], axis=1) / length[ok, None]
    dist = np.abs(np.einsum("ehk,ek->eh", hull_q[None] - hull_q[ok][:, None], normal))
    return diameter, float(dist.max(axis=1).min())


def _rings_of(points: np.ndarray, ring_field: np.ndarray | None, gap_deg: float) -> np.ndarray:
    if ring_field is not None:
        return ring_field.astype(np.int64)
    return rings_from_elevation(points, gap_deg)


def _evaluate(
    points: np.ndarray,
    index: np.ndarray,
    cluster: int,
    ring_field: np.ndarray | None,
    board: Board,
    settings: LidarBoardSettings,
    up: np.ndarray,
    n_refine: int = 0,
    trim: bool = True,
) -> _Candidate:
    """Plane, rings, edges, rectangle (screening fit unless n_refine) and size checks."""
    pts = points[index]
    normal, d = fit_plane_lsq(pts)
    normal, d = orient_normal(normal, d, np.zeros(3))
    fit_rms = float(np.sqrt(np.mean((pts @ normal - d) ** 2)))
    origin = pts.mean(axis=0)
    origin = origin - (origin @ normal - d) * normal
    basis = plane_basis(normal, up)
    # Range noise is along the beam: move each point along its own ray onto the plane (not
    # orthogonally), which removes the in-plane scatter oblique views give the edge points.
    scale = np.clip(d / np.where(np.abs(pts @ normal) > 1e-9, pts @ normal, d), 0.5, 2.0)
    q = (pts * scale[:, None] - origin) @ basis.T
    rings = _rings_of(pts, None if ring_field is None else ring_field[index], settings.ring_gap_deg)
    az = azimuth_rad(pts)
    az = np.angle(np.exp(1j * (az - np.angle(np.exp(1j * az).mean()))))  # unwrap around board
    edges_q, _, spacing = ring_edge_points(
        q, az, rings, settings.edge_compensation, settings.beam_divergence_rad
    )
    counts = np.bincount(rings - rings.min()) if len(rings) else np.zeros(0)
    n_rings = int((counts >= 2).sum())
    w, h = board.board_size_m
    cand = _Candidate(
        index=index,
        cluster=cluster,
        normal=normal,
        d=d,
        basis=basis,
        origin=origin,
        rect=None,
        edges_q=edges_q,
        n_rings=n_rings,
        ring_spacing_m=spacing,
        fit_rms_m=fit_rms,
        size_ok=False,
        size_reason="fewer than 2 rings",
        centre=origin,
    )
    if n_rings < 2 or len(edges_q) < 4:
        return cand
    tol = settings.size_tolerance_m
    allowance = tol + 2.0 * spacing
    hull_q = _convex_hull(q)
    diameter, width = _diameter_width(hull_q)
    # Necessary conditions for points inside a w x h rectangle, sampled by rings spaced
    # ``spacing`` apart: cheap, and most pieces of the scene fail them.
    if diameter > np.hypot(w, h) + tol or width > min(w, h) + tol:
        cand.size_reason = f"too large (diameter {diameter:.2f} m, width {width:.2f} m)"
        if trim and diameter <= settings.max_trim_diameter_m and width <= max(w, h) + tol:
            trimmed = _trimmed(
                points, index, q, rings, cluster, ring_field, board, settings, up, n_refine
            )
            if trimmed is not None:
                return trimmed
        return cand
    if diameter < max(w, h) - allowance:
        cand.size_reason = f"too small (diameter {diameter:.2f} m)"
        return cand
    cand.hull_q = hull_q
    _fit_check(cand, board, settings, n_refine)
    # Points outside the fitted rectangle (strict test, also after a relaxed screening pass):
    # try the densest board-sized window instead.
    if trim and cand.rect.outside_max_m > settings.size_tolerance_m:
        trimmed = _trimmed(
            points, index, q, rings, cluster, ring_field, board, settings, up, n_refine
        )
        if trimmed is not None and trimmed.size_ok:
            return trimmed
    return cand


def _trimmed(points, index, q, rings, cluster, ring_field, board, settings, up, n_refine):
    """A board on a stand, or held by a hand: the candidate made of the points of the densest
    w x h window of the plane, or None when that is no cleaner cut."""
    keep = _densest_window(q, board.board_size_m, settings.inside_margin_m)
    # What is cut off must lie on other scan lines (a stand below the board), not continue
    # the board's own rings (a wall cut into a board-sized piece).
    n_cut_on_rings = int(np.isin(rings[~keep], np.unique(rings[keep])).sum())
    if not (
        settings.min_cluster_points <= keep.sum() < len(q)
        and n_cut_on_rings <= MAX_TRIM_SHARED_RINGS * keep.sum()
    ):
        return None
    trimmed = _evaluate(
        points, index[keep], cluster, ring_field, board, settings, up, n_refine, trim=False
    )
    return trimmed if trimmed.hull_q is not None else None


def _densest_window(
    q: np.ndarray,
    size_wh_m: tuple[float, float],
    margin_m: float,
    bin_m: float = 0.025,
    angle_step_deg: float = 10.0,
) -> np.ndarray:
    """(N,) bool: the 2-D points inside the w x h window (any angle) that holds
    the most points, grown by ``margin_m``; among equally full placements, the middle one.
    Angles in ``angle_step_deg`` steps (the margin absorbs the rest; the fit that follows
    finds the exact angle).

    Counts come from a 2-D histogram and its summed-area table, per angle.
    """
    w, h = size_wh_m
    nw, nh = max(int(round(w / bin_m)), 1), max(int(round(h / bin_m)), 1)
    best = (-1, 0.0, np.zeros(2))
    for theta in np.radians(np.arange(0.0, 180.0, angle_step_deg)):
        r = _rotate(q, theta)
        lo = r.min(axis=0) - bin_m
        ij = np.floor((r - lo) / bin_m).astype(np.int64)
        shape = (max(ij[:, 0].max() + 2, nw + 1), max(ij[:, 1].max() + 2, nh + 1))
        hist = np.bincount(ij[:, 0] * shape[1] + ij[:, 1], minlength=shape[0] * shape[1])
        hist = hist.reshape(shape)
        sat = np.zeros((shape[0] + 1, shape[1] + 1), np.int64)
        sat[1:, 1:] = hist.cumsum(axis=0).cumsum(axis=1)
        counts = sat[nw:, nh:] - sat[:-nw, nh:] - sat[nw:, :-nh] + sat[:-nw, :-nh]
        top = int(counts.max())
        if top > best[0]:
            ties = np.argwhere(counts == top).mean(axis=0)  # window start bins
            start = lo + ties * bin_m
            best = (top, theta, start + np.array([nw, nh]) * bin_m / 2.0)
    _, theta, centre_rot = best
    r = _rotate(q, theta) - centre_rot
    return np.all(np.abs(r) <= np.array([w, h]) / 2.0 + margin_m, axis=1)


def _fit_check(cand: _Candidate, board: Board, settings: LidarBoardSettings, n_refine: int):
    """Fit the rectangle (``n_refine=0``: grid screening only) and apply the size checks."""
    w, h = board.board_size_m
    rect = fit_rectangle_2d(
        cand.edges_q, cand.hull_q, (w, h), settings.rectangle_loss_scale_m, n_refine=n_refine
    )
    cand.rect = rect
    cand.refined = n_refine > 0
    cand.centre = cand.origin + rect.centre @ cand.basis
    tol = settings.size_tolerance_m
    allowance = tol + 2.0 * cand.ring_spacing_m
    max_rms = settings.max_edge_rms_m
    if not cand.refined:
        # The screening fit only sees grid angles, and with few rings a wrong angle inflates
        # the extents: relax its tests (the refined fit decides), keep it for ranking.
        tol, allowance, max_rms = 2.0 * tol + cand.ring_spacing_m, 1.5 * allowance, 2 * max_rms
    ew, eh = rect.extent_m
    cand.size_ok = False
    if ew > w + tol or eh > h + tol or rect.outside_max_m > tol:
        cand.size_reason = f"too large ({ew:.2f} x {eh:.2f} m)"
    elif ew < w - allowance or eh < h - allowance:
        cand.size_reason = f"too small ({ew:.2f} x {eh:.2f} m)"
    elif rect.edge_rms_m > max_rms:
        cand.size_reason = f"not a {w:.2f} x {h:.2f} m rectangle (edge RMS {rect.edge_rms_m:.3f} m)"
    else:
        cand.size_ok = True
        cand.size_reason = ""


def _ground_mask(points: np.ndarray, settings: LidarBoardSettings, up: np.ndarray, rng):
    """(N,) bool points on (or below) the ground plane, and the plane (normal up, d) or
    None (then the mask is all False)."""
    height = points @ up
    below = height < -settings.ground_min_depth_m
    if below.sum() < 3:
        return np.zeros(len(points), bool), None
    # Lowest points of each x-y cell (in the plane perpendicular to up) are ground candidates.
    e = plane_basis(up, np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0, 1.0, 0]))
    cells = np.floor((points @ e.T) / settings.ground_cell_m).astype(np.int64)
    cells -= cells.min(axis=0)
    key = cells[:, 0] * (int(cells[:, 1].max()) + 1) + cells[:, 1]
    _, cell_id = np.unique(key, return_inverse=True)
    cell_min = np.full(cell_id.max() + 1, np.inf)
    np.minimum.at(cell_min, cell_id, height)
    lowest = below & (height < cell_min[cell_id] + settings.ground_threshold_m)
    cand = np.flatnonzero(lowest)
    if len(cand) < 3:
        return np.zeros(len(points), bool), None
    fit = fit_plane_ransac(
        points[cand],
        settings.ground_threshold_m,
        rng,
        n_iterations=settings.ransac_iterations,
        axis=up,
        max_tilt_deg=settings.ground_max_tilt_deg,
    )
    if fit is None or fit[2].sum() < settings.min_cluster_points:
        return np.zeros(len(points), bool), None
    normal, d, inliers = fit
    if normal @ up < 0:
        normal, d = -normal, -d
    if -d < settings.ground_min_depth_m:  # the plane must pass below the sensor
        return np.zeros(len(points), bool), None
    # A ground is an area, not a line: the lowest ring across an upright board (all that a
    # small region box may hold) is level too, and must not be taken for the ground.
    flat = points[cand[inliers]] @ e.T
    if np.linalg.svd(flat - flat.mean(axis=0), compute_uv=False)[1] / np.sqrt(len(flat)) < (
        settings.ground_min_spread_m
    ):
        return np.zeros(len(points), bool), None
    return points @ normal - d < settings.ground_threshold_m, (normal, float(d))


def _planar_already(pts: np.ndarray, threshold_m: float):
    """(normal, d, all-True inliers) when every point is within the threshold of the
    least-squares plane (RANSAC would find the same plane), else None."""
    normal, d = fit_plane_lsq(pts)
    if np.abs(pts @ normal - d).max() < threshold_m:
        return normal, d, np.ones(len(pts), bool)
    return None


def _candidates(points, labels, n_clusters, ring_field, board, settings, up, rng):
    """Evaluate every planar piece of every plausible cluster."""
    min_side = min(board.board_size_m)
    board_diag = float(np.hypot(*board.board_size_m)) + settings.size_tolerance_m
    tol_az = np.radians(settings.cluster_azimuth_tolerance_deg)
    tol_el = np.radians(settings.cluster_elevation_tolerance_deg)
    tol_r = settings.cluster_range_tolerance_m
    gap_deg = settings.ring_gap_deg
    sizes = np.bincount(labels, minlength=n_clusters)
    order = np.argsort(labels, kind="stable")
    starts = np.concatenate([[0], np.cumsum(sizes)])
    out = []
    for cluster in np.flatnonzero(sizes >= settings.min_cluster_points):
        members = order[starts[cluster] : starts[cluster + 1]]
        pts = points[members]
        diag = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
        if diag < 0.5 * min_side or diag > settings.max_cluster_extent_m:
            continue
        rings = _rings_of(pts, None if ring_field is None else ring_field[members], gap_deg)
        if len(np.unique(rings)) < 2:  # one scan line cannot give a board
            continue
        remaining = np.arange(len(members))
        for _ in range(settings.max_planes_per_cluster):
            if len(remaining) < settings.min_cluster_points:
                break
            fit = _planar_already(pts[remaining], settings.plane_threshold_m)
            if fit is None:
                fit = fit_plane_ransac(
                    pts[remaining], settings.plane_threshold_m, rng, settings.ransac_iterations
                )
            if fit is None or fit[2].sum() < settings.min_cluster_points:
                break
            inliers = remaining[fit[2]]
            remaining = remaining[~fit[2]]
            sub = pts[inliers]
            diag = float(np.linalg.norm(sub.max(axis=0) - sub.min(axis=0)))
            if diag < 0.5 * min_side:
                continue
            if diag <= board_diag:  # board-sized already: no need to split it
                pieces = [inliers]
            else:  # the plane may cut through several objects: split into connected pieces
                ring_sub = None if ring_field is None else ring_field[members[inliers]]
                piece_labels, n_pieces = scan_clusters(sub, tol_az, tol_el, tol_r, ring_sub)
                sizes_p = np.bincount(piece_labels, minlength=n_pieces)
                pieces = [
                    inliers[piece_labels == k]
                    for k in np.flatnonzero(sizes_p >= settings.min_cluster_points)
                ]
            for sel in pieces:
                cand = _evaluate(points, members[sel], cluster, ring_field, board, settings, up)
                cand.cluster_size = len(members)
                out.append(cand)
    return out


def _parse_hint(board_hint_lidar) -> tuple[np.ndarray | None, np.ndarray | None]:
    if board_hint_lidar is None:
        return None, None
    if hasattr(board_hint_lidar, "center_lidar"):
        return np.asarray(board_hint_lidar.center_lidar, float), np.asarray(
            board_hint_lidar.normal_lidar, float
        )
    arr = np.asarray(board_hint_lidar, dtype=np.float64)
    if arr.shape == (3,) and np.isfinite(arr).all():
        return arr, None
    if arr.shape == (2, 3) and np.isfinite(arr).all():
        return arr[0], arr[1] / max(np.linalg.norm(arr[1]), 1e-12)
    raise DataError(
        "board_hint_lidar: expected a centre (3,), [centre, normal] (2, 3) or a LidarBoard, "
        f"got shape {arr.shape}"
    )


def _score(cand: _Candidate, board: Board, hint_centre, hint_normal, ground_plane) -> float:
    """Lower is better: distance to the hint when given, else shape fit and plausibility."""
    if hint_centre is not None:
        score = float(np.linalg.norm(cand.centre - hint_centre))
        if hint_normal is not None:
            score += 0.5 * float(np.arccos(np.clip(abs(cand.normal @ hint_normal), 0, 1)))
        return score
    # Every passing candidate has the board's size within tolerance: rank by how well the
    # edges fit the rectangle, favouring candidates crossed by many rings (a chance match
    # of a few scan lines is far likelier than one of ten), standing free (a board is alone
    # in its cluster but for a stand or a hand; a box face comes with its other faces) and
    # clear of the ground (a board is held or mounted; boxes and wall pieces stand on it).
    score = cand.rect.edge_rms_m + 0.1 / max(cand.n_rings, 1)
    score += 0.03 * (1.0 - cand.n_points / max(cand.cluster_size, 1))
    if ground_plane is not None:
        corners = _corners(cand, board)
        clearance = float(np.min(corners @ ground_plane[0] - ground_plane[1]))
        if clearance < GROUND_CLEARANCE_M:
            score += 0.05
    return score


def _refine(points, cand: _Candidate, cluster_members, ring_field, board, settings, up):
    """Re-select the cluster's points on the fitted plane and inside the rectangle; refit."""
    pts = points[cluster_members]
    on_plane = np.abs(pts @ cand.normal - cand.d) < settings.plane_threshold_m
    q = (pts - cand.origin) @ cand.basis.T
    half = np.asarray(board.board_size_m) / 2.0
    inside = rectangle_sdf(q, cand.rect.centre, cand.rect.theta_rad, half) < (
        settings.inside_margin_m
    )
    sel = cluster_members[on_plane & inside]
    if len(sel) < max(settings.min_points, 3):
        return cand
    refined = _evaluate(points, sel, cand.cluster, ring_field, board, settings, up, n_refine=2)
    refined.cluster_size = cand.cluster_size
    return refined if refined.rect is not None and refined.size_ok else cand


def detect_lidar_board(
    cloud: PointCloud,
    board: Board,
    settings: LidarBoardSettings = LidarBoardSettings(),
    source: str = "",
    T_lidar_cam_hint: np.ndarray | None = None,
    board_hint_lidar=None,
) -> LidarBoard:
    """Find the calibration board in a full sweep (see the module docstring for the steps).

    Args:
        cloud: the sweep; ``xyz`` (N, 3) float64 metres in the LiDAR frame, sensor at the
            origin; a ``ring`` field is used when present (else rings come from elevation).
        board: the board (its ``board_size_m`` is what the LiDAR sees).
        settings: detection settings.
        source: a name for log and error messages (e.g. the cloud's file).
        T_lidar_cam_hint: optional (4, 4) camera -> LiDAR transform (an initial extrinsic):
            only candidates within ``hint_max_angle_deg`` of the camera's optical axis count.
        board_hint_lidar: optional expected board centre (3,), or [centre, normal] (2, 3),
            or a LidarBoard, in the LiDAR frame: the candidate nearest to it is chosen.

    Returns:
        LidarBoard: points, plane normal (towards the LiDAR), rectangle centre and corners
        (counter-clockwise seen from the LiDAR), compensated edge points, n_rings, fit RMS,
        measured size, indices into ``cloud``.

    Raises:
        DataError: malformed cloud or hints.
        CaptureRejected: no plane of the board's size, too few rings, too few points.
    """
    name = source or cloud.source or "cloud"
    xyz = as_points(cloud.xyz, f"{name}: points")
    ring_all = cloud.fields.get("ring")
    if ring_all is not None and np.asarray(ring_all).shape != (len(xyz),):
        raise DataError(
            f"{name}: ring field has shape {np.shape(ring_all)}, expected ({len(xyz)},)"
        )
    if T_lidar_cam_hint is not None:
        T_lidar_cam_hint = check_transform(T_lidar_cam_hint, "T_lidar_cam_hint")
    hint_centre, hint_normal = _parse_hint(board_hint_lidar)
    up = np.asarray(settings.up_lidar, dtype=np.float64)
    up = up / np.linalg.norm(up)
    rng = np.random.default_rng(settings.seed)

    rng_m = np.linalg.norm(xyz, axis=1)
    keep = (rng_m >= settings.min_range_m) & (rng_m <= settings.max_range_m)
    if settings.region_lidar is not None:
        lo, hi = np.asarray(settings.region_lidar, dtype=np.float64)
        keep &= np.all((xyz >= lo) & (xyz <= hi), axis=1)
    work = np.flatnonzero(keep)
    ground_plane = None
    if settings.remove_ground and len(work) >= 3:
        ground, ground_plane = _ground_mask(xyz[work], settings, up, rng)
        work = work[~ground]
    if len(work) < settings.min_cluster_points:
        raise CaptureRejected(f"{REASON_NO_BOARD} (only {len(work)} points left after filtering)")
    points = xyz[work]
    ring_field = None if ring_all is None else np.asarray(ring_all)[work]
    labels, n_clusters = scan_clusters(
        points,
        np.radians(settings.cluster_azimuth_tolerance_deg),
        np.radians(settings.cluster_elevation_tolerance_deg),
        settings.cluster_range_tolerance_m,
        ring_field,
    )
    cands = _candidates(points, labels, n_clusters, ring_field, board, settings, up, rng)
    if T_lidar_cam_hint is not None:
        origin_cam, axis_cam = T_lidar_cam_hint[:3, 3], T_lidar_cam_hint[:3, 2]
        cos_max = np.cos(np.radians(settings.hint_max_angle_deg))

        def in_view(c: _Candidate) -> bool:
            ray = c.centre - origin_cam
            return float(axis_cam @ ray) > cos_max * float(np.linalg.norm(ray))

        cands = [c for c in cands if in_view(c)]
    log.debug("%s: %d clusters, %d planar candidates", name, n_clusters, len(cands))

    def enough(c: _Candidate) -> bool:
        return c.n_rings >= settings.min_rings and c.n_points >= settings.min_points

    # Screening fits passed: refine the most promising few (full rectangle fit), re-check.
    screened = sorted(
        (c for c in cands if c.size_ok),
        key=lambda c: (not enough(c), _score(c, board, hint_centre, hint_normal, ground_plane)),
    )[: settings.max_refined_candidates]
    for c in screened:
        _fit_check(c, board, settings, n_refine=1)
    sized = [c for c in screened if c.size_ok]
    good = [c for c in sized if enough(c)]
    if not good:
        raise CaptureRejected(_rejection_reason(cands, sized, board, settings))
    best = min(good, key=lambda c: _score(c, board, hint_centre, hint_normal, ground_plane))
    members = np.flatnonzero(labels == best.cluster)
    best = _refine(points, best, members, ring_field, board, settings, up)
    return _to_lidar_board(points, work, best, board)


def _rejection_reason(cands, sized, board: Board, settings: LidarBoardSettings) -> str:
    if sized:
        top = max(sized, key=lambda c: (c.n_rings, c.n_points))
        if top.n_rings < settings.min_rings:
            return f"{REASON_FEW_RINGS} ({top.n_rings} < {settings.min_rings})"
        return f"{REASON_FEW_POINTS} ({top.n_points} < {settings.min_points})"
    w, h = board.board_size_m
    if not cands:
        return f"{REASON_NO_BOARD} ({w:.2f} x {h:.2f} m): no planar cluster of plausible extent"
    fitted = [c for c in cands if c.rect is not None]
    if not fitted:
        return (
            f"{REASON_NO_BOARD} ({w:.2f} x {h:.2f} m): {len(cands)} planar pieces, none on 2+ rings"
        )
    near = min(fitted, key=lambda c: abs(c.rect.extent_m[0] - w) + abs(c.rect.extent_m[1] - h))
    return (
        f"{REASON_NO_BOARD} ({w:.2f} x {h:.2f} m): {len(cands)} planar pieces, closest is "
        f"{near.size_reason} at {np.linalg.norm(near.centre):.1f} m"
    )


def _corners(cand: _Candidate, board: Board) -> np.ndarray:
    """(4, 3) corners of the candidate's fitted rectangle, counter-clockwise seen from the
    sensor (in (e1, e2) with e1 x e2 = normal, which points to the sensor)."""
    w, h = board.board_size_m
    local = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    c, s = np.cos(cand.rect.theta_rad), np.sin(cand.rect.theta_rad)
    corners_q = cand.rect.centre + local @ np.array([[c, -s], [s, c]]).T
    return cand.origin + corners_q @ cand.basis


def _to_lidar_board(points, work, cand: _Candidate, board: Board) -> LidarBoard:
    rect = cand.rect
    corners = _corners(cand, board)
    edges = cand.origin + cand.edges_q @ cand.basis
    index = np.sort(cand.index)
    return LidarBoard(
        points=points[index].copy(),
        normal_lidar=cand.normal.copy(),
        center_lidar=cand.centre.copy(),
        corners_lidar=corners,
        edge_points=edges,
        n_rings=cand.n_rings,
        fit_rms_m=cand.fit_rms_m,
        size_m=(float(rect.extent_m[0]), float(rect.extent_m[1])),
        indices=work[index].astype(np.int64),
    )
