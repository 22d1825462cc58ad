"""LiDAR points into 2-D boxes: which points belong to each object, then its distance.

For every box the points that project into it are a mix of the object, the ground, the
background and nearer objects that overlap it. ``fuse_boxes`` separates them:

1. ground rejection (one RANSAC plane, :mod:`lidarcam.fusion.ground`);
2. Euclidean clustering of the points in the box's slightly enlarged frustum
   (:mod:`lidarcam.fusion.clusters`);
3. the object's cluster is the one that best explains the box: many points inside, few of
   its points outside the box (background structures spill out of it), a depth consistent
   with the box's height for the class, a footprint no larger than the class allows;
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
from lidarcam.errors import DataError
from lidarcam.fusion.clusters import range_adaptive_clusters
from lidarcam.fusion.ground import GroundSettings, fit_ground_plane, ground_mask
from lidarcam.fusion.priors import class_prior
from lidarcam.fusion.shape import ground_basis, object_box
from lidarcam.geometry import as_points, check_transform, transform_points
from lidarcam.projection import Projection, _project_valid


@dataclass(frozen=True)
class FusionSettings:
    """Settings of point-to-box association and distance estimation.

    Attributes:
        method: ``"cluster"`` (the method above) or ``"shrink"`` (the Udacity baseline: all
            non-ground points in the box shrunk by ``shrink``, no clustering).
        shrink: shrink factor of the box (0.1 = 10 % off each side) for ``"shrink"``; with
            ``"cluster"`` it is applied to the box before selection when > 0.
        margin: the frustum searched for each box is the box enlarged by this fraction per side.
        voxel_m: clustering voxel at 10 m range; it grows linearly with range (beam spacing),
            clipped to [voxel_min_m, voxel_max_m].
        min_points: fewer points than this: the estimate is flagged unreliable.
        near_quantile: quantile of point ranges used as the nearest-surface distance.
        depth_sigma: log-depth tolerance of the box-height depth cue.
        max_overlap: a box covered more than this by nearer boxes is flagged unreliable.
        remove_ground: run the ground rejection.
        ground: ground-plane fit settings (LiDAR frame).
    """

    method: str = "cluster"
    shrink: float = 0.0
    margin: float = 0.15
    voxel_m: float = 0.22
    voxel_min_m: float = 0.2
    voxel_max_m: float = 0.8
    min_points: int = 5
    near_quantile: float = 0.02
    depth_sigma: float = 0.5
    max_overlap: float = 0.5
    remove_ground: bool = True
    ground: GroundSettings = field(default_factory=GroundSettings)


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
    objects: list[ObjectEstimate]
    projection: Projection  # every point that landed in the image
    ground: np.ndarray  # (len(projection),) bool: ground points among them
    ground_plane_lidar: np.ndarray | None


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
        raise DataError(f"fusion method must be 'cluster' or 'shrink', got {settings.method!r}")
    T_cam_lidar = check_transform(T_cam_lidar, "T_cam_lidar", tol=1e-4)
    T_ref_lidar = (
        T_cam_lidar
        if T_ref_lidar is None
        else check_transform(T_ref_lidar, "T_ref_lidar", tol=1e-4)
    )
    proj = _project_valid(pts, T_cam_lidar, camera, 0.1)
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
            _frustum(idx, b, P, uv, labels, inside, settings)
            for idx, (b, _, _) in zip(cand, parsed, strict=True)
        ]
        selections = _assign(frusta, parsed, fy, settings, P.shape[0])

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


def _frustum(idx, box, P, uv, labels, inside, settings):
    """The points of one box's enlarged frustum with compact cluster labels."""
    in_box = inside(idx, box, settings.shrink)
    if not in_box.any():
        return None
    pts = P[idx]
    ranges = np.sqrt((pts**2).sum(axis=1))
    return idx, in_box, pts, ranges, labels[idx], uv[idx]


def _assign(frusta, parsed, fy, settings, n_points):
    """Greedy assignment of clusters to boxes, best-explained object first.

    Each round every unsettled box proposes its best cluster among the points still free;
    the proposal with the highest score is accepted and its points become owned, so a nearer
    object's points are not available to the box of a farther one behind it (and an occluded
    box cannot take the points of the object that occludes it).
    """
    owned = np.zeros(n_points, dtype=bool)
    empty = (np.zeros(0, np.int64), 1.0, 0.0, 0.0)
    proposals = [
        _choose(fr, b, lab, fy, settings, owned)
        for fr, (b, lab, _) in zip(frusta, parsed, strict=True)
    ]
    result: list = [empty] * len(parsed)
    open_boxes = set(range(len(parsed)))
    while open_boxes:
        k = max(open_boxes, key=lambda j: proposals[j][2])
        result[k] = proposals[k]
        open_boxes.discard(k)
        taken = proposals[k][0]
        if taken.size == 0:
            continue
        owned[taken] = True
        for j in open_boxes:
            fr = frusta[j]
            if fr is not None and owned[proposals[j][0]].any():
                proposals[j] = _choose(fr, parsed[j][0], parsed[j][1], fy, settings, owned)
    # Two objects side by side at the same depth (people walking together) can hold one
    # cluster that the first box took whole: a box left with a depth its size rules out may
    # share the points of the overlapping box, flagged.
    for k, (box, label, _) in enumerate(parsed):
        if frusta[k] is None:
            continue
        strict_now = _strict_depth_weight(result[k], settings)
        if strict_now >= 0.8:
            continue
        shared = _choose(frusta[k], box, label, fy, settings, np.zeros(n_points, dtype=bool))
        strict_shared = _strict_depth_weight(shared, settings)
        if strict_shared > 1.3 * strict_now and strict_shared >= 0.5:
            result[k] = (*shared, "shares points with an overlapping box")
    return result


