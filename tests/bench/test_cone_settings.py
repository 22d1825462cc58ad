"""Cone benchmark settings: defaults and one error per validation branch."""

from __future__ import annotations

import pytest

from lidarcam.bench.cone_settings import ConeBenchSettings
from lidarcam.errors import ConfigError


def test_bins_become_floats():
    assert ConeBenchSettings(bins_m=(0, 8)).bins_m == (0.0, 8.0)
    assert ConeBenchSettings().bins_m == (0.0, 5.0, 10.0)


def test_settings_validation():
    with pytest.raises(ConfigError, match="strictly increasing"):
        ConeBenchSettings(bins_m=(0, 10, 5))
    with pytest.raises(ConfigError, match="bins_m must be finite distances >= 0"):
        ConeBenchSettings(bins_m=(-1.0,))
    with pytest.raises(ConfigError, match="error_tolerance_m must be > 0"):
        ConeBenchSettings(error_tolerance_m=0)
    with pytest.raises(ConfigError, match="flip_min_share must be <= 1"):
        ConeBenchSettings(flip_min_share=1.5)
    with pytest.raises(ConfigError, match="min_rows must be >= 2"):
        ConeBenchSettings(min_rows=1)
