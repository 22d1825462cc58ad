"""From the visible points of one object to its nearest-surface range and 3-D centre.

The centre is the visible surface completed by the class's typical extent: an L-shape
(rectangle) fit in the ground plane gives the object's axes and its visible edges; each
extent shorter than the class's is extended away from the sensor, because what the LiDAR sees
is the near side of the object.
"""

from __future__ import annotations

import math

import numpy as np

from lidarcam.fusion.priors import ClassPrior
from lidarcam.geometry import as_points, dot3

TORSO_DEPTH_M = 0.25  # chest depth of an adult: the part of a person the LiDAR sees
HEADING_MAX_POINTS = 160  # the L-shape criteria sum over at most this many points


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
    # Python floats: this is per frame, and numpy's overhead on 3-vectors is most of its cost
    x, y, z = (float(c) for c in up)
    n = math.sqrt(x * x + y * y + z * z)
    x, y, z = x / n, y / n, z / n
    r = (1.0, 0.0, 0.0) if abs(x) < 0.9 else (0.0, 0.0, 1.0)
    along = r[0] * x + r[1] * y + r[2] * z
    a = (r[0] - along * x, r[1] - along * y, r[2] - along * z)
    na = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    a = (a[0] / na, a[1] / na, a[2] / na)
    b = (y * a[2] - z * a[1], z * a[0] - x * a[2], x * a[1] - y * a[0])  # up x e_a
    return np.array([a, b, (x, y, z)])


