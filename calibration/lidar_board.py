"""Find the calibration board in a full LiDAR sweep, without a hand-cropped region.

Pipeline (:func:`detect_lidar_board`):

1. **Pre-selection**: range window ``[min_range_m, max_range_m]``, optional axis-aligned
   ``region_lidar`` box.
2. **Ground removal**: the lowest points of each ``ground_cell_m`` x-y cell that lie below
   the sensor vote in a RANSAC fit of a near-horizontal plane
   (:func:`lidarcam.plane.fit_ground_ransac`, normal within ``ground_max_tilt_deg`` of
   ``up_lidar``); points within ``ground_threshold_m`` of it, or below it, are removed.
3. **Clustering**: range-adaptive Euclidean clustering in (azimuth, elevation, range)
   (:func:`~lidarcam.calibration.segmentation.scan_clusters`; with a ``ring`` field, the
   faster scan-line graph), so the board stays one cluster even when its scan lines are
   15 cm apart, yet separates from the wall behind it.
4. **Planes**: in each cluster of plausible extent crossed by 2+ rings, up to
   ``max_planes_per_cluster`` planes by sequential RANSAC (then least squares); each
   plane's inliers are split again into connected pieces: these pieces are the candidates
   (:mod:`lidarcam.calibration.lidar_candidates`).
5. **Board fit** per candidate: points are moved onto the plane along their own rays (range
   noise is along the beam); rings (the ``ring`` field, or elevation clustering); the two
   end points of each ring's run (left and right edge, moved outward by half an azimuth
   step, see :func:`~lidarcam.calibration.ring_edges.ring_edge_points`); and a w x h
   rectangle fitted in the plane's 2-D coordinates
   (:func:`~lidarcam.calibration.rectangle.fit_rectangle_2d`): centre + in-plane angle,
   robust, with all points inside. The board's up direction is not assumed: every in-plane
   angle is tried. A piece larger than the board but at most ``max_trim_diameter_m``
   across (a board on its stand, or held) is cut to its densest w x h window, unless that
   cut runs along the board's own rings (a wall cut into pieces).
6. **Checks**: board size (with ``size_tolerance_m``; the deficit allowed grows by two ring
   spacings, which sparse rings cannot resolve), rectangle shape (edge RMS), number of
   rings and of points. A cheap screening fit (grid angles only) runs on every piece, the
   full fit on the ``max_refined_candidates`` most promising. The best passing candidate
   (edge RMS, rings, isolation in its cluster, clearance from the ground; or the one nearest
   the optional hint) is refined once more on all its cluster's points inside the rectangle.

Accuracy limit: an upright (axis-aligned) board's vertical position is only known to +/- half
a ring spacing (the top and bottom edges fall between rings); a board turned ~45 deg has every
edge crossed by rings and is located to a few millimetres. The result says which: an edge
counts as determined only when ring end points lie on it away from its corners
(:func:`~lidarcam.calibration.rectangle.determined_edges`); ``LidarBoard.corners_determined``
marks the corners both of whose edges are, ``free_directions_lidar`` the in-plane axes along
which no edge is, ``free_sigma_m`` how well the middle of the rings places the board there
(the solvers weight the corners along those axes by it and drop other corners that only the
board's size placed; the consistency check ignores errors along those axes).

Failures raise :class:`~lidarcam.calibration.features.CaptureRejected` with the reason:
``no plane of the board's size ...``, ``too few rings on the board ...``,
``too few points on the board ...``.
"""

from __future__ import annotations

import logging

import numpy as np

from lidarcam.board import Board
from lidarcam.calibration.features import CaptureRejected, LidarBoard
from lidarcam.calibration.lidar_candidates import (
    BoardCandidate,
    candidate_corners,
    evaluate_piece,
    fit_and_check,
    planar_candidates,
)
from lidarcam.calibration.lidar_settings import LidarBoardSettings
from lidarcam.calibration.rectangle import determined_edges, rectangle_sdf
from lidarcam.calibration.ring_edges import ring_edge_points
from lidarcam.calibration.segmentation import scan_clusters
from lidarcam.clouds import PointCloud
from lidarcam.errors import DataError
from lidarcam.geometry import as_points, check_transform
from lidarcam.plane import fit_ground_ransac, plane_basis

__all__ = [
    "REASON_FEW_POINTS",
    "REASON_FEW_RINGS",
    "REASON_NO_BOARD",
    "LidarBoardSettings",
    "detect_lidar_board",
    "ring_edge_points",
]

log = logging.getLogger(__name__)

