"""Per-ring range corrections of a multi-beam LiDAR, estimated during the calibration.

Each laser of a multi-beam LiDAR has its own range offset: on a VLP-16 they differ by a few
cm from ring to ring (within the data sheet's +/- 3 cm). On a board 1 m tall crossed by 10
rings, 1-2 cm between neighbouring rings tilt and bend the board's plane by about a degree
and move its fitted corners: the extrinsic then fits the planes or the corners, not both.
The board planes from the images measure these offsets: every ring crosses many boards at
different ranges and angles. The joint refinement (:func:`.joint.refine_joint` with
``rings``) estimates one correction per ring along with the extrinsic and the board poses;
the clouds are corrected, the boards re-detected in them (their corners and edges move),
and the estimate repeated (twice is enough: the second pass changes < 1 mm).

Convention: the corrected range of a point of ring k is ``range + corrections[k]`` (along
the point's ray). Rings come from the cloud's ``ring`` field; without it the step is skipped.

Whether the corrections help is a question for the data, not for the capture count: on a
LiDAR without per-laser offsets, 16 more unknowns only fit the noise (one simulated run
doubled its true error with them). :func:`ring_gate` answers it by cross-validation over
the captures: in each of ``ring_gate_folds`` folds, the joint fit with and without the
corrections on the other captures, each scored on the held-out captures (their LiDAR board
points, corrected or not, against their image's board plane: mean squared distance per
capture). The stage is on when the corrections lower the held-out error by at least
``ring_gate_min_gain`` (relative) and consistently over the captures (paired t statistic
of the per-capture differences >= ``ring_gate_min_t``).
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass, replace

import numpy as np

from lidarcam.clouds import PointCloud, correct_ring_ranges

from .joint import refine_joint

log = logging.getLogger(__name__)


def has_rings(outcomes) -> bool:
    """True when every capture with LiDAR features has a cloud with a ``ring`` field."""
    clouds = [o.cloud for o in outcomes if o.features is not None]
    return bool(clouds) and all(c is not None and "ring" in c.fields for c in clouds)


def board_rings(cloud: PointCloud, lidar) -> tuple[np.ndarray, np.ndarray]:
    """Ring ids of a LiDAR board's points (K,) and of its edge points (E,) (the ring of the
    nearest board point: an edge point is its ring's end point moved along the ring)."""
    rings = np.asarray(cloud.fields["ring"]).astype(np.int64)[lidar.indices]
    edges = np.asarray(lidar.edge_points, dtype=np.float64).reshape(-1, 3)
    if edges.shape[0] == 0 or rings.size == 0:
        return rings, np.full(edges.shape[0], -1, np.int64)
    pts = np.asarray(lidar.points, dtype=np.float64)
    d2 = ((edges[:, None, :] - pts[None, :, :]) ** 2).sum(axis=2)
    return rings, rings[np.argmin(d2, axis=1)]


def estimate_ring_corrections(
    outcomes,
    used_ids: set[str],
    T_cam_lidar: np.ndarray,
    camera,
    board,
    settings,
    sigmas: dict,
    redetect,
) -> tuple[dict[int, float], dict[int, float], np.ndarray]:
    """Estimate the per-ring corrections, correcting the outcomes' clouds in place.

    Args:
        outcomes: the pipeline's CaptureOutcomes (``cloud`` and ``features`` are replaced).
        used_ids: ids of the captures the estimate may use (the solve's inliers).
        T_cam_lidar: the current extrinsic; sigmas: the fixed-plane fit's residual sigmas.
        settings: CalibrationSettings (``solver``, ``ring_iterations``, ``ring_prior_m``).
        redetect: ``f(T_cam_lidar)``: re-detects every LiDAR board in the (corrected)
            clouds, guided by the extrinsic.
    Returns:
        ({ring: correction m}, {ring: std m}, the joint fit's T_cam_lidar).
    """
    total: dict[int, float] = {}
    std: dict[int, float] = {}
    T = T_cam_lidar
    for it in range(settings.ring_iterations):
        good = [o for o in outcomes if o.features is not None and o.id in used_ids]
        if len(good) < settings.solver.min_captures:
            break
        rings = [board_rings(o.cloud, o.features.lidar) for o in good]
        T, info = refine_joint(
            [o.features for o in good],
            T,
            camera,
            board,
            settings.solver,
            sigmas,
            rings=rings,
            ring_prior_m=settings.ring_prior_m,
            ring_mean_sigma_m=settings.ring_mean_sigma_m,
            ring_applied_m=total,
        )
        step = info["ring_corrections_m"]
        std = info["ring_std_m"]
        for k, v in step.items():
            total[k] = total.get(k, 0.0) + v
        for o in outcomes:
            if o.cloud is not None and "ring" in o.cloud.fields:
                o.cloud = correct_ring_ranges(o.cloud, step)
        redetect(T)
        largest = max((abs(v) for v in step.values()), default=0.0)
        log.info(
            "ring range corrections, pass %d: %d rings, largest change %.1f mm",
            it + 1,
            len(step),
            1000 * largest,
        )
    return total, std, T


HELDOUT_CLIP_M = 0.1  # a held-out point farther than this from its plane counts as this far
GATE_POINTS = 200  # board points per capture in the test's fits


