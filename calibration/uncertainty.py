"""Uncertainty of the extrinsic: leave-one-out refits, the errors of each capture under the
fit without it, and the jackknife covariance over those refits.

Two leave-one-out refits, both warm-started at the full solution and both Gauss-Newton on
the robust-weighted, whitened problem with one capture's rows removed (the Jacobian of the
full fit reused; exact for a linear problem, and the fit is nearly linear this close to its
optimum):

- :func:`leave_one_out_transforms`: the fixed-plane fit (6 parameters, :mod:`.residuals`);
- :func:`marginal_leave_one_out_transforms`: a fit of the extrinsic with per-capture
  parameters (the joint refinement's board poses), the left-out capture's own parameters
  dropped with its rows.

:func:`extrinsic_uncertainty` is what a calibration run reports: the leave-one-out
extrinsics and errors of the used captures and the covariance (jackknife over the refits
when there are >= 4, else the fit's statistical one).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from lidarcam.board import Board
from lidarcam.camera import CameraModel
from lidarcam.errors import ConfigError
from lidarcam.geometry import make_transform

from .capture_errors import CaptureError, capture_error
from .features import CaptureFeatures
from .residuals import (
    build_problem,
    initial_sigmas,
    loss_weights,
    pose_from_params,
    raw_residuals,
    residual_captures,
    whiten,
    whitened_jacobian,
)
from .settings import SolverSettings

STATISTICAL = "statistical (Jacobian of the fit)"
MIN_LEAVE_ONE_OUT = 4  # leaving one out of fewer would leave < 3 boards


def leave_one_out_transforms(
    captures: Sequence[CaptureFeatures],
    T_cam_lidar: np.ndarray,
    camera: CameraModel,
    board: Board,
    settings: SolverSettings | None = None,
    sigmas: dict | None = None,
    steps: int = 2,
) -> list[np.ndarray]:
    """``T_cam_lidar`` (4, 4) of the fixed-plane fit refitted without each capture in turn
    (list of (4, 4), aligned with ``captures``).

    Warm-started from the full solution: ``steps`` Gauss-Newton steps on the robust-
    weighted, whitened problem with capture i's rows removed, the Jacobian of the full fit
    reused; ``sigmas``: the full fit's residual sigmas (default: the settings').
    """
    s = settings or SolverSettings()
    sig = sigmas or initial_sigmas(s)
    prob = build_problem(captures, T_cam_lidar, board, camera, s)
    raw, r0, J = whitened_jacobian(T_cam_lidar, prob, camera, s, sig)
    w = np.sqrt(loss_weights((r0 / s.f_scale) ** 2, s.loss))
    Jw, rw, rows = J * w[:, None], r0 * w, residual_captures(prob, raw)
    H = Jw.T @ Jw
    g = Jw.T @ rw
    out = []
    for k in range(len(captures)):
        m = rows == k
        Hk = H - Jw[m].T @ Jw[m]
        gk = g - Jw[m].T @ rw[m]
        T = T_cam_lidar
        for step in range(steps):
            try:
                dx = -np.linalg.solve(Hk, gk)
            except np.linalg.LinAlgError:
                break
            R, t = pose_from_params(dx, T)
            T = make_transform(R, t)
            if step + 1 < steps:  # re-linearise this capture's removal at the new point
                r = whiten(raw_residuals(np.zeros(6), T, prob, camera, s), sig)
                wk = np.sqrt(loss_weights((r / s.f_scale) ** 2, s.loss))
                keep = ~m
                # Jacobian kept from the full fit; only the residuals are updated
                gk = Jw[keep].T @ (r * wk)[keep]
        out.append(T)
    return out


def marginal_leave_one_out_transforms(
    T_cam_lidar: np.ndarray,
    Jw,
    rw: np.ndarray,
    H: np.ndarray,
    row_capture: np.ndarray,
    n_captures: int,
) -> list[np.ndarray]:
    """Leave-one-out extrinsics of a fit with 6 per-capture parameters (one Gauss-Newton
    step each, list of (4, 4) per capture).

    Args:
        T_cam_lidar: (4, 4) the full fit's extrinsic (parameters 0..5 perturb it as in
            :func:`.residuals.pose_from_params`); capture k's own parameters are
            ``6 + 6k .. 12 + 6k``.
        Jw: (m, p) the loss-weighted, whitened Jacobian at the solution (sparse or dense).
        rw: (m,) the loss-weighted residuals; H: (p, p) ``Jw^T Jw`` (dense).
        row_capture: (m,) capture index of every row (-1: rows of no capture).
    """
    out = []
    p = H.shape[0]
    g = Jw.T @ rw
    for k in range(n_captures):
        rows = row_capture == k
        keep = np.ones(p, bool)
        keep[6 + 6 * k : 12 + 6 * k] = False
        Jk = Jw[rows].toarray()[:, keep] if hasattr(Jw, "toarray") else Jw[rows][:, keep]
        Hk = H[np.ix_(keep, keep)] - Jk.T @ Jk
        gk = g[keep] - Jk.T @ rw[rows]
        try:
            dx = -np.linalg.solve(Hk, gk)
        except np.linalg.LinAlgError:
            out.append(T_cam_lidar)
            continue
        Rk, tk = pose_from_params(dx[:6], T_cam_lidar)
        out.append(make_transform(Rk, tk))
    return out


def jackknife_covariance(T_cam_lidar: np.ndarray, transforms: Sequence[np.ndarray]) -> np.ndarray:
    """(6, 6) jackknife covariance of ``T_cam_lidar`` from its n leave-one-out refits:
    ``(n - 1) / n * sum (x_i - mean)(x_i - mean)^T`` with x_i the refit as a perturbation of
    ``T_cam_lidar`` (rotation vector of R_i R^T about the camera axes, rad; t_i - t, m), in
    the order of :attr:`.extrinsic.ExtrinsicResult.covariance`. Unlike the Jacobian's, it
    includes how much the captures disagree with one another (not what they share: the
    intrinsics, the LiDAR's common range offset)."""
    n = len(transforms)
    if n < 2:
        raise ConfigError(f"jackknife: needs >= 2 leave-one-out fits, got {n}")
    R = T_cam_lidar[:3, :3]
    x = np.array(
        [
            np.r_[
                Rotation.from_matrix(Ti[:3, :3] @ R.T).as_rotvec(), Ti[:3, 3] - T_cam_lidar[:3, 3]
            ]
            for Ti in transforms
        ]
    )
    d = x - x.mean(axis=0)
    return (n - 1) / n * d.T @ d


def leave_one_out_fits(
    captures: Sequence[CaptureFeatures],
    used: Sequence[int],
    T_cam_lidar: np.ndarray,
    camera: CameraModel,
    board: Board,
    settings: SolverSettings | None = None,
    sigmas: dict | None = None,
    refits: Callable[[], list[np.ndarray]] | None = None,
) -> dict[int, np.ndarray]:
    """{capture index: (4, 4) extrinsic fitted without it} for the used captures; empty when
    fewer than 4 are used (leaving one out would leave fewer than 3 boards).

    Args:
        captures: every capture; used: indices (into ``captures``) of the full fit's.
        refits: the fit's own leave-one-out (e.g. the joint refinement's ``loo``: extrinsics
            aligned with ``used``); default: :func:`leave_one_out_transforms` of the used
            captures with ``sigmas``.
    """
    if len(used) < MIN_LEAVE_ONE_OUT:
        return {}
    if refits is not None:
        transforms = refits()
    else:
        fitted = [captures[j] for j in used]
        transforms = leave_one_out_transforms(fitted, T_cam_lidar, camera, board, settings, sigmas)
    return dict(zip(used, transforms))


def leave_one_out_errors(
    captures: Sequence[CaptureFeatures], fits: dict[int, np.ndarray], camera: CameraModel
) -> dict[int, CaptureError]:
    """{capture index: its errors under the extrinsic fitted without it} (``fits`` from
    :func:`leave_one_out_fits`)."""
    return {
        i: capture_error(T, captures[i].image, captures[i].lidar, camera) for i, T in fits.items()
    }


def leave_one_out(
    captures: Sequence[CaptureFeatures],
    used: Sequence[int],
    T_cam_lidar: np.ndarray,
    camera: CameraModel,
    board: Board,
    settings: SolverSettings | None = None,
    sigmas: dict | None = None,
    refits: Callable[[], list[np.ndarray]] | None = None,
) -> dict[int, CaptureError]:
    """Errors of each used capture under an extrinsic fitted without it (see
    :func:`leave_one_out_fits` for the arguments): {capture index: CaptureError}."""
    fits = leave_one_out_fits(captures, used, T_cam_lidar, camera, board, settings, sigmas, refits)
    return leave_one_out_errors(captures, fits, camera)


@dataclass(frozen=True)
class Uncertainty:
    """What a calibration run reports of the extrinsic's uncertainty.

    Attributes:
        covariance: (6, 6) (rx, ry, rz, tx, ty, tz; rad, m): the jackknife's over the
            leave-one-out fits when there are >= 4, else ``statistical``.
        method: which one, as the report says it.
        statistical: (6, 6) the fit's own (Jacobian) covariance.
        loo_transforms: {capture index: (4, 4) extrinsic fitted without it}.
        loo_errors: {capture index: CaptureError under that extrinsic}.
    """

    covariance: np.ndarray
    method: str
    statistical: np.ndarray
    loo_transforms: dict[int, np.ndarray] = field(default_factory=dict)
    loo_errors: dict[int, CaptureError] = field(default_factory=dict)


def extrinsic_uncertainty(
    captures: Sequence[CaptureFeatures],
    used: Sequence[int],
    T_cam_lidar: np.ndarray,
    covariance: np.ndarray,
    camera: CameraModel,
    board: Board,
    settings: SolverSettings | None = None,
    sigmas: dict | None = None,
    refits: Callable[[], list[np.ndarray]] | None = None,
    leave_one_out: bool = True,
) -> Uncertainty:
    """Leave-one-out fits and errors of the used captures (when ``leave_one_out``) and the
    covariance to report: the jackknife's (:func:`jackknife_covariance`) over >= 4 refits,
    else the fit's statistical ``covariance`` (6, 6). Arguments as :func:`leave_one_out_fits`.
    """
    fits: dict[int, np.ndarray] = {}
    if leave_one_out:
        fits = leave_one_out_fits(
            captures, used, T_cam_lidar, camera, board, settings, sigmas, refits
        )
    errors = leave_one_out_errors(captures, fits, camera)
    cov, method = covariance, STATISTICAL
    if len(fits) >= MIN_LEAVE_ONE_OUT:
        cov = jackknife_covariance(T_cam_lidar, list(fits.values()))
        method = f"jackknife over the {len(fits)} leave-one-out fits"
    return Uncertainty(cov, method, covariance, fits, errors)
