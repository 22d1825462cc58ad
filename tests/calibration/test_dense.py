"""Per-capture sigmas of the joint refinement (issue 12 s6): each capture's rows weighted by
their own scatter, not the pooled one of the term."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from synthetic_features import BOARD, CAMERA, T_TRUE, make_captures

from lidarcam.calibration.extrinsic import solve_extrinsic
from lidarcam.calibration.residuals import capture_sigmas
from lidarcam.calibration.settings import SolverSettings
from lidarcam.errors import ConfigError, DataError
from lidarcam.geometry import transform_difference


def test_capture_sigmas_follow_each_captures_scatter():
    rng = np.random.default_rng(0)
    r = np.r_[rng.normal(0, 0.01, 2000), rng.normal(0, 0.03, 2000), rng.normal(0, 0.03, 2)]
    cap = np.r_[np.zeros(2000, int), np.ones(2000, int), np.full(2, 2)]
    s = capture_sigmas(r, cap, 4, 0.02, 0.001, 10.0)
    assert s.shape == (4,)
    assert s[0] == pytest.approx(0.01, rel=0.1) and s[1] == pytest.approx(0.03, rel=0.1)
    assert abs(s[2] - 0.02) < 0.3 * 0.02  # two rows: about the pooled sigma
    assert s[3] == 0.02  # no rows: the pooled sigma
    assert capture_sigmas(np.zeros(4), np.zeros(4, int), 1, 0.02, 0.005, 0.0)[0] == 0.005


def test_capture_sigmas_rejects_rows_without_capture_ids():
    with pytest.raises(DataError, match="capture_sigmas: .* residuals for"):
        capture_sigmas(np.zeros(5), np.zeros(4, int), 1, 0.01, 0.001, 10.0)


def test_capture_sigma_settings_are_checked():
    with pytest.raises(ConfigError, match="capture_sigma_prior_rows"):
        SolverSettings(capture_sigma_prior_rows=-1.0)
    with pytest.raises(ConfigError, match=r"capture_sigma_terms .* got \['pixel'\]"):
        SolverSettings(capture_sigma_terms=("image", "pixel"))
    assert SolverSettings(capture_sigma_terms=["image"]).capture_sigma_terms == ("image",)


def test_joint_weights_the_noisy_captures_down():
    """A quarter of the captures with 20x the corner noise of the rest (far boards, the image
    edge): with per-capture sigmas they no longer count as much as the precise ones."""
    errors = {True: [], False: []}
    for seed in range(3):
        rng = np.random.default_rng(seed)
        caps = []
        for k, c in enumerate(make_captures(8, seed=seed, noise_m=0.005)):
            px = 3.0 if k % 4 == 0 else 0.15
            uv = c.image.corners_px + rng.normal(0, px, c.image.corners_px.shape)
            im = replace(c.image, corners_px=uv, reprojection_rms_px=px)
            caps.append(replace(c, image=im))
        for on in (True, False):
            terms = ("image", "plane", "edge", "corner") if on else ()
            s = SolverSettings(capture_sigma_terms=terms, reject_outliers=False)
            res = solve_extrinsic(caps, CAMERA, BOARD, s)
            errors[on].append(transform_difference(res.T_cam_lidar, T_TRUE))
    rms = {on: np.sqrt(np.mean(np.square(e), axis=0)) for on, e in errors.items()}
    assert rms[True][0] < 0.8 * rms[False][0]
    assert rms[True][1] < 0.8 * rms[False][1]


def test_joint_edge_offset_absorbs_a_beam_footprint():
    """Ring end points 2 cm outside the board edges (a beam footprint, the same for every
    capture): estimating their common offset recovers the weight of the edge term."""
    errors = {}
    for offset in (True, False):
        rng = np.random.default_rng(4)
        caps = []
        for c in make_captures(8, seed=4, noise_m=0.003):
            e = c.lidar.edge_points.copy()
            u = e[1::2] - e[0::2]  # each ring's left -> right end
            u /= np.linalg.norm(u, axis=1, keepdims=True)
            e[0::2] -= 0.02 * u
            e[1::2] += 0.02 * u
            uv = c.image.corners_px + rng.normal(0, 0.3, c.image.corners_px.shape)
            im = replace(c.image, corners_px=uv, reprojection_rms_px=0.3)
            caps.append(replace(c, image=im, lidar=replace(c.lidar, edge_points=e)))
        res = solve_extrinsic(caps, CAMERA, BOARD, SolverSettings(edge_offset=offset))
        errors[offset] = transform_difference(res.T_cam_lidar, T_TRUE)
    assert errors[True][0] < 0.9 * errors[False][0]
    assert errors[True][1] < 0.8 * errors[False][1]