@dataclass(frozen=True)
class RingGate:
    """The held-out test of the ring corrections (:func:`ring_gate`), as ``report.json``
    gives it (``ring_stage``).

    Attributes:
        wanted: the corrections lower the held-out error enough, and consistently.
        reason: one line saying why the stage is on or off.
        n_captures, folds: captures tested and cross-validation folds.
        heldout_rms_off_m, heldout_rms_on_m: RMS distance of the held-out captures' board
            points to their image's board plane, without / with the corrections.
        gain: relative decrease of the held-out mean squared distance (> 0: they help).
        t_stat: paired t statistic of the per-capture decreases.
    """

    wanted: bool
    reason: str
    n_captures: int = 0
    folds: int = 0
    heldout_rms_off_m: float = float("nan")
    heldout_rms_on_m: float = float("nan")
    gain: float = float("nan")
    t_stat: float = float("nan")

    def to_dict(self) -> dict:
        return asdict(self)


def _heldout_ms(features, point_rings, T_cam_lidar, corrections: dict) -> float:
    """Mean squared distance (m^2) of a capture's LiDAR board points, each moved along its
    ray by its ring's correction, to the image's board plane under ``T_cam_lidar``."""
    pts = np.asarray(features.lidar.points, dtype=np.float64).reshape(-1, 3)
    if corrections:
        c = np.array([corrections.get(int(r), 0.0) for r in point_rings])
        pts = pts + c[:, None] * pts / np.maximum(np.linalg.norm(pts, axis=1, keepdims=True), 1e-9)
    p_cam = pts @ T_cam_lidar[:3, :3].T + T_cam_lidar[:3, 3]
    r = p_cam @ features.image.normal_cam - features.image.plane_offset_m
    return float(np.mean(np.minimum(r**2, HELDOUT_CLIP_M**2))) if r.size else float("nan")


def ring_gate(outcomes, used_ids, T_cam_lidar, camera, board, settings, sigmas) -> RingGate:
    """Cross-validate the ring corrections (module docstring): are they worth estimating?

    Args:
        outcomes: the pipeline's CaptureOutcomes (clouds with a ``ring`` field).
        used_ids: ids of the captures to test on (the fixed-plane solve's inliers).
        T_cam_lidar: the current extrinsic (every fold starts from it); sigmas: the
            fixed-plane fit's residual sigmas.
        settings: CalibrationSettings (``solver``, ``ring_gate_*``, ``ring_prior_m``,
            ``ring_mean_sigma_m``).
    Returns:
        RingGate with the test's numbers.
    """
    good = [o for o in outcomes if o.features is not None and o.id in used_ids]
    good = [o for o in good if len(o.features.lidar.points)]
    n = len(good)
    k = min(settings.ring_gate_folds, n)
    s = settings.solver
    if k < 2 or n - int(np.ceil(n / k)) < s.min_captures:
        return RingGate(False, f"too few captures to test the ring corrections ({n})", n, k)
    feats = [o.features for o in good]
    rings = [board_rings(o.cloud, o.features.lidar) for o in good]
    # the fold fits on fewer points per board (the held-out scores use them all): the test
    # costs 2 x folds joint fits
    s = replace(s, max_points_per_capture=min(s.max_points_per_capture, GATE_POINTS))
    fold = np.arange(n) % k  # captures in their order, dealt out: no fold is one region
    ms = np.full((2, n), np.nan)
    for f in range(k):
        train = np.flatnonzero(fold != f)
        test = np.flatnonzero(fold == f)
        sub = [feats[i] for i in train]
        T_off, _ = refine_joint(sub, T_cam_lidar, camera, board, s, sigmas)
        T_on, info = refine_joint(
            sub,
            T_cam_lidar,
            camera,
            board,
            s,
            sigmas,
            rings=[rings[i] for i in train],
            ring_prior_m=settings.ring_prior_m,
            ring_mean_sigma_m=settings.ring_mean_sigma_m,
        )
        for i in test:
            ms[0, i] = _heldout_ms(feats[i], rings[i][0], T_off, {})
            ms[1, i] = _heldout_ms(feats[i], rings[i][0], T_on, info["ring_corrections_m"])
    ok = np.isfinite(ms).all(axis=0)
    off, on = ms[0, ok], ms[1, ok]
    diff = off - on
    gain = float(diff.sum() / max(off.sum(), 1e-300))
    spread = float(np.std(diff, ddof=1)) if diff.size > 1 else 0.0
    t = float(diff.mean() / (spread / np.sqrt(diff.size))) if spread > 0 else 0.0
    wanted = gain >= settings.ring_gate_min_gain and t >= settings.ring_gate_min_t
    rms_off, rms_on = float(np.sqrt(off.mean())), float(np.sqrt(on.mean()))
    reason = (
        f"held-out board points to planes ({k}-fold over {int(ok.sum())} captures): "
        f"{1000 * rms_off:.1f} mm RMS without, {1000 * rms_on:.1f} mm with the ring "
        f"corrections ({100 * gain:+.1f} %, t = {t:.1f}): "
        + (
            "they help, estimated"
            if wanted
            else f"not estimated (needs >= {100 * settings.ring_gate_min_gain:g} % and "
            f"t >= {settings.ring_gate_min_t:g})"
        )
    )
    return RingGate(wanted, reason, int(ok.sum()), k, rms_off, rms_on, gain, t)
