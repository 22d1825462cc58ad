"""lidarcam.jit: kernels compiled at their first call, calling each other, numpy's division."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from lidarcam.jit import njit


@njit
def _half(x):
    return x / 2.0


@njit
def _sum_of_halves(a):
    total = 0.0
    for v in a:
        total += _half(v)
    return total


@njit
def _ratio(a, b):
    return a / b


def test_a_kernel_calling_a_kernel_compiles_and_gives_the_loop_value():
    a = np.arange(10.0)
    assert _sum_of_halves(a) == 22.5
    assert _half(3.0) == 1.5


def test_division_by_zero_is_numpy_not_an_exception():
    assert _ratio(1.0, 0.0) == np.inf
    assert np.isnan(_ratio(0.0, 0.0))


def test_defining_kernels_does_not_import_numba():
    code = (
        "import sys, lidarcam.projection, lidarcam.fusion.associate; print('numba' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
