"""Lazy package faces: names load on first use, unknown names are AttributeErrors."""

from __future__ import annotations

import subprocess
import sys

import pytest


def test_a_face_loads_its_module_on_first_use():
    code = (
        "import sys, lidarcam.calibration as c; "
        "before = 'lidarcam.calibration.pipeline' in sys.modules; "
        "c.calibrate; print(before, 'lidarcam.calibration.pipeline' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "True"]


def test_unknown_names_and_dir():
    import lidarcam.datasets.recordings as rec

    with pytest.raises(AttributeError, match="has no attribute 'no_such_name'"):
        rec.no_such_name  # noqa: B018
    assert {"open_recording", "deskew_sweep"} <= set(dir(rec))
    assert rec.deskew_sweep is rec.deskew_sweep  # cached as a plain attribute
