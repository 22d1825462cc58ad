"""The next board poses to capture: feasible candidates, their synthesized features, and a
greedy choice of the K that most reduce the extrinsic's predicted uncertainty.

Candidates are poses a user can hold: the whole backing board inside the image with a
margin, inside the LiDAR's vertical field of view and crossed by at least ``min_rings``
scan rings (each with ``min_ring_points`` returns), its centre ``range_m`` from the camera
and its normal within ``max_tilt_deg`` of the line of sight. The LiDAR's scan pattern (ring
elevations and azimuth step) is read off the captured clouds (:func:`scan_pattern`).

For each candidate the features are synthesized exactly at the current estimate
(:func:`synthesize_capture`): the image corners by projecting the board's inner corners, the
LiDAR board points by intersecting the rings with the board rectangle, edge points at the
ring ends (:func:`.ring_edges.ring_edge_points`, as the LiDAR side finds them), corners at
the board's corners. The predictor sees each candidate as a real capture, its information
discounted for a board few rings cross (exact synthesized points overstate what a real
detection gives there). Greedy (:func:`plan_next_poses`): each step adds the candidate that
most reduces the worst predicted axis over its target, given the poses already chosen.

Plan board frame (``PlannedPose.T_cam_board``): origin at the centre of the physical board
(``board_size_m``), x along its width (the ``inner_corners[0]`` direction), y along its
height, z = x x y pointing away from the camera: a board squarely facing the camera at 3 m
is the identity rotation with translation (0, 0, 3). :mod:`lidarcam.board`'s canonical frame
has the same axes with its origin at the *pattern* centre:
``T_cam_board_plan = T_cam_board_canonical @ translation(board.board_center)``
(:func:`plan_from_canonical`).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from lidarcam.board import Board
from lidarcam.camera import CameraModel
from lidarcam.errors import CalibrationError, DataError
from lidarcam.geometry import check_transform, invert_transform, make_transform, transform_points

from .features import CaptureFeatures
from .plan_features import (
    ScanPattern,
    axis_rotation,
    board_outline,
    canonical_from_plan,
    detection_weight,
    discounted,
    elevation_azimuth,
    facing_rotation,
    pose_hint,
    ring_counts,
    ring_hits,
    scan_pattern,
    synthesize_capture,
)
from .predicted import NoiseModel, PredictedStd, capture_information, estimate_noise
from .settings import PlanSettings, PredictionSettings

log = logging.getLogger(__name__)


# ---------------------------------------------------------------- candidates


def _candidate_grid(camera: CameraModel, s: PlanSettings) -> list[np.ndarray]:
    """T_cam_board (plan frame) of a grid of board poses: image positions x distances x
    tilts (about the board's vertical and horizontal axes) x turns in its plane."""
    lo, hi = s.range_m
    distances = np.geomspace(lo, hi, 5)[1:] if hi > lo * 1.3 else np.array([(lo + hi) / 2])
    us, vs = (0.2, 0.35, 0.5, 0.65, 0.8), (0.3, 0.5, 0.7)
    tilt = min(s.max_tilt_deg, 40.0)
    tilts = np.radians(np.unique(np.round([-tilt, -tilt / 2, 0.0, tilt / 2, tilt], 3)))
    turns = np.radians([0.0, 30.0, -30.0])
    out = []
    for u in us:
        for v in vs:
            ray = camera.unproject(np.array([[u * camera.width, v * camera.height]]))[0]
            if not np.isfinite(ray).all():
                continue
            ray = ray / np.linalg.norm(ray)
            R_face = facing_rotation(ray)
            for d in distances:
                for a in tilts:
                    for b in tilts:
                        R_tilt = axis_rotation(1, a) @ axis_rotation(0, b)
                        if np.degrees(np.arccos(np.clip(R_tilt[2, 2], -1, 1))) > s.max_tilt_deg:
                            continue
                        for c in turns:
                            out.append(
                                make_transform(R_face @ R_tilt @ axis_rotation(2, c), d * ray)
                            )
    return out


def feasible(
    T_cam_board_plan: np.ndarray,
    T_cam_lidar: np.ndarray,
    camera: CameraModel,
    board: Board,
    scan: ScanPattern,
    settings: PlanSettings,
) -> tuple[bool, str]:
    """Whether a board at ``T_cam_board_plan`` (plan frame) is a pose the user can hold and
    both sensors see: ``(ok, reason)`` with the first limit it breaks."""
    s = settings
    R, centre = T_cam_board_plan[:3, :3], T_cam_board_plan[:3, 3]
    dist = float(np.linalg.norm(centre))
    if not s.range_m[0] - 1e-9 <= dist <= s.range_m[1] + 1e-9:
        return False, f"distance {dist:.2f} m outside {s.range_m}"
    view = np.degrees(np.arccos(np.clip(R[:, 2] @ centre / dist, -1, 1)))
    if view > s.max_tilt_deg + 1e-6:
        return False, f"tilt {view:.0f} deg beyond {s.max_tilt_deg:g}"
    T_canon = canonical_from_plan(T_cam_board_plan, board)
    outline_cam = transform_points(T_canon, board_outline(board))
    uv, ok = camera.project(outline_cam)
    m = s.image_margin_px
    if not ok.all() or (outline_cam[:, 2] <= 0.05).any():
        return False, "not in front of the camera"
    if (
        uv[:, 0].min() < m
        or uv[:, 1].min() < m
        or uv[:, 0].max() > camera.width - 1 - m
        or uv[:, 1].max() > camera.height - 1 - m
    ):
        return False, "not inside the image with the margin"
    outline_l = transform_points(invert_transform(T_cam_lidar), outline_cam)
    elev, _ = elevation_azimuth(outline_l)
    lo, hi = scan.vertical_fov_rad
    margin = np.radians(s.fov_margin_deg)
    if elev.min() < lo + margin or elev.max() > hi - margin:
        return False, "outside the LiDAR's vertical field of view"
    if scan.ground_lidar is not None:
        n_g, d_g = scan.ground_lidar
        if (outline_l @ n_g - d_g).min() < s.ground_clearance_m:
            return False, "too close to the ground"
    _, _, ring = ring_hits(scan, board, invert_transform(T_cam_lidar) @ T_canon)
    n = int((ring_counts(ring, scan.elevations_rad.size) >= s.min_ring_points).sum())
    if n < s.min_rings:
        return False, f"{n} rings on the board (< {s.min_rings})"
    return True, ""


def candidate_poses(
    T_cam_lidar: np.ndarray,
    camera: CameraModel,
    board: Board,
    scan: ScanPattern,
    settings: PlanSettings | None = None,
) -> list[np.ndarray]:
    """Feasible board poses T_cam_board (plan frame, 4x4): the grid's poses in a seeded
    random order (``seed``) until ``max_candidates`` pass :func:`feasible`, in grid order."""
    s = settings or PlanSettings()
    grid = _candidate_grid(camera, s)
    order = np.random.default_rng(s.seed).permutation(len(grid))
    picked, checked = [], 0
    for i in order:
        checked += 1
        if feasible(grid[i], T_cam_lidar, camera, board, scan, s)[0]:
            picked.append(i)
            if len(picked) >= s.max_candidates:
                break
    log.info(
        "plan: %d feasible poses among %d checked of a %d-pose grid",
        len(picked),
        checked,
        len(grid),
    )
    return [grid[i] for i in sorted(picked)]


# ---------------------------------------------------------------- the plan


@dataclass
class PlannedPose:
    """One proposed board pose.

    Attributes:
        T_cam_board: (4, 4) plan board frame (origin at the board centre) -> camera.
        predicted_std_after: {"translation_m": [3], "rotation_deg": [3]} with this pose and
            the ones before it added.
        hint: the pose in words.
        features: the synthesized capture (canonical board frame), for figures.
    """

    T_cam_board: np.ndarray
    predicted_std_after: dict
    hint: str
    features: CaptureFeatures | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        return {
            "T_cam_board": [[float(v) for v in row] for row in self.T_cam_board],
            "predicted_std_after": self.predicted_std_after,
            "hint": self.hint,
        }


@dataclass
class Plan:
    """The plan: the predicted std now, whether it meets the target, the proposed poses."""

    predicted_std_now: dict
    enough: bool
    poses: list[PlannedPose]
    target: dict
    scan: ScanPattern | None = None
    n_candidates: int = 0
    range_m: tuple[float, float] | None = None

    def to_dict(self) -> dict:
        """What ``next_poses.json`` holds."""
        return {
            "predicted_std_now": self.predicted_std_now,
            "enough": self.enough,
            "poses": [p.to_dict() for p in self.poses],
        }


def _std_dict(std: tuple[np.ndarray, np.ndarray]) -> dict:
    t, r = std
    return {
        "translation_m": [float(v) for v in t],
        "rotation_deg": [float(v) for v in r],
    }


def _normalised(std: tuple[np.ndarray, np.ndarray], s: PlanSettings) -> np.ndarray:
    """(6,) the predicted std of each axis over its target (inf/NaN as huge)."""
    z = np.r_[
        np.asarray(std[0]) / s.target_translation_m, np.asarray(std[1]) / s.target_rotation_deg
    ]
    return np.where(np.isfinite(z), z, 1e9)


def _best(zs: np.ndarray, tolerance: float) -> int:
    """Row of ``zs`` (N, 6) with the smallest worst axis; rows within ``tolerance``
    (relative) of it are told apart by the next worst axis, and so on (so an axis no pose
    can improve does not leave the others to chance); then by the mean square."""
    ranked = -np.sort(-zs, axis=1)  # each row's axes, worst first
    keep = np.arange(len(zs))
    for k in range(ranked.shape[1]):
        level = ranked[keep, k]
        keep = keep[level <= level.min() * (1 + tolerance)]
        if keep.size == 1:
            break
    return int(keep[np.argmin((zs[keep] ** 2).mean(axis=1))])


def _distinct(T_a: np.ndarray, T_b: np.ndarray, s: PlanSettings) -> bool:
    """Whether two poses differ by ``min_separation_deg`` (normals) or ``min_separation_m``
    (centres)."""
    cos = float(np.clip(T_a[:3, 2] @ T_b[:3, 2], -1, 1))
    far = np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]) >= s.min_separation_m
    return far or np.degrees(np.arccos(cos)) >= s.min_separation_deg


