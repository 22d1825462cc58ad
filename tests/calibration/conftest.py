"""The calibration tests' shared pieces: this folder's helpers (``synthetic_features``)
made importable, and one simulated capture folder (8 poses) for the pipeline tests."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

HERE = str(Path(__file__).resolve().parent)
if HERE not in sys.path:  # last: ``from conftest import`` must still find tests/conftest.py
    sys.path.append(HERE)


@pytest.fixture(scope="session")
def sim_folder(tmp_path_factory) -> Path:
    """8 simulated VLP-16 + pinhole captures (seed 3, 1 cm range noise, boards 1.5-3.5 m)."""
    from lidarcam.datasets.sim.simulator import SimSettings, simulate_captures

    out = tmp_path_factory.mktemp("sim") / "captures"
    settings = SimSettings(n_poses=8, seed=3, range_noise_m=0.01, distance_m=(1.5, 3.5))
    simulate_captures(settings, out, progress=False)
    return out
