"""The features a board pose would give, for planning (:mod:`.plan`): the LiDAR's scan
pattern read off its clouds (:func:`scan_pattern`), where its rings hit a board
(:func:`ring_hits`), a whole synthesized capture (:func:`synthesize_capture`), the plan's
board frame (:func:`plan_from_canonical`) and a pose in words (:func:`pose_hint`).

Plan board frame: origin at the centre of the physical board (``board_size_m``), x along its
width (the ``inner_corners[0]`` direction), y along its height, z = x x y pointing away from
the camera. :mod:`lidarcam.board`'s canonical frame has the same axes with its origin at the
*pattern* centre: ``T_cam_board_plan = T_cam_board_canonical @ translation(board_center)``.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lidarcam.board import Board
from lidarcam.camera import CameraModel
from lidarcam.errors import DataError
from lidarcam.geometry import invert_transform, make_transform, transform_points

from .features import CaptureFeatures, ImageBoard, LidarBoard
from .predicted import Information
from .ring_edges import ring_edge_points

log = logging.getLogger(__name__)


# ---------------------------------------------------------------- the LiDAR's scan pattern


@dataclass(frozen=True)
class ScanPattern:
    """The LiDAR's rings as read off its clouds (LiDAR frame).

    Attributes:
        elevations_rad: (R,) ascending ring elevations (radians above the x-y plane).
        azimuth_step_rad: horizontal angle between two returns of one ring.
        source: ``"ring field"`` or ``"elevation histogram"``.
        ground_lidar: (unit normal pointing up, d) of the ground plane n . p = d, when the
            clouds show one below the sensor (z up assumed), else None.
    """

    elevations_rad: np.ndarray
    azimuth_step_rad: float
    source: str = "ring field"
    ground_lidar: tuple[np.ndarray, float] | None = None

    @property
    def vertical_fov_rad(self) -> tuple[float, float]:
        return float(self.elevations_rad[0]), float(self.elevations_rad[-1])


def elevation_azimuth(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.arctan2(xyz[:, 2], np.hypot(xyz[:, 0], xyz[:, 1])), np.arctan2(xyz[:, 1], xyz[:, 0])


def _azimuth_step(azimuth: np.ndarray, rings: np.ndarray) -> float:
    """Median gap between consecutive returns of one ring (radians)."""
    gaps = []
    for r in np.unique(rings):
        a = np.sort(azimuth[rings == r])
        d = np.diff(a)
        d = d[d > 1e-6]
        if d.size >= 10:
            gaps.append(np.median(d))
    return float(np.median(gaps)) if gaps else float("nan")


def _histogram_rings(elevation: np.ndarray) -> np.ndarray:
    """Ring elevations (rad) as the peaks of the elevation histogram (0.05 deg bins): local
    maxima over +/- 2 bins holding at least a tenth of a typical peak."""
    deg = np.degrees(elevation)
    edges = np.arange(deg.min() - 0.1, deg.max() + 0.15, 0.05)
    counts, _ = np.histogram(deg, edges)
    smooth = np.convolve(counts, np.ones(3) / 3, mode="same")
    window = np.lib.stride_tricks.sliding_window_view(np.pad(smooth, 2, constant_values=-1), 5)
    floor = 0.1 * np.percentile(smooth[smooth > 0], 90)
    peaks = np.flatnonzero((smooth >= window.max(axis=1)) & (smooth > floor))
    peaks = peaks[np.r_[True, np.diff(peaks) > 2]] if peaks.size else peaks  # plateaus: once
    centres = (edges[:-1] + edges[1:]) / 2
    near = np.clip(peaks[:, None] + np.arange(-2, 3), 0, counts.size - 1)  # centroid of 5 bins
    weights = counts[near].astype(float)
    return np.radians((centres[near] * weights).sum(axis=1) / np.maximum(weights.sum(axis=1), 1))


def ring_elevations_rad(xyz: np.ndarray, ring: np.ndarray | None = None) -> np.ndarray:
    """(R,) ascending ring elevations (radians) of a multi-beam LiDAR from its returns
    ``xyz`` (N, 3, LiDAR frame): the median elevation of each ``ring`` value when given,
    else the peaks of the elevation histogram; empty without returns."""
    xyz = np.asarray(xyz, dtype=np.float64).reshape(-1, 3)
    if not len(xyz):
        return np.zeros(0)
    elevation = elevation_azimuth(xyz)[0]
    if ring is not None:
        ring = np.asarray(ring).astype(np.int64)
        return np.sort([float(np.median(elevation[ring == r])) for r in np.unique(ring)])
    return np.sort(_histogram_rings(elevation))


def scan_pattern(clouds: Sequence, min_range_m: float = 1.0) -> ScanPattern:
    """The rings of the LiDAR that took ``clouds`` (PointCloud, LiDAR frame): per ring the
    median elevation of its returns (the ``ring`` field), else the peaks of the elevation
    histogram; the azimuth step is the median gap between a ring's consecutive returns.
    Returns nearer than ``min_range_m`` are left out (their elevation is least precise).

    Raises:
        DataError: no cloud, or too few returns to see two rings.
    """
    xyz_all, ring_all, steps = [], [], []
    has_ring = bool(clouds) and all("ring" in getattr(c, "fields", {}) for c in clouds)
    for c in clouds:
        xyz = np.asarray(c.xyz, dtype=np.float64)
        keep = np.isfinite(xyz).all(axis=1) & (np.linalg.norm(xyz, axis=1) > min_range_m)
        xyz_all.append(xyz[keep])
        if has_ring:
            ring_all.append(np.asarray(c.fields["ring"])[keep].astype(np.int64))
    xyz = np.vstack(xyz_all) if xyz_all else np.zeros((0, 3))
    if xyz.shape[0] < 100:
        raise DataError(
            f"plan: the LiDAR's rings cannot be inferred: {xyz.shape[0]} returns beyond "
            f"{min_range_m} m in {len(clouds)} clouds (>= 100 expected)"
        )
    elevation, azimuth = elevation_azimuth(xyz)
    if has_ring:
        rings = np.concatenate(ring_all)
        elev = ring_elevations_rad(xyz, rings)
        source = "ring field"
    else:
        elev = ring_elevations_rad(xyz)
        source = "elevation histogram"
        if elev.size:
            rings = np.argmin(np.abs(elevation[:, None] - elev[None]), axis=1)
    if elev.size < 2:
        raise DataError(f"plan: fewer than 2 LiDAR rings found in the clouds ({source})")
    start = 0
    for part in xyz_all:  # per cloud: the sweeps' azimuths interleave
        a = azimuth[start : start + len(part)]
        steps.append(_azimuth_step(a, rings[start : start + len(part)]))
        start += len(part)
    step = float(np.nanmedian(steps)) if np.isfinite(steps).any() else float("nan")
    if not np.isfinite(step):
        raise DataError("plan: the LiDAR's azimuth step cannot be inferred from the clouds")
    log.info(
        "plan: %d LiDAR rings (%s), %.1f..%.1f deg, azimuth step %.3f deg",
        elev.size,
        source,
        np.degrees(elev.min()),
        np.degrees(elev.max()),
        np.degrees(step),
    )
    return ScanPattern(np.sort(elev), step, source, _ground(xyz_all[0]))


def _ground(xyz: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The ground plane below the sensor (z up), or None: the RANSAC plane within 15 deg of
    level of the returns seen 3+ deg below the horizon, taken as the ground when it holds a
    tenth of them (at least 200) and almost nothing lies under it (under 1 % of the returns
    within 10 m more than 10 cm below: a floor, not a table top or a bench; a cluttered room
    leaves the floor far fewer than half of the low returns)."""
    from lidarcam.plane import fit_plane_ransac

    below = xyz[elevation_azimuth(xyz)[0] < np.radians(-3.0)]
    if len(below) < 200:
        return None
    fit = fit_plane_ransac(
        below, 0.05, np.random.default_rng(0), axis=np.array([0.0, 0.0, 1.0]), max_tilt_deg=15.0
    )
    if fit is None or fit[2].sum() < max(200, 0.1 * len(below)):
        return None
    n, d = fit[0], fit[1]
    if n[2] < 0:
        n, d = -n, -d
    near = np.hypot(xyz[:, 0], xyz[:, 1]) < 10.0  # where boards are held (a road may fall away)
    if np.count_nonzero((xyz @ n - d < -0.1) & near) > 0.01 * np.count_nonzero(near):
        return None
    return (n, float(d)) if d < -0.2 else None


