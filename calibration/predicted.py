"""Predicted accuracy of the extrinsic for a set of captures, and the verdict built on it.

Each capture carries errors shared by all its rows (the LiDAR's board shifted or tilted
against the camera's: segmentation and edge bias, a range bias, the PnP pose's error beyond
the corners' noise), so its points are not independent. The noise model (:class:`NoiseModel`):

- per term (image px, plane / edge / corner m) independent noise, sigma from the residuals;
- per capture a random relative pose of the LiDAR's board against the camera's, independent
  between captures (``EFFECT_NAMES``: rotation about the board's x, y, z; shift along its x,
  y and along the line of sight, PnP's weak direction and a range error's; about / from the
  board centre), std per component the maximum-likelihood one of the captures' estimated
  offsets given their white-noise variance (floors :class:`PredictionSettings`);
- common terms no number of captures averages away (:mod:`.common_terms`: range offset,
  depth scale, view-angle offset), fitted to the captures' offsets, counted by their
  empirical-Bayes posterior mean's outer product (shrunk most along what the captures cannot
  tell apart) plus a floor each.

The solver weights every row as independent: the predicted covariance is the sandwich
``S^-1 (S + sum_k u_k Q u_k^T + C Sc C^T) S^-1`` (``S`` the extrinsic's information, board
poses marginalised; ``u_k`` how capture k's offset moves the estimate, ``C`` how the common
terms do, ``Sc`` their moment) x ``inflation`` = nu / (nu - 2), nu = 6n - 9. With the
per-ring range corrections estimated (``rings``), each ring's correction is an unknown with
its prior, marginalised (:mod:`.ring_information`), and carries the range offset. The
solver's per-capture image sigmas (its default) are modelled (:func:`image_sigma_ratios`);
per-capture LiDAR sigmas (opt-in) are not. Captures add (:class:`Information`), so a
hypothetical capture is cheap (the planner's ``predict_std(..., extra=[...])``).

Order of the covariance: (rx, ry, rz, tx, ty, tz), rad about the camera axes and m (as
:attr:`.extrinsic.ExtrinsicResult.covariance`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lidarcam.board import Board
from lidarcam.camera import CameraModel
from lidarcam.errors import ConfigError
from lidarcam.geometry import check_transform

from .capture_offsets import EFFECT_NAMES, fit_offsets, offset_columns
from .common_terms import COMMON_NAMES, common_moment
from .features import CaptureFeatures
from .joint import JOINT_TERMS, joint_linearisation
from .residuals import shrunk_sigma
from .ring_information import embed_rings, ring_marginal_covariance, ring_row_shares
from .settings import PredictionSettings, SolverSettings

METHOD = "predicted: noise model from the residuals, per-capture offsets, common terms"
_LIDAR_TERMS = np.array([JOINT_TERMS.index(k) for k in ("plane", "edge", "corner")])


@dataclass(frozen=True)
class PredictedStd:
    """Predicted 1-sigma of the extrinsic.

    Attributes:
        translation_m: (3,) std of tx, ty, tz (m, camera axes).
        rotation_deg: (3,) std of the rotation about the camera's x, y, z (deg).
        covariance: (6, 6) (rx, ry, rz, tx, ty, tz), rad and m.
    """

    translation_m: np.ndarray
    rotation_deg: np.ndarray
    covariance: np.ndarray

    @classmethod
    def from_covariance(cls, cov: np.ndarray) -> PredictedStd:
        std = np.sqrt(np.clip(np.diag(cov), 0, None))
        return cls(std[3:].copy(), np.degrees(std[:3]), np.array(cov, dtype=np.float64))

    def to_dict(self) -> dict:
        return {
            "translation_m": [float(v) for v in self.translation_m],
            "rotation_deg": [float(v) for v in self.rotation_deg],
        }


@dataclass(frozen=True)
class NoiseModel:
    """What :func:`estimate_noise` found (see the module docstring).

    Attributes:
        sigmas: per-row noise per term: "image" px, "plane", "edge", "corner" m.
        effect_std: (6,) std of the per-capture random offset (``EFFECT_NAMES``: rotation about
            the board's x, y, z in rad, shift along its x, y and the line of sight in m).
        common_std: (3,) floor std of the common terms (``COMMON_NAMES``: a LiDAR range
            offset along every ray, m; a depth scale of the camera's boards against the
            LiDAR's, relative; an offset along the board normal of (1 - cos(view angle)) x
            this, m), counted on top of their estimate.
        common: (3, 3) what the captures show of the common terms: m m^T, m their
            estimate shrunk where its noise dominates (:func:`.common_terms.common_moment`),
            or None.
        common_estimate, common_estimate_cov: (3,) that estimate and (3, 3) its covariance.
        sight_ref_var: the sight component's ``effect_std`` is for a capture of this
            image-only variance along the sight line (m^2); a capture's scales with its own
            (:mod:`.capture_offsets`; None: the same for all).
        inflation: variance factor for the small sample the effects were estimated from.
        n_captures: captures it was estimated from.
    """

    sigmas: dict
    effect_std: np.ndarray
    common_std: tuple[float, float, float]
    inflation: float
    n_captures: int
    common: np.ndarray | None = None
    common_estimate: np.ndarray | None = None
    common_estimate_cov: np.ndarray | None = None
    sight_ref_var: float | None = None

    def to_dict(self) -> dict:
        return {
            "sigmas": {k: float(v) for k, v in self.sigmas.items()},
            "capture_offset_std": dict(zip(EFFECT_NAMES, (float(v) for v in self.effect_std))),
            "common_std": dict(zip(COMMON_NAMES, (float(v) for v in self.common_std))),
            "common_estimated_std": None
            if self.common is None
            else dict(zip(COMMON_NAMES, (float(v) for v in np.sqrt(np.diag(self.common))))),
            "sight_reference_var_m2": None if self.sight_ref_var is None else self.sight_ref_var,
            "inflation": float(self.inflation),
            "n_captures": int(self.n_captures),
        }


@dataclass
class _CaptureBlock:
    """One capture's linearised rows, split by parameter group."""

    A_e: np.ndarray  # (m, 6) extrinsic columns
    A_b: np.ndarray  # (m, 6) its board's columns
    G: np.ndarray  # (m, 3) the common terms' columns (``COMMON_NAMES``)
    D: np.ndarray  # (m, 6) the random offset's columns (zero on image rows)
    r: np.ndarray  # (m,) whitened residuals
    term: np.ndarray  # (m,)
    A_r: np.ndarray | None = None  # (m, R) the ring corrections' columns (with rings)
    sight_var: float = float("nan")  # image-only white variance along the line of sight


@dataclass
class _Linear:
    """The joint problem linearised (:func:`.joint.joint_linearisation`): whitened
    Jacobian (extrinsic 6, 6 per board, the range offset last), residuals, capture and term
    of every row, the board poses."""

    jacobian: object
    residuals: np.ndarray
    row_capture: np.ndarray
    row_term: np.ndarray
    R_cam_board: np.ndarray
    t_cam_board: np.ndarray


def _linearise(captures, T, camera, board, sigmas, solver) -> _Linear:
    from scipy.sparse import csr_matrix, diags, hstack

    raw, jac, caps, Rb, tb = joint_linearisation(captures, T, camera, board, sigmas, solver)
    if jac.shape[1] == 6 + 6 * len(captures):  # no LiDAR rows: a zero range column
        jac = hstack([jac, csr_matrix((jac.shape[0], 1))])
    keys = [k for k in JOINT_TERMS if k in raw]
    r = np.concatenate([raw[k] / sigmas[k] for k in keys])
    terms = np.concatenate([np.full(raw[k].size, JOINT_TERMS.index(k)) for k in keys])
    caps = caps[: r.size]
    jac = jac.tocsr()
    if "image" in solver.capture_sigma_terms and "image" in raw:
        # the solver's per-capture image sigmas: each capture's rows weighted by its own
        # scatter (its PnP RMS against the captures' median, shrunk towards the pooled sigma
        # as residuals.capture_sigmas does); a hypothetical capture (the planner's, at the
        # median RMS) keeps the pooled one
        scale = np.ones(r.size)
        rows = np.flatnonzero(terms == JOINT_TERMS.index("image"))
        ratio = image_sigma_ratios(captures, raw["image"].size, solver.capture_sigma_prior_rows)
        scale[rows] = 1.0 / ratio[caps[rows]]
        r = r * scale
        jac = (diags(scale) @ jac).tocsr()
    return _Linear(jac, r, caps, terms, Rb, tb)


def image_sigma_ratios(captures, n_image_rows: int, prior_rows: float) -> np.ndarray:
    """(n,) each capture's image sigma over the pooled one, as the solver weights them with
    per-capture image sigmas (``SolverSettings.capture_sigma_terms``): its PnP RMS (at least
    0.05 px) over the captures' median, shrunk towards 1 as :func:`.residuals.capture_sigmas`
    shrinks (``prior_rows``); 1 for a capture without a finite RMS."""
    rms = np.array([c.image.reprojection_rms_px for c in captures], dtype=np.float64)
    ok = np.isfinite(rms)
    if not ok.any():
        return np.ones(len(captures))
    rel = np.where(ok, np.maximum(rms, 0.05), np.nan) / max(float(np.median(rms[ok])), 0.05)
    rel = np.where(ok, rel, 1.0)
    return shrunk_sigma(rel, n_image_rows / max(len(captures), 1), 1.0, prior_rows)


def _blocks(lin: _Linear, board: Board, ring_cols=None) -> list[_CaptureBlock]:
    """Per capture its rows split by parameter group; ``ring_cols`` (:func:`_ring_rows`):
    the ring columns too."""
    Jw = lin.jacobian
    n = lin.R_cam_board.shape[0]
    centre_b = board.outer_corner_points().mean(axis=0)
    out = []
    for k in range(n):
        rows = np.flatnonzero(lin.row_capture == k)
        A = Jw[rows].toarray()
        A_b = A[:, 6 + 6 * k : 12 + 6 * k]
        lidar = np.isin(lin.row_term[rows], _LIDAR_TERMS)
        R, t = lin.R_cam_board[k], lin.t_cam_board[k]
        D, a_s, a_v, sight_var = offset_columns(A_b, lidar, R, t, centre_b)
        G = np.column_stack([A[:, -1], a_s, a_v])
        blk = _CaptureBlock(A[:, :6], A_b, G, D, lin.residuals[rows], lin.row_term[rows])
        blk.sight_var = sight_var
        if ring_cols is not None:  # the range column, split by ring (corners: by share)
            blk.A_r = A[:, -1:] * ring_cols[k]
        out.append(blk)
    return out


@dataclass
class Information:
    """Additive per-capture terms of the predicted covariance (see the module docstring).

    Over the extrinsic's 6 parameters, then (with rings) one per ring of ``ring_ids``."""

    S: np.ndarray  # (6 + R, 6 + R) information, board poses marginalised
    UQU: np.ndarray  # (6 + R, 6 + R) sum_k u_k Q u_k^T
    C: np.ndarray  # (6 + R, 3) sum_k C_k: how the common terms move the estimate
    n: int
    ring_ids: tuple = ()  # (R,) the rings' ids (none: no ring unknowns)
    ring_prior_m: float = 0.03  # the corrections' Gaussian prior (sigma, m)
    ring_mean_sigma_m: float | None = None  # a prior on their mean too

    def __add__(self, other: Information) -> Information:
        if self.ring_ids == other.ring_ids:
            a, b = self, other
        else:
            ids = tuple(sorted(set(self.ring_ids) | set(other.ring_ids)))
            a, b = (
                Information(
                    *embed_rings(i.S, i.UQU, i.C, i.ring_ids, ids),
                    i.n,
                    ids,
                    i.ring_prior_m,
                    i.ring_mean_sigma_m,
                )
                for i in (self, other)
            )
        ring = self if self.ring_ids else other
        return Information(
            a.S + b.S,
            a.UQU + b.UQU,
            a.C + b.C,
            a.n + b.n,
            a.ring_ids,
            ring.ring_prior_m,
            ring.ring_mean_sigma_m,
        )

    def covariance(self, noise: NoiseModel) -> np.ndarray:
        """(6, 6) predicted covariance of the extrinsic under ``noise`` (with rings: the
        rings' priors added, the rings marginalised)."""
        # (with rings: C's ring rows let the corrections take up a common range offset)
        extra = self.UQU + (self.C * np.asarray(noise.common_std) ** 2) @ self.C.T
        if noise.common is not None:  # the common terms as estimated (jointly: correlated)
            extra = extra + self.C @ noise.common @ self.C.T
        if self.ring_ids:  # the rings' priors added, the rings marginalised
            cov = ring_marginal_covariance(self.S, extra, self.ring_prior_m, self.ring_mean_sigma_m)
            return (cov + cov.T) / 2 * noise.inflation
        w, V = np.linalg.eigh((self.S + self.S.T) / 2)
        w = np.maximum(w, max(float(w.max()), 1.0) * 1e-14)
        S_inv = (V / w) @ V.T
        # S^-1 (S + extra) S^-1, written so that a direction no capture constrains keeps
        # its (huge) S^-1
        cov = (S_inv + S_inv @ extra @ S_inv) * noise.inflation
        return (cov + cov.T) / 2


def _information(
    blocks: Sequence[_CaptureBlock], noise: NoiseModel, ring_ids: tuple = (), **prior
) -> Information:
    """The additive terms of ``blocks``; with ``ring_ids``, over the extrinsic and the rings
    (the blocks' ``A_r``), ``prior``: ``ring_prior_m``, ``ring_mean_sigma_m``."""
    p = 6 + len(ring_ids)
    S, UQU, C = np.zeros((p, p)), np.zeros((p, p)), np.zeros((p, len(COMMON_NAMES)))
    for b in blocks:
        A_e = b.A_e if not ring_ids else np.hstack([b.A_e, b.A_r])
        H_bb = b.A_b.T @ b.A_b
        H_eb = A_e.T @ b.A_b
        K = np.linalg.solve(H_bb + 1e-12 * np.eye(6), H_eb.T).T  # H_eb H_bb^-1
        S += A_e.T @ A_e - K @ H_eb.T
        u = A_e.T @ b.D - K @ (b.A_b.T @ b.D)
        UQU += (u * _offset_variance(noise, b.sight_var)) @ u.T
        C += A_e.T @ b.G - K @ (b.A_b.T @ b.G)
    return Information(S, UQU, C, len(blocks), tuple(int(r) for r in ring_ids), **prior)


def capture_information(
    captures: Sequence[CaptureFeatures],
    T_cam_lidar: np.ndarray,
    camera: CameraModel,
    board: Board,
    noise: NoiseModel,
    settings: PredictionSettings | None = None,
    rings: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
    ring_prior_m: float = 0.03,
    ring_mean_sigma_m: float | None = None,
) -> Information:
    """The additive terms of ``captures`` (linearised at ``T_cam_lidar`` and their PnP board
    poses, whitened by ``noise.sigmas``); sum them with ``+`` and call ``.covariance``.

    With ``rings`` (per capture: the ring id of every LiDAR board point and of every edge
    point, :func:`.ring_corrections.board_rings`), the per-ring range corrections are
    unknowns too, with the Gaussian prior ``ring_prior_m`` (sigma, m; ``ring_mean_sigma_m``:
    on their mean too), as :func:`.joint.refine_joint` estimates them."""
    if not captures:
        return Information(np.zeros((6, 6)), np.zeros((6, 6)), np.zeros((6, 3)), 0)
    s = settings or PredictionSettings()
    if rings is not None and (len(rings) != len(captures) or not ring_prior_m > 0):
        raise ConfigError(
            f"capture_information: {len(rings)} ring arrays for {len(captures)} captures "
            f"(expected one each) and ring_prior_m {ring_prior_m} (expected > 0)"
        )
    lin = _linearise(captures, T_cam_lidar, camera, board, noise.sigmas, s.solver)
    mp = s.solver.max_points_per_capture
    ids, cols = np.zeros(0), None
    if rings is not None:
        ids, cols = ring_row_shares(lin.row_capture, lin.row_term, captures, rings, mp)
    if ids.size == 0:  # no ring unknowns: the extrinsic's 6 only
        return _information(_blocks(lin, board), noise)
    prior = {"ring_prior_m": float(ring_prior_m), "ring_mean_sigma_m": ring_mean_sigma_m}
    return _information(_blocks(lin, board, cols), noise, tuple(ids), **prior)


def _offset_variance(noise: NoiseModel, sight_var: float) -> np.ndarray:
    """(6,) a capture's offset variances: the sight component's scaled by the capture's
    image-only variance along the sight line over the captures' median."""
    q = np.asarray(noise.effect_std, dtype=np.float64) ** 2
    ref = noise.sight_ref_var
    if ref is not None and np.isfinite(sight_var) and sight_var > 0:
        q = np.r_[q[:5], q[5] * sight_var / ref]
    return q


def _default_sigmas(captures, solver: SolverSettings, sigmas: dict | None) -> dict:
    rms = np.array([c.image.reprojection_rms_px for c in captures], dtype=np.float64)
    rms = rms[np.isfinite(rms)]
    base = {
        "image": max(float(np.median(rms)) if rms.size else 0.5, 0.05),
        "plane": solver.point_sigma_m,
        "edge": solver.edge_sigma_m,
        "corner": solver.corner_sigma_m,
    }
    base.update({k: v for k, v in (sigmas or {}).items() if k in base})
    return base


def estimate_noise(
    captures: Sequence[CaptureFeatures],
    T_cam_lidar: np.ndarray,
    camera: CameraModel,
    board: Board,
    settings: PredictionSettings | None = None,
    sigmas: dict | None = None,
) -> NoiseModel:
    """The noise model of a fit (``T_cam_lidar``: its extrinsic) from its captures' residuals.

    Per capture, the board pose and the random offset are fitted to its rows (linearised at
    the PnP pose); the per-term sigmas are 1.4826 MAD of what is left, corrected for the
    rows' leverage (twice, starting from ``sigmas``: the fit's, else the solver's defaults).
    The common terms (``COMMON_NAMES``) are fitted to the captures' offsets
    (generalised least squares, with the extrinsic's 6), and each offset component's std is
    the maximum-likelihood one of what is left (x 6n / (6n - 9): the fitted terms), not below
    the settings' floors; the common terms count by their estimate shrunk towards 0 where
    its noise dominates (:func:`.common_terms.common_moment`) plus the floors.
    """
    s = settings or PredictionSettings()
    T = check_transform(T_cam_lidar, "T_cam_lidar", tol=1e-4)
    if len(captures) < 1:
        raise ConfigError("estimate_noise: no captures")
    sig = _default_sigmas(captures, s.solver, sigmas)
    floors = {
        "image": 0.02,
        "plane": s.solver.sigma_floor_fraction * s.solver.point_sigma_m,
        "edge": s.solver.sigma_floor_fraction * s.solver.edge_sigma_m,
        "corner": s.solver.sigma_floor_fraction * s.solver.corner_sigma_m,
    }
    blocks, fits = _local_fits(captures, T, camera, board, sig, s)
    for _ in range(2):
        res = np.concatenate([f[2] for f in fits])
        lev = np.concatenate([f[3] for f in fits])
        term = np.concatenate([b.term for b in blocks])
        new = dict(sig)
        for name in sig:
            m = term == JOINT_TERMS.index(name)
            dof = float(np.clip(1 - lev[m], 0, 1).sum())
            if m.sum() >= 6 and dof >= 3:  # MAD, corrected for what the fit absorbed
                mad = 1.4826 * float(np.median(np.abs(res[m]))) * np.sqrt(m.sum() / dof)
                new[name] = max(mad * sig[name], floors[name])
        sig = new
        blocks, fits = _local_fits(captures, T, camera, board, sig, s)
    offsets, (g, cov_g), ref = fit_offsets(blocks, fits)
    n = len(blocks)
    floor = np.array(
        [np.radians(s.capture_tilt_floor_deg)] * 3 + [s.capture_shift_floor_m] * 3, dtype=float
    )
    effect = np.sqrt(np.maximum(offsets, floor**2))
    # small sample: the offsets' variances are estimated from 6n numbers less the fitted
    # extrinsic and common terms: E[nu / chi2_nu] = nu / (nu - 2)
    nu = 6 * n - 6 - len(COMMON_NAMES)
    inflation = nu / (nu - 2) if nu > 4 else 3.0
    floors = (s.range_offset_std_m, s.scale_floor, s.view_offset_floor_m)
    common = common_moment(g, cov_g)
    return NoiseModel(sig, effect, floors, float(inflation), n, common, g, cov_g, ref)


def _local_fits(captures, T, camera, board, sig, s: PredictionSettings):
    """Per capture, its board pose and random offset fitted to its rows (whitened by
    ``sig``): (blocks, [(parameters (12,), their covariance, residuals, leverages)])."""
    blocks = _blocks(_linearise(captures, T, camera, board, sig, s.solver), board)
    fits = []
    for b in blocks:
        L = np.hstack([b.A_b, b.D])
        w, V = np.linalg.eigh(L.T @ L)
        cov = (V / np.maximum(w, 1e-12 * max(float(w.max()), 1e-30))) @ V.T
        theta = -cov @ (L.T @ b.r)
        leverage = np.einsum("ij,jk,ik->i", L, cov, L)  # rows' share of the fit
        fits.append((theta, cov, b.r + L @ theta, leverage))
    return blocks, fits


def predict_std(
    captures: Sequence[CaptureFeatures],
    T_cam_lidar: np.ndarray,
    camera: CameraModel,
    board: Board,
    settings: PredictionSettings | None = None,
    noise: NoiseModel | None = None,
    extra: Sequence[CaptureFeatures] = (),
    rings: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
    ring_prior_m: float = 0.03,
    ring_mean_sigma_m: float | None = None,
) -> PredictedStd:
    """Predicted 1-sigma of ``T_cam_lidar`` fitted to ``captures`` (+ ``extra``).

    Args:
        captures: the captures of the fit (>= 1; >= 3 for a full constraint).
        T_cam_lidar: (4, 4) the fit's extrinsic (the linearisation point).
        noise: the noise model (default: :func:`estimate_noise` of ``captures``); pass it to
            evaluate many ``extra`` sets cheaply (the terms of ``captures`` are cached for the
            last few (captures, T, noise) seen).
        extra: hypothetical captures (features as they would be measured at ``T_cam_lidar``,
            zero residual): they add information under ``noise``.
        rings: per capture of ``captures`` (ring of every board point, of every edge point):
            the per-ring range corrections were estimated; their uncertainty (prior
            ``ring_prior_m``, ``ring_mean_sigma_m``) is included (:func:`capture_information`).
    """
    s = settings or PredictionSettings()
    if not captures and not extra:
        raise ConfigError("predict_std: no captures")
    nm = noise if noise is not None else estimate_noise(captures, T_cam_lidar, camera, board, s)
    key = (tuple(id(c) for c in captures), np.asarray(T_cam_lidar).tobytes(), id(nm), id(camera))
    key += (id(rings), ring_prior_m, ring_mean_sigma_m)
    hit = _CACHE.get(key)
    if hit is None:  # the entry holds the objects, so their ids stay theirs
        ring_args = (rings, ring_prior_m, ring_mean_sigma_m)
        hit = (
            list(captures),
            nm,
            camera,
            capture_information(captures, T_cam_lidar, camera, board, nm, s, *ring_args),
            rings,
        )
        _CACHE[key] = hit
        while len(_CACHE) > 4:
            _CACHE.pop(next(iter(_CACHE)))
    base = hit[3]
    info = base + capture_information(extra, T_cam_lidar, camera, board, nm, s) if extra else base
    return PredictedStd.from_covariance(info.covariance(nm))


_CACHE: dict = {}
