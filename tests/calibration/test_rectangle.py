"""2-D rectangles in a plane: signed distance, the known-size rectangle fit from scan-line
ends, the densest window, convex hull diameter and width."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.calibration.rectangle import (
    convex_hull_2d,
    densest_window,
    diameter_and_width,
    fit_rectangle_2d,
    rectangle_sdf,
)


def rotation(theta: float) -> np.ndarray:
    return np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])


def scan_lines(centre, theta, half, spacing=0.07):
    """Edge points (run ends) and all points of horizontal scan lines across a rectangle."""
    edges, points = [], []
    rot = rotation(theta)
    for y in np.arange(-0.5, 0.5, spacing):
        xs = np.linspace(-1, 1, 2001)
        q = np.stack([xs, np.full_like(xs, y)], axis=1) + centre
        local = (q - centre) @ rot
        inside = np.all(np.abs(local) <= half, axis=1)
        if inside.sum() >= 2:
            run = q[inside]
            points.append(run)
            edges += [run[0], run[-1]]
    return np.array(edges), np.vstack(points)


def test_rectangle_sdf_signs():
    q = np.array([[0.0, 0.0], [0.5, 0.0], [0.3, 0.0], [0.4, 0.5]])
    sd = rectangle_sdf(q, np.zeros(2), 0.0, np.array([0.3, 0.4]))
    np.testing.assert_allclose(sd, [-0.3, 0.2, 0.0, np.hypot(0.1, 0.1)], atol=1e-12)


def test_rectangle_sdf_follows_the_rectangle_angle():
    half = np.array([0.3, 0.1])
    q = np.array([[0.0, 0.3], [0.3, 0.0]])  # on the long axis once turned a quarter turn
    np.testing.assert_allclose(
        rectangle_sdf(q, np.zeros(2), np.pi / 2, half), [0.0, 0.2], atol=1e-12
    )


@pytest.mark.parametrize("theta_deg", [0.0, 30.0, 45.0, 100.0])
def test_fit_rectangle_recovers_pose_from_scan_line_ends(theta_deg):
    rng = np.random.default_rng(int(theta_deg))
    half = np.array([0.305, 0.425])
    theta = np.radians(theta_deg)
    centre = np.array([0.05, -0.03])
    edges, points = scan_lines(centre, theta, half)
    edges = edges + rng.normal(0, 0.003, edges.shape)
    fit = fit_rectangle_2d(edges, points, (0.61, 0.85))
    err = fit.centre - centre
    if theta_deg == 0.0:  # upright: between the outermost lines, +/- half a line spacing
        assert abs(err[0]) < 0.005 and abs(err[1]) <= 0.035
    else:
        assert np.linalg.norm(err) < 0.01
    d_theta = (fit.theta_rad - theta + np.pi / 2) % np.pi - np.pi / 2
    assert abs(np.degrees(d_theta)) < 1.5
    assert fit.edge_rms_m < 0.01
    assert 0.0 <= fit.theta_rad < np.pi


def test_screening_fit_is_the_best_grid_angle():
    half = np.array([0.305, 0.425])
    edges, points = scan_lines(np.zeros(2), np.radians(40.0), half)
    coarse = fit_rectangle_2d(edges, points, (0.61, 0.85), n_refine=0)
    fine = fit_rectangle_2d(edges, points, (0.61, 0.85), n_refine=2)
    assert np.degrees(coarse.theta_rad) % 5.0 == pytest.approx(0.0, abs=1e-9)
    assert abs(np.degrees(coarse.theta_rad) - 40.0) <= 5.0
    assert fine.edge_rms_m <= coarse.edge_rms_m
    w, h = fine.extent_m  # extent of the edge points along the fitted axes
    assert w == pytest.approx(0.61, abs=0.02) and h == pytest.approx(0.85, abs=0.08)
    assert fine.outside_max_m < 0.01


def test_densest_window_cuts_a_stand_off_the_board():
    rng = np.random.default_rng(4)
    board = rng.uniform([-0.3, -0.4], [0.3, 0.4], (600, 2))
    post = np.c_[rng.uniform(-0.02, 0.02, 100), rng.uniform(-1.5, -0.45, 100)]
    keep = densest_window(np.vstack([board, post]), (0.61, 0.85), margin_m=0.04)
    assert keep[:600].all()
    assert keep[600:].mean() < 0.1


def test_convex_hull_diameter_and_width_of_a_rectangle():
    rng = np.random.default_rng(2)
    q = rng.uniform([-0.3, -0.4], [0.3, 0.4], (500, 2))
    q = np.vstack([q, [[-0.3, -0.4], [0.3, -0.4], [0.3, 0.4], [-0.3, 0.4]]]) @ rotation(0.7).T
    hull = convex_hull_2d(q)
    assert 4 <= len(hull) < 20
    diameter, width = diameter_and_width(hull)
    assert diameter == pytest.approx(1.0, abs=1e-6)
    assert width == pytest.approx(0.6, abs=1e-6)
    few = np.array([[0.0, 0.0], [1.0, 0.0]])
    np.testing.assert_array_equal(convex_hull_2d(few), few)
    assert diameter_and_width(few) == (1.0, 0.0)  # a segment: no width


def test_sdf_jacobian_matches_finite_differences():
    from lidarcam.calibration.rectangle import _sdf_jacobian

    rng = np.random.default_rng(3)
    q = rng.uniform(-0.6, 0.6, (200, 2))
    half, params = np.array([0.305, 0.425]), np.array([0.02, -0.01, 0.4])
    for outside_only in (False, True):

        def f(p, outside_only=outside_only):
            sd = rectangle_sdf(q, p[:2], p[2], half)
            return np.maximum(sd, 0.0) if outside_only else sd

        numeric = np.stack(
            [(f(params + h) - f(params - h)) / 2e-7 for h in np.eye(3) * 1e-7], axis=1
        )
        analytic = _sdf_jacobian(q, params[:2], params[2], half, outside_only)
        np.testing.assert_allclose(analytic, numeric, atol=1e-5)
