"""Compiled loops: numba's ``njit`` with the project's defaults, compiled on first use.

The hot paths of fusion (one pass over a 120k-point sweep, the per-box work on a few
thousand points) are loops that numpy can only express as many small array operations, each
a pass over memory and a Python call. Compiled, each is one pass. The machine code is cached
on disk beside the module (``__pycache__``; numba falls back to a per-user cache when that
is not writable): the first run on a machine compiles (~15 s for the fusion's kernels), a
later process loads them (~0.4 s, on the first call that needs them).

numba itself (~0.2 s to import, and it imports part of scipy) is imported on the first call
of a kernel, not when a module defining one is imported: ``import lidarcam`` and
``lidarcam --help`` stay light. At that first call every kernel of the module (and the
kernels it imported by name) is replaced in the module's namespace by its numba dispatcher,
so that kernels calling kernels compile as one.

``error_model="numpy"``: a division by zero gives inf/NaN as in numpy, never an exception.
"""

from __future__ import annotations

import functools
import threading

__all__ = ["njit"]

_LOCK = threading.RLock()


class _Kernel:
    """A function to be compiled by numba at its first call (see the module)."""

    def __init__(self, fn):
        self._fn = fn
        self._dispatcher = None
        functools.update_wrapper(self, fn)

    def compiled(self):
        """The numba dispatcher (created on the first call; every kernel of the module's
        namespace is then bound to its dispatcher)."""
        if self._dispatcher is None:
            with _LOCK:
                if self._dispatcher is None:
                    import numba

                    self._dispatcher = numba.njit(cache=True, nogil=True, error_model="numpy")(
                        self._fn
                    )
                    _bind(self._fn.__globals__)
        return self._dispatcher

    def __call__(self, *args):
        return self.compiled()(*args)


def _bind(namespace: dict) -> None:
    """Replace every :class:`_Kernel` in a module's namespace by its dispatcher."""
    for name, value in list(namespace.items()):
        if isinstance(value, _Kernel):
            namespace[name] = value.compiled()


def njit(fn):
    """``numba.njit`` cached on disk, releasing the GIL, with numpy's division semantics,
    compiled at the first call."""
    return _Kernel(fn)
