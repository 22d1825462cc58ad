"""Compiled loops: numba's ``njit`` with the project's defaults.

The hot paths of fusion (one pass over a 120k-point sweep, the per-box work on a few
thousand points) are loops that numpy can only express as many small array operations, each
a pass over memory and a Python call. Compiled, each is one pass. The machine code is cached
on disk beside the module (``__pycache__``; numba falls back to a per-user cache when that
is not writable), so only the first run on a machine pays the compilation (a few seconds).

``error_model="numpy"``: a division by zero gives inf/NaN as in numpy, never an exception.
"""

from __future__ import annotations

import numba

__all__ = ["njit"]


def njit(fn):
    """``numba.njit`` cached on disk, releasing the GIL, with numpy's division semantics."""
    return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)
