"""Simulation settings: validation, the dict round trip, the noise default, random streams."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.datasets.sim.lidar_models import get_lidar_model
from lidarcam.datasets.sim.settings import (
    ACFR_BOARD,
    POSES_STREAM,
    SWEEP_STREAM,
    SimSettings,
    stream_rng,
)
from lidarcam.errors import ConfigError


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"lidar": "velo"}, "unknown LiDAR model"),
        ({"camera": "stereo"}, "camera must be 'pinhole' or 'fisheye'"),
        ({"n_poses": 0}, "n_poses must be >= 1"),
        ({"range_noise_m": 2.0}, "standard deviation in metres"),
        ({"distance_m": (3.0, 2.0)}, "distance_m must be"),
        ({"max_tilt_deg": 85.0}, "max_tilt_deg"),
        ({"pose_fov": "wide"}, "pose_fov must be"),
        ({"supersample": 0}, "supersample must be"),
        ({"exposure_jitter": 0.7}, "exposure_jitter"),
        ({"beam_range_bias_sigma_m": -0.1}, "beam_range_bias_sigma_m"),
        ({"T_cam_lidar": ((1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0))}, "4 rows of 4"),
        ({"T_cam_lidar": tuple(tuple(r) for r in np.diag([2.0, 2.0, 2.0, 1.0]))}, "not a rotation"),
    ],
)
def test_bad_settings_raise_config_errors(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        SimSettings(**kwargs)


def test_settings_round_trip_and_noise_default():
    settings = SimSettings(lidar="hdl32", n_poses=3, seed=9, distance_m=(2.5, 5.0))
    assert SimSettings.from_dict(settings.to_dict()) == settings
    assert settings.noise_m == get_lidar_model("hdl32").range_accuracy_m
    assert SimSettings(range_noise_m=0.01).noise_m == 0.01
    with pytest.raises(ConfigError, match="unknown simulation settings"):
        SimSettings.from_dict({"lidar": "vlp16", "beams": 16})


def test_defaults_use_the_acfr_board():
    settings = SimSettings()
    assert settings.board == ACFR_BOARD and settings.board.inner_corners == (5, 7)
    assert settings.lidar_model.name == "vlp16"


def test_streams_are_reproducible_and_independent():
    a = stream_rng(3, SWEEP_STREAM, 0).normal(size=4)
    np.testing.assert_array_equal(a, stream_rng(3, SWEEP_STREAM, 0).normal(size=4))
    for other in (stream_rng(3, SWEEP_STREAM, 1), stream_rng(3, POSES_STREAM), stream_rng(4)):
        assert not np.allclose(a, other.normal(size=4))
    # seeds are taken modulo 2**32 (negative seeds work)
    np.testing.assert_array_equal(
        stream_rng(-1, POSES_STREAM).normal(size=2),
        stream_rng(2**32 - 1, POSES_STREAM).normal(size=2),
    )