def _meets(std, s: PlanSettings) -> bool:
    return float(_normalised(std, s).max()) <= 1.0


def plan_next_poses(
    captures: Sequence[CaptureFeatures],
    T_cam_lidar: np.ndarray,
    camera: CameraModel,
    board: Board,
    scan: ScanPattern | Sequence,
    settings: PlanSettings | None = None,
    prediction: PredictionSettings | None = None,
    sigmas: dict | None = None,
    noise: NoiseModel | None = None,
) -> Plan:
    """The ``settings.n_poses`` next board poses that most reduce the predicted uncertainty
    of ``T_cam_lidar`` (worst axis relative to its target first), among feasible poses.

    The prediction is :mod:`.predicted`'s (per capture additive information under a noise
    model estimated from ``captures``); each candidate enters it as a synthesized capture.

    Args:
        captures: the captures used by the calibration (their features).
        T_cam_lidar: (4, 4) the current estimate.
        scan: the LiDAR's :class:`ScanPattern`, or its clouds (PointCloud) to infer it from.
        prediction: the predictor's settings; sigmas: the fit's residual sigmas
            (``ExtrinsicResult.sigmas``), its starting point.
        noise: the predictor's noise model (None: estimated from ``captures``).
    Raises:
        CalibrationError: fewer than 3 captures, or no feasible pose within the limits.
    """
    s = settings or PlanSettings()
    T_cam_lidar = check_transform(T_cam_lidar, "T_cam_lidar", tol=1e-4)
    if len(captures) < 3:
        raise CalibrationError(
            f"plan: needs >= 3 calibrated captures to predict the uncertainty, got {len(captures)}"
        )
    if not isinstance(scan, ScanPattern):
        scan = scan_pattern(scan)
    cands = candidate_poses(T_cam_lidar, camera, board, scan, s)
    if not cands:
        raise CalibrationError(
            f"plan: no feasible board pose within range_m {s.range_m}, max_tilt_deg "
            f"{s.max_tilt_deg:g} and min_rings {s.min_rings} for this camera and LiDAR"
        )
    rms = np.array([c.image.reprojection_rms_px for c in captures], dtype=float)
    fit = np.array([c.lidar.fit_rms_m for c in captures], dtype=float)
    rms_px = float(np.nanmedian(rms)) if np.isfinite(rms).any() else 0.1
    fit_m = float(np.nanmedian(fit)) if np.isfinite(fit).any() else 0.02
    feats = [
        synthesize_capture(
            f"planned{k + 1}",
            canonical_from_plan(T, board),
            T_cam_lidar,
            camera,
            board,
            scan,
            rms_px,
            fit_m,
            s.min_ring_points,
        )
        for k, T in enumerate(cands)
    ]
    if noise is None:
        noise = estimate_noise(captures, T_cam_lidar, camera, board, prediction, sigmas)
    base = capture_information(captures, T_cam_lidar, camera, board, noise, prediction)
    rel = (s.reliable_rings, s.reliable_ring_points, s.weight_power)
    infos = [capture_information([f], T_cam_lidar, camera, board, noise, prediction) for f in feats]
    infos = [discounted(i, detection_weight(f, *rel)) for i, f in zip(infos, feats)]

    ranking = noise if s.rank_common_estimate else replace(noise, common=None)

    def std_of(info, model=noise) -> tuple[np.ndarray, np.ndarray]:
        p = PredictedStd.from_covariance(info.covariance(model))
        return np.asarray(p.translation_m), np.asarray(p.rotation_deg)

    now = std_of(base)
    log.info("plan: predicted std now %s; %d candidates", _std_dict(now), len(cands))
    chosen: list[int] = []
    poses: list[PlannedPose] = []
    total = base
    for step in range(min(s.n_poses, len(cands))):
        free = [
            i for i in range(len(cands)) if all(_distinct(cands[i], cands[j], s) for j in chosen)
        ]
        if not free:
            log.info("plan: no candidate left that differs enough from the chosen poses")
            break
        zs = np.array([_normalised(std_of(total + infos[i], ranking), s) for i in free])
        best = free[_best(zs, s.tie_tolerance)]
        chosen.append(best)
        total = total + infos[best]
        T = cands[best]
        poses.append(PlannedPose(T, _std_dict(std_of(total)), pose_hint(T), feats[best]))
        log.info(
            "plan: pose %d: %s (worst axis %.2f x target)",
            step + 1,
            poses[-1].hint,
            _normalised(std_of(total), s).max(),
        )
    target = {"translation_m": s.target_translation_m, "rotation_deg": s.target_rotation_deg}
    return Plan(_std_dict(now), _meets(now, s), poses, target, scan, len(cands), s.range_m)


