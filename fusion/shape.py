"""From the visible points of one object to its nearest-surface range and 3-D centre.

The centre is the visible surface completed by the class's typical extent: an L-shape
(rectangle) fit in the ground plane gives the object's axes and its visible edges; each
extent shorter than the class's is extended away from the sensor, because what the LiDAR sees
is the near side of the object.
"""

from __future__ import annotations

import math

import numpy as np

from lidarcam.errors import ConfigError
from lidarcam.fusion.arrays import numpy_sum, pairwise_sum, select_kth
from lidarcam.fusion.priors import ClassPrior
from lidarcam.geometry import as_points
from lidarcam.jit import njit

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


@njit
def _closeness(q0, q1, cos, sin):
    """Closeness criterion (Zhang et al. 2017) of ground-plane points (x ``q0``, y ``q1``, each
    (N,), N >= 1) for each heading (K,) given by its ``cos`` and ``sin``: (K,) in the points'
    dtype (float32 stays float32), the sum over the points of 1 / max(their distance to the
    nearest edge of the heading's bounding rectangle, 5 cm), summed in numpy's order."""
    n, k = q0.shape[0], cos.shape[0]
    one, floor = q0.dtype.type(1.0), q0.dtype.type(0.05)
    hi1, lo1, hi2, lo2 = np.empty((4, k), q0.dtype)
    for j in range(k):
        hi1[j] = lo1[j] = cos[j] * q0[0] + sin[j] * q1[0]
        hi2[j] = lo2[j] = cos[j] * q1[0] - sin[j] * q0[0]
    for i in range(1, n):  # the rectangles' edges: all headings at once (a vector loop)
        x0, x1 = q0[i], q1[i]
        for j in range(k):
            a, b = cos[j] * x0 + sin[j] * x1, cos[j] * x1 - sin[j] * x0
            hi1[j] = a if a > hi1[j] else hi1[j]
            lo1[j] = a if a < lo1[j] else lo1[j]
            hi2[j] = b if b > hi2[j] else hi2[j]
            lo2[j] = b if b < lo2[j] else lo2[j]
    w, score = np.empty_like(q0), np.empty(k, q0.dtype)
    ranges, sums = np.empty((64, 2), np.int64), np.empty(64, q0.dtype)
    for j in range(k):
        c, s, h1, l1, h2, l2 = cos[j], sin[j], hi1[j], lo1[j], hi2[j], lo2[j]
        for i in range(n):  # selects, not min/max: a vector loop
            a, b = c * q0[i] + s * q1[i], c * q1[i] - s * q0[i]
            d1 = h1 - a if h1 - a < a - l1 else a - l1
            d2 = h2 - b if h2 - b < b - l2 else b - l2
            d = d1 if d1 < d2 else d2
            w[i] = one / (d if d > floor else floor)
        score[j] = pairwise_sum(w, ranges, sums)
    return score


@njit
def _ground_coords(points, basis, step, dtype):
    """(x, y, up) coordinates ``(points[::step] @ basis.T).T`` of (N, 3) points: (3, M) of
    ``dtype`` (computed in float64 as numpy's ``dot3``, then rounded)."""
    m = (points.shape[0] + step - 1) // step
    q = np.empty((3, m), dtype)
    for i in range(m):
        x, y, z = points[i * step, 0], points[i * step, 1], points[i * step, 2]
        for r in range(3):
            q[r, i] = x * basis[r, 0] + y * basis[r, 1] + z * basis[r, 2]
    return q


@njit
def _box_heading(points, basis, step, coarse_cos, coarse_sin, fine_cos, fine_sin):
    """The ground coordinates (3, N) of the (N, 3) points, and the L-shape fit on every
    ``step``-th (``step`` 0: no fit): (coarse index, fine index) of the best heading, searched
    on the coarse headings then on the (coarse, fine) ones around the best; (-1, -1) and the
    sums of x and y (numpy's order) when not fitted."""
    q = _ground_coords(points, basis, 1, np.float64)
    if step == 0:
        return q, -1, -1, numpy_sum(q[0]), numpy_sum(q[1])
    q0, q1 = q[0, ::step].copy(), q[1, ::step].copy()
    coarse = np.argmax(_closeness(q0, q1, coarse_cos, coarse_sin))
    fine = np.argmax(_closeness(q0, q1, fine_cos[coarse], fine_sin[coarse]))
    return q, coarse, fine, 0.0, 0.0


