"""The batch runner: ordered results whatever the processes, a bad item reported with its
reason (any exception), the one-process fallback, the progress callback."""

from __future__ import annotations

import logging
import math
import os
from functools import partial

import pytest

from lidarcam.batch import ItemResult, cpu_count, run_batch
from lidarcam.errors import ConfigError, DataError


def checked_sqrt(x: float, fail_on: tuple = ()) -> float:
    """A worker task: sqrt, a DataError on negatives, a ZeroDivisionError on ``fail_on``."""
    if x < 0:
        raise DataError(f"item {x}: expected >= 0")
    if x in fail_on:
        return 1 / 0
    return math.sqrt(x)


def environment(name: str) -> tuple[str | None, int]:
    """A worker task: an environment variable and the process id."""
    return os.environ.get(name), os.getpid()


ITEMS = [4.0, -1.0, 9.0, 0.0, 16.0, 2.0]


def expected():
    return [
        ItemResult(4.0, 2.0),
        ItemResult(-1.0, None, "item -1.0: expected >= 0"),
        ItemResult(9.0, 3.0),
        ItemResult(0.0, None, "ZeroDivisionError: division by zero"),
        ItemResult(16.0, 4.0),
        ItemResult(2.0, math.sqrt(2.0)),
    ]


def strip(results):
    """Results without the traceback detail (its text names this process's paths)."""
    return [ItemResult(r.item, r.value, r.error) for r in results]


def test_one_process_keeps_order_and_reports_every_failure():
    results = run_batch(partial(checked_sqrt, fail_on=(0.0,)), ITEMS, jobs=1)
    assert strip(results) == expected()
    assert [r.ok for r in results] == [True, False, True, False, True, True]
    assert results[1].detail is None  # a LidarcamError is its message
    assert "ZeroDivisionError" in results[3].detail  # anything else keeps its traceback


def test_worker_processes_give_the_same_results():
    seen = []
    results = run_batch(
        partial(checked_sqrt, fail_on=(0.0,)),
        ITEMS,
        jobs=2,
        on_result=lambda k, n, r: seen.append((k, n, r.item)),
    )
    assert strip(results) == expected()
    assert [k for k, _, _ in seen] == list(range(1, 7)) and {n for _, n, _ in seen} == {6}
    assert sorted(item for _, _, item in seen) == sorted(ITEMS)


def test_unpicklable_work_runs_in_this_process(caplog):
    with caplog.at_level(logging.WARNING, logger="lidarcam.batch"):
        results = run_batch(lambda x: 2 * x, [1, 2, 3], jobs=2)
    assert [r.value for r in results] == [2, 4, 6]
    assert "cannot send the work to processes" in caplog.text


def test_progress_bar_and_bad_jobs(capsys):
    assert [r.value for r in run_batch(abs, [-1, 2], jobs=1, progress=True, desc="t")] == [1, 2]
    assert "t: 100%" in capsys.readouterr().err
    assert run_batch(abs, [], jobs=None) == []
    with pytest.raises(ConfigError, match="jobs: expected a whole number of processes >= 1"):
        run_batch(abs, [1], jobs=0)
    assert cpu_count() >= 1


def test_workers_run_blas_on_one_thread(monkeypatch):
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.setenv("MKL_NUM_THREADS", "1")
    results = run_batch(environment, ["OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"], jobs=2)
    assert [r.value[0] for r in results] == ["1", "1"]
    assert os.getpid() not in {r.value[1] for r in results}  # ran in worker processes
    assert "OPENBLAS_NUM_THREADS" not in os.environ  # this process is left as it was
    assert os.environ["MKL_NUM_THREADS"] == "1"  # and a setting of the user's kept


def test_no_worker_processes_falls_back_to_this_process(monkeypatch, caplog):
    import concurrent.futures

    class NoProcesses:
        def __init__(self, *args, **kwargs):
            raise OSError("no /dev/shm here")

    monkeypatch.setattr(concurrent.futures, "ProcessPoolExecutor", NoProcesses)
    with caplog.at_level(logging.WARNING, logger="lidarcam.batch"):
        results = run_batch(partial(checked_sqrt, fail_on=(0.0,)), ITEMS, jobs=2)
    assert strip(results) == expected()
    assert "worker processes failed (no /dev/shm here); continuing in this process" in caplog.text
