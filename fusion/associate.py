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
5. a box cut by the image border takes its object's points past the border too
   (:mod:`lidarcam.fusion.border`);
6. distance = robust range to the nearest surface; centre = the visible surface completed by
   the class's extent (:mod:`lidarcam.fusion.shape`);
7. a 1-sigma for both and the ``reliable`` flag with its reason
   (:mod:`lidarcam.fusion.uncertainty`). A bad box (not finite, empty, outside the image)
   gets its reason and no estimate; it never stops the frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from lidarcam.camera import CameraModel
from lidarcam.errors import ConfigError, DataError
from lidarcam.fusion.arrays import (
    NO_PLANE,
    box_candidates,
    column_median,
    count_below,
    covered_share,
    in_any_box,
    in_box_indices,
    pixel_extent_area,
    range_spread,
    reference_points,
    reference_points_into,
    row_norms,
    take_rows,
    ties_in_index_order,
    xyz_rows,
)
from lidarcam.fusion.border import border_sides, extend_past_border
from lidarcam.fusion.clusters import range_adaptive_clusters
from lidarcam.fusion.ground import fit_ground_plane, ground_mask
from lidarcam.fusion.priors import class_prior, max_extent_m
from lidarcam.fusion.selection import Selection, assign_clusters, box_frustum
from lidarcam.fusion.settings import FusionSettings
from lidarcam.fusion.shape import ground_basis, heading_spread_valid, object_box
from lidarcam.fusion.uncertainty import ObjectDiagnostics, object_sigmas, sigma_reasons
from lidarcam.geometry import as_points, check_transform, transform_points
from lidarcam.limits import limits
from lidarcam.projection import Projection, project_with_beyond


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
    distance_sigma_m: float | None = None
    center_sigma_m: float | None = None
    diagnostics: ObjectDiagnostics | None = field(default=None, repr=False)

    def to_json(self) -> dict:
        return {
            "box_xyxy": [_finite(v) for v in self.box_xyxy],
            "label": self.label,
            "score": _finite(self.score),
            "n_points": int(self.n_points),
            "distance_m": None if self.distance_m is None else round(float(self.distance_m), 4),
            "center_m": None
            if self.center_m is None
            else [round(float(v), 4) for v in self.center_m],
            "distance_sigma_m": _rounded(self.distance_sigma_m),
            "center_sigma_m": _rounded(self.center_sigma_m),
            "reliable": bool(self.reliable),
            "reason": self.reason,
        }