def _closeness(q0: np.ndarray, q1: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
    """Closeness criterion (Zhang et al. 2017) of ground-plane points (x ``q0``, y ``q1``, each
    (N,) contiguous) for each heading (K,) given by its ``cos`` and ``sin``; (K, N) arrays so
    that every reduction runs along contiguous memory."""
    c1 = cos[:, None] * q0 + sin[:, None] * q1
    c2 = cos[:, None] * q1 - sin[:, None] * q0
    d1 = np.minimum(c1.max(axis=1)[:, None] - c1, c1 - c1.min(axis=1)[:, None])
    d2 = np.minimum(c2.max(axis=1)[:, None] - c2, c2 - c2.min(axis=1)[:, None])
    np.minimum(d1, d2, out=d1)
    np.maximum(d1, 0.05, out=d1)
    return (1.0 / d1).sum(axis=1)


_COARSE = np.radians(np.arange(0.0, 90.0, 6.0))
_COARSE_COS, _COARSE_SIN = np.cos(_COARSE), np.sin(_COARSE)
_FINE = np.radians(np.arange(-5.0, 6.0, 1.0))


def _best_heading(q0: np.ndarray, q1: np.ndarray) -> float:
    """L-shape fitting of ground-plane points (x ``q0``, y ``q1``, (N,) contiguous): the
    rectangle's heading in [0, pi/2), searched every 6 degrees, then every degree around the
    best."""
    coarse = _COARSE[int(np.argmax(_closeness(q0, q1, _COARSE_COS, _COARSE_SIN)))]
    fine = coarse + _FINE
    best = fine[int(np.argmax(_closeness(q0, q1, np.cos(fine), np.sin(fine))))]
    return float(np.mod(best, np.pi / 2))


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
    q0, q1, h = dot3(points, basis[0]), dot3(points, basis[1]), dot3(points, basis[2])
    n = q0.shape[0]
    small = max(prior.length_m, prior.width_m) < 1.0
    if n < 3 or small:
        # Too few points, or an object too small for its sides to show (people, cones):
        # face the sensor, so the nearest point is the middle of the front face.
        theta = math.atan2(float(q1.sum()) / n, float(q0.sum()) / n) % (math.pi / 2)
    else:  # heading from at most HEADING_MAX_POINTS (evenly picked): the criterion sums them
        step = max(1, n // HEADING_MAX_POINTS)
        theta = _best_heading(q0[::step].copy(), q1[::step].copy())
    cos, sin = math.cos(theta), math.sin(theta)
    axes = np.array([[cos, sin], [-sin, cos]])
    coords = (q0 * cos + q1 * sin, q1 * cos - q0 * sin)
    spans = [_robust_span(c, quantile) for c in coords]
    ext = [hi - lo for lo, hi in spans]
    view = (float(coords[0].sum()) / n, float(coords[1].sum()) / n)  # their means
    if max(ext) > 1.2 * prior.width_m:
        length_axis = 0 if ext[0] >= ext[1] else 1
    else:  # one face seen: the axis along the viewing ray is the object's length
        length_axis = 0 if abs(view[0]) >= abs(view[1]) else 1
    targets = [prior.width_m, prior.width_m]
    targets[length_axis] = prior.length_m
    full = [_extend(lo, hi, t, small) for (lo, hi), t in zip(spans, targets, strict=True)]
    if side_rays is not None:
        full = _fit_inside_rays(full, spans, axes, basis, side_rays)
    mid = [(a + b) / 2 for a, b in full]
    c_a = mid[0] * cos - mid[1] * sin  # (mid @ axes): the centre on the ground axes
    c_b = mid[0] * sin + mid[1] * cos
    top = float(h.max())
    bottom = float(h.min()) if ground_offset is None else min(float(h.min()), ground_offset)
    if top - bottom < 0.5 * prior.height_m:
        bottom = top - prior.height_m
    center = c_a * basis[0] + c_b * basis[1] + (top + bottom) / 2 * basis[2]
    # Nearest point of the box to the origin: per axis, the gap from 0 to the span.
    gaps = [max(lo, 0.0, -hi) for lo, hi in spans] + [max(bottom, 0.0, -top)]
    distance = math.sqrt(sum(g * g for g in gaps))
    if small:  # a person's box front is ahead of the body the LiDAR sees (arms, legs)
        distance = max(distance - (prior.width_m - TORSO_DEPTH_M) / 2, 0.0)
    return center, distance


def _fit_inside_rays(full, spans, axes, basis, side_rays):
    """Slide the completed rectangle along each axis, within what keeps the visible points
    inside it, so that it lies between the two side rays of its 2-D box (ground plane).
    (Two-vectors as Python floats: numpy's per-call cost dwarfs arithmetic this small.)"""
    origin, left, right = side_rays
    b0, b1 = basis[0].tolist(), basis[1].tolist()
    (a00, a01), (a10, a11) = axes.tolist()

    def on_axes(v):  # (v @ basis[0], v @ basis[1]) @ axes.T
        v = v.tolist()
        g0 = v[0] * b0[0] + v[1] * b0[1] + v[2] * b0[2]
        g1 = v[0] * b1[0] + v[1] * b1[1] + v[2] * b1[2]
        return g0 * a00 + g1 * a01, g0 * a10 + g1 * a11

    o = on_axes(origin)
    d_left, d_right = on_axes(left), on_axes(right)
    # Inward normals of the two side lines (the frustum lies between them).
    n_left = (-d_left[1], d_left[0])
    n_right = (d_right[1], -d_right[0])
    if n_left[0] * d_right[0] + n_left[1] * d_right[1] < 0:
        n_left, n_right = (-n_left[0], -n_left[1]), (-n_right[0], -n_right[1])
    full = [list(f) for f in full]
    for axis in range(2):
        corners = [(a - o[0], b - o[1]) for a in full[0] for b in full[1]]
        lo_shift = spans[axis][1] - full[axis][1]  # <= 0: keep the visible points inside
        hi_shift = spans[axis][0] - full[axis][0]  # >= 0
        # A face turned to the sensor is seen: the box never grows in front of it.
        if spans[axis][0] - o[axis] >= 0:
            lo_shift = max(lo_shift, spans[axis][0] - full[axis][0])
        elif spans[axis][1] - o[axis] <= 0:
            hi_shift = min(hi_shift, spans[axis][1] - full[axis][1])
        shift = 0.0
        for n in (n_left, n_right):
            gap = min(c0 * n[0] + c1 * n[1] for c0, c1 in corners)
            if gap < 0 and abs(n[axis]) > 1e-6:
                shift += -gap / n[axis]
        shift = min(max(shift, lo_shift), hi_shift)
        full[axis] = [full[axis][0] + shift, full[axis][1] + shift]
    return [tuple(f) for f in full]


# heading_spread: headings HEADING_STEP_DEG apart whose L-shape criterion is within
# HEADING_SUPPORT of the best are supported by the points about as well (chosen on the 18
# labelled KITTI frames, docs/benchmarks.md); at most HEADING_MAX_POINTS points, evenly
# picked as the heading fit picks them.
HEADING_SUPPORT = 0.95
HEADING_STEP_DEG = 2.0
_SPREAD = np.radians(np.arange(0.0, 90.0, HEADING_STEP_DEG))
# float32: micrometres at these ranges, and several times faster here
_SPREAD_COS, _SPREAD_SIN = np.cos(_SPREAD).astype(np.float32), np.sin(_SPREAD).astype(np.float32)


def heading_spread(
    points: np.ndarray, basis: np.ndarray, prior: ClassPrior, quantile: float = 0.02
) -> float:
    """How much a rigid object's distance changes over the headings its points support.

    The distance is to the nearest point of the rectangle fitted to the points (in the ground
    plane), which turns with the fitted heading. Every heading (``HEADING_STEP_DEG`` apart)
    whose L-shape criterion (the one :func:`object_box` maximises) is within
    ``HEADING_SUPPORT`` of the best is supported by the points about as well; the result is
    the largest change of the distance from the best heading's over them (metres): large for
    a car seen end-on with its side at grazing incidence, 0 for a clean L-shape. The
    fusion's ``ObjectDiagnostics.heading_spread_m``.

    Args:
        points: (N, 3) the object's points in the reference frame (origin at the sensor).
        basis: (3, 3) :func:`ground_basis` of the reference frame's up direction.
        prior: the object's class; a person class (narrower than 1 m) has no rectangle: 0.
        quantile: the rectangle spans the points between these quantiles (as the fit).
    Raises:
        DataError: ``points`` is not an (N, 3) finite array.
    """
    points = as_points(points)
    n_all = points.shape[0]
    if prior.width_m < 1.0 or n_all < 3:
        return 0.0
    picked = points[:: max(1, n_all // HEADING_MAX_POINTS)]
    q0 = dot3(picked, basis[0]).astype(np.float32)
    q1 = dot3(picked, basis[1]).astype(np.float32)
    score = _closeness(q0, q1, _SPREAD_COS, _SPREAD_SIN)
    supported = np.flatnonzero(score >= HEADING_SUPPORT * score.max())
    best = int(np.flatnonzero(supported == int(np.argmax(score)))[0])
    # The rectangle spanned by the points (between their quantiles) at each supported heading,
    # and the range to its nearest point.
    cos, sin = _SPREAD_COS[supported][:, None], _SPREAD_SIN[supported][:, None]
    n = q0.size
    k = int(quantile * (n - 1)) if n >= 20 else 0
    gaps = []
    for along in (cos * q0 + sin * q1, cos * q1 - sin * q0):
        ends = np.sort(along, axis=1)[:, [k, n - 1 - k]]
        gaps.append(np.maximum(np.maximum(ends[:, 0], 0.0), -ends[:, 1]))
    distance = np.hypot(gaps[0], gaps[1])
    return float(np.abs(distance - distance[best]).max())
