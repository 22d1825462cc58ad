"""Compiled loops: numba's ``njit`` with the project's defaults, compiled on first use.

The hot paths of fusion (one pass over a 120k-point sweep, the per-box work on a few
thousand points) are loops that numpy can only express as many small array operations, each
a pass over memory and a Python call. Compiled, each is one pass. The machine code is cached
on disk beside the module (``__pycache__``; numba falls back to a per-user cache when that
is not writable, and with no writable folder at all each process compiles them): the first
run on a machine compiles (~25 s for the fusion's kernels), a later process loads them
(~0.4 s, on the first call that needs them).

numba itself (~0.2 s to import, and it imports part of scipy) is imported on the first call
of a kernel, not when a module defining one is imported: ``import lidarcam`` and
``lidarcam --help`` stay light. At that first call every kernel defined so far gets its
numba dispatcher, bound in place of the kernel in the namespaces of lidarcam's modules, so
that kernels calling kernels compile as one and calls go straight to numba.

``error_model="numpy"``: a division by zero gives inf/NaN as in numpy, never an exception.
"""

from __future__ import annotations

import functools
import sys
import threading

__all__ = ["njit"]

_LOCK = threading.RLock()


class _Kernel:
    """A function to be compiled by numba at its first call (see the module)."""

    def __init__(self, fn):
        self._fn = fn
        self._dispatcher = None
        functools.update_wrapper(self, fn)
        _KERNELS.append(self)

    def compiled(self):
        """The numba dispatcher (every kernel's is created at the first call of one)."""
        if self._dispatcher is None:
            with _LOCK:
                if self._dispatcher is None:
                    _dispatch_all()
        return self._dispatcher

    def __call__(self, *args):
        return self.compiled()(*args)


_KERNELS: list[_Kernel] = []


def _dispatch_all() -> None:
    """Give every kernel defined so far its numba dispatcher (compiled, or loaded from the
    disk cache, at its own first call), and bind the dispatchers in place of the kernels in
    the namespaces of the modules defining them and of lidarcam's modules (those importing
    them: a call then goes straight to numba, and a kernel calling a kernel compiles as
    one)."""
    import numba

    for kernel in _KERNELS:
        if kernel._dispatcher is None:
            try:
                kernel._dispatcher = numba.njit(cache=True, nogil=True, error_model="numpy")(
                    kernel._fn
                )
            except RuntimeError:  # no writable cache folder at all: compile in each process
                kernel._dispatcher = numba.njit(nogil=True, error_model="numpy")(kernel._fn)
    namespaces = {id(k._fn.__globals__): k._fn.__globals__ for k in _KERNELS}
    for name, module in list(sys.modules.items()):
        if name == "lidarcam" or name.startswith("lidarcam."):
            namespaces[id(vars(module))] = vars(module)
    for namespace in namespaces.values():
        for key, value in list(namespace.items()):
            if isinstance(value, _Kernel):
                namespace[key] = value._dispatcher


def njit(fn):
    """``numba.njit`` cached on disk, releasing the GIL, with numpy's division semantics,
    compiled at the first call."""
    return _Kernel(fn)
