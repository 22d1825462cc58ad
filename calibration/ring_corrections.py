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
"""

from __future__ import annotations

import logging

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