# ---------------------------------------------------------------- frames


def plan_from_canonical(T_cam_board: np.ndarray, board: Board) -> np.ndarray:
    """The plan board frame (origin at the backing board's centre) from the canonical board
    frame of :mod:`lidarcam.board` (origin at the pattern centre, same axes)."""
    return T_cam_board @ make_transform(np.eye(3), board.board_center)


def canonical_from_plan(T_cam_board_plan: np.ndarray, board: Board) -> np.ndarray:
    """Inverse of :func:`plan_from_canonical`."""
    return T_cam_board_plan @ make_transform(np.eye(3), -board.board_center)


def board_outline(board: Board, n: int = 8) -> np.ndarray:
    """(4 n, 3) points along the backing board's outline, canonical frame."""
    c = board.outer_corner_points()
    s = np.linspace(0, 1, n, endpoint=False)[:, None]
    return np.vstack([c[i] + s * (c[(i + 1) % 4] - c[i]) for i in range(4)])


# ---------------------------------------------------------------- synthesized features


def ring_hits(
    scan: ScanPattern, board: Board, T_lidar_board: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where the rings hit the backing board (no noise, nothing in front of it).

    Returns:
        (points_lidar (K, 3), q (K, 2) in-plane coordinates about the board centre,
        ring index (K,)); azimuths on a grid of ``scan.azimuth_step_rad``.
    """
    R, t = T_lidar_board[:3, :3], T_lidar_board[:3, 3]
    centre = R @ board.board_center + t
    normal = R[:, 2]
    corners = transform_points(T_lidar_board, board.outer_corner_points())
    az_c = np.arctan2(centre[1], centre[0])
    az = np.arctan2(corners[:, 1], corners[:, 0])
    rel = (az - az_c + np.pi) % (2 * np.pi) - np.pi
    step = scan.azimuth_step_rad
    k = np.arange(np.floor((az_c + rel.min()) / step) - 1, np.ceil((az_c + rel.max()) / step) + 2)
    E, A = np.meshgrid(scan.elevations_rad, k * step, indexing="ij")
    d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1)
    d = d.reshape(-1, 3)
    ring = np.repeat(np.arange(E.shape[0]), E.shape[1])
    denom = d @ normal
    with np.errstate(divide="ignore", invalid="ignore"):
        rng = (centre @ normal) / denom
    ok = np.isfinite(rng) & (rng > 0.1)
    p = d[ok] * rng[ok, None]
    q = (p - centre) @ R[:, :2]
    w, h = board.board_size_m
    inside = (np.abs(q[:, 0]) <= w / 2) & (np.abs(q[:, 1]) <= h / 2)
    return p[inside], q[inside], ring[ok][inside]


def ring_counts(ring: np.ndarray, n_rings: int) -> np.ndarray:
    return np.bincount(ring, minlength=n_rings)


def synthesize_capture(
    capture_id: str,
    T_cam_board: np.ndarray,
    T_cam_lidar: np.ndarray,
    camera: CameraModel,
    board: Board,
    scan: ScanPattern,
    reprojection_rms_px: float = 0.1,
    fit_rms_m: float = 0.02,
    min_ring_points: int = 3,
) -> CaptureFeatures:
    """The features a capture of the board at ``T_cam_board`` (canonical board frame, 4x4)
    would give, exactly at ``T_cam_lidar``: the image's inner corners projected, the LiDAR
    board points where the rings hit the board, the ring end points (moved out by half an
    azimuth step, :func:`.ring_edges.ring_edge_points`) and the board's corners."""
    T_lidar_board = invert_transform(T_cam_lidar) @ T_cam_board
    R_cb, t_cb = T_cam_board[:3, :3], T_cam_board[:3, 3]
    uv, _ = camera.project(transform_points(T_cam_board, board.inner_corner_points()))
    image = ImageBoard(
        corners_px=uv,
        T_cam_board=T_cam_board.copy(),
        normal_cam=-R_cb[:, 2],
        center_cam=R_cb @ board.board_center + t_cb,
        corners_cam=transform_points(T_cam_board, board.outer_corner_points()),
        reprojection_rms_px=float(reprojection_rms_px),
    )
    pts, q, ring = ring_hits(scan, board, T_lidar_board)
    counts = ring_counts(ring, scan.elevations_rad.size)
    keep = counts[ring] >= min_ring_points
    pts, q, ring = pts[keep], q[keep], ring[keep]
    R_lb = T_lidar_board[:3, :3]
    centre_l = R_lb @ board.board_center + T_lidar_board[:3, 3]
    az = np.unwrap(np.arctan2(pts[:, 1], pts[:, 0])) if len(pts) else np.zeros(0)
    edges_q, _, _ = ring_edge_points(q, az, ring)
    edges = centre_l + edges_q @ R_lb[:, :2].T
    normal = -R_lb[:, 2]
    if normal @ centre_l > 0:  # towards the LiDAR origin
        normal = -normal
    lidar = LidarBoard(
        points=pts,
        normal_lidar=normal,
        center_lidar=centre_l,
        corners_lidar=transform_points(T_lidar_board, board.outer_corner_points()),
        edge_points=edges,
        n_rings=int(np.unique(ring).size),
        fit_rms_m=float(fit_rms_m),
        size_m=tuple(float(v) for v in board.board_size_m),
    )
    return CaptureFeatures(capture_id, image, lidar)


def detection_weight(
    features: CaptureFeatures, reliable_rings: int, reliable_ring_points: int, power: float
) -> float:
    """In (0, 1]: how much of a synthesized capture's predicted information a real capture
    of that pose is expected to give: ``(min(1, rings / reliable_rings) * min(1, returns per
    ring / reliable_ring_points)) ** power``. A board crossed by few rings (far, small, or
    between sparse rings) gives a plane and ring ends found less reliably than the exact
    synthesized points suggest; 1 for a board the LiDAR sees well
    (:class:`.settings.PlanSettings` holds the defaults)."""
    lidar = features.lidar
    n_rings = int(lidar.n_rings) if lidar is not None else 0
    if n_rings < 1:
        return 1e-6
    per_ring = len(lidar.points) / n_rings
    w = min(1.0, n_rings / reliable_rings) * min(1.0, per_ring / reliable_ring_points)
    return float(max(w, 1e-6) ** power)


def discounted(info: Information, weight: float) -> Information:
    """``info`` (:class:`.predicted.Information`) as if its measurement noise were
    ``1 / sqrt(weight)`` times larger: the information and the common terms' effect scale by
    ``weight``, the per-capture offset term by ``weight ** 2``."""
    return Information(info.S * weight, info.UQU * weight**2, info.C * weight, info.n)


def axis_rotation(axis: int, angle_rad: float) -> np.ndarray:
    """(3, 3) rotation by ``angle_rad`` about axis 0 (x), 1 (y) or 2 (z)."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


def facing_rotation(direction_cam: np.ndarray) -> np.ndarray:
    """R_cam_board of a board whose z points along ``direction_cam`` (unit) with its x kept
    level (in the camera's x-z plane as far as possible)."""
    z = direction_cam / np.linalg.norm(direction_cam)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def pose_hint(T_cam_board_plan: np.ndarray) -> str:
    """The pose in words, e.g. "2.5 m, 15 deg left of centre, tilted 40 deg about the
    vertical (right edge towards the camera), turned 30 deg clockwise" (as the camera sees
    it: left / right and up / down of the image, clockwise on the screen)."""
    R, c = T_cam_board_plan[:3, :3], T_cam_board_plan[:3, 3]
    dist = float(np.linalg.norm(c))
    parts = [f"{dist:.1f} m"]
    h = np.degrees(np.arctan2(c[0], c[2]))
    v = np.degrees(np.arctan2(-c[1], np.hypot(c[0], c[2])))
    where = []
    if abs(h) >= 3:
        where.append(f"{abs(h):.0f}° {'right' if h > 0 else 'left'} of centre")
    if abs(v) >= 3:
        where.append(f"{abs(v):.0f}° {'above' if v > 0 else 'below'} centre")
    parts.append(", ".join(where) if where else "straight ahead")
    F = facing_rotation(c / dist)
    n = F.T @ R[:, 2]  # the normal in the facing frame (x right, y down, z away)
    yaw = np.degrees(np.arctan2(n[0], n[2]))
    pitch = np.degrees(np.arctan2(n[1], np.hypot(n[0], n[2])))
    if abs(yaw) >= 3:
        side = "right" if yaw > 0 else "left"
        parts.append(f"tilted {abs(yaw):.0f}° about the vertical, {side} edge towards the camera")
    if abs(pitch) >= 3:
        side = "bottom" if pitch > 0 else "top"
        parts.append(
            f"tilted {abs(pitch):.0f}° about the horizontal, {side} edge towards the camera"
        )
    if abs(yaw) < 3 and abs(pitch) < 3:
        parts.append("facing the camera")
    x_b = F.T @ R[:, 0]
    turn = np.degrees(np.arctan2(x_b[1], x_b[0]))
    if abs(turn) >= 3:
        parts.append(f"turned {abs(turn):.0f}° {'clockwise' if turn > 0 else 'anticlockwise'}")
    return ", ".join(parts)
