"""The LiDAR-to-camera extrinsic from board features: closed-form initial estimate, robust
joint refinement, 6x6 covariance, rejection of inconsistent captures, pose-diversity check.

Model. Each capture gives, from the image (PnP), the board pose ``T_cam_board`` (hence its
plane n_c . p = d_c, its centre and 4 outer corners in the camera frame) and, from the cloud,
the board points, plane, rectangle corners and scan-line edge points in the LiDAR frame. The
unknown is ``T_cam_lidar``; parameters are a left rotation perturbation and a translation,
``R = exp([w]x) R0``, ``t = t0 + dt`` (rx, ry, rz in rad about the camera axes; tx, ty, tz in m).

Residuals (each divided by its sigma, so they are unit-less and comparable; the kernel
shared with the joint refinement and the leave-one-out refits is :mod:`.residuals`):

- plane: n_c . (R p + t) - d_c for every LiDAR board point p (m), sigma ``point_sigma_m``;
- edge: distance of each scan-line end point, moved into the board frame, to the board
  rectangle's boundary (m, in the board plane), sigma ``edge_sigma_m``;
- corner: LiDAR rectangle corners moved into the camera frame minus the camera's board
  corners (matched by cyclic order), 3 components (m), sigma ``corner_sigma_m``;
- pixel: the same corners projected into the image minus the camera corners' pixels (px),
  sigma ``pixel_sigma_px``.

The sigmas start at the settings' values and are re-estimated once from the residuals of the
first solve (1.4826 x median absolute residual per term, not below the settings' floors),
then the problem is solved again: the weights follow the data. The loss is robust (Huber at
``f_scale`` sigmas by default).

Joint refinement (``SolverSettings.joint``, default on): after the rejection loop, the
extrinsic is refined together with every board pose, from the image's inner corners (px)
and the LiDAR terms above expressed in each board's frame (:mod:`.joint`). The PnP
planes are then no longer taken as exact: the LiDAR corrects their depth and tilt where the
image is weak (far boards), the image fixes their in-plane position.

Covariance (fixed-plane fit): ``(J^T J)^-1 s^2`` with J the Jacobian of the whitened,
robust-weighted residuals at the solution (central differences) and
``s^2 = sum(rho) / (m - 6)`` the reduced chi-square of the fit; order (rx, ry, rz, tx, ty,
tz), units rad and m; rotation as the left perturbation above (about the camera frame's
axes). For the joint fit, the extrinsic's 6x6 block of the same expression over all
6 + 6n parameters (board poses marginalised). Leave-one-out refits and the jackknife
covariance over them: :mod:`.uncertainty`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from lidarcam.board import Board
from lidarcam.camera import CameraModel
from lidarcam.errors import CalibrationError
from lidarcam.geometry import check_transform, make_transform

from .capture_errors import CaptureError, capture_error
from .features import CaptureFeatures
from .joint import refine_joint
from .residuals import (
    build_problem,
    initial_sigmas,
    loss_rho,
    loss_weights,
    pose_from_params,
    raw_residuals,
    whiten,
    whitened_jacobian,
)
from .settings import SolverSettings

log = logging.getLogger(__name__)


@dataclass
class ExtrinsicResult:
    """The solved extrinsic.

    Attributes:
        T_cam_lidar: (4, 4) LiDAR -> camera.
        covariance: (6, 6) (rx, ry, rz, tx, ty, tz), rad and m (see the module docstring).
        used: indices of the captures in the final fit.
        rejected: {capture index: reason} captures rejected as inconsistent.
        errors: {capture index: CaptureError} under ``T_cam_lidar`` (used and rejected).
        warnings: texts for the report (pose diversity, rejections, ...).
        sigmas: the residual sigmas of the final fit, per term.
        T_initial: the closed-form estimate.
        ring_corrections_m, ring_std_m: {ring: metres added to its ranges} and their std,
            when the LiDAR's per-ring range corrections were estimated (see
            :mod:`.ring_corrections`); the extrinsic holds for the corrected clouds.
    """

    T_cam_lidar: np.ndarray
    covariance: np.ndarray
    used: list[int]
    rejected: dict[int, str] = field(default_factory=dict)
    errors: dict[int, CaptureError] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    sigmas: dict[str, float] = field(default_factory=dict)
    T_initial: np.ndarray | None = None
    n_residuals: int = 0
    reduced_chi2: float = float("nan")
    # joint fit: () -> the leave-one-out T_cam_lidar of every used capture (in ``used`` order)
    loo_transforms: Callable[[], list[np.ndarray]] | None = None
    ring_corrections_m: dict[int, float] | None = None  # set by the pipeline's ring stage
    ring_std_m: dict[int, float] | None = None
    ring_stage: dict | None = None  # why the ring stage ran or not (its held-out test)

    @property
    def std_rad_m(self) -> np.ndarray:
        """(6,) standard deviations (rx, ry, rz rad; tx, ty, tz m)."""
        return np.sqrt(np.clip(np.diag(self.covariance), 0, None))


# --------------------------------------------------------------------------- initial estimate
def _kabsch(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """R minimising sum w |b - R a|^2 for (N, 3) vectors."""
    H = (a * w[:, None]).T @ b
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    return Vt.T @ D @ U.T


def initial_estimate(captures: Sequence[CaptureFeatures], centre_weight: float = 0.3) -> np.ndarray:
    """Closed-form ``T_cam_lidar`` from plane and centre correspondences.

    Rotation: weighted Kabsch on the board normals (weight 1) and on the board centres about
    their mean (weight ``centre_weight``, scaled to unit spread): needs >= 2 non-parallel
    normals, or centres that spread. Translation: least squares of the plane constraints
    ``n_c . t = d_c - n_c . R c_l`` (one per capture, exact for the board's plane) plus the
    centre constraints ``t = c_c - R c_l`` at weight ``centre_weight`` (for in-plane
    directions that few board orientations leave unconstrained).
    """
    if len(captures) < 2:
        raise CalibrationError(f"initial estimate: needs >= 2 captures, got {len(captures)}")
    n_c = np.array([c.image.normal_cam for c in captures])
    n_l = np.array([c.lidar.normal_lidar for c in captures])
    c_c = np.array([c.image.center_cam for c in captures])
    c_l = np.array([c.lidar.center_lidar for c in captures])
    dc, dl = c_c - c_c.mean(0), c_l - c_l.mean(0)
    scale = max(float(np.sqrt((dl**2).sum(1).mean())), 1e-6)
    a = np.vstack([n_l, dl / scale])
    b = np.vstack([n_c, dc / scale])
    w = np.r_[np.ones(len(captures)), np.full(len(captures), centre_weight)]
    R = _kabsch(a, b, w)
    d_c = np.einsum("ij,ij->i", n_c, c_c)
    rows = [n_c, centre_weight * np.tile(np.eye(3), (len(captures), 1))]
    rhs = [d_c - np.einsum("ij,ij->i", n_c, c_l @ R.T), centre_weight * (c_c - c_l @ R.T).ravel()]
    t, *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)
    return make_transform(R, t)


def diversity(captures: Sequence[CaptureFeatures]) -> tuple[np.ndarray, np.ndarray]:
    """Singular values (3,) of the stacked camera-frame normals / sqrt(n), and the weakest
    direction (3,) (right singular vector of the smallest one)."""
    n_c = np.array([c.image.normal_cam for c in captures]) / np.sqrt(len(captures))
    _, s, Vt = np.linalg.svd(n_c, full_matrices=True)
    s = np.pad(s, (0, 3 - s.size))
    return s, Vt[-1]


def diversity_warning(captures: Sequence[CaptureFeatures], minimum: float) -> str | None:
    """A warning text when the board normals are nearly parallel (or span only a plane)."""
    s, weak = diversity(captures)
    if s[1] < minimum:
        return (
            f"pose diversity: the {len(captures)} boards' normals are nearly parallel (spread "
            f"{np.degrees(np.arcsin(min(s[1], 1.0))):.1f} deg): rotation about and translation "
            "along them is poorly constrained; tilt the board in different directions "
            "(see the covariance)"
        )
    if s[2] < minimum:
        return (
            f"pose diversity: the boards' normals span little of 3-D (spread "
            f"{np.degrees(np.arcsin(min(s[2], 1.0))):.1f} deg towards camera axis "
            f"{np.round(weak, 2).tolist()}): translation along it is poorly constrained; tilt "
            "the board about a second axis (see the covariance)"
        )
    return None


# --------------------------------------------------------------------------- refinement
def _covariance(T, prob, camera, s, sigmas) -> tuple[np.ndarray, float, int]:
    """(6, 6) covariance at T (see module docstring), reduced chi-square, residual count."""
    _, r0, J = whitened_jacobian(T, prob, camera, s, sigmas)
    z = (r0 / s.f_scale) ** 2
    w = np.sqrt(loss_weights(z, s.loss))
    Jw = J * w[:, None]
    dof = max(r0.size - 6, 1)
    chi2 = float(s.f_scale**2 * loss_rho(z, s.loss).sum() / dof)
    try:
        cov = np.linalg.inv(Jw.T @ Jw) * chi2
    except np.linalg.LinAlgError:
        cov = np.full((6, 6), np.inf)
    return cov, chi2, int(r0.size)


def _solve_once(captures, T0, camera, board, s, sigmas, max_nfev) -> np.ndarray:
    prob = build_problem(captures, T0, board, camera, s)

    def fun(x):
        return whiten(raw_residuals(x, T0, prob, camera, s), sigmas)

    res = least_squares(
        fun,
        np.zeros(6),
        loss=s.loss,
        f_scale=s.f_scale,
        method="trf",
        x_scale=np.r_[0.01, 0.01, 0.01, 0.01, 0.01, 0.01],
        max_nfev=max_nfev,
        xtol=1e-8,
        ftol=1e-8,
    )
    R, t = pose_from_params(res.x, T0)
    return make_transform(R, t)


def _reestimate(captures, T, camera, board, s, sigmas) -> dict:
    prob = build_problem(captures, T, board, camera, s)
    raw = raw_residuals(np.zeros(6), T, prob, camera, s)
    base = initial_sigmas(s)
    out = dict(sigmas)
    for k, r in raw.items():
        if r.size >= 6:
            out[k] = max(1.4826 * float(np.median(np.abs(r))), s.sigma_floor_fraction * base[k])
    return out


def refine_extrinsic(
    captures: Sequence[CaptureFeatures],
    T_init: np.ndarray,
    camera: CameraModel,
    board: Board,
    settings: SolverSettings | None = None,
    sigmas: dict | None = None,
    quick: bool = False,
) -> tuple[np.ndarray, dict]:
    """Robust non-linear refinement of ``T_cam_lidar`` from ``T_init`` (4, 4).

    Args:
        captures: the captures to fit (>= 3 with non-parallel boards for a full constraint).
        sigmas: residual sigmas per term; default: the settings', re-estimated after a first
            solve when ``settings.reestimate_sigmas``.
        quick: a short warm-started solve with the given sigmas (leave-one-out refits).
    Returns:
        (T_cam_lidar (4, 4), info) with info keys ``covariance`` (6, 6), ``sigmas``,
        ``reduced_chi2``, ``n_residuals``.
    """
    s = settings or SolverSettings()
    T = check_transform(T_init, "T_init", tol=1e-4)
    sig = dict(sigmas) if sigmas else initial_sigmas(s)
    if quick:
        T = _solve_once(captures, T, camera, board, s, sig, max_nfev=30)
        return T, {"sigmas": sig}
    T = _solve_once(captures, T, camera, board, s, sig, max_nfev=200)
    if s.reestimate_sigmas and not sigmas:
        sig = _reestimate(captures, T, camera, board, s, sig)
        T = _solve_once(captures, T, camera, board, s, sig, max_nfev=200)
    prob = build_problem(captures, T, board, camera, s)
    cov, chi2, m = _covariance(T, prob, camera, s, sig)
    return T, {"covariance": cov, "sigmas": sig, "reduced_chi2": chi2, "n_residuals": m}


def solve_planes_reference(
    points_lidar: Sequence[np.ndarray],
    T_cam_board: Sequence[np.ndarray],
    T_init: np.ndarray,
) -> np.ndarray:
    """Plain least squares of LiDAR board points to the image's board planes.

    The "perfect segmentation" reference: with the points known to hit each board
    (``points_lidar[i]`` (K_i, 3), LiDAR frame) and each board's pose from the image alone
    (``T_cam_board[i]`` (4, 4)), minimise sum of squared point-to-plane distances over
    ``T_cam_lidar`` starting at ``T_init``. No robust loss, no other terms.
    """
    pts = np.vstack([np.asarray(p, dtype=np.float64).reshape(-1, 3) for p in points_lidar])
    n = np.vstack(
        [np.tile(T[:3, 2] * -1.0, (len(p), 1)) for p, T in zip(points_lidar, T_cam_board)]
    )
    d = np.concatenate(
        [np.full(len(p), -T[:3, 2] @ T[:3, 3]) for p, T in zip(points_lidar, T_cam_board)]
    )
    T0 = check_transform(T_init, "T_init", tol=1e-4)

    def fun(x):
        R, t = pose_from_params(x, T0)
        return np.einsum("ij,ij->i", pts @ R.T + t, n) - d

    res = least_squares(fun, np.zeros(6), method="lm", xtol=1e-12, ftol=1e-12)
    R, t = pose_from_params(res.x, T0)
    return make_transform(R, t)


# --------------------------------------------------------------------------- full solve
def _outlier(errors: dict[int, CaptureError], s: SolverSettings) -> tuple[int, float, str] | None:
    """The worst inconsistent capture: (index, score > 1, reason), or None."""
    metrics = [
        ("reprojection_error_px", "reprojection", "px", s.reject_floor_reprojection_px, 1.0),
        ("translation_error_m", "translation", "cm", s.reject_floor_translation_m, 100.0),
        ("rotation_error_deg", "rotation", "deg", s.reject_floor_rotation_deg, 1.0),
        ("plane_rms_m", "plane distance", "cm", s.reject_floor_plane_rms_m, 100.0),
    ]
    idx = list(errors)
    best = None
    for key, label, unit, floor, mult in metrics:
        vals = np.array([getattr(errors[i], key) for i in idx], dtype=np.float64)
        vals = np.where(np.isfinite(vals), vals, np.inf)
        finite = vals[np.isfinite(vals)]
        if finite.size < 3:
            continue
        med = float(np.median(finite))
        mad = float(np.median(np.abs(finite - med)))
        thr = max(med + s.reject_k_mad * 1.4826 * mad, floor)
        for i, v in zip(idx, vals):
            score = v / thr
            if score > 1 and (best is None or score > best[1]):
                shown = "not projectable" if not np.isfinite(v) else f"{v * mult:.1f} {unit}"
                best = (
                    i,
                    score,
                    f"inconsistent with the other captures: {label} {shown} "
                    f"vs median {med * mult:.1f} {unit}",
                )
    return best


def solve_extrinsic(
    captures: Sequence[CaptureFeatures],
    camera: CameraModel,
    board: Board,
    settings: SolverSettings | None = None,
    T_init: np.ndarray | None = None,
) -> ExtrinsicResult:
    """Initial estimate, robust refinement, automatic rejection of inconsistent captures.

    ``T_init``: an optional (4, 4) starting ``T_cam_lidar`` used in place of
    :func:`initial_estimate` (e.g. a recording's ``/tf_static``).

    Rejection: after each fit, every capture's MATLAB errors and point-to-plane RMS are
    compared with the others'; the worst one beyond median + k * 1.4826 * MAD (and beyond the
    absolute floors) is rejected and the fit redone, until none is left or
    ``max_reject_fraction`` of the captures is gone.

    Raises:
        CalibrationError: fewer than ``settings.min_captures`` captures.
    """
    s = settings or SolverSettings()
    n = len(captures)
    if n < s.min_captures:
        raise CalibrationError(
            f"needs >= {s.min_captures} usable captures, got {n}"
            + (f" ({', '.join(c.id for c in captures)})" if captures else "")
        )
    if T_init is None:
        T_init = initial_estimate(captures)
    else:
        T_init = check_transform(T_init, "T_init", tol=1e-4)
    active = list(range(n))
    rejected: dict[int, str] = {}
    warnings: list[str] = []
    T = T_init
    max_reject = int(np.floor(s.max_reject_fraction * n))
    while True:
        T, info = refine_extrinsic([captures[i] for i in active], T, camera, board, s)
        errors = {i: capture_error(T, captures[i].image, captures[i].lidar, camera) for i in active}
        if not s.reject_outliers:
            break
        worst = _outlier(errors, s)
        if worst is None:
            break
        if len(active) - 1 < s.min_captures or len(rejected) >= max_reject:
            warnings.append(
                f"capture {captures[worst[0]].id} looks {worst[2]} but was kept: no more "
                f"captures can be rejected ({len(rejected)} already)"
            )
            break
        i, _, reason = worst
        log.info("rejecting capture %s: %s", captures[i].id, reason)
        rejected[i] = reason
        active.remove(i)
        # warm start from the current solution (the robust loss kept the outlier's pull small)
    loo_fn = None
    if s.joint:
        T, info = refine_joint([captures[i] for i in active], T, camera, board, s, info["sigmas"])
        loo_fn = info["loo"]
    all_errors = {i: capture_error(T, c.image, c.lidar, camera) for i, c in enumerate(captures)}
    warn = diversity_warning([captures[i] for i in active], s.diversity_min)
    if warn:
        warnings.insert(0, warn)
    if rejected:
        warnings.append(
            f"{len(rejected)} capture(s) rejected as inconsistent: "
            + ", ".join(captures[i].id for i in rejected)
        )
    return ExtrinsicResult(
        T_cam_lidar=T,
        covariance=info["covariance"],
        used=active,
        rejected=rejected,
        errors=all_errors,
        warnings=warnings,
        sigmas=info["sigmas"],
        T_initial=T_init,
        n_residuals=info["n_residuals"],
        reduced_chi2=info["reduced_chi2"],
        loo_transforms=loo_fn,
    )
