"""LiDAR points into 2-D boxes: which points belong to each object, then its distance.

For every box the points that project into it are a mix of the object, the ground, the
background and nearer objects that overlap it. ``fuse_boxes`` separates them:

1. ground rejection (one RANSAC plane, :mod:`lidarcam.fusion.ground`);
2. Euclidean clustering of the points in the box's slightly enlarged frustum
   (:mod:`lidarcam.fusion.clusters`);
3. the object's cluster is the one that best explains the box: many points inside, few of
   its points outside the box (background structures spill out of it), a depth consistent
   with the box's height for the class, a footprint no larger than the class allows
   (:mod:`lidarcam.fusion.selection`);
4. nearest-object ownership: boxes are settled nearest first, and a point taken by a nearer
   object is not available to a farther box behind it;
5. distance = robust range to the nearest surface; centre = the visible surface completed by
   the class's extent (:mod:`lidarcam.fusion.shape`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from lidarcam.camera import CameraModel
from lidarcam.errors import ConfigError, DataError
from lidarcam.fusion.clusters import range_adaptive_clusters
from lidarcam.fusion.ground import fit_ground_plane, ground_mask
from lidarcam.fusion.priors import class_prior
from lidarcam.fusion.selection import assign_clusters, box_frustum
from lidarcam.fusion.settings import FusionSettings
from lidarcam.fusion.shape import ground_basis, object_box
from lidarcam.geometry import as_points, check_transform, transform_points
from lidarcam.projection import Projection, project_valid


@dataclass
class ObjectEstimate:
    """One object: its box and what the LiDAR says about it.

    ``distance_m`` is the range from the reference frame's origin to the object's nearest
    surface; ``center_m`` its estimated 3-D centre in that frame; ``point_index`` the indices
    of the points used, into the input cloud.
    """

    box_xyxy: tuple[float, float, float, float]
    label: str
    score: float
    n_points: int
    distance_m: float | None
    center_m: list[float] | None
    reliable: bool
    reason: str | None = None
    point_index: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64), repr=False)

    def to_json(self) -> dict:
        return {
            "box_xyxy": [float(v) for v in self.box_xyxy],
            "label": self.label,
            "score": float(self.score),
            "n_points": int(self.n_points),
            "distance_m": None if self.distance_m is None else round(float(self.distance_m), 4),
            "center_m": None
            if self.center_m is None
            else [round(float(v), 4) for v in self.center_m],
            "reliable": bool(self.reliable),
            "reason": self.reason,
        }


@dataclass
class FusionResult:
    """What :func:`fuse_boxes` found in one frame.

    Attributes:
        objects: one estimate per box, in the order the boxes were given.
        projection: every point that landed in the image.
        ground: (len(projection),) bool, the ground points among them.
        ground_plane_lidar: (4,) plane ``[a, b, c, d]`` in the LiDAR frame, or None.
    """

    objects: list[ObjectEstimate]
    projection: Projection
    ground: np.ndarray
    ground_plane_lidar: np.ndarray | None

    def to_json(self, frame: str, frame_of_reference: str) -> dict:
        """The per-frame report ``lidarcam fuse`` writes: the frame's id, the frame the
        distances and centres are given in (``"cam0_rect"``, ``"camera"``), the objects."""
        return {
            "frame": frame,
            "frame_of_reference": frame_of_reference,
            "objects": [o.to_json() for o in self.objects],
        }


def _box_tuple(box) -> tuple[tuple[float, float, float, float], str, float]:
    if hasattr(box, "box_xyxy"):
        return (
            tuple(float(v) for v in box.box_xyxy),
            str(getattr(box, "label", "")),
            float(getattr(box, "score", 1.0) if getattr(box, "score", None) is not None else 1.0),
        )
    values = list(box)
    return (
        tuple(float(v) for v in values[:4]),
        str(values[4]) if len(values) > 4 else "",
        (float(values[5]) if len(values) > 5 else 1.0),
    )


def fuse_boxes(
    points_lidar: np.ndarray,
    boxes: Sequence,
    camera: CameraModel,
    T_cam_lidar: np.ndarray,
    T_ref_lidar: np.ndarray | None = None,
    settings: FusionSettings = FusionSettings(),
) -> FusionResult:
    """Distances and positions of the objects in 2-D boxes from one LiDAR sweep.

    Args:
        points_lidar: (N, >=3) float, LiDAR frame, metres.
        boxes: objects with ``box_xyxy`` (pixels of the camera's image), ``label``, ``score``
            (detections, label files), or tuples ``(x1, y1, x2, y2[, label[, score]])``.
        camera: the image's intrinsics.
        T_cam_lidar: LiDAR -> image camera frame.
        T_ref_lidar: LiDAR -> the frame distances and centres are given in (KITTI: cam0_rect);
            default the image camera's frame.
        settings: association settings.
    Returns:
        One ``ObjectEstimate`` per box, in the order given, plus the projection.
    """
    pts = as_points(points_lidar, "points_lidar")[:, :3]
    if settings.method not in ("cluster", "shrink"):
        raise ConfigError(f"fusion method must be 'cluster' or 'shrink', got {settings.method!r}")
    T_cam_lidar = check_transform(T_cam_lidar, "T_cam_lidar", tol=1e-4)
    T_ref_lidar = (
        T_cam_lidar
        if T_ref_lidar is None
        else check_transform(T_ref_lidar, "T_ref_lidar", tol=1e-4)
    )
    proj = project_valid(pts, T_cam_lidar, camera, 0.1)
    fov_lidar = pts[proj.index]
    plane = fit_ground_plane(fov_lidar, settings.ground) if settings.remove_ground else None
    ground = ground_mask(fov_lidar, plane, settings.ground.clearance_m)
    keep = np.flatnonzero(~ground)
    uv = proj.uv[keep]
    P = transform_points(T_ref_lidar, fov_lidar[keep])
    cloud_index = proj.index[keep]
    up_ref = T_ref_lidar[:3, :3] @ (
        plane[:3] if plane is not None else np.asarray(settings.ground.up, dtype=np.float64)
    )
    ground_offset = None
    if plane is not None:  # plane n.p + d = 0 in LiDAR -> n_ref.p = -d + n_ref.t in ref
        ground_offset = float(-plane[3] + up_ref @ T_ref_lidar[:3, 3])
    basis = ground_basis(up_ref)
    order_u = np.argsort(uv[:, 0], kind="stable")
    u_sorted = uv[order_u, 0]
    fy = float(camera.K[1, 1])
    T_ref_cam = T_ref_lidar @ np.linalg.inv(T_cam_lidar)

    parsed = [_box_tuple(b) for b in boxes]
    for box, _, _ in parsed:
        if not (np.isfinite(box).all() and box[2] > box[0] and box[3] > box[1]):
            raise DataError(f"box {list(box)}: expected finite x1 < x2, y1 < y2 (pixels)")
    # Rays of each box's left and right sides, in the reference frame, for the completion.
    sides = np.array([[(b[0], (b[1] + b[3]) / 2), (b[2], (b[1] + b[3]) / 2)] for b, _, _ in parsed])
    side_dirs = np.zeros((0, 2, 3))
    if parsed:
        side_dirs = (camera.unproject(sides.reshape(-1, 2)) @ T_ref_cam[:3, :3].T).reshape(-1, 2, 3)

    def candidates(box, margin):
        w, h = box[2] - box[0], box[3] - box[1]
        x1, x2 = box[0] - margin * w, box[2] + margin * w
        y1, y2 = box[1] - margin * h, box[3] + margin * h
        lo, hi = np.searchsorted(u_sorted, [x1, x2])
        idx = order_u[lo:hi]
        v = uv[idx, 1]
        return idx[(v >= y1) & (v <= y2)]

    def inside(idx, box, shrink):
        w, h = box[2] - box[0], box[3] - box[1]
        u, v = uv[idx, 0], uv[idx, 1]
        return (
            (u >= box[0] + shrink * w)
            & (u <= box[2] - shrink * w)
            & (v >= box[1] + shrink * h)
            & (v <= box[3] - shrink * h)
        )

    # Per box: (indices into P, depth-cue weight, score, log depth ratio[, shared note]).
    selections: list[tuple] = []
    if settings.method == "shrink":
        for box, _, _ in parsed:
            idx = candidates(box, 0.0)
            selections.append((idx[inside(idx, box, settings.shrink)], 1.0, 0.0, 0.0))
    else:
        cand = [candidates(b, settings.margin) for b, _, _ in parsed]
        # One clustering of the points in any box's frustum, with a range-adaptive voxel.
        labels = np.full(P.shape[0], -1, dtype=np.int64)
        if cand:
            union = np.unique(np.concatenate(cand))
            labels[union] = range_adaptive_clusters(
                P[union] - T_ref_cam[:3, 3],
                settings.voxel_m,
                10.0,
                settings.voxel_min_m,
                settings.voxel_max_m,
            )
        frusta = [
            box_frustum(idx, b, P, uv, labels, inside, settings)
            for idx, (b, _, _) in zip(cand, parsed, strict=True)
        ]
        selections = assign_clusters(frusta, parsed, fy, settings, P.shape[0])

    objects = []
    nearest_order = np.argsort([_median_depth(P, s[0]) for s in selections], kind="stable")
    rank = np.empty(len(parsed), dtype=np.int64)
    rank[nearest_order] = np.arange(len(parsed))
    for k, ((box, label, score), (sel, depth_weight, *_)) in enumerate(
        zip(parsed, selections, strict=True)
    ):
        n = int(sel.size)
        reasons = [selections[k][4]] if len(selections[k]) > 4 else []
        distance = center = None
        if n:
            pts_obj = P[sel]
            center, distance = object_box(
                pts_obj,
                class_prior(label),
                basis,
                ground_offset,
                settings.near_quantile,
                (T_ref_cam[:3, 3], side_dirs[k, 0], side_dirs[k, 1]),
            )
            center = center.tolist()
        else:
            reasons.append("no LiDAR points on the object")
        if 0 < n < settings.min_points:
            reasons.append(f"only {n} points")
        overlap = _overlap_by_nearer(k, parsed, rank)
        if overlap > settings.max_overlap:
            reasons.append(f"{overlap:.0%} of the box covered by nearer objects")
        if n and depth_weight < 0.05:
            reasons.append("LiDAR depth disagrees with the box size")
        objects.append(
            ObjectEstimate(
                box,
                label,
                score,
                n,
                distance,
                center,
                not reasons,
                "; ".join(reasons) or None,
                cloud_index[sel],
            )
        )
    return FusionResult(objects, proj, ground, plane)


def _median_depth(P: np.ndarray, sel: np.ndarray) -> float:
    return float(np.median(P[sel, 2])) if sel.size else np.inf


_GRID16 = np.linspace(0.0, 1.0, 16)


def _overlap_by_nearer(k: int, parsed, rank: np.ndarray) -> float:
    """Share of box k's area covered by the union of boxes settled as nearer (16x16 raster)."""
    nearer = np.array([parsed[j][0] for j in range(len(parsed)) if rank[j] < rank[k]])
    if nearer.size == 0:
        return 0.0
    x1, y1, x2, y2 = parsed[k][0]
    gx = x1 + (x2 - x1) * _GRID16
    gy = y1 + (y2 - y1) * _GRID16
    in_x = (gx[None, :] >= nearer[:, :1]) & (gx[None, :] <= nearer[:, 2:3])  # (B, 16)
    in_y = (gy[None, :] >= nearer[:, 1:2]) & (gy[None, :] <= nearer[:, 3:4])
    covered = (in_y[:, :, None] & in_x[:, None, :]).any(axis=0)
    return float(covered.mean())
