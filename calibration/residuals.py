"""The residual kernel of the fixed-plane extrinsic solve, shared by the solvers
(:mod:`.extrinsic`), the joint refinement (:mod:`.joint`) and the leave-one-out refits
(:mod:`.uncertainty`).

The unknown ``T_cam_lidar`` is parametrised about a reference ``T0`` by ``x`` (6,): a left
rotation perturbation and a translation, ``R = exp([x[:3]]x) R0``, ``t = t0 + x[3:]`` (rad
about the camera axes; m). The captures' arrays are stacked once (:func:`build_problem`) so
that every residual term is one vectorised expression (:func:`raw_residuals`): plane (m),
edge (m, in the board plane), corner (m, 3 components) and pixel (px). :func:`whiten`
divides each term by its sigma; :func:`loss_weights` and :func:`loss_rho` are scipy's robust
losses, for covariances and iteratively re-weighted solves.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from lidarcam.board import Board, box_sdf
from lidarcam.camera import CameraModel
from lidarcam.errors import DataError
from lidarcam.geometry import invert_transform, transform_points

from .capture_errors import match_corners
from .features import CaptureFeatures
from .settings import SolverSettings

TERMS = ("plane", "edge", "corner", "pixel")


def initial_sigmas(s: SolverSettings) -> dict[str, float]:
    """The settings' residual sigmas per term (m; px for ``pixel``)."""
    return {
        "plane": s.point_sigma_m,
        "edge": s.edge_sigma_m,
        "corner": s.corner_sigma_m,
        "pixel": s.pixel_sigma_px,
    }


@dataclass
class ResidualProblem:
    """Arrays of all captures, stacked for vectorised residuals."""

    pts: np.ndarray  # (P, 3) LiDAR board points
    pts_n: np.ndarray  # (P, 3) camera-frame plane normal of each point's capture
    pts_d: np.ndarray  # (P,) plane offset
    edge: np.ndarray  # (E, 3) edge points (LiDAR)
    edge_R: np.ndarray  # (E, 3, 3) R_board_cam of each edge point's capture
    edge_t: np.ndarray  # (E, 3)
    half: np.ndarray  # (2,) board half sizes
    centre: np.ndarray  # (2,) board centre in the board frame (xy)
    corners_l: np.ndarray  # (C, 3) LiDAR corners
    corners_c: np.ndarray  # (C, 3) matched camera corners
    corners_uv: np.ndarray  # (C, 2) pixels of the camera corners
    capture_of: dict[str, np.ndarray]  # per term: capture index of every residual row block
    # (C,) which outer corner (Board.outer_corner_points order) each corner row is
    corner_index: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    # (C, 3, 3) camera-frame weight of each corner residual (I, or less along free directions)
    corner_W: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))


def subsample(n: int, at_most: int) -> np.ndarray:
    """Indices of ``at_most`` evenly spread rows of ``n`` (all of them when fewer)."""
    if n <= at_most:
        return np.arange(n)
    return np.linspace(0, n - 1, at_most).astype(int)


