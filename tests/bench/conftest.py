"""Helpers of the cone-benchmark tests: small hand-made cone tables (the ``cones`` fixture)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from lidarcam.datasets.cones import read_cone_tables

HEADER = "Cones,True x,True y,True Distance,Cam x,Cam y,Cam Distance,Cam Error"


def clean_rows(rng: np.random.Generator, n: int = 8, noise: float = 0.03) -> list[str]:
    """Cones at 2..16 m with a camera reading 5 % long plus noise: nothing wrong."""
    lines = []
    for i in range(n):
        tx, ty = 2.0 + 2.0 * i, rng.uniform(-2.5, 2.5)
        td = np.hypot(tx, ty)
        scale = 1.05 + rng.normal(0, noise / td)
        mx, my = tx * scale, ty * scale
        md = np.hypot(mx, my)
        lines.append(
            f"C{i},{tx:.2f},{ty:.2f},{td:.2f},{mx:.2f},{my:.2f},{md:.2f},{abs(md - td):.2f}"
        )
    return lines


def table(tmp_path, lines: list[str], header: str = HEADER, name: str = "t.csv"):
    """Write a wide table (header + lines) and read it: (tables, records)."""
    path = tmp_path / name
    path.write_text("\n".join([header, *lines]) + "\n")
    return read_cone_tables([path])


@pytest.fixture
def cones() -> SimpleNamespace:
    """``HEADER``, ``clean_rows(rng, n, noise)`` and ``table(tmp_path, lines, header, name)``."""
    return SimpleNamespace(HEADER=HEADER, clean_rows=clean_rows, table=table)
