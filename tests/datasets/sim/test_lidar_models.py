"""LiDAR models: the data-sheet scan patterns, ring order, firing directions and times."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.datasets.sim.lidar_models import LIDAR_MODELS, get_lidar_model, scan_directions
from lidarcam.errors import ConfigError


@pytest.mark.parametrize(
    "name, beams, lo, hi, columns",
    [
        ("vlp16", 16, -15.0, 15.0, 1800),
        ("rs16", 16, -15.0, 15.0, 1800),
        ("hdl32", 32, -30.67, 10.67, 2250),
        ("hdl64", 64, -24.9, 2.0, 2083),
        ("os1-64", 64, -16.6, 16.6, 1024),
    ],
)
def test_lidar_models_follow_the_data_sheets(name, beams, lo, hi, columns):
    model = get_lidar_model(name)
    assert model.n_beams == beams
    assert model.elevation_range_deg == pytest.approx((lo, hi), abs=0.01)
    assert model.n_columns == columns
    assert np.all(np.diff(model.elevations_deg) > 0)  # ring = beam sorted by elevation
    dirs, ring, time_s = scan_directions(model)
    assert dirs.shape == (beams * columns, 3)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0, atol=1e-12)
    elevation = np.degrees(np.arcsin(dirs[:, 2]))
    np.testing.assert_allclose(elevation, np.asarray(model.elevations_deg)[ring], atol=1e-9)
    assert time_s.min() == 0.0 and time_s.max() < 1.0 / model.rate_hz


def test_hdl64_has_two_blocks_of_beams():
    spacing = np.diff(get_lidar_model("hdl64").elevations_deg)
    assert spacing.min() == pytest.approx(1 / 3, abs=0.01)  # upper block
    assert spacing.max() == pytest.approx(0.52, abs=0.02)  # lower block
    assert get_lidar_model("OS1_64").name == "os1-64"


def test_unknown_lidar_is_a_config_error():
    with pytest.raises(ConfigError, match="unknown LiDAR model 'vlp32'"):
        get_lidar_model("vlp32")


def test_custom_elevations_and_azimuth_phase():
    model = get_lidar_model("vlp16")
    elevations = np.asarray(model.elevations_deg) + 0.25
    dirs, ring, _ = scan_directions(model, elevations, azimuth_phase_deg=0.1)
    np.testing.assert_allclose(np.degrees(np.arcsin(dirs[:, 2])), elevations[ring], atol=1e-9)
    azimuth = np.degrees(np.arctan2(dirs[:, 1], dirs[:, 0]))
    assert azimuth[0] == pytest.approx(180.0 - 0.1)  # the sweep starts at the rear
    assert ring[:16].tolist() == list(range(16))  # one column fires every beam
    with pytest.raises(ConfigError, match=r"vlp16: expected 16 elevations, got \(3,\)"):
        scan_directions(model, np.zeros(3))


def test_model_table_is_consistent():
    for name, model in LIDAR_MODELS.items():
        assert model.name == name and get_lidar_model(name.upper()) is model
        assert 0 < model.min_range_m < model.max_range_m
        assert 0 < model.range_accuracy_m <= 0.05
        assert model.to_dict()["name"] == name
