"""LidarBoardSettings: defaults, validation (one check per rule), mapping round trip."""

from __future__ import annotations

import pytest

from lidarcam.calibration.lidar_settings import LidarBoardSettings
from lidarcam.errors import ConfigError


def test_defaults_are_valid_and_round_trip():
    s = LidarBoardSettings()
    assert s.up_lidar == (0.0, 0.0, 1.0) and s.remove_ground and s.seed == 0
    assert LidarBoardSettings.from_dict(s.to_dict()) == s


def test_from_dict_converts_sequences_to_tuples():
    s = LidarBoardSettings.from_dict(
        {"region_lidar": [[0, 0, 0], [1, 1, 1]], "min_rings": 4, "up_lidar": [0, 1, 1]}
    )
    assert s.region_lidar == ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)) and s.min_rings == 4
    assert s.up_lidar == (0.0, 1.0, 1.0)
    assert LidarBoardSettings.from_dict(s.to_dict()) == s


@pytest.mark.parametrize(
    "values, match",
    [
        ({"min_range_m": 5.0, "max_range_m": 1.0}, "min_range_m < max_range_m"),
        ({"min_range_m": -1.0}, "min_range_m < max_range_m"),
        ({"plane_threshold_m": 0.0}, "plane_threshold_m must be > 0"),
        ({"ground_cell_m": -0.5}, "ground_cell_m must be > 0"),
        ({"min_rings": 0}, "min_rings must be >= 1"),
        ({"ransac_iterations": 0}, "ransac_iterations must be >= 1"),
        ({"max_planes_per_cluster": 0}, "max_planes_per_cluster must be >= 1"),
        ({"edge_compensation": 2.0}, r"edge_compensation must be in \[0, 1\]"),
        ({"beam_divergence_rad": 0.1}, "beam_divergence_rad must be in"),
        ({"up_lidar": (0.0, 0.0, 0.0)}, "up_lidar must be a non-zero vector"),
        ({"region_lidar": ((0, 0, 0), (-1, 1, 1))}, "region_lidar must be"),
        ({"region_lidar": ((0, 0), (1, 1))}, "region_lidar must be"),
    ],
)
def test_invalid_settings_raise(values, match):
    with pytest.raises(ConfigError, match=match):
        LidarBoardSettings(**values)


def test_unknown_keys_raise():
    with pytest.raises(ConfigError, match=r"unknown settings \['cluster_tolerance'\]"):
        LidarBoardSettings.from_dict({"cluster_tolerance": 0.1})
