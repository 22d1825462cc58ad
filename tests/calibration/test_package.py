"""The package's public face: every name of ``__all__`` resolves, lazily, without pulling
matplotlib in."""

from __future__ import annotations

import subprocess
import sys

import pytest

import lidarcam.calibration as calibration
from lidarcam.calibration.extrinsic import solve_extrinsic
from lidarcam.calibration.lidar_board import detect_lidar_board


def test_every_public_name_resolves_to_its_module_object():
    for name in calibration.__all__:
        assert getattr(calibration, name) is not None, name
    assert calibration.solve_extrinsic is solve_extrinsic
    assert calibration.detect_lidar_board is detect_lidar_board
    assert set(calibration.__all__) <= set(dir(calibration))
    with pytest.raises(AttributeError, match="has no attribute 'nope'"):
        calibration.nope  # noqa: B018


def test_importing_the_package_and_its_names_is_light():
    code = (
        "import sys; import lidarcam.calibration as c; "
        "assert 'lidarcam.calibration.pipeline' not in sys.modules; "
        "[getattr(c, n) for n in c.__all__]; "
        "assert 'matplotlib' not in sys.modules, 'matplotlib imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