def _finite(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None  # JSON has no NaN


def _rounded(value: float | None) -> float | None:
    return None if value is None else round(float(value), 4)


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
    """(x1, y1, x2, y2), label, score of one box; coordinates that are not 4 numbers become
    NaN (the box is then reported as not finite, never an exception)."""
    if hasattr(box, "box_xyxy"):
        xyxy, label = box.box_xyxy, str(getattr(box, "label", ""))
        score = getattr(box, "score", None)
    else:
        values = list(box)
        xyxy = values[:4]
        label = str(values[4]) if len(values) > 4 else ""
        score = values[5] if len(values) > 5 else None
    try:
        coords = tuple(float(v) for v in xyxy)
    except (TypeError, ValueError):
        coords = ()
    if len(coords) != 4:
        coords = (float("nan"),) * 4
    try:
        score = 1.0 if score is None else float(score)
    except (TypeError, ValueError):
        score = float("nan")
    return coords, label, score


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
    cloud = as_points(points_lidar, "points_lidar", check_finite=False)  # by the projection
    if settings.method not in ("cluster", "shrink"):
        raise ConfigError(f"fusion method must be 'cluster' or 'shrink', got {settings.method!r}")
    if not settings.margin >= 0.0:  # the enlarged frusta must hold the boxes
        raise ConfigError(f"fusion margin must be >= 0, got {settings.margin!r}")
    T_cam_lidar = check_transform(T_cam_lidar, "T_cam_lidar", tol=1e-4)
    T_ref_lidar = (
        T_cam_lidar
        if T_ref_lidar is None
        else check_transform(T_ref_lidar, "T_ref_lidar", tol=1e-4)
    )
    parsed = [_box_tuple(b) for b in boxes]
    max_boxes = limits().max_boxes
    if len(parsed) > max_boxes:
        raise DataError(
            f"{len(parsed)} boxes in one frame, more than the limit max_boxes={max_boxes} "
            "(raise it with LIDARCAM_LIMITS=max_boxes=N or lidarcam.limits.set_limits)"
        )
    # A bad box is reported as such (its own reason) and takes part in nothing.
    bad = [_box_problem(b, camera) for b, _, _ in parsed]
    box_given = [b for b, _, _ in parsed]
    parsed = [
        (_OFF_IMAGE if why is not None else _clipped(b, camera), lab, sc)
        for (b, lab, sc), why in zip(parsed, bad, strict=True)
    ]
    # The points past the left/right border in the rows of the boxes cut by it: found in the
    # projection's pass (the object of a cut box is followed past the border, below).
    cut_rows = [
        b[1::2]
        for (b, _, _), why in zip(parsed, bad, strict=True)
        if why is None and any(border_sides(b, camera))
    ]
    rows = None
    if settings.method == "cluster" and cut_rows:
        rows = (min(r[0] for r in cut_rows), max(r[1] for r in cut_rows))
    proj, beyond_uv, beyond_index = project_with_beyond(
        cloud, T_cam_lidar, camera, 0.1, rows, "points_lidar"
    )
    fov_lidar = xyz_rows(cloud, proj.index)
    plane = fit_ground_plane(fov_lidar, settings.ground) if settings.remove_ground else None
    ground = ground_mask(fov_lidar, plane, settings.ground.clearance_m)
    keep = np.flatnonzero(~ground)
    uv = take_rows(proj.uv, keep)
    # The non-ground points in the reference frame: every one for the "shrink" method; for
    # "cluster" only those of the boxes' enlarged frusta (the rest are never read: NaN).
    if settings.method == "cluster":
        P = np.full((keep.size, 3), np.nan)
    else:
        P = transform_points(T_ref_lidar, take_rows(fov_lidar, keep))
    cloud_index = proj.index[keep]
    up_ref = T_ref_lidar[:3, :3] @ (
        plane[:3] if plane is not None else np.asarray(settings.ground.up, dtype=np.float64)
    )
    ground_offset = None
    if plane is not None:  # plane n.p + d = 0 in LiDAR -> n_ref.p = -d + n_ref.t in ref
        ground_offset = float(-plane[3] + up_ref @ T_ref_lidar[:3, 3])
    basis = ground_basis(up_ref)
    u_all, v_all = np.ascontiguousarray(uv[:, 0]), np.ascontiguousarray(uv[:, 1])
    fy = float(camera.K[1, 1])
    T_ref_cam = T_ref_lidar @ np.linalg.inv(T_cam_lidar)

    # Rays of each box's left and right sides, in the reference frame, for the completion.
    sides = np.array([[(b[0], (b[1] + b[3]) / 2), (b[2], (b[1] + b[3]) / 2)] for b, _, _ in parsed])
    side_dirs = np.zeros((0, 2, 3))
    if parsed:
        side_dirs = (camera.unproject(sides.reshape(-1, 2)) @ T_ref_cam[:3, :3].T).reshape(-1, 2, 3)

    def candidates(box, margin):
        # the points with x1 <= u < x2, y1 <= v <= y2, in the order of u (ties: of index)
        idx = in_box_indices(u_all, v_all, *_enlarged(box, margin))
        u = np.take(u_all, idx)
        return ties_in_index_order(idx, u, np.argsort(u))  # numpy's quicksort: SIMD, not stable

    def inside(idx, box, shrink):
        w, h = box[2] - box[0], box[3] - box[1]
        u, v = np.take(u_all, idx), np.take(v_all, idx)
        return (
            (u >= box[0] + shrink * w)
            & (u <= box[2] - shrink * w)
            & (v >= box[1] + shrink * h)
            & (v <= box[3] - shrink * h)
        )

    # Per box: (indices into P, depth-cue weight, score, log depth ratio[, shared note]).
    selections: list[tuple] = []
    frusta: list = [None] * len(parsed)
    if settings.method == "shrink":
        for box, _, _ in parsed:
            idx = candidates(box, 0.0)
            selections.append(Selection(idx[inside(idx, box, settings.shrink)]))
    else:
        # The candidates of every box, in the order of u (ties: of index): the points in any
        # enlarged box sorted by u once, then each box's range of u and its rows.
        enlarged = np.array(
            [_enlarged(b, settings.margin) for b, _, _ in parsed], dtype=np.float64
        ).reshape(-1, 4)
        union = in_any_box(u_all, v_all, enlarged)  # increasing
        u_union = np.take(u_all, union)
        by_u = ties_in_index_order(union, u_union, np.argsort(u_union))
        u_by_u = np.take(u_all, by_u)
        cand = [box_candidates(by_u, u_by_u, v_all, e) for e in enlarged]
        # One clustering of the points in any box's frustum, with a range-adaptive voxel.
        labels = np.full(P.shape[0], -1, dtype=np.int64)
        if cand:
            centred = reference_points_into(
                P, union, fov_lidar, keep[union], T_ref_lidar, T_ref_cam[:3, 3]
            )
            labels[union] = range_adaptive_clusters(
                centred,
                settings.voxel_m,
                10.0,
                settings.voxel_min_m,
                settings.voxel_max_m,
            )
        frusta = [
            box_frustum(idx, b, P, uv, labels, settings)
            for idx, (b, _, _) in zip(cand, parsed, strict=True)
        ]
        selections = assign_clusters(frusta, parsed, fy, settings, P.shape[0])

    objects = []
    nearest_order = np.argsort([_median_depth(P, s.index) for s in selections], kind="stable")
    rank = np.empty(len(parsed), dtype=np.int64)
    rank[nearest_order] = np.arange(len(parsed))
    box_array = np.array([b for b, _, _ in parsed], dtype=np.float64).reshape(-1, 4)
    # The points of the boxes that share another box's cluster (their selection has a note).
    shared_points = np.zeros(P.shape[0], dtype=bool)
    for s in selections:
        if s.note:
            shared_points[s.index] = True
    past = None  # the non-ground points past the image border: (P, uv, cloud index), on demand
    for k, ((box, label, score), selection) in enumerate(zip(parsed, selections, strict=True)):
        sel = selection.index
        n = int(sel.size)
        if bad[k] is not None:
            objects.append(ObjectEstimate(box_given[k], label, score, 0, None, None, False, bad[k]))
            continue
        reasons = [selection.note] if selection.note else []
        distance = center = sigma_d = sigma_c = diag = None
        prior = class_prior(label)
        used = cloud_index[sel]
        cut = settings.method == "cluster" and any(border_sides(box, camera))
        if n:
            pts_obj = take_rows(P, sel)
            if cut:  # the object goes on past the image border, and the LiDAR sees it there
                if past is None:
                    past = _past_border(
                        cloud, beyond_uv, beyond_index, T_ref_lidar, T_ref_cam, plane, settings
                    )
                more = extend_past_border(
                    pts_obj - T_ref_cam[:3, 3],
                    past[3],
                    past[1],
                    box,
                    camera,
                    max_extent_m(prior),
                    lambda q: range_adaptive_clusters(
                        q, settings.voxel_m, 10.0, settings.voxel_min_m, settings.voxel_max_m
                    ),
                    take_rows(uv, sel),
                )
                pts_obj = np.vstack([pts_obj, take_rows(past[0], more)])
                used = np.concatenate([used, past[2][more]])
            center, distance = object_box(
                pts_obj,
                prior,
                basis,
                ground_offset,
                settings.near_quantile,
                None if cut else (T_ref_cam[:3, 3], side_dirs[k, 0], side_dirs[k, 1]),
            )
            center = center.tolist()
            # the points in the box nearer than the object by 0.5 m+ (occluders)
            if frusta[k] is not None:
                n_front = count_below(frusta[k].ranges, frusta[k].in_box, distance - 0.5)
            else:
                in_box = candidates(box, 0.0)
                r_box = row_norms(take_rows(P, in_box[inside(in_box, box, 0.0)]))
                n_front = int(np.count_nonzero(r_box < distance - 0.5))
            spread = range_spread(pts_obj, 10.0, 90.0) if n > 2 else 0.0
            shared = bool(not selection.note and shared_points[sel].any())
            heading = heading_spread_valid(pts_obj, basis, prior, settings.near_quantile)
            diag = _diagnostics(
                box, selection, distance, uv, n_front, camera, spread, shared, float(score), heading
            )
            sigma_d, sigma_c, terms = object_sigmas(diag, prior)
        else:
            reasons.append("no LiDAR points on the object")
        if 0 < n < settings.min_points:
            reasons.append(f"only {n} points")
        overlap = covered_share(k, box_array, rank)
        if overlap > settings.max_overlap:
            reasons.append(f"{overlap:.0%} of the box covered by nearer objects")
        if n and selection.depth_weight < 0.05:
            reasons.append("LiDAR depth disagrees with the box size")
        if n and diag.shared:
            reasons.append("ambiguous clusters: its points are shared with an overlapping box")
        if n and not reasons:
            reasons += sigma_reasons(terms, sigma_d, settings.max_sigma_m)
        objects.append(
            ObjectEstimate(
                box_given[k],
                label,
                score,
                int(used.size),
                distance,
                center,
                not reasons,
                "; ".join(reasons) or None,
                used,
                sigma_d,
                sigma_c,
                diag,
            )
        )
    return FusionResult(objects, proj, ground, plane)


def _enlarged(box, margin: float) -> tuple[float, float, float, float]:
    """A (x1, y1, x2, y2) box grown by ``margin`` of its width and height on each side."""
    w, h = box[2] - box[0], box[3] - box[1]
    return box[0] - margin * w, box[1] - margin * h, box[2] + margin * w, box[3] + margin * h


def _past_border(cloud, uv, index, T_ref_lidar, T_ref_cam, plane, settings):
    """(P (M, 3) reference frame, uv (M, 2), cloud index (M,), P - the camera's position) of
    the non-ground points among the points past the image border (pixels ``uv``, ``index``
    into the (N, >=3) ``cloud``)."""
    off, P, centred = reference_points(
        cloud,
        index,
        T_ref_lidar,
        T_ref_cam[:3, 3],
        NO_PLANE if plane is None else plane,
        settings.ground.clearance_m,
    )
    return P, take_rows(uv, off), index[off], centred


_OFF_IMAGE = (-10.0, -10.0, -9.0, -9.0)  # stands in for a bad box: no point can fall in it


def _box_problem(box, camera: CameraModel) -> str | None:
    """Why a box cannot be fused (not finite, empty, outside the image), or None."""
    if not all(math.isfinite(v) for v in box):
        return f"box {[float(v) for v in box]} is not finite"
    if not (box[2] > box[0] and box[3] > box[1]):
        return f"box {[float(v) for v in box]} has zero area (expected x1 < x2, y1 < y2)"
    if box[2] <= 0 or box[3] <= 0 or box[0] >= camera.width or box[1] >= camera.height:
        return f"box {[float(v) for v in box]} is outside the {camera.width}x{camera.height} image"
    return None


def _clipped(box, camera: CameraModel) -> tuple[float, float, float, float]:
    return (
        max(box[0], 0.0),
        max(box[1], 0.0),
        min(box[2], float(camera.width)),
        min(box[3], float(camera.height)),
    )


def _diagnostics(box, selection, distance, uv, n_front, camera, spread, shared, box_score, heading):
    """What the frame says about one object's estimate (:class:`ObjectDiagnostics`);
    ``n_front``: the (non-ground) points in its box nearer than it by 0.5 m or more;
    ``spread``, ``shared``, ``box_score``, ``heading``: its fields of those names
    (``heading_spread_m``)."""
    sel = selection.index
    n = int(sel.size)
    f = math.sqrt(camera.K[0, 0] * camera.K[1, 1])
    box_w, box_h = box[2] - box[0], box[3] - box[1]
    area_px = max(float(pixel_extent_area(uv, sel)), 1.0) if n > 2 else box_w * box_h
    spacing_rad = math.sqrt(area_px / max(n, 1)) / f
    front_share = n_front / (n_front + max(n, 1))
    edge = 2.0
    border = bool(
        box[0] <= edge
        or box[1] <= edge
        or box[2] >= camera.width - edge
        or box[3] >= camera.height - edge
    )
    expected = n * (box_w * box_h) / area_px if n > 2 else 0.0
    ratio = selection.runner_up_score / selection.score if selection.score > 0 else 0.0
    return ObjectDiagnostics(
        n,
        float(distance),
        spacing_rad,
        float(selection.log_depth_ratio),
        float(ratio),
        float(selection.runner_up_range_m - distance),
        float(front_share),
        border,
        float(expected),
        range_spread_m=spread,
        shared=shared,
        box_score=box_score,
        heading_spread_m=heading,
    )


def _median_depth(P: np.ndarray, sel: np.ndarray) -> float:
    return column_median(P, sel, 2) if sel.size else np.inf
