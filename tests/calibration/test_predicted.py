"""The predicted accuracy of the extrinsic (calibration/predicted.py) and the verdict on it
(calibration/verdict.py): it shrinks with captures, shows a direction no capture constrains,
and the calibrate command ends with the verdict."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from synthetic_features import BOARD, CAMERA, T_TRUE, biased, make_captures, ring_ids

from lidarcam.calibration.capture_offsets import ml_variance
from lidarcam.calibration.common_terms import common_moment
from lidarcam.calibration.features import CaptureFeatures
from lidarcam.calibration.predicted import PredictedStd, estimate_noise, predict_std
from lidarcam.calibration.settings import CalibrationSettings, PredictionSettings
from lidarcam.calibration.verdict import make_verdict
from lidarcam.cli import main
from lidarcam.errors import ConfigError


@pytest.fixture(scope="module")
def captures():
    return make_captures(12, seed=1, noise_m=0.01)


@pytest.fixture(scope="module")
def noise(captures):
    return estimate_noise(captures, T_TRUE, CAMERA, BOARD)


def test_noise_model_from_the_residuals(noise):
    d = noise.to_dict()
    # 1 cm range-like noise on the synthetic points: the plane sigma is about that
    assert 0.006 < d["sigmas"]["plane"] < 0.014
    assert set(d["capture_offset_std"]) == {
        "tilt_x_rad", "tilt_y_rad", "spin_rad", "shift_x_m", "shift_y_m", "sight_m"
    }  # fmt: skip
    assert noise.n_captures == 12 and 1.0 < noise.inflation < 1.1
    assert d["sight_reference_var_m2"] > 0


def test_offset_variance_by_maximum_likelihood():
    """est_k ~ N(0, s^2 w_k + var_k): s^2 back from 4000 draws, per-capture weights (the
    sight offset's: its image-only variance) included."""
    rng = np.random.default_rng(3)
    w = rng.uniform(0.2, 5.0, 4000)
    var = rng.uniform(0.5, 2.0, 4000) * 1e-6
    est = rng.normal(0.0, np.sqrt(4e-6 * w + var))
    assert abs(ml_variance(est, var, w) / 4e-6 - 1) < 0.1
    assert ml_variance(rng.normal(0.0, np.sqrt(var)), var) < 0.3e-6  # white only: ~0
    assert ml_variance(np.zeros(0), np.zeros(0)) == 0.0


def test_predicted_std_shrinks_with_more_captures(captures, noise):
    stds = [predict_std(captures[:n], T_TRUE, CAMERA, BOARD, noise=noise) for n in (4, 8, 12)]
    for a, b in zip(stds, stds[1:]):
        assert (b.translation_m[:2] < a.translation_m[:2]).all()
        assert (b.translation_m <= 1.02 * a.translation_m).all()
        assert (b.rotation_deg < a.rotation_deg).all()
    # in-plane: about 1 / sqrt(n); along the camera axis the common terms (no number of
    # captures averages them away) take a larger share
    assert (stds[-1].translation_m[:2] < 0.7 * stds[0].translation_m[:2]).all()
    assert stds[0].covariance.shape == (6, 6)
    assert set(stds[0].to_dict()) == {"translation_m", "rotation_deg"}


def test_per_capture_image_sigmas_weight_as_the_solver_does(captures, noise):
    """With the solver's per-capture image sigmas (the default), a capture whose corners
    scatter 4x more counts less: the prediction is that of the pooled weights when every
    capture has the same PnP RMS, and grows when one capture's image is poor."""
    from lidarcam.calibration.predicted import image_sigma_ratios
    from lidarcam.calibration.settings import SolverSettings

    def with_rms(caps, rms):
        return [
            replace(c, image=replace(c.image, reprojection_rms_px=r)) for c, r in zip(caps, rms)
        ]

    same = with_rms(captures[:6], [0.1] * 6)
    assert np.allclose(image_sigma_ratios(same, 6 * 70, 10.0), 1.0)
    pooled = PredictionSettings(solver=SolverSettings(capture_sigma_terms=()))
    per = PredictionSettings()
    assert "image" in per.solver.capture_sigma_terms
    a = predict_std(same, T_TRUE, CAMERA, BOARD, settings=per, noise=noise)
    b = predict_std(same, T_TRUE, CAMERA, BOARD, settings=pooled, noise=noise)
    np.testing.assert_allclose(a.covariance, b.covariance, rtol=1e-9)
    poor = with_rms(captures[:6], [0.1] * 5 + [0.4])
    ratios = image_sigma_ratios(poor, 6 * 70, 10.0)
    assert ratios[-1] > 3.0 and np.allclose(ratios[:-1], 1.0)  # against the median
    c = predict_std(poor, T_TRUE, CAMERA, BOARD, settings=per, noise=noise)
    assert np.trace(c.covariance) > np.trace(a.covariance)


def test_extra_captures_add_information_cheaply(captures, noise):
    base = predict_std(captures[:6], T_TRUE, CAMERA, BOARD, noise=noise)
    more = predict_std(captures[:6], T_TRUE, CAMERA, BOARD, noise=noise, extra=captures[6:9])
    assert (more.translation_m < base.translation_m).all()
    # the same as if they were measured (zero residual: the noise model is given)
    full = predict_std(captures[:9], T_TRUE, CAMERA, BOARD, noise=noise)
    assert np.allclose(more.covariance, full.covariance, rtol=1e-6, atol=1e-12)


def test_ring_unknowns_add_their_uncertainty(captures, noise):
    """Per-ring range corrections estimated: each ring's correction is one more unknown
    (prior ring_prior_m), marginalised: with no common range offset in the data the
    predicted std grows (the looser the prior, the more); a prior that pins them gives
    back the std without rings."""
    caps = captures[:6]
    rings = [ring_ids(c) for c in caps]
    base = predict_std(caps, T_TRUE, CAMERA, BOARD, noise=noise)
    with_r = predict_std(caps, T_TRUE, CAMERA, BOARD, noise=noise, rings=rings)
    loose = predict_std(caps, T_TRUE, CAMERA, BOARD, noise=noise, rings=rings, ring_prior_m=0.3)
    pinned = predict_std(caps, T_TRUE, CAMERA, BOARD, noise=noise, rings=rings, ring_prior_m=1e-7)
    sd = [np.sqrt(np.diag(p.covariance)) for p in (base, with_r, loose, pinned)]
    assert (sd[1] >= 0.999 * sd[0]).all() and (sd[1] > 1.05 * sd[0]).any()
    assert (sd[2] >= 0.999 * sd[1]).all()
    assert np.allclose(sd[3], sd[0], rtol=1e-3)
    # a hypothetical capture (no rings) adds to the ring terms
    more = predict_std(caps, T_TRUE, CAMERA, BOARD, noise=noise, rings=rings, extra=captures[6:9])
    assert (more.translation_m < with_r.translation_m).all()
    with pytest.raises(ConfigError, match="capture_information: 2 ring arrays for 6 captures"):
        predict_std(caps, T_TRUE, CAMERA, BOARD, noise=noise, rings=rings[:2])


def test_common_terms_count_only_beyond_their_noise():
    """The common terms' estimate counts by its empirical-Bayes posterior mean m (m m^T):
    0 when it is what noise gives, ~ g g^T when far beyond; ``keep`` leaves terms out (rows
    and columns 0), and so does a term without noise (not determined)."""
    cov = np.diag([0.002, 0.0004, 0.002]) ** 2
    sd = np.sqrt(np.diag(cov))
    assert np.all(common_moment(sd * [1.0, -0.5, 0.8], cov) == 0)  # z^2 = 1.9 < 3: noise
    g = sd * [10.0, 0.0, 0.0]  # independent: tau^2 = 100 / 3 - 1, m = (1 - 3 / 100) g
    assert np.allclose(common_moment(g, cov), (1 - 3 / 100) ** 2 * np.outer(g, g), rtol=2e-3)
    kept = common_moment(sd * [10.0, 3.0, 0.0], cov, keep=(1, 2))  # z^2 = 9 over 2 terms
    assert np.all(kept[0] == 0) and np.all(kept[:, 0] == 0)
    assert np.isclose(kept[1, 1], ((1 - 2 / 9) * 3 * sd[1]) ** 2, rtol=5e-3)
    blind = np.diag([0.002, 0.0, 0.002]) ** 2  # the depth scale not determined
    assert np.all(common_moment(sd * [10.0, 5.0, 0.0], blind)[1] == 0)
    assert common_moment(None, cov) is None


def test_common_terms_shrink_most_where_their_noise_is():
    """Two terms the captures barely tell apart (correlation -0.95, as a range offset and a
    depth scale at similar distances) and a true offset only in their well-determined
    combination: that combination is kept, the weak one's noise mostly is not (the earlier
    rule, (1 - 3 / z^2) g g^T, kept all of it: ~1.0x its noise variance); seeded."""
    rng = np.random.default_rng(0)
    sd = np.array([0.01, 0.002, 0.01])
    corr = np.array([[1.0, -0.95, 0.0], [-0.95, 1.0, 0.0], [0.0, 0.0, 1.0]])
    cov = corr * np.outer(sd, sd)
    lam, U = np.linalg.eigh(corr)
    strong, weak = U[:, 0] / sd, U[:, -1] / sd  # functionals of the terms
    theta = sd * U[:, 0] * 8 * np.sqrt(lam[0])  # 8 sigma along the strong one, 0 along weak
    chol = np.linalg.cholesky(cov)
    moments = [common_moment(theta + chol @ rng.normal(size=3), cov) for _ in range(1000)]
    weak_share = np.mean([weak @ m @ weak for m in moments]) / (weak @ cov @ weak)
    strong_share = np.mean([strong @ m @ strong for m in moments]) / (strong @ theta) ** 2
    assert weak_share < 0.5
    assert 0.9 < strong_share < 1.1


def test_a_common_range_offset_the_captures_show(captures):
    """Every range 1 cm long: the noise model finds the offset and tz's predicted std grows
    to about it (no number of captures averages it away); with the per-ring corrections
    estimated their mean is that offset: not counted twice."""
    off = [biased(c, np.full(8, 0.01)) for c in captures]
    nb = estimate_noise(off, T_TRUE, CAMERA, BOARD)
    assert 0.006 < nb.common_estimate[0] < 0.012
    base = predict_std(captures, T_TRUE, CAMERA, BOARD)
    p = predict_std(off, T_TRUE, CAMERA, BOARD, noise=nb)
    assert p.translation_m[2] > 4 * base.translation_m[2] and p.translation_m[2] > 0.005
    rings = [ring_ids(c) for c in off]
    pr = predict_std(off, T_TRUE, CAMERA, BOARD, noise=nb, rings=rings)
    assert pr.translation_m[2] < 0.4 * p.translation_m[2]


def _no_corners(c: CaptureFeatures) -> CaptureFeatures:
    return CaptureFeatures(c.id, c.image, replace(c.lidar, corners_lidar=np.full((4, 3), np.nan)))


def test_parallel_boards_leave_their_in_plane_direction_undetermined(noise):
    """Boards all facing the camera, crossed by level rings only (edge points on the side
    edges, no corners): nothing places the LiDAR along the camera's y."""
    parallel = [_no_corners(c) for c in make_captures(6, seed=2, noise_m=0.01, parallel=True)]
    tilted = [_no_corners(c) for c in make_captures(6, seed=2, noise_m=0.01)]
    p = predict_std(parallel, T_TRUE, CAMERA, BOARD, noise=noise)
    t = predict_std(tilted, T_TRUE, CAMERA, BOARD, noise=noise)
    assert p.translation_m[1] > 100 * t.translation_m[1]
    assert t.translation_m[1] < 0.02
    v = make_verdict(p, 0.01, 0.2, len(parallel))
    assert not v.enough
    assert "camera's y" in v.advice[0] and "tilt the board" in v.advice[0]


def test_verdict_fields_and_line():
    cov = np.diag(np.r_[[np.radians(0.05)] * 3, 0.002, 0.03, 0.003] ** 2)
    v = make_verdict(PredictedStd.from_covariance(cov), 0.01, 0.2, 5)
    d = v.to_dict()
    assert set(d) == {"enough", "predicted_std", "target", "advice"}
    assert d["enough"] is False and d["target"] == {"translation_m": 0.01, "rotation_deg": 0.2}
    assert np.allclose(d["predicted_std"]["translation_m"], [0.002, 0.03, 0.003])
    assert "translation along the camera's y" in d["advice"][0] and "3.0x" in d["advice"][0]
    assert "40 more captures" in d["advice"][0]  # 5 * (3^2 - 1)
    assert v.line().startswith("verdict: NOT enough for the target 1 cm / 0.2 deg")
    ok = make_verdict(PredictedStd.from_covariance(cov / 100), 0.01, 0.2, 5)
    assert ok.enough and ok.advice == () and "meets the target" in ok.line()


def test_settings_validation():
    with pytest.raises(ConfigError, match="target_translation_m and target_rotation_deg"):
        CalibrationSettings(target_translation_m=0.0)
    with pytest.raises(ConfigError, match="target_translation_m and target_rotation_deg"):
        CalibrationSettings(target_rotation_deg=-1.0)
    with pytest.raises(ConfigError, match="capture_shift_floor_m must be >= 0"):
        PredictionSettings(capture_shift_floor_m=-0.001)
    with pytest.raises(ConfigError, match="verdict: target_translation_m"):
        make_verdict(PredictedStd.from_covariance(np.eye(6)), 0.0, 0.2, 3)
    with pytest.raises(ConfigError, match="predict_std: no captures"):
        predict_std([], T_TRUE, CAMERA, BOARD)


def test_calibrate_cli_target_flags_validated(sim_folder, tmp_path, capsys):
    rc = main(
        ["calibrate", "--folder", str(sim_folder), "--out", str(tmp_path / "o")]
        + ["--target-translation-m", "0"]
    )
    assert rc == 2
    assert "target_translation_m and target_rotation_deg must be > 0" in capsys.readouterr().err


def test_calibrate_cli_ends_with_the_verdict(sim_folder, tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(
        ["calibrate", "--folder", str(sim_folder), "--out", str(out), "--no-figures"]
        + ["--no-overlays", "--target-translation-m", "0.001", "--target-rotation-deg", "0.5"]
    )
    assert rc == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[-1].startswith("verdict: NOT enough for the target 0.1 cm / 0.5 deg")
    assert "weakest: " in lines[-1] and "more captures" in lines[-1]
    assert any(line.startswith("std (predicted") for line in lines)
    assert any("cross-check, jackknife" in line for line in lines)
    report = json.loads((out / "report.json").read_text())
    v = report["verdict"]
    assert v["enough"] is False and v["target"] == {"translation_m": 0.001, "rotation_deg": 0.5}
    assert np.allclose(v["predicted_std"]["translation_m"], report["std"]["translation_m"])
    assert report["covariance_method"].startswith("predicted")
    assert np.array(report["covariance_jackknife"]).shape == (6, 6)
    # 8 simulated captures at 1 cm range noise: a few mm (measured 0.2-0.6 cm per axis)
    assert all(0.0005 < s < 0.02 for s in v["predicted_std"]["translation_m"])
    assert report["noise_model"]["n_captures"] == 8
