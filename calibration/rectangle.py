"""Rectangles in a plane's 2-D coordinates: the fit of a rectangle of known size (centre and
in-plane angle) to a board's edge points, the densest window of that size, and the
diameter and width of a convex hull.

Pure functions on (N, 2) float64 arrays of in-plane coordinates (metres).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import least_squares

from lidarcam.board import box_sdf, box_sdf_gradient


def rectangle_sdf(q: np.ndarray, centre: np.ndarray, theta: float, half: np.ndarray) -> np.ndarray:
    """Signed distance (metres, > 0 outside) of 2-D points (N, 2) to a rectangle.

    The rectangle has centre (2,), half sizes ``half`` (2,) along its own axes, and its
    first axis at angle ``theta`` (radians) from the 2-D x axis.
    """
    return box_sdf(_rotate(q - centre, theta), half)


def _sdf_jacobian(q, centre, theta, half, outside_only: bool) -> np.ndarray:
    """(N, 3) derivatives of :func:`rectangle_sdf` w.r.t. (cx, cy, theta).

    With outside_only, the derivatives of max(sdf, 0) (zero for points inside).
    """
    c, s = np.cos(theta), np.sin(theta)
    local = _rotate(q - centre, theta)
    x, y = local.T
    gx, gy = box_sdf_gradient(local, half).T
    if outside_only:
        outside = box_sdf(local, half) > 0
        gx, gy = gx * outside, gy * outside
    # x = dx c + dy s, y = -dx s + dy c, (dx, dy) = q - centre
    return np.stack([-gx * c + gy * s, -gx * s - gy * c, gx * y - gy * x], axis=1)


def _rotate(q: np.ndarray, theta: float) -> np.ndarray:
    """2-D points (N, 2) expressed in axes rotated by theta."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([q[:, 0] * c + q[:, 1] * s, -q[:, 0] * s + q[:, 1] * c], axis=1)


def _grid_starts(edges_q, points_q, half, loss_scale_m, inside_weight, angle_step_deg):
    """Robust cost of the rectangle at every grid angle, centred on the edges' extent.

    Returns a list of (cost, theta, centre (2,)) sorted by cost. Vectorised over angles.
    """
    thetas = np.radians(np.arange(0.0, 180.0, angle_step_deg))
    c, s = np.cos(thetas)[:, None], np.sin(thetas)[:, None]  # (A, 1)

    def local(q):  # (A, N) x and y in each rotated frame
        return q[:, 0] * c + q[:, 1] * s, -q[:, 0] * s + q[:, 1] * c

    ex, ey = local(edges_q)
    mx = (ex.min(axis=1) + ex.max(axis=1)) / 2.0
    my = (ey.min(axis=1) + ey.max(axis=1)) / 2.0

    def sdf(x, y):
        ax = np.abs(x - mx[:, None]) - half[0]
        ay = np.abs(y - my[:, None]) - half[1]
        out = np.hypot(np.maximum(ax, 0.0), np.maximum(ay, 0.0))
        return out + np.minimum(np.maximum(ax, ay), 0.0)

    r_edge = sdf(ex, ey)
    px, py = local(points_q)
    r_in = inside_weight * np.maximum(sdf(px, py), 0.0)
    res = np.concatenate([r_edge, r_in], axis=1)
    cost = np.sum(2.0 * (np.sqrt(1.0 + (res / loss_scale_m) ** 2) - 1.0), axis=1)
    centres = np.stack([mx * c[:, 0] - my * s[:, 0], mx * s[:, 0] + my * c[:, 0]], axis=1)
    order = np.argsort(cost, kind="stable")
    return [(float(cost[i]), float(thetas[i]), centres[i]) for i in order]


@dataclass(frozen=True)
class RectangleFit:
    """A w x h rectangle fitted in a plane's 2-D coordinates.

    Attributes:
        centre: (2,) centre (metres, plane coordinates).
        theta_rad: angle of the rectangle's width axis from the plane's first axis.
        edge_rms_m: RMS distance of the edge points to the rectangle boundary.
        extent_m: (2,) extent of the edge points along the width and height axes.
        outside_max_m: largest distance of a board point outside the rectangle.
    """

    centre: np.ndarray
    theta_rad: float
    edge_rms_m: float
    extent_m: np.ndarray
    outside_max_m: float


