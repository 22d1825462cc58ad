"""Joint refinement of the extrinsic with every board pose (and, optionally, one range
correction per LiDAR ring): the second stage of :func:`extrinsic.solve_extrinsic`.

Unknowns: ``T_cam_lidar`` (a left rotation perturbation and a translation about ``T0``, as in
:mod:`.residuals`), one pose per board (the same about its PnP pose), and per ring a range
correction. Residuals: the image's inner corners through each board pose (px), the LiDAR
board points to each board's plane, the ring end points to its edges and the LiDAR
rectangle corners to its corners (m, in the board's frame), and a prior on the corrections.
Solved by Levenberg-Marquardt on the robust-weighted problem with an analytic Jacobian for
the LiDAR terms (:func:`_joint_jac`); the normal matrix is small (6 + 6n + rings) and solved
directly.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial.transform import Rotation

from lidarcam.board import Board, box_sdf, box_sdf_gradient
from lidarcam.camera import CameraModel
from lidarcam.errors import ConfigError
from lidarcam.geometry import check_transform, make_transform

from .features import CaptureFeatures
from .residuals import build_problem, capture_sigmas, loss_weights, pose_from_params, subsample
from .robust_lm import robust_lm
from .settings import SolverSettings
from .so3 import left_jacobian as _left_jacobian
from .uncertainty import marginal_leave_one_out_transforms


@dataclass
class _Joint:
    """Stacked arrays of the joint problem (extrinsic + every board pose)."""

    T0: np.ndarray
    Rb0: np.ndarray  # (n, 3, 3) initial R_cam_board per capture (PnP)
    tb0: np.ndarray  # (n, 3)
    inner: np.ndarray  # (Nc, 3) inner corners, board frame
    uv: np.ndarray  # (n * Nc, 2) detected corners
    pts: np.ndarray  # (P, 3) LiDAR board points
    pcap: np.ndarray  # (P,)
    edge: np.ndarray  # (E, 3)
    ecap: np.ndarray
    corners_l: np.ndarray  # (C, 3) LiDAR corners, matched to ...
    corners_b: np.ndarray  # (C, 3) ... the board's outer corners (board frame)
    ccap: np.ndarray
    half: np.ndarray
    centre: np.ndarray
    # (C, 3, 3) board-frame weight of each corner residual (None: I), residuals.build_problem
    corner_W: np.ndarray | None = None
    # per-ring range corrections (optional): ring column of every point / edge point (-1:
    # none), unit rays, and per capture the share of its points on each ring (corners move
    # with the capture's mean correction)
    ring_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    pring: np.ndarray | None = None
    pu: np.ndarray | None = None
    ering: np.ndarray | None = None
    eu: np.ndarray | None = None
    cap_ring_share: np.ndarray | None = None  # (n, R)
    corner_u: np.ndarray | None = None  # (C, 3)
    ring_prior_m: float = 0.03
    ring_mean_sigma_m: float | None = None  # prior on the mean correction (None: free)
    ring_applied: np.ndarray | None = None  # (R,) corrections already applied (prior on total)

    @property
    def n_ring(self) -> int:
        return int(self.ring_ids.size)

    @property
    def n_ring_rows(self) -> int:
        return self.n_ring + (self.n_ring > 0 and self.ring_mean_sigma_m is not None)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)


def _joint_rings(J: _Joint, captures, rings, s: SolverSettings, prior_m: float) -> None:
    """Fill the per-ring fields of ``J`` from ``rings``: per capture (ring id of every LiDAR
    board point (K,), ring id of every edge point (E,)), global ring ids (e.g. the cloud's
    ``ring`` field)."""
    rows_per_capture = np.bincount(J.pcap, minlength=len(captures))
    point_rings = [  # features-only boards (no points) stand in with rows of no ring
        np.asarray(r[0]).astype(int)[subsample(len(c.lidar.points), s.max_points_per_capture)]
        if len(c.lidar.points)
        else np.full(rows_per_capture[k], -1)
        for k, (c, r) in enumerate(zip(captures, rings))
    ]
    edge_rings = [np.asarray(r[1]).astype(int) for r in rings]
    ids = np.unique(np.concatenate(point_rings + edge_rings))
    ids = ids[ids >= 0]
    col = {int(r): k for k, r in enumerate(ids)}

    def cols(a):
        return np.array([col.get(int(v), -1) for v in a], dtype=int)

    J.ring_ids = ids
    J.pring = cols(np.concatenate(point_rings))
    J.ering = cols(np.concatenate(edge_rings)) if J.edge.shape[0] else np.zeros(0, int)
    J.pu, J.eu = _unit(J.pts), _unit(J.edge)
    share = np.zeros((len(captures), ids.size))
    for k, pr in enumerate(point_rings):
        c = cols(pr)
        c = c[c >= 0]
        if c.size:
            share[k] = np.bincount(c, minlength=ids.size) / c.size
    J.cap_ring_share = share
    J.corner_u = _unit(J.corners_l)
    J.ring_prior_m = prior_m


def _joint_build(captures, T0, board: Board, s: SolverSettings) -> _Joint:
    prob = build_problem(captures, T0, board, None, replace(s, use_pixels=False))
    outer = board.outer_corner_points()
    # build_problem matched (and kept) LiDAR corners to corners_cam: outer[prob.corner_index]
    corners_b = [outer[prob.corner_index]] if prob.corner_index.size else []
    n = len(captures)
    edge_cap = prob.capture_of["edge"]
    # the corner weights in each board's frame (PnP pose): W_board = R_bc W_cam R_cb
    R_cb = np.stack([c.image.T_cam_board[:3, :3] for c in captures])[prob.capture_of["corner"]]
    corner_W = np.einsum("cji,cjk,ckl->cil", R_cb, prob.corner_W, R_cb) if n else None
    return (
        _Joint(
            T0=T0,
            Rb0=np.stack([c.image.T_cam_board[:3, :3] for c in captures]),
            tb0=np.stack([c.image.T_cam_board[:3, 3] for c in captures]),
            inner=board.inner_corner_points(),
            uv=np.vstack([np.asarray(c.image.corners_px, dtype=np.float64) for c in captures]),
            pts=prob.pts,
            pcap=prob.capture_of["plane"],
            edge=prob.edge if s.use_edges else np.zeros((0, 3)),
            ecap=edge_cap if s.use_edges else np.zeros(0, int),
            corners_l=prob.corners_l if s.use_corners else np.zeros((0, 3)),
            corners_b=(np.vstack(corners_b) if corners_b and s.use_corners else np.zeros((0, 3))),
            ccap=prob.capture_of["corner"] if s.use_corners else np.zeros(0, int),
            half=prob.half,
            centre=prob.centre,
            corner_W=corner_W if s.use_corners else None,
        )
        if n
        else None
    )


def _corrected(J: _Joint, corr: np.ndarray):
    """Board points, edge points and corners with the per-ring range corrections ``corr``
    (R,) added along their rays."""
    if corr.size == 0:
        return J.pts, J.edge, J.corners_l
    c = np.r_[corr, 0.0]  # column -1: no correction
    pts = J.pts + c[J.pring][:, None] * J.pu
    edge = J.edge + c[J.ering][:, None] * J.eu if J.edge.shape[0] else J.edge
    corners = J.corners_l
    if corners.shape[0]:
        corners = corners + (J.cap_ring_share @ corr)[J.ccap][:, None] * J.corner_u
    return pts, edge, corners


def _board_poses(J: _Joint, xb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R_cam_board (n, 3, 3), t_cam_board (n, 3)) of the boards at parameters ``xb`` (n, 6)."""
    return Rotation.from_rotvec(xb[:, :3]).as_matrix() @ J.Rb0, J.tb0 + xb[:, 3:]


