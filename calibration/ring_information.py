"""The per-ring range corrections' share of the predicted accuracy (:mod:`.predicted`).

When the LiDAR's per-ring range corrections were estimated (:mod:`.ring_corrections`), each
ring's correction is one more unknown of the joint problem: every board point and edge
point moves along its ray by its ring's correction, the corners by the capture's mean (as
:mod:`.joint` does), with a Gaussian prior (``ring_prior_m``). Here: which rows carry which
ring (:func:`ring_row_shares`), the additive terms over a larger ring set
(:func:`embed_rings`) and the extrinsic's covariance with the rings marginalised
(:func:`ring_marginal_covariance`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .joint import JOINT_TERMS
from .residuals import subsample


def ring_row_shares(
    row_capture: np.ndarray, row_term: np.ndarray, captures, rings, max_points: int
) -> tuple[np.ndarray, list[np.ndarray]]:
    """(ring ids (R,), per capture (m_k, R) the share of each of its rows' range column that
    is each ring's: 1 on a point's / edge point's own ring, the capture's point share on its
    corner rows, 0 on image rows).

    Args:
        row_capture, row_term: capture and ``JOINT_TERMS`` index of every row of
            :func:`.joint.joint_linearisation` (points subsampled to ``max_points``).
        rings: per capture (ring of every board point (K,), ring of every edge point (E,)),
            as :func:`.ring_corrections.board_rings`; rows whose count does not match get none.
    """
    plane, edge, corner = (JOINT_TERMS.index(k) for k in ("plane", "edge", "corner"))
    per = []
    for c, (pr, er) in zip(captures, rings):
        pr = np.asarray(pr).astype(int).ravel()
        if len(c.lidar.points) and pr.size == len(c.lidar.points):
            pr = pr[subsample(pr.size, max_points)]
        per.append((pr, np.asarray(er).astype(int).ravel()))
    ids = np.unique(np.concatenate([np.r_[p, e] for p, e in per] + [np.zeros(0, int)]))
    ids = ids[ids >= 0]
    col = {int(r): j for j, r in enumerate(ids)}
    out = []
    for k, (pr, er) in enumerate(per):
        term = row_term[row_capture[: row_term.size] == k]
        W = np.zeros((term.size, ids.size))
        for t_id, rr in ((plane, pr), (edge, er)):
            m = np.flatnonzero(term == t_id)
            if m.size and m.size == rr.size:
                j = np.array([col.get(int(v), -1) for v in rr], dtype=int)
                W[m[j >= 0], j[j >= 0]] = 1.0
        pc = np.array([col.get(int(v), -1) for v in pr], dtype=int)
        pc = pc[pc >= 0]
        if pc.size:
            W[term == corner] = np.bincount(pc, minlength=ids.size) / pc.size
        out.append(W)
    return ids, out


def embed_rings(S, UQU, C, own: Sequence[int], ids: Sequence[int]):
    """(S, UQU, C) over the extrinsic and the rings ``own`` re-laid over ``ids`` (a superset
    of ``own``), zeros for the rings they lack."""
    ids = list(ids)
    where = list(range(6)) + [6 + ids.index(r) for r in own]
    p = 6 + len(ids)
    S2, UQU2, C2 = np.zeros((p, p)), np.zeros((p, p)), np.zeros((p, C.shape[1]))
    S2[np.ix_(where, where)] = S
    UQU2[np.ix_(where, where)] = UQU
    C2[where] = C
    return S2, UQU2, C2


def ring_marginal_covariance(
    S: np.ndarray,
    extra: np.ndarray,
    ring_prior_m: float,
    ring_mean_sigma_m: float | None = None,
) -> np.ndarray:
    """(6, 6) the extrinsic's block of H^-1 + H^-1 ``extra`` H^-1, H = ``S`` (information
    over the extrinsic's 6 and R rings) plus the rings' priors: the sandwich of the joint
    estimator with the true corrections drawn from their prior, rings marginalised."""
    R = S.shape[0] - 6
    H = (S + S.T) / 2
    H[6:, 6:] += np.eye(R) / ring_prior_m**2
    if ring_mean_sigma_m is not None:
        H[6:, 6:] += 1.0 / (R * ring_mean_sigma_m) ** 2
    w, V = np.linalg.eigh(H)
    w = np.maximum(w, max(float(w.max()), 1.0) * 1e-14)
    H_inv = (V / w) @ V.T
    return (H_inv + H_inv @ extra @ H_inv)[:6, :6]