def build_problem(
    captures: Sequence[CaptureFeatures],
    T0: np.ndarray,
    board: Board,
    camera: CameraModel | None,
    s: SolverSettings,
) -> ResidualProblem:
    """Stack the captures' arrays; LiDAR corners are matched to the camera's under ``T0``
    (4, 4); corners placed by the board's known size rather than by rings give no corner
    rows, or weaker ones (:func:`_corner_weights`). Boards without points stand in with
    their centre and corners as plane points; at most ``s.max_points_per_capture`` points
    per board (evenly subsampled). ``camera`` None: no corner pixels (the pixel term is then
    unusable)."""
    pts, pn, pd, pcap = [], [], [], []
    edge, eR, et, ecap = [], [], [], []
    cl, cc, ccap, cidx, cW = [], [], [], [], []
    for k, cap in enumerate(captures):
        im, li = cap.image, cap.lidar
        p = np.asarray(li.points, dtype=np.float64).reshape(-1, 3)
        if p.shape[0] == 0:  # features only (no points): centre and corners as plane points
            p = np.vstack([li.center_lidar, li.corners_lidar])
        p = p[subsample(p.shape[0], s.max_points_per_capture)]
        pts.append(p)
        pn.append(np.tile(im.normal_cam, (p.shape[0], 1)))
        pd.append(np.full(p.shape[0], im.plane_offset_m))
        pcap.append(np.full(p.shape[0], k))
        T_board_cam = invert_transform(im.T_cam_board)
        e = np.asarray(li.edge_points, dtype=np.float64).reshape(-1, 3)
        if s.use_edges and e.shape[0]:
            edge.append(e)
            eR.append(np.tile(T_board_cam[:3, :3], (e.shape[0], 1, 1)))
            et.append(np.tile(T_board_cam[:3, 3], (e.shape[0], 1)))
            ecap.append(np.full(e.shape[0], k))
        corners = np.asarray(li.corners_lidar, dtype=np.float64)
        if corners.shape == (4, 3) and np.isfinite(corners).all():
            matched = match_corners(transform_points(T0, corners), im.corners_cam)
            # keep LiDAR corners in LiDAR frame, in the matched order
            order = [
                int(np.argmin(np.linalg.norm(transform_points(T0, corners) - m, axis=1)))
                for m in matched
            ]
            keep, W = _corner_weights(li, T0, s)
            keep = keep[order]
            cl.append(corners[order][keep])
            cc.append(im.corners_cam[keep])
            ccap.append(np.full(int(keep.sum()), k))
            cidx.append(np.flatnonzero(keep))
            cW.append(np.tile(W, (int(keep.sum()), 1, 1)))
    empty3 = np.zeros((0, 3))
    uv = np.zeros((0, 2))
    corners_c = np.vstack(cc) if cc else empty3
    if corners_c.shape[0] and camera is not None:
        uv, _ = camera.project(corners_c)
    return ResidualProblem(
        pts=np.vstack(pts),
        pts_n=np.vstack(pn),
        pts_d=np.concatenate(pd),
        edge=np.vstack(edge) if edge else empty3,
        edge_R=np.concatenate(eR) if eR else np.zeros((0, 3, 3)),
        edge_t=np.vstack(et) if et else empty3,
        half=np.array(board.board_size_m) / 2,
        centre=board.board_center[:2],
        corners_l=np.vstack(cl) if cl else empty3,
        corners_c=corners_c,
        corners_uv=uv,
        capture_of={
            "plane": np.concatenate(pcap),
            "edge": np.concatenate(ecap) if ecap else np.zeros(0, int),
            "corner": np.concatenate(ccap) if ccap else np.zeros(0, int),
        },
        corner_index=np.concatenate(cidx) if cidx else np.zeros(0, int),
        corner_W=np.concatenate(cW) if cW else np.zeros((0, 3, 3)),
    )


def _corner_weights(li, T0: np.ndarray, s: SolverSettings) -> tuple[np.ndarray, np.ndarray]:
    """Which of a LiDAR board's corners give corner rows (4,) bool, and the (3, 3) camera-frame
    weight W of their residual (``W (corner - camera corner)``).

    A corner both of whose edges the rings cross is data: W = I. Along a direction the rings
    leave free (``free_directions_lidar``: an upright board's vertical) the rectangle sits in
    the middle of the outermost rings, known to ``free_sigma_m``: all four corners are kept
    with that component scaled to that uncertainty (4 corners sharing one error: 2 x the
    sigma each), relative to the corner sigma's floor (the scaled rows never outweigh it).
    Other corners placed only by the board's known size give no rows."""
    keep = np.asarray(li.corners_determined, dtype=bool).reshape(-1)
    free = np.asarray(li.free_directions_lidar, dtype=np.float64).reshape(-1, 3)
    if free.shape[0] == 0:
        return keep, np.eye(3)
    F = np.linalg.qr(T0[:3, :3] @ free.T)[0]  # (3, k) free directions, camera frame
    sigma_ref = s.sigma_floor_fraction * s.corner_sigma_m
    sigma_free = 2.0 * float(li.free_sigma_m)
    scale = min(sigma_ref / sigma_free, 1.0) if np.isfinite(sigma_free) and sigma_free > 0 else 0.0
    return np.ones(4, bool), np.eye(3) - (1.0 - scale) * F @ F.T