def fit_rectangle_2d(
    edges_q: np.ndarray,
    points_q: np.ndarray,
    size_wh_m: tuple[float, float],
    loss_scale_m: float = 0.01,
    inside_weight: float = 1.0,
    prior_weight: float = 0.02,
    angle_step_deg: float = 5.0,
    n_refine: int = 2,
) -> RectangleFit:
    """Fit a rectangle of known size (pose = centre + in-plane angle) to 2-D edge points.

    Minimises, with a soft-L1 loss of scale ``loss_scale_m``: the signed distances of the
    edge points (E, 2) to the rectangle boundary, plus ``inside_weight`` times how far each
    board point (K, 2) lies outside the rectangle, plus a weak pull (``prior_weight``)
    of the centre towards the middle of the points' extent (it only decides along
    directions the edges leave free, e.g. the vertical of an upright board between its top
    and bottom rings). All angles are tried on a ``angle_step_deg`` grid (the board's up
    direction is not known), then the best ``n_refine`` are refined with ``least_squares``
    (``n_refine=0``: the best grid pose, a cheap screening fit).

    Returns:
        RectangleFit (theta in [0, pi): a rectangle is symmetric under a half turn).
    """
    half = np.asarray(size_wh_m, dtype=np.float64) / 2.0

    def residuals(params: np.ndarray, prior: np.ndarray) -> np.ndarray:
        centre, theta = params[:2], params[2]
        r_edge = rectangle_sdf(edges_q, centre, theta, half)
        r_in = inside_weight * np.maximum(rectangle_sdf(points_q, centre, theta, half), 0.0)
        r_prior = prior_weight * (centre - prior)
        return np.concatenate([r_edge, r_in, r_prior])

    def jacobian(params: np.ndarray, prior: np.ndarray) -> np.ndarray:
        centre, theta = params[:2], params[2]
        j_edge = _sdf_jacobian(edges_q, centre, theta, half, outside_only=False)
        j_in = inside_weight * _sdf_jacobian(points_q, centre, theta, half, outside_only=True)
        j_prior = np.array([[prior_weight, 0.0, 0.0], [0.0, prior_weight, 0.0]])
        return np.vstack([j_edge, j_in, j_prior])

    starts = _grid_starts(edges_q, points_q, half, loss_scale_m, inside_weight, angle_step_deg)
    if n_refine <= 0:
        best = (0.0, np.r_[starts[0][2], starts[0][1]])
    else:
        best = None
        for _, theta0, c0 in starts[:n_refine]:
            sol = least_squares(
                residuals,
                np.r_[c0, theta0],
                jac=jacobian,
                args=(c0,),
                loss="soft_l1",
                f_scale=loss_scale_m,
            )
            if best is None or sol.cost < best[0]:
                best = (sol.cost, sol.x)
    centre, theta = best[1][:2], float(best[1][2]) % np.pi
    r_edge = rectangle_sdf(edges_q, centre, theta, half)
    local = _rotate(edges_q - centre, theta)
    outside = rectangle_sdf(points_q, centre, theta, half)
    return RectangleFit(
        centre=centre,
        theta_rad=theta,
        edge_rms_m=float(np.sqrt(np.mean(r_edge**2))),
        extent_m=local.max(axis=0) - local.min(axis=0),
        outside_max_m=float(max(outside.max(), 0.0)),
    )


def convex_hull_2d(q: np.ndarray) -> np.ndarray:
    """(H, 2) float64 convex-hull vertices of 2-D points (all points when fewer than 3)."""
    if len(q) < 3:
        return q
    hull = cv2.convexHull(q.astype(np.float32)).reshape(-1, 2).astype(np.float64)
    return hull if len(hull) >= 3 else q