def _strict_depth_weight(selection, settings) -> float:
    """How well a selection's depth fits the box height for the class (both directions)."""
    if selection[0].size == 0:
        return 0.0
    return float(np.exp(-0.5 * (selection[3] / settings.depth_sigma) ** 2))


def _range_split(ranges: np.ndarray, gap_m: float) -> np.ndarray:
    """Labels splitting 1-D ranges at gaps larger than ``gap_m`` (or 3 % of the range)."""
    order = np.argsort(ranges)
    r = ranges[order]
    cuts = np.diff(r) > np.maximum(gap_m, 0.03 * r[1:])
    labels = np.empty(r.size, dtype=np.int64)
    labels[order] = np.concatenate([[0], np.cumsum(cuts)])
    return labels


def _choose(frustum, box, label, fy, settings, owned):
    """The points of the object in one box.

    Returns:
        (indices into P, depth-cue weight, score, log of depth / expected depth).
    """
    empty = (np.zeros(0, np.int64), 1.0, 0.0, 0.0)
    if frustum is None:
        return empty
    idx, in_box, pts, ranges, labels, uv_box = frustum
    free = ~owned[idx]
    inside = np.flatnonzero(in_box & free)  # positions in the frustum
    if inside.size == 0:
        return empty
    n_all = np.bincount(labels[free])
    # Group the in-box points by cluster: one sort, then per-cluster statistics by reduceat.
    lab_in = labels[inside]
    order = np.argsort(lab_in, kind="stable")
    members_all = inside[order]
    sorted_lab = lab_in[order]
    starts = np.concatenate(([0], np.flatnonzero(sorted_lab[1:] != sorted_lab[:-1]) + 1))
    counts = np.diff(np.append(starts, sorted_lab.size))
    top = np.argsort(-counts, kind="stable")[:6]
    g = pts[members_all]
    guv = uv_box[members_all]
    stats = np.stack([g[:, 0], g[:, 2], guv[:, 0], guv[:, 1]], axis=1)
    lo = np.minimum.reduceat(stats, starts, axis=0)[top]
    hi = np.maximum.reduceat(stats, starts, axis=0)[top]
    z_mean = (np.add.reduceat(g[:, 2], starts) / counts)[top]
    extent = (hi[:, 0] - lo[:, 0]) + (hi[:, 1] - lo[:, 1])
    prior = class_prior(label)
    box_w, box_h = box[2] - box[0], box[3] - box[1]
    z_expected = fy * prior.height_m / max(box_h, 1.0)
    max_extent = 1.5 * float(np.hypot(prior.length_m, prior.width_m)) + 0.5
    n_c = counts[top].astype(np.float64)
    total = n_all[sorted_lab[starts[top]]].astype(np.float64)
    fill = np.clip((hi[:, 2] - lo[:, 2]) / box_w, 0.05, 1.0) * np.clip(
        (hi[:, 3] - lo[:, 3]) / box_h, 0.05, 1.0
    )
    candidates = [
        (
            members_all[starts[t] : starts[t] + counts[t]],
            n_c[i],
            total[i],
            z_mean[i],
            extent[i],
            fill[i],
        )
        for i, t in enumerate(top)
    ]
    for i in np.flatnonzero((extent > max_extent) & (n_c > 1)):
        # Too large for the class: several objects joined; split along the range.
        members = candidates[i][0]
        sub = _range_split(ranges[members], 0.5)
        for s_label in range(int(sub.max()) + 1):
            part = members[sub == s_label]
            if part.size >= 3:
                pp, pu = pts[part], uv_box[part]
                f = min(max(np.ptp(pu[:, 0]) / box_w, 0.05), 1.0) * min(
                    max(np.ptp(pu[:, 1]) / box_h, 0.05), 1.0
                )
                candidates.append(
                    (
                        part,
                        float(part.size),
                        float(part.size),
                        float(pp[:, 2].mean()),
                        _extent(pp),
                        f,
                    )
                )
    best, best_score, best_w, best_log = None, -1.0, 1.0, 0.0
    for members, n, tot, z_c, ext, f in candidates:
        # Box height underestimates the object when it is truncated/occluded: only penalise
        # depths nearer than expected (ratio < 1) and far beyond it, with a soft log-normal.
        log_ratio = float(np.log(z_c / z_expected))
        w_depth = float(np.exp(-0.5 * (log_ratio / settings.depth_sigma) ** 2))
        if log_ratio > 0.0:
            w_depth = max(w_depth, float(np.exp(-0.5 * log_ratio**2)))
        w_size = 1.0 if n < 2 or ext <= max_extent else 0.3
        # The object fills its box; a pole or a sign in front of it does not.
        score = n * (n / tot) * w_depth * w_size * (f if n > 1 else 0.0025) ** 0.5
        if score > best_score:
            best, best_score, best_w, best_log = members, score, w_depth, log_ratio
    r = ranges[best]
    k = int(settings.near_quantile * (r.size - 1))
    gate = float(np.partition(r, k)[k]) + max_extent
    return idx[best[r <= gate]], best_w, float(best_score), best_log


def _extent(points: np.ndarray) -> float:
    """Ground-plane extent proxy of (N, 3) reference-frame points: x span + z span."""
    x, z = points[:, 0], points[:, 2]
    return float(x.max() - x.min() + z.max() - z.min())
