"""The per-capture random offset of the predicted accuracy's noise model (:mod:`.predicted`):
how it enters a capture's rows, and how large it is.

A capture's LiDAR board sits off the camera's by a small rigid motion shared by all its rows
(``EFFECT_NAMES``, board frame, about the board centre): rotation about the board's x, y, z
and a shift along its x, y and along the line of sight. The last is PnP's weak direction (a
board slightly nearer looks slightly larger) and a range error's, and its size grows with
the camera's own uncertainty there: on simulated captures the camera's depth error along
the sight line is ~2.5e-4 x distance^2 at every distance, as PnP's white-noise std is. So
its variance is modelled as proportional to the capture's image-only white variance along
the sight line (:func:`offset_columns` ``sight_var``), the factor estimated from the
captures (:func:`ml_variance` with weights); the other components have one variance each.
"""

from __future__ import annotations

import numpy as np

from .common_terms import COMMON_NAMES

EFFECT_NAMES = ("tilt_x_rad", "tilt_y_rad", "spin_rad", "shift_x_m", "shift_y_m", "sight_m")


def effect_map(R_cam_board: np.ndarray, t_cam_board: np.ndarray, centre_b: np.ndarray):
    """(6, 6) board-pose parameters (rotation about the board origin in camera axes,
    translation in the camera frame) of a relative offset given in the board frame about the
    board centre ``centre_b`` (3,): rotation w_b, shift s_b."""
    M = np.zeros((6, 6))
    M[:3, :3] = R_cam_board
    c = R_cam_board @ centre_b  # board centre from its origin, camera axes
    # a point X moves by w x (X - t - c) + R s = w x (X - t) + (c x w + R s)
    cx = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
    M[3:, :3] = cx @ R_cam_board
    M[3:, 3:] = R_cam_board
    return M


def offset_columns(A_b, lidar, R_cam_board, t_cam_board, centre_b):
    """A capture's columns of its random offset and of two common terms, from its board-pose
    columns ``A_b`` (m, 6) (whitened rows; ``lidar`` (m,) bool: the LiDAR rows):
    (D (m, 6) the offset's (``EFFECT_NAMES``; 0 on image rows), a_s (m,) a depth scale's
    (the camera's board at 1 + s its distance), a_v (m,) an offset along the normal of
    (1 - cos(view angle)) metres, sight_var: the image rows' white variance of the board
    centre along the line of sight, m^2 (nan without image rows))."""
    M = effect_map(R_cam_board, t_cam_board, centre_b)
    E = A_b @ M
    centre = t_cam_board + R_cam_board @ centre_b
    sight = centre / max(float(np.linalg.norm(centre)), 1e-9)
    a_v = E[:, 5] * (1.0 - abs(float(R_cam_board[:, 2] @ sight))) * lidar
    E[:, 5] = A_b[:, 3:] @ sight
    image = E[~lidar]
    sight_var = float("nan")
    if image.shape[0] >= 6:
        w, V = np.linalg.eigh(image.T @ image)
        if w.min() > 1e-12 * max(float(w.max()), 1e-30):
            sight_var = float((V[5] ** 2 / w) @ np.ones(6))
    return E * lidar[:, None], (A_b[:, 3:] @ -centre) * lidar, a_v, sight_var


def ml_variance(est: np.ndarray, var: np.ndarray, weight: np.ndarray | None = None) -> float:
    """Maximum-likelihood s^2 >= 0 of est_k ~ N(0, s^2 weight_k + var_k) (weight: 1)."""
    w = np.ones_like(est) if weight is None else np.asarray(weight, dtype=np.float64)
    ok = np.isfinite(est) & np.isfinite(var) & (var > 0) & np.isfinite(w) & (w > 0)
    est, var, w = est[ok], var[ok], w[ok]
    if est.size == 0:
        return 0.0
    scale = max(float(np.sqrt(np.median((est**2 + var) / w))), 1e-12)
    grid = np.r_[0.0, scale**2 * np.logspace(-6, 2, 161)]
    tot = var[None, :] + grid[:, None] * w[None, :]
    ll = -0.5 * (np.log(tot) + est[None, :] ** 2 / tot).sum(axis=1)
    return float(grid[int(np.argmax(ll))])


def fit_offsets(blocks, fits):
    """The offsets' variance per component and the common terms, from the captures' local
    fits (:func:`.predicted.estimate_noise`): ``blocks`` (per capture its rows' ``A_e``,
    ``A_b``, ``G``, ``D`` and ``sight_var``), ``fits`` (per capture its board pose and offset
    (12,) and their covariance).

    A generalised least-squares fit of the common terms (``COMMON_NAMES``, with the
    extrinsic's 6) to the captures' estimated offsets, alternated with the maximum-likelihood
    variance (:func:`ml_variance`) of what is left (x 6n / (6n - 9): the fitted terms).

    Returns (Q (6,) the offsets' variance per component (``EFFECT_NAMES``; the sight one for
    a capture of the reference sight variance), (g (3,) the common terms' estimate, cov_g
    (3, 3) its covariance, the extrinsic marginalised), the reference sight variance or
    None)."""
    n = len(blocks)
    est = np.array([theta[6:] for theta, *_ in fits])
    var = np.array([np.diag(cov)[6:] for _, cov, *_ in fits])
    F, info = [], []
    for b, (_, cov, *_) in zip(blocks, fits):
        L = np.hstack([b.A_b, b.D])
        A_g = np.column_stack([b.A_e, b.G])
        F.append((cov @ (L.T @ A_g))[6:])  # how the offsets respond to the common terms
        H = L.T @ L
        Hbb = H[:6, :6] + 1e-12 * np.eye(6)
        info.append(H[6:, 6:] - H[6:, :6] @ np.linalg.solve(Hbb, H[:6, 6:]))
    sv = np.array([b.sight_var for b in blocks])
    ok = np.isfinite(sv) & (sv > 0)
    ref = float(np.median(sv[ok])) if ok.any() else None
    wt = np.ones((n, 6))  # per capture the weight of each component's variance
    if ref is not None:
        wt[ok, 5] = sv[ok] / ref
    Q = np.zeros(6)
    p = 6 + len(COMMON_NAMES)
    for _ in range(3):
        W = [I @ np.linalg.inv(np.eye(6) + np.diag(Q * w) @ I) for I, w in zip(info, wt)]
        M = sum(f.T @ w @ f for f, w in zip(F, W))
        g = -np.linalg.lstsq(M, sum(f.T @ w @ e for f, w, e in zip(F, W, est)), rcond=1e-10)[0]
        left = est + np.array([f @ g for f in F])
        dof = 6 * n / max(6 * n - p, 1)  # the fitted common terms and extrinsic
        Q = np.array([ml_variance(left[:, j], var[:, j], wt[:, j]) for j in range(6)]) * dof
    return Q, (g[6:], np.linalg.pinv(M, rcond=1e-10)[6:, 6:]), ref