REASON_NO_BOARD = "no plane of the board's size"
REASON_FEW_RINGS = "too few rings on the board"
REASON_FEW_POINTS = "too few points on the board"
GROUND_CLEARANCE_M = 0.2  # a candidate whose rectangle comes closer to the ground ranks lower
# a ring end point this close to a corner (nearer to the other edge than this) belongs to no
# edge: it cannot tell whether the ring ended on the side or on the top of the board
CORNER_MARGIN_M = 0.03


def _ground_mask(points: np.ndarray, settings: LidarBoardSettings, up: np.ndarray, rng):
    """(N,) bool points on (or below) the ground plane, and the plane (normal up, d) or
    None (then the mask is all False)."""
    none = np.zeros(len(points), bool), None
    height = points @ up
    below = height < -settings.ground_min_depth_m
    if below.sum() < 3:
        return none
    e = plane_basis(up, np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0, 1.0, 0]))
    cand = np.flatnonzero(below & _lowest_in_cell(points @ e.T, height, settings))
    if len(cand) < 3:
        return none
    fit = fit_ground_ransac(
        points[cand],
        up,
        settings.ground_threshold_m,
        settings.ground_max_tilt_deg,
        rng,
        n_iterations=settings.ransac_iterations,
    )
    if fit is None or fit[2].sum() < settings.min_cluster_points:
        return none
    normal, d, inliers = fit
    if -d < settings.ground_min_depth_m:  # the plane must pass below the sensor
        return none
    # A ground is an area, not a line: the lowest ring across an upright board (all that a
    # small region box may hold) is level too, and must not be taken for the ground.
    flat = points[cand[inliers]] @ e.T
    if np.linalg.svd(flat - flat.mean(axis=0), compute_uv=False)[1] / np.sqrt(len(flat)) < (
        settings.ground_min_spread_m
    ):
        return none
    return points @ normal - d < settings.ground_threshold_m, (normal, float(d))


def _lowest_in_cell(flat: np.ndarray, height: np.ndarray, settings: LidarBoardSettings):
    """(N,) bool: the points within ``ground_threshold_m`` of the lowest one of their
    ``ground_cell_m`` cell (``flat`` (N, 2): coordinates across ``up``, ``height`` (N,))."""
    cells = np.floor(flat / settings.ground_cell_m).astype(np.int64)
    cells -= cells.min(axis=0)
    key = cells[:, 0] * (int(cells[:, 1].max()) + 1) + cells[:, 1]
    _, cell_id = np.unique(key, return_inverse=True)
    cell_min = np.full(cell_id.max() + 1, np.inf)
    np.minimum.at(cell_min, cell_id, height)
    return height < cell_min[cell_id] + settings.ground_threshold_m


def _parse_hint(board_hint_lidar) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(centre (3,) or None, unit normal (3,) or None) of the board hint."""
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


def _score(cand: BoardCandidate, board: Board, hint_centre, hint_normal, ground_plane) -> float:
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
        corners = candidate_corners(cand, board)
        clearance = float(np.min(corners @ ground_plane[0] - ground_plane[1]))
        if clearance < GROUND_CLEARANCE_M:
            score += 0.05
    return score


def _refine(points, cand: BoardCandidate, cluster_members, ring_field, board, settings, up):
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
    refined = evaluate_piece(points, sel, cand.cluster, ring_field, board, settings, up, n_refine=2)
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
    xyz, ring_all = _checked_cloud(cloud, name)
    if T_lidar_cam_hint is not None:
        T_lidar_cam_hint = check_transform(T_lidar_cam_hint, "T_lidar_cam_hint")
    hint = _parse_hint(board_hint_lidar)
    up = np.asarray(settings.up_lidar, dtype=np.float64)
    up = up / np.linalg.norm(up)
    rng = np.random.default_rng(settings.seed)

    work = _in_range(xyz, settings)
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
    cands = planar_candidates(points, labels, n_clusters, ring_field, board, settings, up, rng)
    if T_lidar_cam_hint is not None:
        cands = _in_view(cands, T_lidar_cam_hint, settings.hint_max_angle_deg)
    log.debug("%s: %d clusters, %d planar candidates", name, n_clusters, len(cands))

    def score(c: BoardCandidate) -> float:
        return _score(c, board, hint[0], hint[1], ground_plane)

    best = _choose(cands, board, settings, score)
    members = np.flatnonzero(labels == best.cluster)
    best = _refine(points, best, members, ring_field, board, settings, up)
    return _to_lidar_board(points, work, best, board)


def _checked_cloud(cloud: PointCloud, name: str) -> tuple[np.ndarray, np.ndarray | None]:
    """The cloud's (N, 3) points (validated) and its (N,) ring field or None."""
    xyz = as_points(cloud.xyz, f"{name}: points")
    ring_all = cloud.fields.get("ring")
    if ring_all is not None and np.asarray(ring_all).shape != (len(xyz),):
        raise DataError(
            f"{name}: ring field has shape {np.shape(ring_all)}, expected ({len(xyz)},)"
        )
    return xyz, ring_all


