"""Board candidates in a LiDAR sweep: every planar piece of every plausible cluster, moved
into its plane's 2-D coordinates, its ring end points, a rectangle of the board's size
fitted to them and the size and shape checks (see :mod:`lidarcam.calibration.lidar_board`
for the whole detection).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidarcam.board import Board
from lidarcam.calibration.lidar_settings import LidarBoardSettings
from lidarcam.calibration.lidar_stubs import board_explains_stub, stub_rings
from lidarcam.calibration.rectangle import (
    RectangleFit,
    convex_hull_2d,
    densest_window,
    diameter_and_width,
    fit_rectangle_2d,
)
from lidarcam.calibration.ring_edges import ring_edge_points
from lidarcam.calibration.segmentation import azimuth_rad, ring_labels, scan_clusters
from lidarcam.plane import fit_plane_lsq, fit_plane_ransac, orient_normal, plane_basis

MAX_TRIM_SHARED_RINGS = 0.25  # trimmed-off points on the kept rings, per kept point


@dataclass
class BoardCandidate:
    """One planar piece evaluated as a board.

    Attributes:
        index: (K,) int64 indices of its points into the working (pre-selected, ground-free)
            points.
        cluster: label of the cluster it comes from; ``cluster_size`` its number of points.
        normal, d: its least-squares plane ``normal . p = d``, normal towards the sensor.
        basis, origin: (2, 3) in-plane axes (:func:`~lidarcam.plane.plane_basis`) and (3,)
            origin of its 2-D coordinates (metres).
        rect: the fitted rectangle (None before the fit); ``refined``: by the full fit.
        edges_q: (E, 2) ring end points in the 2-D coordinates.
        n_rings, ring_spacing_m: rings with 2+ points on it, median in-plane ring spacing.
        fit_rms_m: RMS distance of its points to the plane.
        size_ok, size_reason: whether it passed the size and shape checks, else why not.
        centre: (3,) rectangle centre (the origin before the fit), LiDAR frame.
        hull_q: (H, 2) convex hull of its 2-D points, once the cheap size checks pass.
    """

    index: np.ndarray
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


def evaluate_piece(
    points: np.ndarray,
    index: np.ndarray,
    cluster: int,
    ring_field: np.ndarray | None,
    board: Board,
    settings: LidarBoardSettings,
    up: np.ndarray,
    n_refine: int = 0,
    trim: bool = True,
) -> BoardCandidate:
    """One planar piece as a board: plane, rings, edges, rectangle (screening fit unless
    ``n_refine``) and size checks; with ``trim``, a piece too large (a board on its stand) is
    cut to its densest board-sized window when that cut is clean.

    Args:
        points: (N, 3) float64 metres, the working points; ``index`` (K,) the piece's.
        cluster: the piece's cluster label.
        ring_field: optional (N,) ring labels of the working points.
        board, settings, up: the board, the detection settings, (3,) unit up direction.
        n_refine: rectangle refinements (0: the grid screening fit only).
        trim: allow the cut to the densest window.
    """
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
    rings = ring_labels(
        pts, None if ring_field is None else ring_field[index], settings.ring_gap_deg
    )
    az = azimuth_rad(pts)
    az = np.angle(np.exp(1j * (az - np.angle(np.exp(1j * az).mean()))))  # unwrap around board
    edges_q, _, spacing = ring_edge_points(
        q, az, rings, settings.edge_compensation, settings.beam_divergence_rad
    )
    counts = np.bincount(rings - rings.min()) if len(rings) else np.zeros(0)
    n_rings = int((counts >= 2).sum())
    w, h = board.board_size_m
    cand = BoardCandidate(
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
    hull_q = convex_hull_2d(q)
    diameter, width = diameter_and_width(hull_q)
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
    fit_and_check(cand, board, settings, n_refine)
    if trim:  # rings that only graze the board's plane (a stand): refit without them
        cut = _without_stubs(
            points, index, pts, q, rings, cand, board, settings, up, n_refine, ring_field
        )
        if cut is not None:
            return cut
    # Points outside the fitted rectangle (strict test, also after a relaxed screening pass),
    # or a rectangle too large along one side: try the densest board-sized window instead.
    if trim and (cand.rect.outside_max_m > settings.size_tolerance_m or _too_large(cand)):
        trimmed = _trimmed(
            points, index, q, rings, cluster, ring_field, board, settings, up, n_refine
        )
        if trimmed is not None and trimmed.size_ok:
            return trimmed
    return cand


def _trimmed(points, index, q, rings, cluster, ring_field, board, settings, up, n_refine):
    """A board on a stand, or held by a hand: the candidate made of the points of the densest
    w x h window of the plane, or None when that is no cleaner cut."""
    keep = densest_window(q, board.board_size_m, settings.inside_margin_m)
    # What is cut off must lie on other scan lines (a stand below the board), not continue
    # the board's own rings (a wall cut into a board-sized piece).
    n_cut_on_rings = int(np.isin(rings[~keep], np.unique(rings[keep])).sum())
    if not (
        settings.min_cluster_points <= keep.sum() < len(q)
        and n_cut_on_rings <= MAX_TRIM_SHARED_RINGS * keep.sum()
    ):
        return None
    trimmed = evaluate_piece(
        points, index[keep], cluster, ring_field, board, settings, up, n_refine, trim=False
    )
    return trimmed if trimmed.hull_q is not None else None


def _too_large(cand: BoardCandidate) -> bool:
    """Whether the fitted rectangle failed the size check for being too large."""
    return not cand.size_ok and cand.size_reason.startswith("too large")


def _without_stubs(points, index, pts, q, rings, cand, board, settings, up, n_refine, ring_field):
    """``cand`` refitted without its stub rings (a post, a tripod leg or a hand where it
    crosses the board's plane, :mod:`~lidarcam.calibration.lidar_stubs`) that no placement of
    the board, at the angle refitted without them, explains (outermost first, one at a time:
    a stub the board explains is its corner, and keeps the rings beyond it); None when there
    are none or the refit is not a clean board."""
    low, high, directions, gap = stub_rings(pts, q, rings, cand.normal, cand.basis)
    half = np.asarray(board.board_size_m, dtype=np.float64) / 2.0
    drop, best = [], None
    for end in (low, high):
        for r in end:
            keep = ~np.isin(rings, drop + [r])
            n_left = len(np.unique(rings[keep]))
            if keep.sum() < settings.min_cluster_points or n_left < settings.min_rings:
                break
            n_fit = min(n_refine, 1)  # enough to tell; the kept cut gets the full fit below
            cut = evaluate_piece(
                points, index[keep], cand.cluster, ring_field, board, settings, up, n_fit, False
            )
            if cut.rect is None or not cut.size_ok:
                break
            c, s = np.cos(cut.rect.theta_rad), np.sin(cut.rect.theta_rad)
            axes = (np.array([[c, s], [-s, c]]) @ cut.basis) @ cand.basis.T  # in q coordinates
            axes /= np.linalg.norm(axes, axis=1, keepdims=True)
            stub = q[rings == r] @ axes.T
            if board_explains_stub(q[keep] @ axes.T, stub, axes @ directions[r], half, gap):
                break
            drop, best = drop + [r], cut
    if best is not None and n_refine > 1:
        best = evaluate_piece(
            points, best.index, cand.cluster, ring_field, board, settings, up, n_refine, False
        )
        best = best if best.rect is not None and best.size_ok else None
    return best


def fit_and_check(cand: BoardCandidate, board: Board, settings: LidarBoardSettings, n_refine: int):
    """Fit the rectangle to ``cand`` (``n_refine=0``: grid screening only, with relaxed
    tolerances) and apply the size and shape checks; sets ``rect``, ``refined``, ``centre``,
    ``size_ok`` and ``size_reason`` in place."""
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


def _planar_already(pts: np.ndarray, threshold_m: float):
    """(normal, d, all-True inliers) when every point is within the threshold of the
    least-squares plane (RANSAC would find the same plane), else None."""
    normal, d = fit_plane_lsq(pts)
    if np.abs(pts @ normal - d).max() < threshold_m:
        return normal, d, np.ones(len(pts), bool)
    return None


def planar_candidates(
    points: np.ndarray,
    labels: np.ndarray,
    n_clusters: int,
    ring_field: np.ndarray | None,
    board: Board,
    settings: LidarBoardSettings,
    up: np.ndarray,
    rng: np.random.Generator,
) -> list[BoardCandidate]:
    """Every planar piece of every plausible cluster, evaluated as a board (screening fit).

    Args:
        points: (N, 3) float64 metres, the working (pre-selected, ground-free) points.
        labels, n_clusters: (N,) int cluster labels of the points and their number
            (:func:`~lidarcam.calibration.segmentation.scan_clusters`).
        ring_field: optional (N,) ring labels (else rings come from elevation).
        board, settings, up: the board, the detection settings, (3,) unit up direction.
        rng: the generator of the plane RANSACs (drawn from cluster by cluster).

    Returns:
        The candidates, cluster by cluster (a cluster's planes in extraction order).
    """
    sizes = np.bincount(labels, minlength=n_clusters)
    order = np.argsort(labels, kind="stable")
    starts = np.concatenate([[0], np.cumsum(sizes)])
    out = []
    for cluster in np.flatnonzero(sizes >= settings.min_cluster_points):
        members = order[starts[cluster] : starts[cluster + 1]]
        ring_sub = None if ring_field is None else ring_field[members]
        for sel in _planar_pieces(points[members], ring_sub, board, settings, rng):
            cand = evaluate_piece(points, members[sel], cluster, ring_field, board, settings, up)
            cand.cluster_size = len(members)
            out.append(cand)
    return out


def _planar_pieces(pts, ring_sub, board: Board, settings: LidarBoardSettings, rng):
    """Index arrays into one cluster's points ``pts`` (M, 3): the connected pieces of its up
    to ``max_planes_per_cluster`` planes (sequential RANSAC); none for a cluster of
    implausible extent or on one ring."""
    min_side = min(board.board_size_m)
    diag = float(np.linalg.norm(pts.max(axis=0) - pts.min(axis=0)))
    if diag < 0.5 * min_side or diag > settings.max_cluster_extent_m:
        return []
    if len(np.unique(ring_labels(pts, ring_sub, settings.ring_gap_deg))) < 2:
        return []  # one scan line cannot give a board
    board_diag = float(np.hypot(*board.board_size_m)) + settings.size_tolerance_m
    pieces = []
    remaining = np.arange(len(pts))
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
            pieces.append(inliers)
        else:  # the plane may cut through several objects: split into connected pieces
            pieces += _connected_pieces(sub, inliers, ring_sub, settings)
    return pieces


def _connected_pieces(sub, inliers, ring_sub, settings: LidarBoardSettings):
    """The scan-connected pieces (of ``min_cluster_points`` or more) of one plane's inlier
    points ``sub`` = pts[inliers], as index arrays into the cluster's points."""
    piece_labels, n_pieces = scan_clusters(
        sub,
        np.radians(settings.cluster_azimuth_tolerance_deg),
        np.radians(settings.cluster_elevation_tolerance_deg),
        settings.cluster_range_tolerance_m,
        None if ring_sub is None else ring_sub[inliers],
    )
    sizes = np.bincount(piece_labels, minlength=n_pieces)
    return [
        inliers[piece_labels == k] for k in np.flatnonzero(sizes >= settings.min_cluster_points)
    ]


def candidate_corners(cand: BoardCandidate, board: Board) -> np.ndarray:
    """(4, 3) corners of the candidate's fitted rectangle, counter-clockwise seen from the
    sensor (in (e1, e2) with e1 x e2 = normal, which points to the sensor)."""
    w, h = board.board_size_m
    local = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    c, s = np.cos(cand.rect.theta_rad), np.sin(cand.rect.theta_rad)
    corners_q = cand.rect.centre + local @ np.array([[c, -s], [s, c]]).T
    return cand.origin + corners_q @ cand.basis