def diameter_and_width(hull_q: np.ndarray) -> tuple[float, float]:
    """Diameter and minimal width (rotating calipers) of a 2-D convex polygon (H, 2)."""
    diff = hull_q[:, None] - hull_q[None]
    diameter = float(np.sqrt(np.max(np.einsum("ijk,ijk->ij", diff, diff))))
    edge = np.roll(hull_q, -1, axis=0) - hull_q
    length = np.linalg.norm(edge, axis=1)
    ok = length > 1e-12
    if not ok.any():
        return diameter, 0.0
    normal = np.stack([-edge[ok, 1], edge[ok, 0]], axis=1) / length[ok, None]
    dist = np.abs(np.einsum("ehk,ek->eh", hull_q[None] - hull_q[ok][:, None], normal))
    return diameter, float(dist.max(axis=1).min())


def densest_window(
    q: np.ndarray,
    size_wh_m: tuple[float, float],
    margin_m: float,
    bin_m: float = 0.025,
    angle_step_deg: float = 10.0,
) -> np.ndarray:
    """(N,) bool: the 2-D points inside the w x h window (any angle) that holds
    the most points, grown by ``margin_m``; among equally full placements, the middle one.
    Angles in ``angle_step_deg`` steps (the margin absorbs the rest; the fit that follows
    finds the exact angle).

    Counts come from a 2-D histogram and its summed-area table, per angle.
    """
    w, h = size_wh_m
    nw, nh = max(int(round(w / bin_m)), 1), max(int(round(h / bin_m)), 1)
    best = (-1, 0.0, np.zeros(2))
    for theta in np.radians(np.arange(0.0, 180.0, angle_step_deg)):
        r = _rotate(q, theta)
        lo = r.min(axis=0) - bin_m
        ij = np.floor((r - lo) / bin_m).astype(np.int64)
        shape = (max(ij[:, 0].max() + 2, nw + 1), max(ij[:, 1].max() + 2, nh + 1))
        hist = np.bincount(ij[:, 0] * shape[1] + ij[:, 1], minlength=shape[0] * shape[1])
        hist = hist.reshape(shape)
        sat = np.zeros((shape[0] + 1, shape[1] + 1), np.int64)
        sat[1:, 1:] = hist.cumsum(axis=0).cumsum(axis=1)
        counts = sat[nw:, nh:] - sat[:-nw, nh:] - sat[nw:, :-nh] + sat[:-nw, :-nh]
        top = int(counts.max())
        if top > best[0]:
            ties = np.argwhere(counts == top).mean(axis=0)  # window start bins
            start = lo + ties * bin_m
            best = (top, theta, start + np.array([nw, nh]) * bin_m / 2.0)
    _, theta, centre_rot = best
    r = _rotate(q, theta) - centre_rot
    return np.all(np.abs(r) <= np.array([w, h]) / 2.0 + margin_m, axis=1)


def determined_edges(
    edges_q: np.ndarray,
    centre: np.ndarray,
    theta: float,
    size_wh_m: tuple[float, float],
    corner_margin_m: float,
    min_points: int = 2,
) -> np.ndarray:
    """(4,) bool: which edges of a fitted w x h rectangle the ring end points determine.

    Edges in corner order ``(-w/2,-h/2) -> (w/2,-h/2) -> (w/2,h/2) -> (-w/2,h/2)``: edge k
    runs from corner k to corner k + 1 (0: y = -h/2, 1: x = +w/2, 2: y = +h/2, 3: x = -w/2
    in the rectangle's own axes). An end point (E, 2) lies on an edge when it is nearer to
    that edge than to any other by more than ``corner_margin_m`` (an end point near a corner
    could belong to either edge: it counts for none); an edge is determined when at least
    ``min_points`` end points lie on it, i.e. rings cross it (at an angle) rather than end
    at its corners. Rings parallel to an edge never end on it: such an edge is placed only
    by the board's known size, not by the data.
    """
    if len(edges_q) == 0:
        return np.zeros(4, bool)
    half = np.asarray(size_wh_m, dtype=np.float64) / 2.0
    x, y = _rotate(np.asarray(edges_q, dtype=np.float64) - centre, theta).T
    # distance of every end point to each edge's line (E, 4), in edge order
    dist = np.abs(np.stack([y + half[1], x - half[0], y - half[1], x + half[0]], axis=1))
    order = np.sort(dist, axis=1)
    on = (order[:, 1] - order[:, 0]) > corner_margin_m
    counts = np.bincount(np.argmin(dist, axis=1)[on], minlength=4)
    return counts >= min_points