def _in_range(xyz: np.ndarray, settings: LidarBoardSettings) -> np.ndarray:
    """(M,) int64 indices of the points in the range window (and the region box, if any)."""
    rng_m = np.linalg.norm(xyz, axis=1)
    keep = (rng_m >= settings.min_range_m) & (rng_m <= settings.max_range_m)
    if settings.region_lidar is not None:
        lo, hi = np.asarray(settings.region_lidar, dtype=np.float64)
        keep &= np.all((xyz >= lo) & (xyz <= hi), axis=1)
    return np.flatnonzero(keep)


def _in_view(cands, T_lidar_cam: np.ndarray, max_angle_deg: float) -> list[BoardCandidate]:
    """The candidates within ``max_angle_deg`` of the camera's optical axis."""
    origin_cam, axis_cam = T_lidar_cam[:3, 3], T_lidar_cam[:3, 2]
    cos_max = np.cos(np.radians(max_angle_deg))

    def in_view(c: BoardCandidate) -> bool:
        ray = c.centre - origin_cam
        return float(axis_cam @ ray) > cos_max * float(np.linalg.norm(ray))

    return [c for c in cands if in_view(c)]


def _choose(cands, board: Board, settings: LidarBoardSettings, score) -> BoardCandidate:
    """The best candidate by ``score`` among those that pass the full fit, its rings and
    points; the screening fits passed, the most promising few get the full fit first."""

    def enough(c: BoardCandidate) -> bool:
        return c.n_rings >= settings.min_rings and c.n_points >= settings.min_points

    screened = sorted((c for c in cands if c.size_ok), key=lambda c: (not enough(c), score(c)))[
        : settings.max_refined_candidates
    ]
    for c in screened:
        fit_and_check(c, board, settings, n_refine=1)
    sized = [c for c in screened if c.size_ok]
    good = [c for c in sized if enough(c)]
    if not good:
        raise CaptureRejected(_rejection_reason(cands, sized, board, settings))
    return min(good, key=score)


def _rejection_reason(cands, sized, board: Board, settings: LidarBoardSettings) -> str:
    """Why no candidate passed: the best sized one's rings or points, else the nearest size."""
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


def _to_lidar_board(points, work, cand: BoardCandidate, board: Board) -> LidarBoard:
    """The result: the candidate's points (indices into the cloud via ``work``), rectangle."""
    rect = cand.rect
    corners = candidate_corners(cand, board)
    edges = cand.origin + cand.edges_q @ cand.basis
    index = np.sort(cand.index)
    corners_ok, free = _determined(cand, board)
    # the centre along a free direction: the middle of the outermost rings, each edge within
    # a ring spacing beyond them (uniform): std spacing / sqrt(24)
    free_sigma = float(cand.ring_spacing_m) / np.sqrt(24.0) if free.shape[0] else float("nan")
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
        corners_determined=corners_ok,
        free_directions_lidar=free,
        free_sigma_m=free_sigma,
    )


def _determined(cand: BoardCandidate, board: Board) -> tuple[np.ndarray, np.ndarray]:
    """Which corners of the candidate's rectangle (``candidate_corners`` order) the rings
    determine, and the in-plane directions (k, 3) they leave free (see
    :func:`~lidarcam.calibration.rectangle.determined_edges`: an edge counts when ring end
    points lie on it away from its corners)."""
    rect = cand.rect
    edge_ok = determined_edges(
        cand.edges_q, rect.centre, rect.theta_rad, board.board_size_m, CORNER_MARGIN_M
    )
    corners_ok = edge_ok & np.roll(edge_ok, 1)  # corner k joins edges k - 1 and k
    c, s = np.cos(rect.theta_rad), np.sin(rect.theta_rad)
    axes = np.array([[c, s], [-s, c]]) @ cand.basis  # the rectangle's width, height axes
    free = [axes[0]] if not (edge_ok[1] or edge_ok[3]) else []
    free += [axes[1]] if not (edge_ok[0] or edge_ok[2]) else []
    return corners_ok, np.array(free, dtype=np.float64).reshape(-1, 3)
