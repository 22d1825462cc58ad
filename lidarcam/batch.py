"""One batch runner for every many-items job (frames, captures): map a function over items
in worker processes, results in the items' order, a bad item reported with its reason and
never fatal.

::

    from functools import partial
    from lidarcam.batch import run_batch

    results = run_batch(partial(fuse_one, kitti_dir), frames, jobs=2, desc="fuse")
    for r in results:
        print(r.item, r.value if r.ok else f"failed: {r.error}")

The function and the items must pickle (a top-level function, or a
:func:`functools.partial` of one, with picklable arguments). Workers are started with
``forkserver`` (``spawn`` where that is missing): they hold no copy of the caller's
threads or open sessions, and everything they use is built inside them. Each worker runs
numpy's BLAS on one thread (the processes are the parallelism; a multi-threaded BLAS on
small matrices costs several times the CPU, most of all on a busy machine) unless
``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS`` / ``MKL_NUM_THREADS`` are set (the
environment of this process when its first batch starts the forkserver). Where worker
processes cannot start (no ``/dev/shm``, a sandbox, a function that does not pickle), the
batch runs in this process instead, with the same results.
"""

from __future__ import annotations

import logging
import os
import pickle
import traceback
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from lidarcam.errors import ConfigError, LidarcamError

log = logging.getLogger(__name__)
WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}

__all__ = ["ItemResult", "cpu_count", "run_batch"]


@dataclass(frozen=True)
class ItemResult:
    """The outcome of one item: its value, or the reason it failed.

    Attributes:
        item: the item as given.
        value: what the function returned (None when it failed).
        error: None, or a one-line reason: the message of a :class:`LidarcamError`, else
            ``"<ExceptionType>: <message>"``.
        detail: the traceback of an unexpected exception (not of a LidarcamError), or None.
    """

    item: Any
    value: Any = None
    error: str | None = None
    detail: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


def cpu_count() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _call(fn: Callable, item) -> tuple[bool, Any, str | None]:
    """Run ``fn(item)``; any exception becomes ``(False, reason, traceback)``. A worker task."""
    try:
        return True, fn(item), None
    except LidarcamError as exc:
        return False, str(exc) or type(exc).__name__, None
    except Exception as exc:  # a bad item never aborts the batch: it is reported
        reason = f"{type(exc).__name__}: {exc}".strip().splitlines()[0]
        return False, reason, traceback.format_exc()


def _result(item, outcome: tuple[bool, Any, str | None]) -> ItemResult:
    ok, value, detail = outcome
    return ItemResult(item, value) if ok else ItemResult(item, None, value, detail)


def _pickles(fn, items) -> str | None:
    """None when ``fn`` and every item pickle, else why not."""
    try:
        pickle.dumps(fn)
        for item in items:
            pickle.dumps(item)
    except Exception as exc:  # pickle raises PicklingError, TypeError, AttributeError, ...
        return f"{type(exc).__name__}: {exc}"
    return None


def _context():
    import multiprocessing  # on first use: the core face imports this module

    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def run_batch(
    fn: Callable[[Any], Any],
    items: Iterable,
    jobs: int | None = None,
    desc: str | None = None,
    progress: bool = False,
    unit: str = "item",
    on_result: Callable[[int, int, ItemResult], None] | None = None,
) -> list[ItemResult]:
    """``fn`` over ``items`` in ``jobs`` worker processes; one :class:`ItemResult` per item,
    in the items' order (whatever order they finish in), so the results do not depend on
    ``jobs``.

    Args:
        fn: a picklable callable of one item (see the module docstring).
        items: the items (each picklable).
        jobs: worker processes; None = :func:`cpu_count`; 1 = in this process. Never more
            than the number of items.
        desc, progress, unit: a tqdm progress bar over the items (on stderr) when
            ``progress``.
        on_result: called as ``on_result(k, n, result)`` in this process as each item
            finishes (``k`` counts finished items from 1), e.g. to log it.
    Raises:
        ConfigError: ``jobs`` below 1.
    """
    items = list(items)
    if jobs is None:
        jobs = cpu_count()
    if int(jobs) != jobs or jobs < 1:
        raise ConfigError(f"jobs: expected a whole number of processes >= 1, got {jobs!r}")
    jobs = min(int(jobs), len(items))
    results: dict[int, ItemResult] = {}
    bar = None
    if progress and items:
        from tqdm import tqdm

        bar = tqdm(total=len(items), desc=desc, unit=unit)

    def done(i: int, res: ItemResult) -> None:
        results[i] = res
        if res.detail:
            log.debug("%s failed:\n%s", res.item, res.detail)
        if bar is not None:
            bar.update(1)
        if on_result is not None:
            on_result(len(results), len(items), res)

    try:
        if jobs > 1:
            why = _pickles(fn, items)
            if why is None:
                _run_pool(fn, items, jobs, done)
            else:
                log.warning("batch: cannot send the work to processes (%s); running in one", why)
        for i, item in enumerate(items):  # everything, or what the workers did not finish
            if i not in results:
                done(i, _result(item, _call(fn, item)))
    finally:
        if bar is not None:
            bar.close()
    return [results[i] for i in range(len(items))]


def _run_pool(fn, items: list, jobs: int, done: Callable[[int, ItemResult], None]) -> None:
    """Run the items in a process pool, calling ``done`` as each finishes; returns early
    (items left undone) when the pool cannot start or breaks."""
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from concurrent.futures.process import BrokenProcessPool

    unset = [k for k in WORKER_ENV if k not in os.environ]
    os.environ.update({k: WORKER_ENV[k] for k in unset})  # read by the workers as they start
    try:
        with ProcessPoolExecutor(max_workers=jobs, mp_context=_context()) as pool:
            futures = {pool.submit(_call, fn, item): i for i, item in enumerate(items)}
            try:
                for fut in as_completed(futures):
                    i = futures[fut]
                    try:
                        outcome = fut.result()
                    except BrokenProcessPool:
                        raise
                    except Exception as exc:  # the result did not come back (e.g. unpicklable)
                        outcome = (False, f"{type(exc).__name__}: {exc}", None)
                    done(i, _result(items[i], outcome))
            except BaseException:
                for fut in futures:
                    fut.cancel()
                raise
    except (OSError, BrokenProcessPool) as exc:  # no worker processes here, or one died
        log.warning("batch: worker processes failed (%s); continuing in this process", exc)
    finally:
        for k in unset:
            os.environ.pop(k, None)