def plan_from_result(
    result,
    camera: CameraModel,
    board: Board,
    settings: PlanSettings | None = None,
    prediction: PredictionSettings | None = None,
) -> tuple[Plan, list[CaptureFeatures], np.ndarray | None]:
    """Plan the next poses after a calibration (:func:`.pipeline.calibrate`'s result): its
    used captures and extrinsic, the scan pattern of its clouds.

    Returns:
        (plan, the used captures' features, the first used capture's image (BGR) or None).
    Raises:
        CalibrationError: fewer than 3 used captures, or no feasible pose.
        DataError: the clouds show no rings.
    """
    good = [o for o in result.outcomes if o.features is not None]
    used = [good[i] for i in result.extrinsic.used]
    feats = [o.features for o in used]
    clouds = [o.cloud for o in used if o.cloud is not None]
    if not clouds:
        raise DataError("plan: the calibration kept no clouds to read the LiDAR's rings from")
    plan = plan_next_poses(
        feats,
        result.T_cam_lidar,
        camera,
        board,
        scan_pattern(clouds),
        settings,
        prediction,
        result.extrinsic.sigmas,
        noise=result.noise_model,  # the calibration's own: not estimated again
    )
    image = None
    if used and used[0].image_path is not None:
        from lidarcam.io import read_image

        try:
            image = read_image(used[0].image_path)
        except (DataError, OSError) as exc:  # the figure is drawn without it
            log.warning("plan: %s: image not readable for the figure (%s)", used[0].image_path, exc)
    return plan, feats, image


def plan_lines(plan: Plan) -> list[str]:
    """What the CLI prints of a plan: the predicted std now, then each pose and its hint."""

    def fmt(std: dict) -> str:
        return (
            "translation ["
            + ", ".join(f"{v * 100:.2f}" for v in std["translation_m"])
            + "] cm, rotation ["
            + ", ".join(f"{v:.3f}" for v in std["rotation_deg"])
            + "] deg"
        )

    t = plan.target
    lines = [
        f"predicted 1-sigma now: {fmt(plan.predicted_std_now)} (target "
        f"{t['translation_m'] * 100:g} cm, {t['rotation_deg']:g} deg: "
        + ("met" if plan.enough else "not met")
        + ")"
    ]
    for k, p in enumerate(plan.poses):
        lines.append(f"next pose {k + 1}: {p.hint}")
        lines.append(f"  predicted after it: {fmt(p.predicted_std_after)}")
    return lines