def _inner_uv(J: _Joint, Rb: np.ndarray, tb: np.ndarray, camera: CameraModel) -> np.ndarray:
    """(n * Nc, 2) pixels of every board's inner corners (NaN where not projectable)."""
    Xc = np.einsum("nij,kj->nki", Rb, J.inner) + tb[:, None, :]
    return camera.project(Xc.reshape(-1, 3))[0]


def _joint_raw(x, J: _Joint, camera: CameraModel) -> dict:
    n = J.Rb0.shape[0]
    R, t = pose_from_params(x[:6], J.T0)
    xb = x[6 : 6 + 6 * n].reshape(n, 6)
    corr = x[6 + 6 * n :]
    pts, edge, corners_l = _corrected(J, corr)
    Rb, tb = _board_poses(J, xb)
    out = {}
    r = _inner_uv(J, Rb, tb, camera) - J.uv
    r[~np.isfinite(r)] = 1e3
    out["image"] = r.ravel()

    def to_board(p, cap):
        pc = p @ R.T + t - tb[cap]
        return np.einsum("pji,pj->pi", Rb[cap], pc)

    # plane term: only the board-frame z is needed: n_i . (R p + t - tb_i), n_i = Rb_i[:, 2]
    normals = Rb[:, :, 2]
    pc = pts @ R.T + t
    out["plane"] = (
        np.einsum("pj,pj->p", pc, normals[J.pcap]) - np.einsum("nj,nj->n", normals, tb)[J.pcap]
    )
    if edge.shape[0]:
        out["edge"] = box_sdf(to_board(edge, J.ecap)[:, :2] - J.centre, J.half)
    if corners_l.shape[0]:
        d = to_board(corners_l, J.ccap) - J.corners_b
        W = J.corner_W
        out["corner"] = (d if W is None else np.einsum("cij,cj->ci", W, d)).ravel()
    if corr.size:
        # the prior: total corrections of a few cm at most (sigma ring_prior_m)
        total = corr if J.ring_applied is None else corr + J.ring_applied
        out["ring"] = total
        if J.ring_mean_sigma_m is not None:  # whitened: mean / ring_mean_sigma_m
            out["ring"] = np.r_[total, total.mean() * J.ring_prior_m / J.ring_mean_sigma_m]
    return out


