"""Fusion's ground rejection: the plane [a, b, c, e] (a x + b y + c z + e = 0, normal up)
from the core tilt-limited RANSAC, and the ground mask."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.fusion.ground import GroundSettings, fit_ground_plane, ground_mask
from lidarcam.plane import fit_ground_ransac

SENSOR_HEIGHT_M = 1.73


def street(seed: int = 0, tilt_deg: float = 0.0, n_ground: int = 4000) -> np.ndarray:
    """(N, 3) LiDAR points: a ground plane 1.73 m below the sensor (turned by tilt_deg about
    the y axis), a car-sized box and a wall; 2 cm noise."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform([2.0, -15.0], [40.0, 15.0], (n_ground, 2))
    t = np.radians(tilt_deg)
    ground = np.c_[xy, -SENSOR_HEIGHT_M + np.tan(t) * xy[:, 0] + rng.normal(0, 0.02, n_ground)]
    car = rng.uniform([8.0, -1.0, -SENSOR_HEIGHT_M + 0.3], [12.0, 1.0, -0.2], (800, 3))
    wall = np.c_[rng.uniform(5, 40, 1500), np.full(1500, 8.0), rng.uniform(-1.7, 3.0, 1500)]
    return np.vstack([ground, car, wall])


def test_recovers_the_ground_plane_in_the_fusion_convention():
    pts = street()
    plane = fit_ground_plane(pts)
    assert plane.shape == (4,)
    np.testing.assert_allclose(plane[:3], [0, 0, 1], atol=5e-3)
    assert np.linalg.norm(plane[:3]) == pytest.approx(1.0)
    assert plane[3] == pytest.approx(SENSOR_HEIGHT_M, abs=0.02)  # n . p + e = 0
    height = pts @ plane[:3] + plane[3]
    assert np.abs(height[:4000]).max() < 0.15


def test_the_plane_is_the_core_fit_with_the_offset_negated():
    """fit_ground_plane = the core fitter (n . p = d) on the lower 40 % of the points, at most
    ``sample`` of them drawn with the same generator, then [n, -d]."""
    pts = street(seed=1)
    settings = GroundSettings(sample=500)
    plane = fit_ground_plane(pts, settings, seed=3)
    rng = np.random.default_rng(3)
    low = np.flatnonzero(pts[:, 2] <= np.percentile(pts[:, 2], 40))
    cand = pts[rng.choice(low, 500, replace=False)]
    normal, d, _ = fit_ground_ransac(
        cand,
        np.array([0.0, 0.0, 1.0]),
        settings.inlier_m,
        settings.max_tilt_deg,
        rng,
        n_iterations=settings.iterations,
        max_eval_points=None,
        refine_iterations=1,
        min_hypothesis_inliers=30,
        tilt_fallback="through_inliers",
    )
    np.testing.assert_array_equal(plane, np.append(normal, -d))


def test_the_fit_is_seeded():
    pts = street(seed=2)
    np.testing.assert_array_equal(fit_ground_plane(pts, seed=5), fit_ground_plane(pts, seed=5))


def test_a_tilted_ground_within_the_limit_and_beyond():
    tilted = street(seed=3, tilt_deg=8.0)
    plane = fit_ground_plane(tilted)
    tilt = np.degrees(np.arccos(plane[2]))
    assert tilt == pytest.approx(8.0, abs=0.5) and plane[0] < 0  # the ground rises along x
    # 4 deg limit: at best a strip of the slope that is level within 4 deg, never the slope
    strip = fit_ground_plane(tilted, GroundSettings(max_tilt_deg=4.0))
    assert strip is not None and np.degrees(np.arccos(strip[2])) <= 4.0
    assert (np.abs(tilted[:4000] @ strip[:3] + strip[3]) < 0.08).mean() < 0.5


def test_up_may_be_any_axis():
    pts = street(seed=4)[:, [2, 0, 1]]  # the LiDAR's up is its x axis
    plane = fit_ground_plane(pts, GroundSettings(up=(1.0, 0.0, 0.0)))
    np.testing.assert_allclose(plane[:3], [1, 0, 0], atol=5e-3)


def test_no_plane_for_few_points_or_no_ground():
    assert fit_ground_plane(street()[:49]) is None
    rng = np.random.default_rng(6)
    scatter = rng.uniform(-20, 20, (2000, 3))  # no 8 cm band holds 30 points and 5 %
    assert fit_ground_plane(scatter) is None


def test_ground_mask_uses_the_clearance():
    plane = np.array([0.0, 0.0, 1.0, SENSOR_HEIGHT_M])
    pts = np.array([[5.0, 0.0, -1.73], [5.0, 0.0, -1.6], [5.0, 0.0, -1.5], [5.0, 0.0, -2.0]])
    np.testing.assert_array_equal(ground_mask(pts, plane, 0.2), [True, True, False, True])
    np.testing.assert_array_equal(ground_mask(pts, None, 0.2), [False] * 4)