def pose_from_params(x: np.ndarray, T0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R (3, 3), t (3,)) of the pose ``x`` (6,) (rotation vector rad, translation m) about
    ``T0`` (4, 4): ``R = exp([x[:3]]x) R0``, ``t = t0 + x[3:]``."""
    R = Rotation.from_rotvec(x[:3]).as_matrix() @ T0[:3, :3]
    return R, T0[:3, 3] + x[3:6]


def raw_residuals(x, T0, prob: ResidualProblem, camera: CameraModel, s: SolverSettings) -> dict:
    """Residuals per term in their own units (m or px), before weighting."""
    R, t = pose_from_params(x, T0)
    out = {}
    p_cam = prob.pts @ R.T + t
    out["plane"] = np.einsum("ij,ij->i", p_cam, prob.pts_n) - prob.pts_d
    if s.use_edges and prob.edge.shape[0]:
        e_cam = prob.edge @ R.T + t
        q = np.einsum("nij,nj->ni", prob.edge_R, e_cam) + prob.edge_t
        out["edge"] = box_sdf(q[:, :2] - prob.centre, prob.half)
    if prob.corners_l.shape[0]:
        c_cam = prob.corners_l @ R.T + t
        if s.use_corners:
            d = c_cam - prob.corners_c
            if prob.corner_W.shape[0] == d.shape[0]:
                d = np.einsum("cij,cj->ci", prob.corner_W, d)
            out["corner"] = d.ravel()
        if s.use_pixels:
            uv, ok = camera.project(c_cam)
            r = uv - prob.corners_uv
            r[~np.isfinite(r)] = 1e3  # behind the camera: a large, finite residual
            out["pixel"] = r.ravel()
    return out


def whiten(raw: dict, sigmas: dict) -> np.ndarray:
    """The residual terms divided by their sigmas, concatenated in ``TERMS`` order."""
    return np.concatenate([raw[k] / sigmas[k] for k in TERMS if k in raw])


def loss_weights(z: np.ndarray, loss: str) -> np.ndarray:
    """rho'(z) for scipy's losses, z = (r / f_scale)^2."""
    if loss == "linear":
        return np.ones_like(z)
    if loss == "huber":
        return np.where(z <= 1, 1.0, 1.0 / np.sqrt(np.maximum(z, 1e-300)))
    if loss == "soft_l1":
        return 1.0 / np.sqrt(1 + z)
    if loss == "cauchy":
        return 1.0 / (1 + z)
    return 1.0 / (1 + z**2)  # arctan


def loss_rho(z: np.ndarray, loss: str) -> np.ndarray:
    """rho(z) for scipy's losses, z = (r / f_scale)^2."""
    if loss == "linear":
        return z
    if loss == "huber":
        return np.where(z <= 1, z, 2 * np.sqrt(z) - 1)
    if loss == "soft_l1":
        return 2 * (np.sqrt(1 + z) - 1)
    if loss == "cauchy":
        return np.log1p(z)
    return np.arctan(z)


def residual_captures(prob: ResidualProblem, raw: dict) -> np.ndarray:
    """Capture index of every whitened residual row (same order as :func:`_whiten`)."""
    parts = []
    for k in TERMS:
        if k not in raw:
            continue
        cap = prob.capture_of["corner" if k == "pixel" else k]
        parts.append(np.repeat(cap, raw[k].size // max(cap.size, 1)))
    return np.concatenate(parts)


def whitened_jacobian(
    T: np.ndarray, prob: ResidualProblem, camera: CameraModel, s: SolverSettings, sigmas: dict
) -> tuple[dict, np.ndarray, np.ndarray]:
    """Raw residuals at ``T`` (dict per term), the whitened ones (m,) and their Jacobian
    (m, 6) with respect to ``x`` at 0 (central differences, step 1e-6)."""
    raw = raw_residuals(np.zeros(6), T, prob, camera, s)
    r0 = whiten(raw, sigmas)
    J = np.empty((r0.size, 6))
    for j in range(6):
        h = 1e-6
        dx = np.zeros(6)
        dx[j] = h
        rp = whiten(raw_residuals(dx, T, prob, camera, s), sigmas)
        rm = whiten(raw_residuals(-dx, T, prob, camera, s), sigmas)
        J[:, j] = (rp - rm) / (2 * h)
    return raw, r0, J


def shrunk_sigma(own, n_rows, pooled, prior_rows):
    """A capture's sigma from its own ``own`` over ``n_rows`` rows, shrunk towards ``pooled``
    as if the pooled value were ``prior_rows`` more rows (arrays broadcast): the weights of
    :func:`capture_sigmas`, and of their model in :func:`.predicted.image_sigma_ratios`."""
    return np.sqrt((n_rows * own**2 + prior_rows * pooled**2) / (n_rows + prior_rows))


def capture_sigmas(
    residuals: np.ndarray,
    capture: np.ndarray,
    n_captures: int,
    pooled_sigma: float,
    floor: float,
    prior_rows: float,
) -> np.ndarray:
    """(n_captures,) sigma of one residual term per capture, from its own scatter.

    A capture's noise differs from the pooled one by distance, incidence and image position
    (a far board's corners and ring ends scatter more than a near board's), which the term's
    single sigma cannot show: weighting every capture alike by the pooled sigma lets the
    captures with the most rows, not the most precise ones, decide. Each capture's sigma is
    its rows' 1.4826 MAD, shrunk towards ``pooled_sigma`` as if the pooled value were
    ``prior_rows`` more rows (a capture with few rows keeps about the pooled sigma), and at
    least ``floor``. Captures without rows get ``pooled_sigma``.

    Args:
        residuals: (m,) the term's raw residuals (m or px); capture: (m,) int capture index
            of every row.
    """
    r = np.abs(np.asarray(residuals, dtype=np.float64).ravel())
    capture = np.asarray(capture, dtype=int).ravel()
    if r.shape != capture.shape:
        raise DataError(f"capture_sigmas: {r.shape} residuals for {capture.shape} capture ids")
    out = np.full(n_captures, float(pooled_sigma))
    for i in np.unique(capture):
        own = r[capture == i]
        mad = 1.4826 * float(np.median(own))
        out[i] = shrunk_sigma(mad, own.size, pooled_sigma, prior_rows)
    return np.maximum(out, floor)
