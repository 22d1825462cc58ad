"""The held-out test that decides whether the per-ring range corrections are estimated."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
from synthetic_features import BOARD, CAMERA, T_TRUE, biased, make_captures, ring_ids

from lidarcam.calibration import CalibrationSettings
from lidarcam.calibration.ring_corrections import ring_gate
from lidarcam.clouds import PointCloud
from lidarcam.errors import ConfigError

SETTINGS = CalibrationSettings(ring_gate_folds=3)
SIGMAS = {"plane": 0.01, "edge": 0.01, "corner": 0.01}


def outcomes(bias_m: np.ndarray, n: int = 9, seed: int = 5):
    """Captures as the pipeline holds them: features and a cloud with a ``ring`` field (the
    board's points only), every ring's ranges off by ``bias_m[ring]``."""
    out = []
    for cap in make_captures(n, seed=seed, noise_m=0.01):
        cap = biased(cap, bias_m)
        rings, _ = ring_ids(cap)
        lidar = dataclasses.replace(cap.lidar, indices=np.arange(len(cap.lidar.points)))
        cloud = PointCloud(lidar.points, {"ring": rings.astype(np.uint16)}, cap.id)
        out.append(
            SimpleNamespace(id=cap.id, features=dataclasses.replace(cap, lidar=lidar), cloud=cloud)
        )
    return out


def gate(outs, settings=SETTINGS):
    ids = {o.id for o in outs}
    return ring_gate(outs, ids, T_TRUE, CAMERA, BOARD, settings, SIGMAS)


def test_corrections_that_help_held_out_captures_are_wanted():
    bias = np.random.default_rng(1).normal(0.0, 0.02, 8)
    g = gate(outcomes(bias))
    assert g.wanted
    assert g.gain > 0.3 and g.t_stat > 2
    assert g.heldout_rms_on_m < g.heldout_rms_off_m
    assert g.folds == 3 and g.n_captures == 9
    assert "they help" in g.reason
    assert g.to_dict()["wanted"] is True


def test_corrections_without_offsets_to_find_are_not_wanted():
    g = gate(outcomes(np.zeros(8)))
    assert not g.wanted
    assert g.gain < SETTINGS.ring_gate_min_gain
    assert "not estimated" in g.reason


def test_too_few_captures_to_test():
    g = gate(outcomes(np.zeros(8), n=4))
    assert not g.wanted and g.reason.startswith("too few captures")


def test_gate_settings_are_validated():
    with pytest.raises(ConfigError, match="ring_gate_folds must be >= 2"):
        CalibrationSettings(ring_gate_folds=1)
