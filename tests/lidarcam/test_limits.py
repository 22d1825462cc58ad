"""Reader limits: defaults, the environment variable, raising a limit for the process."""

from __future__ import annotations

import pytest

from lidarcam import limits as lim
from lidarcam.errors import ConfigError


@pytest.fixture(autouse=True)
def fresh_limits(monkeypatch):
    monkeypatch.setattr(lim, "_CURRENT", None)
    yield
    lim._CURRENT = None


def test_defaults_and_set_limits():
    assert lim.limits() == lim.Limits()
    raised = lim.set_limits(max_points=123)
    assert raised.max_points == 123 and lim.limits().max_points == 123


def test_environment_variable(monkeypatch):
    monkeypatch.setenv("LIDARCAM_LIMITS", "max_points=2e8, max_ring_correction_m=0.5")
    got = lim.limits()
    assert got.max_points == 200_000_000 and got.max_ring_correction_m == 0.5


def test_bad_limits(monkeypatch):
    with pytest.raises(ConfigError, match="must be a positive number"):
        lim.Limits(max_points=0)
    monkeypatch.setenv("LIDARCAM_LIMITS", "max_pints=3")
    with pytest.raises(ConfigError, match="expected name=value pairs"):
        lim.limits()
    monkeypatch.setenv("LIDARCAM_LIMITS", "max_points=lots")
    with pytest.raises(ConfigError, match="is not a number"):
        lim.limits()
