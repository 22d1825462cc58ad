"""Fixtures of the simulator tests: one rendered VLP-16 + pinhole run shared by the modules."""

from __future__ import annotations

import pytest

from lidarcam.datasets.sim.settings import SimSettings
from lidarcam.datasets.sim.simulator import simulate_scene


@pytest.fixture(scope="session")
def vlp16_scene():
    """Eight VLP-16 + pinhole captures (seed 5), rendered once for the session."""
    return simulate_scene(SimSettings(lidar="vlp16", camera="pinhole", n_poses=8, seed=5))
