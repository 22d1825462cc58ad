"""The LiDAR-to-camera extrinsic from board features: closed-form initial estimate, robust
joint refinement, 6x6 covariance, rejection of inconsistent captures, pose-diversity check.

Model. Each capture gives, from the image (PnP), the board pose ``T_cam_board`` (hence its
plane n_c . p = d_c, its centre and 4 outer corners in the camera frame) and, from the cloud,
the board points, plane, rectangle corners and scan-line edge points in the LiDAR frame. The
unknown is ``T_cam_lidar``; parameters are a left rotation perturbation and a translation,
``R = exp([w]x) R0``, ``t = t0 + dt`` (rx, ry, rz in rad about the camera axes; tx, ty, tz in m).

Residuals (each divided by its sigma, so they are unit-less and comparable):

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
6 + 6n parameters (board poses marginalised).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from lidarcam.board import Board, box_sdf
from lidarcam.camera import CameraModel
from lidarcam.errors import CalibrationError, ConfigError
from lidarcam.geometry import check_transform, invert_transform, make_transform, transform_points

from .capture_errors import CaptureError, capture_error, match_corners
from .features import ImageBoard, LidarBoard

log = logging.getLogger(__name__)

TERMS = ("plane", "edge", "corner", "pixel")


@dataclass(frozen=True)
class SolverSettings:
    """Weights, loss and rejection thresholds of the extrinsic solve (defaults in one place).

    Attributes:
        point_sigma_m, edge_sigma_m, corner_sigma_m, pixel_sigma_px: initial residual sigmas
            and (x ``sigma_floor_fraction``) the floors of the re-estimated ones.
        use_edges, use_corners, use_pixels: include those terms (plane is always in).
        loss, f_scale: ``scipy.optimize.least_squares`` robust loss and its scale in sigmas.
        max_points_per_capture: LiDAR board points per capture used in the plane term
            (evenly subsampled beyond it, for speed).
        reestimate_sigmas: solve twice, re-estimating the sigmas from the first residuals.
        reject_outliers, reject_k_mad: reject captures whose error exceeds
            median + k * 1.4826 * MAD of the others (and the absolute floors below).
        reject_floor_*: errors below these never reject a capture.
        max_reject_fraction: at most this fraction of the captures is rejected.
        min_captures: fewer usable captures raise CalibrationError.
        diversity_min: warn when the boards' normals spread less than this (smallest singular
            value of the stacked unit normals / sqrt(n); ~ sine of the typical tilt).
        joint: after rejection, refine the extrinsic together with every board pose from the
            image corners and the LiDAR terms (:func:`.joint.refine_joint`; ~1.5 s more for 40
            captures; better where PnP's depth/tilt is the limit, e.g. boards far away).
    """

    point_sigma_m: float = 0.02
    edge_sigma_m: float = 0.03
    corner_sigma_m: float = 0.05
    pixel_sigma_px: float = 20.0
    sigma_floor_fraction: float = 0.1
    use_edges: bool = True
    use_corners: bool = True
    use_pixels: bool = False
    loss: str = "huber"
    f_scale: float = 2.5
    max_points_per_capture: int = 500
    reestimate_sigmas: bool = True
    reject_outliers: bool = True
    reject_k_mad: float = 4.0
    reject_floor_translation_m: float = 0.05
    reject_floor_rotation_deg: float = 2.0
    reject_floor_reprojection_px: float = 10.0
    reject_floor_plane_rms_m: float = 0.03
    max_reject_fraction: float = 0.4
    min_captures: int = 3
    diversity_min: float = 0.1
    joint: bool = True

    def __post_init__(self):
        for name in ("point_sigma_m", "edge_sigma_m", "corner_sigma_m", "pixel_sigma_px"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"solver: {name} must be positive")
        if self.loss not in ("linear", "huber", "soft_l1", "cauchy", "arctan"):
            raise ConfigError(f"solver: unknown loss {self.loss!r}")
        if self.min_captures < 3:
            raise ConfigError("solver: min_captures must be >= 3 (3 non-parallel boards)")


@dataclass
class CaptureFeatures:
    """One capture's features from both sensors, with its id for reports."""

    id: str
    image: ImageBoard
    lidar: LidarBoard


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
    loo_transforms: object = None  # joint fit: callable -> leave-one-out T per used capture
    ring_corrections_m: dict[int, float] | None = None  # set by the pipeline's ring stage
    ring_std_m: dict[int, float] | None = None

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
@dataclass
class _Problem:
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


def _subsample(n: int, at_most: int) -> np.ndarray:
    """Indices of ``at_most`` evenly spread rows of ``n`` (all of them when fewer)."""
    if n <= at_most:
        return np.arange(n)
    return np.linspace(0, n - 1, at_most).astype(int)


def _build(captures, T0, board: Board, camera: CameraModel, s: SolverSettings) -> _Problem:
    pts, pn, pd, pcap = [], [], [], []
    edge, eR, et, ecap = [], [], [], []
    cl, cc, ccap = [], [], []
    for k, cap in enumerate(captures):
        im, li = cap.image, cap.lidar
        p = np.asarray(li.points, dtype=np.float64).reshape(-1, 3)
        if p.shape[0] == 0:  # features only (no points): centre and corners as plane points
            p = np.vstack([li.center_lidar, li.corners_lidar])
        p = p[_subsample(p.shape[0], s.max_points_per_capture)]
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
            cl.append(corners[order])
            cc.append(im.corners_cam)
            ccap.append(np.full(4, k))
    empty3 = np.zeros((0, 3))
    uv = np.zeros((0, 2))
    corners_c = np.vstack(cc) if cc else empty3
    if corners_c.shape[0] and camera is not None:
        uv, _ = camera.project(corners_c)
    return _Problem(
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
    )


def _pose(x: np.ndarray, T0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    R = Rotation.from_rotvec(x[:3]).as_matrix() @ T0[:3, :3]
    return R, T0[:3, 3] + x[3:6]


def _raw_residuals(x, T0, prob: _Problem, camera: CameraModel, s: SolverSettings) -> dict:
    """Residuals per term in their own units (m or px), before weighting."""
    R, t = _pose(x, T0)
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
            out["corner"] = (c_cam - prob.corners_c).ravel()
        if s.use_pixels:
            uv, ok = camera.project(c_cam)
            r = uv - prob.corners_uv
            r[~np.isfinite(r)] = 1e3  # behind the camera: a large, finite residual
            out["pixel"] = r.ravel()
    return out


def _whiten(raw: dict, sigmas: dict) -> np.ndarray:
    return np.concatenate([raw[k] / sigmas[k] for k in TERMS if k in raw])


def _loss_weights(z: np.ndarray, loss: str) -> np.ndarray:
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


def _loss_rho(z: np.ndarray, loss: str) -> np.ndarray:
    if loss == "linear":
        return z
    if loss == "huber":
        return np.where(z <= 1, z, 2 * np.sqrt(z) - 1)
    if loss == "soft_l1":
        return 2 * (np.sqrt(1 + z) - 1)
    if loss == "cauchy":
        return np.log1p(z)
    return np.arctan(z)


def _covariance(T, prob, camera, s, sigmas) -> tuple[np.ndarray, float, int]:
    """(6, 6) covariance at T (see module docstring), reduced chi-square, residual count."""
    zero = np.zeros(6)
    r0 = _whiten(_raw_residuals(zero, T, prob, camera, s), sigmas)
    J = np.empty((r0.size, 6))
    for j in range(6):
        h = 1e-6
        dx = np.zeros(6)
        dx[j] = h
        rp = _whiten(_raw_residuals(dx, T, prob, camera, s), sigmas)
        rm = _whiten(_raw_residuals(-dx, T, prob, camera, s), sigmas)
        J[:, j] = (rp - rm) / (2 * h)
    z = (r0 / s.f_scale) ** 2
    w = np.sqrt(_loss_weights(z, s.loss))
    Jw = J * w[:, None]
    dof = max(r0.size - 6, 1)
    chi2 = float(s.f_scale**2 * _loss_rho(z, s.loss).sum() / dof)
    try:
        cov = np.linalg.inv(Jw.T @ Jw) * chi2
    except np.linalg.LinAlgError:
        cov = np.full((6, 6), np.inf)
    return cov, chi2, int(r0.size)


def _solve_once(captures, T0, camera, board, s, sigmas, max_nfev) -> np.ndarray:
    prob = _build(captures, T0, board, camera, s)

    def fun(x):
        return _whiten(_raw_residuals(x, T0, prob, camera, s), sigmas)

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
    R, t = _pose(res.x, T0)
    return make_transform(R, t)


def _reestimate(captures, T, camera, board, s, sigmas) -> dict:
    prob = _build(captures, T, board, camera, s)
    raw = _raw_residuals(np.zeros(6), T, prob, camera, s)
    base = {
        "plane": s.point_sigma_m,
        "edge": s.edge_sigma_m,
        "corner": s.corner_sigma_m,
        "pixel": s.pixel_sigma_px,
    }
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
    sig = (
        dict(sigmas)
        if sigmas
        else {
            "plane": s.point_sigma_m,
            "edge": s.edge_sigma_m,
            "corner": s.corner_sigma_m,
            "pixel": s.pixel_sigma_px,
        }
    )
    if quick:
        T = _solve_once(captures, T, camera, board, s, sig, max_nfev=30)
        return T, {"sigmas": sig}
    T = _solve_once(captures, T, camera, board, s, sig, max_nfev=200)
    if s.reestimate_sigmas and not sigmas:
        sig = _reestimate(captures, T, camera, board, s, sig)
        T = _solve_once(captures, T, camera, board, s, sig, max_nfev=200)
    prob = _build(captures, T, board, camera, s)
    cov, chi2, m = _covariance(T, prob, camera, s, sig)
    return T, {"covariance": cov, "sigmas": sig, "reduced_chi2": chi2, "n_residuals": m}


def _rows_capture(prob: _Problem, raw: dict) -> np.ndarray:
    """Capture index of every whitened residual row (same order as :func:`_whiten`)."""
    parts = []
    for k in TERMS:
        if k not in raw:
            continue
        cap = prob.capture_of["corner" if k == "pixel" else k]
        parts.append(np.repeat(cap, raw[k].size // max(cap.size, 1)))
    return np.concatenate(parts)


def leave_one_out_transforms(
    captures: Sequence[CaptureFeatures],
    T_cam_lidar: np.ndarray,
    camera: CameraModel,
    board: Board,
    settings: SolverSettings | None = None,
    sigmas: dict | None = None,
    steps: int = 2,
) -> list[np.ndarray]:
    """``T_cam_lidar`` refitted without each capture in turn (list aligned with captures).

    Warm-started from the full solution: Gauss-Newton steps (``steps``) on the robust-
    weighted, whitened problem with capture i's rows removed, the Jacobian of the full fit
    reused (exact for a linear problem; the fit is nearly linear this close to the optimum).
    """
    s = settings or SolverSettings()
    sig = sigmas or {
        "plane": s.point_sigma_m,
        "edge": s.edge_sigma_m,
        "corner": s.corner_sigma_m,
        "pixel": s.pixel_sigma_px,
    }
    prob = _build(captures, T_cam_lidar, board, camera, s)

    def jac_res(T):
        raw = _raw_residuals(np.zeros(6), T, prob, camera, s)
        r0 = _whiten(raw, sig)
        J = np.empty((r0.size, 6))
        for j in range(6):
            dx = np.zeros(6)
            dx[j] = 1e-6
            rp = _whiten(_raw_residuals(dx, T, prob, camera, s), sig)
            rm = _whiten(_raw_residuals(-dx, T, prob, camera, s), sig)
            J[:, j] = (rp - rm) / 2e-6
        w = np.sqrt(_loss_weights((r0 / s.f_scale) ** 2, s.loss))
        return J * w[:, None], r0 * w, _rows_capture(prob, raw)

    Jw, rw, rows = jac_res(T_cam_lidar)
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
            R, t = _pose(dx, T)
            T = make_transform(R, t)
            if step + 1 < steps:  # re-linearise this capture's removal at the new point
                raw = _raw_residuals(np.zeros(6), T, prob, camera, s)
                r0 = _whiten(raw, sig)
                w = np.sqrt(_loss_weights((r0 / s.f_scale) ** 2, s.loss))
                keep = ~m
                # Jacobian kept from the full fit; only the residuals are updated
                gk = Jw[keep].T @ (r0 * w)[keep]
        out.append(T)
    return out


def jackknife_covariance(T_cam_lidar: np.ndarray, transforms: Sequence[np.ndarray]) -> np.ndarray:
    """(6, 6) jackknife covariance of ``T_cam_lidar`` from its n leave-one-out refits:
    ``(n - 1) / n * sum (x_i - mean)(x_i - mean)^T`` with x_i the refit as a perturbation of
    ``T_cam_lidar`` (rotation vector of R_i R^T about the camera axes, rad; t_i - t, m), in
    the order of :attr:`ExtrinsicResult.covariance`. Unlike the Jacobian's, it includes how
    much the captures disagree with one another (not what they share: the intrinsics, the
    LiDAR's common range offset)."""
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
        R, t = _pose(x, T0)
        return np.einsum("ij,ij->i", pts @ R.T + t, n) - d

    res = least_squares(fun, np.zeros(6), method="lm", xtol=1e-12, ftol=1e-12)
    R, t = _pose(res.x, T0)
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
) -> ExtrinsicResult:
    """Initial estimate, robust refinement, automatic rejection of inconsistent captures.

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
    T_init = initial_estimate(captures)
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
        from .joint import refine_joint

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


def with_settings(settings: SolverSettings, **changes) -> SolverSettings:
    """A copy of the settings with some fields changed (validated)."""
    return replace(settings, **changes)
