"""Settings of the solver and of a calibration run: validation and the dumped mapping."""

from __future__ import annotations

import pytest

from lidarcam.calibration.settings import CalibrationSettings, SolverSettings
from lidarcam.errors import ConfigError


def test_settings_validated():
    with pytest.raises(ConfigError, match="min_captures"):
        SolverSettings(min_captures=2)
    with pytest.raises(ConfigError, match="loss"):
        SolverSettings(loss="l3")
    with pytest.raises(ConfigError, match="edge_sigma_m must be positive"):
        SolverSettings(edge_sigma_m=0.0)
    with pytest.raises(ConfigError, match="ring_corrections must be auto, on or off"):
        CalibrationSettings(ring_corrections="yes")


def test_calibration_settings_dict_nests_the_solver():
    d = CalibrationSettings(jobs=2, solver=SolverSettings(joint=False)).to_dict()
    assert d["jobs"] == 2 and d["solver"]["joint"] is False and d["solver"]["loss"] == "huber"
    assert d["image"] is None and d["lidar"] is None and "ring_corrections" in d