JOINT_TERMS = ("image", "plane", "edge", "corner", "ring")


def _joint_jac(x, J: _Joint, camera: CameraModel, sig: dict):
    """Sparse Jacobian of the whitened joint residuals (rows as :func:`_joint_raw` and
    ``JOINT_TERMS``): analytic for the LiDAR terms, central differences (all boards at once:
    a board's image rows depend on its own pose only) for the image term."""
    from scipy.sparse import csr_matrix

    n = J.Rb0.shape[0]
    nb = 6 + 6 * n
    R, t = pose_from_params(x[:6], J.T0)
    xb = x[6:nb].reshape(n, 6)
    corr = x[nb:]
    pts, edge, corners_l = _corrected(J, corr)
    Rb, tb = _board_poses(J, xb)
    Jl = _left_jacobian(x[:3])
    Jlb = _left_jacobian(xb[:, :3])
    rows, cols, vals = [], [], []
    row0 = 0

    # image term: rows of board i depend on its 6 pose parameters only
    nc = J.inner.shape[0]
    h = 1e-6
    blocks = np.empty((n, nc, 2, 6))
    for j in range(6):
        d = np.zeros(6)
        d[j] = h
        res = []
        for sgn in (1.0, -1.0):
            uv = _inner_uv(J, *_board_poses(J, xb + sgn * d), camera)
            res.append(np.where(np.isfinite(uv), uv, 0.0).reshape(n, nc, 2))
        blocks[..., j] = (res[0] - res[1]) / (2 * h)
    r_img = np.arange(2 * nc * n).reshape(n, nc, 2)
    rows.append(np.repeat(r_img[..., None], 6, axis=-1).ravel())
    cols.append(
        np.broadcast_to(
            6 + 6 * np.arange(n)[:, None, None, None] + np.arange(6), blocks.shape
        ).ravel()
    )
    # sigma: px, or one per row (n * Nc * 2,)
    vals.append((blocks.reshape(-1, 6) / np.reshape(sig["image"], (-1, 1))).ravel())
    row0 += 2 * nc * n

    def lidar_rows(p, cap, G, ray, ring_col, ring_share, sigma):
        """Rows d f / d params for residuals f = G . q (q: the point in board ``cap``'s frame,
        G = Rb g in the camera frame with g = df/dq): extrinsic, board, ring columns."""
        nonlocal row0
        a = p @ R.T
        v = a + t - tb[cap]
        d_rot = np.cross(a, G) @ Jl
        d_brot = np.einsum("pi,pij->pj", np.cross(G, v), Jlb[cap])
        block = np.hstack([d_rot, G, d_brot, -G]) / np.reshape(sigma, (-1, 1))  # (m, 12)
        r = row0 + np.arange(len(p))
        rows.append(np.repeat(r, 12))
        c_board = 6 + 6 * cap[:, None] + np.arange(6)
        cols.append(np.hstack([np.broadcast_to(np.arange(6), (len(p), 6)), c_board]).ravel())
        vals.append(block.ravel())
        if J.n_ring and ray is not None:
            dc = np.einsum("pi,pi->p", G, ray @ R.T) / sigma
            if ring_col is not None:
                ok = ring_col >= 0
                rows.append(r[ok])
                cols.append(nb + ring_col[ok])
                vals.append(dc[ok])
            else:  # corners: the capture's mean correction
                share = ring_share[cap]  # (m, R)
                ii, kk = np.nonzero(share)
                rows.append(r[ii])
                cols.append(nb + kk)
                vals.append(dc[ii] * share[ii, kk])
        row0 += len(p)

    lidar_rows(pts, J.pcap, Rb[J.pcap, :, 2], J.pu, J.pring, None, sig["plane"])
    if edge.shape[0]:
        q = np.einsum("pji,pj->pi", Rb[J.ecap], edge @ R.T + t - tb[J.ecap])
        g = np.zeros((len(q), 3))
        g[:, :2] = box_sdf_gradient(q[:, :2] - J.centre, J.half)
        G = np.einsum("pij,pj->pi", Rb[J.ecap], g)
        lidar_rows(edge, J.ecap, G, J.eu, J.ering, None, sig["edge"])
    if corners_l.shape[0]:
        m = corners_l.shape[0]
        p3 = np.repeat(corners_l, 3, axis=0)
        cap3 = np.repeat(J.ccap, 3)
        G = Rb[cap3, :, np.tile(np.arange(3), m)]  # row k of q - corner_b: g = e_k
        if J.corner_W is not None:  # row k of W (q - corner_b): g = W[k]
            G = np.einsum("pij,pj->pi", Rb[cap3], J.corner_W.reshape(-1, 3))
        lidar_rows(
            p3,
            cap3,
            G,
            np.repeat(J.corner_u, 3, axis=0) if J.n_ring else None,
            None,
            J.cap_ring_share,
            sig["corner"],
        )
    if J.n_ring:
        rows.append(row0 + np.arange(J.n_ring))
        cols.append(nb + np.arange(J.n_ring))
        vals.append(np.full(J.n_ring, 1.0 / sig["ring"]))
        row0 += J.n_ring
        if J.ring_mean_sigma_m is not None:
            rows.append(np.full(J.n_ring, row0))
            cols.append(nb + np.arange(J.n_ring))
            vals.append(np.full(J.n_ring, 1.0 / (J.n_ring * J.ring_mean_sigma_m)))
            row0 += 1
    return csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(row0, nb + J.n_ring),
    )


