"""From the visible points of one object to its nearest-surface range and 3-D centre.

The centre is the visible surface completed by the class's typical extent: an L-shape
(rectangle) fit in the ground plane gives the object's axes and its visible edges; each
extent shorter than the class's is extended away from the sensor, because what the LiDAR sees
is the near side of the object.
"""

from __future__ import annotations

import numpy as np

from lidarcam.fusion.priors import ClassPrior
from lidarcam.geometry import dot3

TORSO_DEPTH_M = 0.25  # chest depth of an adult: the part of a person the LiDAR sees


def nearest_range_m(points: np.ndarray, quantile: float = 0.02) -> float:
    """Robust range (metres) from the frame origin to the nearest surface of (N, 3) points:
    a low quantile of the ranges, never the single nearest point (stray returns)."""
    r = np.sort(np.linalg.norm(points, axis=1))
    if r.size <= 2:
        return float(r[0])
    k = max(1, int(np.floor(quantile * (r.size - 1))))
    return float(r[k])


def ground_basis(up: np.ndarray) -> np.ndarray:
    """(3, 3) rows e_a, e_b, e_up: two horizontal axes and the up axis of a frame with up."""
    up = up / np.linalg.norm(up)
    ref = np.array([1.0, 0.0, 0.0]) if abs(up[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
    e_a = ref - (ref @ up) * up
    e_a /= np.linalg.norm(e_a)
    return np.stack([e_a, np.cross(up, e_a), up])


def _closeness(q: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Closeness criterion (Zhang et al. 2017) of (N, 2) points for each heading."""
    cos, sin = np.cos(angles), np.sin(angles)
    c1 = q[:, :1] * cos + q[:, 1:2] * sin
    c2 = -q[:, :1] * sin + q[:, 1:2] * cos
    d1 = np.minimum(c1.max(axis=0) - c1, c1 - c1.min(axis=0))
    d2 = np.minimum(c2.max(axis=0) - c2, c2 - c2.min(axis=0))
    return (1.0 / np.maximum(np.minimum(d1, d2), 0.05)).sum(axis=0)


_COARSE = np.radians(np.arange(0.0, 90.0, 6.0))
_FINE = np.radians(np.arange(-5.0, 6.0, 1.0))


def _best_heading(q: np.ndarray) -> float:
    """L-shape fitting of (N, 2) ground-plane points: the rectangle's heading in [0, pi/2),
    searched every 6 degrees, then every degree around the best."""
    coarse = _COARSE[int(np.argmax(_closeness(q, _COARSE)))]
    fine = coarse + _FINE
    return float(np.mod(fine[int(np.argmax(_closeness(q, fine)))], np.pi / 2))


def _extend(lo: float, hi: float, target: float, centred: bool = False) -> tuple[float, float]:
    """Extend the visible span [lo, hi] (origin at the sensor, 0) to at least ``target``:
    away from the sensor, or about the span's middle when ``centred`` (people: the box holds
    the swing of arms and legs around the body the LiDAR sees)."""
    if hi - lo >= target:
        return lo, hi
    if lo >= 0 and not centred:  # sensor before the span: the near edge (lo) is the visible one
        return lo, lo + target
    if hi <= 0 and not centred:
        return hi - target, hi
    mid = (lo + hi) / 2
    return mid - target / 2, mid + target / 2


def _robust_span(values: np.ndarray, quantile: float) -> tuple[float, float]:
    if values.size >= 20:
        k = int(quantile * (values.size - 1))
        part = np.partition(values, (k, values.size - 1 - k))
        return float(part[k]), float(part[values.size - 1 - k])
    return float(values.min()), float(values.max())


def object_box(
    points: np.ndarray,
    prior: ClassPrior,
    basis: np.ndarray,
    ground_offset: float | None,
    quantile: float = 0.02,
    side_rays: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, float]:
    """Estimated 3-D box of an object from its visible (N, 3) points.

    Args:
        points: the object's points in the reference frame (origin at the sensor).
        prior: typical size of the object's class.
        basis: (3, 3) :func:`ground_basis` of the reference frame's up direction.
        ground_offset: ``g`` such that the ground is where ``p @ basis[2] == g`` (None: unknown).
        quantile: the visible extents are taken between these quantiles of the points, so
            that a stray return does not stretch the box.
        side_rays: (origin, left ray, right ray) of the 2-D box's sides in the reference
            frame: the completed box is slid (never off its visible points) to stay between
            them, so an object occluded on one side is completed on that side.
    Returns:
        (centre (3,), range from the origin to the nearest point of the box): the same
        definitions as the KITTI ground truth (box centre, nearest point of the 3-D box).
    """
    q = np.stack([dot3(points, basis[0]), dot3(points, basis[1])], axis=1)
    h = dot3(points, basis[2])
    if q.shape[0] < 3 or max(prior.length_m, prior.width_m) < 1.0:
        # Too few points, or an object too small for its sides to show (people, cones):
        # face the sensor, so the nearest point is the middle of the front face.
        mean = q.mean(axis=0)
        theta = float(np.mod(np.arctan2(mean[1], mean[0]), np.pi / 2))
    else:  # heading from at most 160 points (evenly picked): the criterion sums over them
        theta = _best_heading(q[:: max(1, q.shape[0] // 160)])
    axes = np.array([[np.cos(theta), np.sin(theta)], [-np.sin(theta), np.cos(theta)]])
    coords = np.einsum("nk,ak->na", q, axes)
    spans = [_robust_span(coords[:, i], quantile) for i in range(2)]
    ext = np.array([hi - lo for lo, hi in spans])
    centroid = coords.mean(axis=0)
    view = centroid / max(np.linalg.norm(centroid), 1e-9)
    if ext.max() > 1.2 * prior.width_m:
        length_axis = int(np.argmax(ext))
    else:  # one face seen: the axis along the viewing ray is the object's length
        length_axis = int(np.argmax(np.abs(view)))
    targets = np.empty(2)
    targets[length_axis] = prior.length_m
    targets[1 - length_axis] = prior.width_m
    small = max(prior.length_m, prior.width_m) < 1.0
    full = [_extend(lo, hi, t, small) for (lo, hi), t in zip(spans, targets, strict=True)]
    if side_rays is not None:
        full = _fit_inside_rays(full, spans, axes, basis, side_rays)
    center_2d = np.array([(a + b) / 2 for a, b in full]) @ axes
    top = float(h.max())
    bottom = float(h.min()) if ground_offset is None else min(float(h.min()), ground_offset)
    if top - bottom < 0.5 * prior.height_m:
        bottom = top - prior.height_m
    center = center_2d[0] * basis[0] + center_2d[1] * basis[1] + (top + bottom) / 2 * basis[2]
    # Nearest point of the box to the origin: per axis, the gap from 0 to the span.
    gaps = [max(lo, 0.0, -hi) for lo, hi in spans] + [max(bottom, 0.0, -top)]
    distance = float(np.linalg.norm(gaps))
    if small:  # a person's box front is ahead of the body the LiDAR sees (arms, legs)
        distance = max(distance - (prior.width_m - TORSO_DEPTH_M) / 2, 0.0)
    return center, distance


def _fit_inside_rays(full, spans, axes, basis, side_rays):
    """Slide the completed rectangle along each axis, within what keeps the visible points
    inside it, so that it lies between the two side rays of its 2-D box (ground plane)."""
    origin, left, right = side_rays
    o = np.array([origin @ basis[0], origin @ basis[1]]) @ axes.T
    dirs = [np.array([d @ basis[0], d @ basis[1]]) @ axes.T for d in (left, right)]
    # Inward normals of the two side lines (the frustum lies between them).
    n_left = np.array([-dirs[0][1], dirs[0][0]])
    n_right = np.array([dirs[1][1], -dirs[1][0]])
    if n_left @ dirs[1] < 0:
        n_left, n_right = -n_left, -n_right
    full = [list(f) for f in full]
    for axis in range(2):
        corners = np.array([[a, b] for a in full[0] for b in full[1]]) - o
        lo_shift = spans[axis][1] - full[axis][1]  # <= 0: keep the visible points inside
        hi_shift = spans[axis][0] - full[axis][0]  # >= 0
        # A face turned to the sensor is seen: the box never grows in front of it.
        if spans[axis][0] - o[axis] >= 0:
            lo_shift = max(lo_shift, spans[axis][0] - full[axis][0])
        elif spans[axis][1] - o[axis] <= 0:
            hi_shift = min(hi_shift, spans[axis][1] - full[axis][1])
        shift = 0.0
        for n in (n_left, n_right):
            gap = (corners @ n).min()
            if gap < 0 and abs(n[axis]) > 1e-6:
                shift += -gap / n[axis]
        shift = float(min(max(shift, lo_shift), hi_shift))  # np.clip, on floats
        full[axis] = [full[axis][0] + shift, full[axis][1] + shift]
    return [tuple(f) for f in full]