_COARSE = np.radians(np.arange(0.0, 90.0, 6.0))
_COARSE_COS, _COARSE_SIN = np.cos(_COARSE), np.sin(_COARSE)
_FINE = np.radians(np.arange(-5.0, 6.0, 1.0))
# (coarse, fine) headings of the fine search around each coarse one, and their cos, sin (the
# same numbers as np.cos(coarse + _FINE) for one coarse heading: tests/fusion/test_shape_jit)
_FINE_ALL = _COARSE[:, None] + _FINE
_FINE_COS, _FINE_SIN = np.cos(_FINE_ALL), np.sin(_FINE_ALL)
_HEADINGS = np.mod(_FINE_ALL, np.pi / 2).tolist()  # the fitted heading in [0, pi/2)
_NO_RAYS = (np.empty(0),) * 3


@njit
def _ends(a, k):
    """(k-th smallest, k-th largest) of the (N,) array ``a`` (N > k, no NaN): exact order
    statistics (``np.partition``'s numbers); ``a`` is reordered."""
    n = a.shape[0]
    if n < 512 or 8 * (k + 1) > n:
        low = select_kth(a, k, 0, n - 1)
        if n - 1 - k > k:
            return low, select_kth(a, n - 1 - k, k + 1, n - 1)
        return low, select_kth(a, n - 1 - k, 0, k)
    # Few at each end: when at least k + 1 values are <= t, the k + 1 smallest are among
    # them; t from a sample of 128, so that a few times k + 1 are (else: the whole array).
    sample = a[:: n // 128].copy()
    m = sample.shape[0]
    expect = m * (k + 1) / n
    r = min(m - 1, int(expect + 3.0 * np.sqrt(expect) + 2.0))
    t_lo, t_hi = select_kth(sample, r, 0, m - 1), select_kth(sample, m - 1 - r, 0, m - 1)
    low, high = np.empty_like(a), np.empty_like(a)
    n_lo = n_hi = 0
    for i in range(n):  # no branch: every value is written, the count moves when it is in
        low[n_lo], high[n_hi] = a[i], a[i]
        n_lo += a[i] <= t_lo
        n_hi += a[i] >= t_hi
    lo = select_kth(low, k, 0, n_lo - 1) if n_lo > k else select_kth(a, k, 0, n - 1)
    if n_hi > k:
        return lo, select_kth(high, n_hi - 1 - k, 0, n_hi - 1)
    return lo, select_kth(a, n - 1 - k, 0, n - 1)


# Python's max(a, b) and min(a, b): the first unless the second is larger (smaller)
@njit
def _max(a, b):
    return b if b > a else a


@njit
def _min(a, b):
    return b if b < a else a


@njit
def _hilo(a):
    """(max, min) of the (N,) array ``a`` (N >= 1, no NaN): four running pairs, not one chain
    of dependent compares (numba's ``a.max()`` also tests every value for NaN)."""
    n = a.shape[0]
    h0 = h1 = h2 = h3 = l0 = l1 = l2 = l3 = a[0]
    for i in range(0, n - n % 4, 4):
        h0, h1, h2, h3 = _max(h0, a[i]), _max(h1, a[i + 1]), _max(h2, a[i + 2]), _max(h3, a[i + 3])
        l0, l1, l2, l3 = _min(l0, a[i]), _min(l1, a[i + 1]), _min(l2, a[i + 2]), _min(l3, a[i + 3])
    for i in range(n - n % 4, n):
        h0, l0 = _max(h0, a[i]), _min(l0, a[i])
    return _max(_max(h0, h1), _max(h2, h3)), _min(_min(l0, l1), _min(l2, l3))


@njit
def _extend(lo, hi, target, centred):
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


@njit
def _box_fit(q, cos, sin, quantile, size, small, ground, basis, origin, left, right):
    """:func:`object_box` from the points' ground coordinates ``q`` (3, N), N >= 1, and the
    heading (``cos``, ``sin``): ``size`` (width, length, height) of the class, ``small`` its
    "no sides" flag, ``ground`` offset (NaN: unknown), the side rays (3,) ``origin``, ``left``,
    ``right`` (empty: none). Returns (centre (3,), distance), by Python's float arithmetic."""
    n = q.shape[1]
    c0, c1 = np.empty(n), np.empty(n)
    for i in range(n):
        c0[i] = q[0, i] * cos + q[1, i] * sin
        c1[i] = q[1, i] * cos - q[0, i] * sin
    view0, view1 = numpy_sum(c0) / n, numpy_sum(c1) / n  # the mean point on the axes
    spans = np.empty((2, 2))
    if n >= 20:  # robust spans: between the quantiles
        k = int(quantile * (n - 1))
        spans[0, 0], spans[0, 1] = _ends(c0, k)
        spans[1, 0], spans[1, 1] = _ends(c1, k)
    else:
        spans[0, 1], spans[0, 0] = _hilo(c0)
        spans[1, 1], spans[1, 0] = _hilo(c1)
    ext0, ext1 = spans[0, 1] - spans[0, 0], spans[1, 1] - spans[1, 0]
    if _max(ext0, ext1) > 1.2 * size[0]:
        length_axis = 0 if ext0 >= ext1 else 1
    else:  # one face seen: the axis along the viewing ray is the object's length
        length_axis = 0 if abs(view0) >= abs(view1) else 1
    full = np.empty((2, 2))
    for axis in range(2):
        target = size[1] if axis == length_axis else size[0]
        full[axis, 0], full[axis, 1] = _extend(spans[axis, 0], spans[axis, 1], target, small)
    if origin.shape[0]:
        _fit_inside_rays(full, spans, cos, sin, basis, origin, left, right)
    mid0, mid1 = (full[0, 0] + full[0, 1]) / 2, (full[1, 0] + full[1, 1]) / 2
    c_a = mid0 * cos - mid1 * sin  # (mid @ axes): the centre on the ground axes
    c_b = mid0 * sin + mid1 * cos
    top, bottom = _hilo(q[2])
    if not np.isnan(ground):
        bottom = _min(bottom, ground)
    if top - bottom < 0.5 * size[2]:
        bottom = top - size[2]
    half = (top + bottom) / 2
    center = np.empty(3)
    for r in range(3):
        center[r] = c_a * basis[0, r] + c_b * basis[1, r] + half * basis[2, r]
    # Nearest point of the box to the origin: per axis, the gap from 0 to the span.
    square = 0.0
    for lo, hi in ((spans[0, 0], spans[0, 1]), (spans[1, 0], spans[1, 1]), (bottom, top)):
        gap = _max(_max(lo, 0.0), -hi)
        square += gap * gap
    distance = np.sqrt(square)
    if small:  # a person's box front is ahead of the body the LiDAR sees (arms, legs)
        distance = _max(distance - (size[0] - TORSO_DEPTH_M) / 2, 0.0)
    return center, distance


@njit
def _on_axes(v, basis, cos, sin):
    """(v @ basis[0], v @ basis[1]) @ axes.T, axes = [[cos, sin], [-sin, cos]]."""
    g0 = v[0] * basis[0, 0] + v[1] * basis[0, 1] + v[2] * basis[0, 2]
    g1 = v[0] * basis[1, 0] + v[1] * basis[1, 1] + v[2] * basis[1, 2]
    return g0 * cos + g1 * sin, g0 * -sin + g1 * cos


@njit
def _fit_inside_rays(full, spans, cos, sin, basis, origin, left, right):
    """Slide the completed rectangle ``full`` (2, 2) (in place) along each axis, within what
    keeps the visible points (``spans``) inside it, so that it lies between the two side rays
    of its 2-D box (ground plane; heading ``cos``, ``sin``)."""
    o = _on_axes(origin, basis, cos, sin)
    d_left, d_right = _on_axes(left, basis, cos, sin), _on_axes(right, basis, cos, sin)
    # Inward normals of the two side lines (the frustum lies between them).
    n_left = (-d_left[1], d_left[0])
    n_right = (d_right[1], -d_right[0])
    if n_left[0] * d_right[0] + n_left[1] * d_right[1] < 0:
        n_left, n_right = (-n_left[0], -n_left[1]), (-n_right[0], -n_right[1])
    for axis in range(2):
        lo_shift = spans[axis, 1] - full[axis, 1]  # <= 0: keep the visible points inside
        hi_shift = spans[axis, 0] - full[axis, 0]  # >= 0
        # A face turned to the sensor is seen: the box never grows in front of it.
        if spans[axis, 0] - o[axis] >= 0:
            lo_shift = _max(lo_shift, spans[axis, 0] - full[axis, 0])
        elif spans[axis, 1] - o[axis] <= 0:
            hi_shift = _min(hi_shift, spans[axis, 1] - full[axis, 1])
        shift = 0.0
        for n in (n_left, n_right):
            gap = np.inf  # the least over the corners (finite: Python's min of them)
            for a in (full[0, 0], full[0, 1]):
                for b in (full[1, 0], full[1, 1]):
                    gap = _min(gap, (a - o[0]) * n[0] + (b - o[1]) * n[1])
            if gap < 0 and abs(n[axis]) > 1e-6:
                shift += -gap / n[axis]
        shift = _min(_max(shift, lo_shift), hi_shift)
        full[axis, 0] += shift
        full[axis, 1] += shift


def _check_quantile(quantile: float) -> None:
    if not 0.0 <= quantile <= 1.0:  # the compiled loops index by it, unchecked
        raise ConfigError(f"quantile: expected a number in [0, 1], got {quantile}")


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
    Raises:
        ConfigError: ``quantile`` is not in [0, 1].
    """
    _check_quantile(quantile)
    small = max(prior.length_m, prior.width_m) < 1.0
    n = points.shape[0]
    # heading from at most HEADING_MAX_POINTS (evenly picked): the criterion sums them
    step = 0 if n < 3 or small else max(1, n // HEADING_MAX_POINTS)
    q, coarse, fine, sum0, sum1 = _box_heading(
        points, basis, step, _COARSE_COS, _COARSE_SIN, _FINE_COS, _FINE_SIN
    )
    if step == 0:
        # Too few points, or an object too small for its sides to show (people, cones):
        # face the sensor, so the nearest point is the middle of the front face.
        theta = math.atan2(sum1 / n, sum0 / n) % (math.pi / 2)
    else:
        theta = _HEADINGS[coarse][fine]
    cos, sin = math.cos(theta), math.sin(theta)
    size = (float(prior.width_m), float(prior.length_m), float(prior.height_m))
    ground = math.nan if ground_offset is None else float(ground_offset)
    rays = _NO_RAYS if side_rays is None else side_rays
    return _box_fit(q, cos, sin, float(quantile), size, small, ground, basis, *rays)


# heading_spread: headings HEADING_STEP_DEG apart whose L-shape criterion is within
# HEADING_SUPPORT of the best are supported by the points about as well (chosen on the 18
# labelled KITTI frames, docs/benchmarks.md); at most HEADING_MAX_POINTS points, evenly
# picked as the heading fit picks them.
HEADING_SUPPORT = 0.95
HEADING_STEP_DEG = 2.0
_SPREAD = np.radians(np.arange(0.0, 90.0, HEADING_STEP_DEG))
# float32: micrometres at these ranges, and several times faster here
_SPREAD_COS, _SPREAD_SIN = np.cos(_SPREAD).astype(np.float32), np.sin(_SPREAD).astype(np.float32)
_SUPPORT = np.float32(HEADING_SUPPORT)  # the criterion's float32 sums are compared in float32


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
        ConfigError: ``quantile`` is not in [0, 1].
    """
    return heading_spread_valid(as_points(points), basis, prior, quantile)


def heading_spread_valid(
    points: np.ndarray, basis: np.ndarray, prior: ClassPrior, quantile: float = 0.02
) -> float:
    """:func:`heading_spread` of (N, 3) points already validated (finite: the fusion's own
    points; no check, for the hot path)."""
    _check_quantile(quantile)
    n_all = points.shape[0]
    if prior.width_m < 1.0 or n_all < 3:
        return 0.0
    step = max(1, n_all // HEADING_MAX_POINTS)
    q = float(quantile)
    return float(_spread(points, basis, step, _SPREAD_COS, _SPREAD_SIN, _SUPPORT, q))


@njit
def _spread(points, basis, step, cos, sin, support, quantile):
    """:func:`heading_spread` of every ``step``-th of the (N, 3) points (at least 3 picked),
    over the headings (K,) of float32 ``cos``, ``sin``: the ground coordinates rounded to
    float32 and float32 from there on, as numpy computes it."""
    q = _ground_coords(points, basis, step, np.float32)
    q0, q1 = q[0], q[1]  # contiguous rows
    n = q0.shape[0]
    score = _closeness(q0, q1, cos, sin)
    best = np.argmax(score)
    bar = support * score[best]
    # The rectangle spanned by the points (between their quantiles) at each supported heading,
    # and the range to its nearest point.
    k = int(quantile * (n - 1)) if n >= 20 else 0
    zero = np.float32(0.0)
    along0, along1 = np.empty_like(q0), np.empty_like(q0)
    distance = np.empty_like(score)
    for j in range(score.shape[0]):
        if not score[j] >= bar:
            continue
        c, s = cos[j], sin[j]
        for i in range(n):
            along0[i] = c * q0[i] + s * q1[i]
            along1[i] = c * q1[i] - s * q0[i]
        lo0, hi0 = _ends(along0, k)
        lo1, hi1 = _ends(along1, k)
        distance[j] = np.hypot(_max(_max(lo0, zero), -hi0), _max(_max(lo1, zero), -hi1))
    spread = zero
    for j in range(score.shape[0]):
        if score[j] >= bar:
            spread = _max(spread, abs(distance[j] - distance[best]))
    return spread