def _joint_rows(J: _Joint) -> tuple[np.ndarray, np.ndarray]:
    """(capture index, depends-on-extrinsic) of every residual row, in _joint_raw order."""
    n = J.Rb0.shape[0]
    nc = J.inner.shape[0]
    caps = [np.repeat(np.arange(n), 2 * nc), J.pcap]
    dep = [np.zeros(2 * nc * n, bool), np.ones(J.pcap.size, bool)]
    if J.edge.shape[0]:
        caps.append(J.ecap)
        dep.append(np.ones(J.ecap.size, bool))
    if J.corners_l.shape[0]:
        caps.append(np.repeat(J.ccap, 3))
        dep.append(np.ones(3 * J.ccap.size, bool))
    if J.n_ring:
        caps.append(np.full(J.n_ring_rows, -1))
        dep.append(np.zeros(J.n_ring_rows, bool))
    return np.concatenate(caps), np.concatenate(dep)


def refine_joint(
    captures: Sequence[CaptureFeatures],
    T_init: np.ndarray,
    camera: CameraModel,
    board: Board,
    settings: SolverSettings | None = None,
    sigmas: dict | None = None,
    rings: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
    ring_prior_m: float = 0.03,
    ring_mean_sigma_m: float | None = None,
    ring_applied_m: dict[int, float] | None = None,
) -> tuple[np.ndarray, dict]:
    """Joint refinement of ``T_cam_lidar`` and every board pose ``T_cam_board``.

    Unknowns: the extrinsic and one board pose per capture (6 + 6 n). Residuals: the image's
    inner corners reprojected through each board pose (px, sigma ``image``), and the LiDAR
    terms (plane, edge, corner) in each board's frame. The image alone fixes a board's
    in-plane position well but its depth and tilt less so (PnP); the LiDAR measures the
    plane directly: refining both together uses each sensor where it is strong. The sigmas
    start from ``sigmas`` (the fixed-plane fit's) and the PnP RMS, and are re-estimated once
    from the residuals (1.4826 MAD; per capture too: ``capture_sigma_terms``). The
    covariance is the extrinsic's 6x6 block of ``(J^T J)^-1 s^2`` (board poses
    marginalised).

    With ``rings`` (per capture: the ring id of every LiDAR board point and of every edge
    point), one range correction per ring is estimated as well: every point, edge point and
    (by the capture's mean) corner moves along its ray by its ring's correction. This is the
    per-laser range offset of multi-beam LiDARs (a few cm each on a VLP-16), which tilts and
    bends the board planes; a Gaussian prior of ``ring_prior_m`` keeps rings seen by few
    boards near 0 (on the total, with ``ring_applied_m``: the corrections the points already
    carry from an earlier pass; ``ring_mean_sigma_m``: a prior on their mean too).

    Returns:
        (T_cam_lidar (4, 4), info) with ``covariance``, ``sigmas``, ``reduced_chi2``,
        ``n_residuals``, ``T_cam_board`` (n, 4, 4) refined board poses, ``loo``: a
        function giving the leave-one-out extrinsics (Gauss-Newton steps, see
        :func:`.uncertainty.marginal_leave_one_out_transforms`), and with ``rings``,
        ``ring_corrections_m`` {ring id: metres to add to that ring's ranges} and
        ``ring_std_m`` {ring id: std}.
    """
    s = settings or SolverSettings()
    T0 = check_transform(T_init, "T_init", tol=1e-4)
    J = _joint_build(captures, T0, board, s)
    n = len(captures)
    if rings is not None:
        if len(rings) != n:
            raise ConfigError(f"refine_joint: {len(rings)} ring arrays for {n} captures")
        _joint_rings(J, captures, rings, s, ring_prior_m)
        J.ring_mean_sigma_m = ring_mean_sigma_m
        if ring_applied_m:
            J.ring_applied = np.array([ring_applied_m.get(int(r), 0.0) for r in J.ring_ids])
    rms = np.array([c.image.reprojection_rms_px for c in captures], dtype=np.float64)
    rms = rms[np.isfinite(rms)]
    sig = {
        "image": max(float(np.median(rms)) if rms.size else 0.5, 0.05),
        "plane": (sigmas or {}).get("plane", s.point_sigma_m),
        "edge": (sigmas or {}).get("edge", s.edge_sigma_m),
        "corner": (sigmas or {}).get("corner", s.corner_sigma_m),
        "ring": ring_prior_m,
    }

    def whiten(raw, sg):
        return np.concatenate([raw[k] / sg[k] for k in JOINT_TERMS if k in raw])

    # --- per-capture sigmas (issue 12 s6; h_dense): each capture's rows of a term weighted
    # by that capture's own scatter (first its PnP RMS), see residuals.capture_sigmas
    nc = J.inner.shape[0]
    row_cap = {"image": np.repeat(np.arange(n), 2 * nc), "plane": J.pcap, "edge": J.ecap}
    row_cap["corner"] = np.repeat(J.ccap, 3)
    rms_i = np.array([c.image.reprojection_rms_px for c in captures], dtype=np.float64)
    per = {"image": np.where(np.isfinite(rms_i), np.maximum(rms_i, 0.05), sig["image"])}
    per = {k: v for k, v in per.items() if k in s.capture_sigma_terms}
    # --- end per-capture sigmas
    x = np.zeros(6 + 6 * n + J.n_ring)
    for _ in range(2):  # solve, re-estimate the sigmas, solve again
        rows = {**sig, **{k: v[row_cap[k]] for k, v in per.items()}}
        x, f, Jw, cost = robust_lm(
            lambda v, sg=rows: whiten(_joint_raw(v, J, camera), sg),
            lambda v, sg=rows: _joint_jac(v, J, camera, sg),
            x,
            s.loss,
            s.f_scale,
        )
        raw = _joint_raw(x, J, camera)
        if s.edge_offset and raw.get("edge", np.zeros(0)).size >= 20:  # (h_dense)
            # ring ends outside the true edges by a common offset (a beam footprint): the
            # median signed edge residual; the edge term then measures from the grown box
            J.half = J.half + float(np.median(raw["edge"]))
            raw = _joint_raw(x, J, camera)
        floors = {
            "image": 0.02,
            "plane": s.sigma_floor_fraction * s.point_sigma_m,
            "edge": s.sigma_floor_fraction * s.edge_sigma_m,
            "corner": s.sigma_floor_fraction * s.corner_sigma_m,
        }
        sig = {
            k: (
                max(1.4826 * float(np.median(np.abs(raw[k]))), floors[k])
                if k in raw and k in floors and raw[k].size >= 6
                else sig[k]
            )
            for k in sig
        }
        per = {  # per-capture sigmas (h_dense)
            k: capture_sigmas(raw[k], c, n, sig[k], floors[k], s.capture_sigma_prior_rows)
            for k, c in row_cap.items()
            if k in s.capture_sigma_terms and k in raw and raw[k].size >= 6
        }
    R, t = pose_from_params(x[:6], T0)
    T = make_transform(R, t)
    m, p = f.size, x.size
    chi2 = float(2 * cost / max(m - p, 1))
    H = (Jw.T @ Jw).toarray()
    try:
        H_inv = np.linalg.inv(H) * chi2
    except np.linalg.LinAlgError:
        H_inv = np.full((p, p), np.inf)
    cov = H_inv[:6, :6]
    Rb, tb = _board_poses(J, x[6 : 6 + 6 * n].reshape(n, 6))
    T_boards = np.stack([make_transform(Rb[i], tb[i]) for i in range(n)])
    w = np.sqrt(loss_weights((f / s.f_scale) ** 2, s.loss))
    caps, _ = _joint_rows(J)

    def loo() -> list[np.ndarray]:
        return marginal_leave_one_out_transforms(T, Jw, f * w, H, caps, n)

    info = {
        "covariance": cov,
        "sigmas": sig,
        "reduced_chi2": chi2,
        "n_residuals": m,
        "T_cam_board": T_boards,
        "loo": loo,
    }
    if J.n_ring:
        std = np.sqrt(np.clip(np.diag(H_inv)[6 + 6 * n :], 0, None))
        info["ring_corrections_m"] = {int(r): float(v) for r, v in zip(J.ring_ids, x[6 + 6 * n :])}
        info["ring_std_m"] = {int(r): float(v) for r, v in zip(J.ring_ids, std)}
    return T, info


