"""The plane fitter: least squares, RANSAC with outliers, the tilt-limited ground RANSAC
(tilt limit, orientation, the n . p = d convention, refinement and fallbacks), in-plane
axes."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.errors import ConfigError
from lidarcam.plane import (
    fit_ground_ransac,
    fit_plane_lsq,
    fit_plane_ransac,
    orient_normal,
    plane_basis,
)

UP = np.array([0.0, 0.0, 1.0])


def tilted_ground(rng, tilt_deg: float, height_m: float = -1.5, n: int = 600) -> np.ndarray:
    """(n, 3) points of a plane through (0, 0, height_m), its normal turned tilt_deg about x,
    with 1 cm noise along the normal."""
    t = np.radians(tilt_deg)
    normal = np.array([0.0, -np.sin(t), np.cos(t)])
    e1 = np.array([1.0, 0.0, 0.0])
    e2 = np.cross(normal, e1)
    uv = rng.uniform(-10, 10, (n, 2))
    noise = rng.normal(0, 0.01, n)
    return np.array([0, 0, height_m]) + uv[:, :1] * e1 + uv[:, 1:] * e2 + noise[:, None] * normal


def test_lsq_plane_convention_and_orientation():
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-1, 1, (50, 2)), np.full(50, 2.0)]
    normal, d = fit_plane_lsq(pts)
    np.testing.assert_allclose(np.abs(normal), [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(pts @ normal, d, atol=1e-12)  # n . p = d on the plane
    up_normal, up_d = orient_normal(normal, d, np.array([0.0, 0.0, 10.0]))
    assert up_normal[2] > 0 and up_d == pytest.approx(2.0)
    down_normal, down_d = orient_normal(normal, d, np.zeros(3))
    assert down_normal[2] < 0 and down_d == pytest.approx(-2.0)
    assert np.zeros(3) @ down_normal - down_d > 0  # the origin on the positive side


def test_ransac_finds_the_dominant_plane():
    rng = np.random.default_rng(1)
    plane = np.c_[rng.uniform(-1, 1, (300, 2)), rng.normal(0, 0.005, 300)]
    clutter = rng.uniform(-1, 1, (100, 3))
    normal, d, inliers = fit_plane_ransac(np.vstack([plane, clutter]), 0.02, rng)
    assert abs(abs(normal[2]) - 1) < 1e-3 and abs(d) < 0.01
    assert inliers[:300].mean() > 0.98 and inliers[300:].mean() < 0.1


def test_ransac_is_deterministic_and_scores_a_subset_of_large_clouds():
    rng = np.random.default_rng(2)
    pts = tilted_ground(rng, 0.0, n=5000)
    a = fit_plane_ransac(pts, 0.05, np.random.default_rng(3), max_eval_points=1000)
    b = fit_plane_ransac(pts, 0.05, np.random.default_rng(3), max_eval_points=1000)
    assert np.array_equal(a[0], b[0]) and a[1] == b[1] and np.array_equal(a[2], b[2])
    assert a[2].mean() > 0.99


def test_ransac_returns_none_without_a_plane():
    rng = np.random.default_rng(4)
    assert fit_plane_ransac(np.zeros((2, 3)), 0.1, rng) is None
    same = np.ones((10, 3))  # every triple degenerate
    assert fit_plane_ransac(same, 0.1, rng) is None
    pts = tilted_ground(rng, 0.0, n=100)
    assert fit_plane_ransac(pts, 0.05, rng, min_hypothesis_inliers=101) is None


def test_ransac_rejects_a_bad_fallback_name():
    with pytest.raises(ConfigError, match="tilt_fallback must be one of"):
        fit_plane_ransac(np.zeros((5, 3)), 0.1, np.random.default_rng(0), tilt_fallback="x")


@pytest.mark.parametrize("tilt_deg", [0.0, 4.0, -8.0])
def test_ground_ransac_recovers_a_tilted_ground_among_walls(tilt_deg):
    rng = np.random.default_rng(5)
    ground = tilted_ground(rng, tilt_deg)
    wall = np.c_[np.full(300, 4.0), rng.uniform(-5, 5, 300), rng.uniform(-1.5, 2, 300)]
    pts = np.vstack([ground, wall])
    normal, d, inliers = fit_ground_ransac(pts, UP, 0.05, 10.0, rng, n_iterations=100)
    t = np.radians(tilt_deg)
    np.testing.assert_allclose(normal, [0.0, -np.sin(t), np.cos(t)], atol=2e-3)
    assert normal @ UP > 0  # oriented up: points @ normal - d is the height
    assert d == pytest.approx(-1.5 * np.cos(t), abs=5e-3)
    assert inliers[:600].mean() > 0.99 and inliers[600:].mean() < 0.1
    height = pts @ normal - d
    assert np.abs(height[:600]).max() < 0.05 and height[600:].max() > 1.0


def test_ground_ransac_keeps_to_the_tilt_limit():
    rng = np.random.default_rng(6)
    steep = tilted_ground(rng, 20.0)
    assert fit_ground_ransac(steep, UP, 0.05, 10.0, rng, n_iterations=100) is None
    fit = fit_ground_ransac(steep, UP, 0.05, 25.0, rng, n_iterations=100)
    assert fit is not None and np.degrees(np.arccos(fit[0] @ UP)) == pytest.approx(20.0, abs=0.5)


def test_ground_ransac_is_sign_blind_to_the_hypotheses():
    """A ground below the sensor and one above (a ceiling seen by a flipped sensor): the
    normal always points along up, so d changes sign with the side."""
    rng = np.random.default_rng(7)
    below = tilted_ground(rng, 0.0, height_m=-2.0)
    above = below * [1, 1, -1]
    n_below, d_below, _ = fit_ground_ransac(below, UP, 0.05, 5.0, rng, n_iterations=50)
    n_above, d_above, _ = fit_ground_ransac(above, UP, 0.05, 5.0, rng, n_iterations=50)
    assert n_below @ UP > 0 and n_above @ UP > 0
    assert d_below == pytest.approx(-2.0, abs=5e-3) and d_above == pytest.approx(2.0, abs=5e-3)


def test_tilt_fallbacks_when_the_refined_normal_leaves_the_limit():
    """A noisy 8 deg slope, 7 deg limit: the best hypothesis is within the limit, its
    refinement is not. "keep" returns the hypothesis plane, "through_inliers" moves it
    through the inliers' centroid; the normal is the hypothesis' either way."""
    rng = np.random.default_rng(8)
    pts = tilted_ground(rng, 8.0, n=300)
    pts[:, 2] += rng.normal(0, 0.1, 300)
    results = [
        fit_ground_ransac(
            pts, UP, 0.5, 7.0, np.random.default_rng(9), n_iterations=64, tilt_fallback=mode
        )
        for mode in ("keep", "through_inliers")
    ]
    (n_keep, d_keep, in_keep), (n_thr, d_thr, in_thr) = results
    np.testing.assert_array_equal(n_keep, n_thr)
    assert np.degrees(np.arccos(n_keep @ UP)) <= 7.0
    refined, _ = fit_plane_lsq(pts[in_keep])
    assert np.degrees(np.arccos(abs(refined @ UP))) > 7.0  # why the refinement stopped
    assert d_thr == pytest.approx(n_thr @ pts[in_keep].mean(axis=0), abs=1e-12)
    np.testing.assert_array_equal(in_thr, np.abs(pts @ n_thr - d_thr) < 0.5)
    assert d_keep != pytest.approx(d_thr, abs=1e-6)


def test_more_refinements_do_not_worsen_the_fit():
    rng = np.random.default_rng(10)
    pts = tilted_ground(rng, 3.0)
    rms = []
    for k in (0, 1, 2):
        normal, d, inliers = fit_ground_ransac(
            pts, UP, 0.05, 10.0, np.random.default_rng(11), n_iterations=20, refine_iterations=k
        )
        rms.append(np.sqrt(np.mean((pts[inliers] @ normal - d) ** 2)))
    assert rms[1] <= rms[0] + 1e-12 and rms[2] <= rms[1] + 1e-12


def test_plane_basis_is_right_handed_with_up_as_vertical():
    normal = np.array([-1.0, 0.0, 0.0])
    e1, e2 = plane_basis(normal)
    np.testing.assert_allclose(e2, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(np.cross(e1, e2), normal, atol=1e-12)
    flat = plane_basis(np.array([0.0, 0.0, 1.0]))  # perpendicular to up: x fallback
    np.testing.assert_allclose(flat[1], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(flat @ flat.T, np.eye(2), atol=1e-12)