def joint_linearisation(captures, T_cam_lidar, camera: CameraModel, board: Board, sigmas, s=None):
    """The joint problem of :func:`refine_joint` (no ring corrections; one common range
    offset column last, no prior row) at ``T_cam_lidar`` and the PnP board poses, whitened
    by ``sigmas`` (image px; plane, edge, corner m), for :mod:`.predicted`: (raw residuals
    per term, sparse Jacobian, capture of every row, R_cam_board (n, 3, 3), t (n, 3))."""
    s = s or SolverSettings()
    J = _joint_build(captures, check_transform(T_cam_lidar, "T_cam_lidar", tol=1e-4), board, s)
    one = [
        (np.zeros(len(c.lidar.points), int), np.zeros(len(c.lidar.edge_points), int))
        for c in captures
    ]
    _joint_rings(J, captures, one, s, 1.0)
    n = len(captures)
    x = np.zeros(6 + 6 * n + J.n_ring)
    raw = _joint_raw(x, J, camera)
    raw.pop("ring", None)
    jac = _joint_jac(x, J, camera, {**sigmas, "ring": 1.0})[: sum(v.size for v in raw.values())]
    return raw, jac, _joint_rows(J)[0], *_board_poses(J, x[6 : 6 + 6 * n].reshape(n, 6))
