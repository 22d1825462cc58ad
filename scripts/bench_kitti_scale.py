#!/usr/bin/env python3
"""Frames per second and peak memory of ``lidarcam bench kitti`` over many frames, one
process against worker processes (``--jobs``).

The shared labelled KITTI frames are repeated through symlinks into a folder of ``--copies``
times as many frames (frame ids ``CCCNNN``: copy, index), then ``lidarcam bench kitti`` runs
on it once per ``--jobs`` value, as a child process. Measured per run: wall time, CPU time of
the whole process tree (``os.wait4`` of the child and per-process samples from ``/proc``),
the largest single process (``ru_maxrss`` / ``VmHWM``), and the tree's summed RSS and PSS
sampled every 50 ms from ``/proc`` (PSS counts pages shared between processes once). The
runs' summaries must be equal (frames in worker processes give the same results). The
machine may be shared: the load average before and after is reported beside the times.

To measure code that is being edited meanwhile, run it from a snapshot: copy ``lidarcam/``
and the five package folders into ``SNAP/lidarcam/`` and run with ``PYTHONPATH=SNAP`` from
outside the repository (the runs start in ``--work``).

    .venv/bin/python scripts/bench_kitti_scale.py [--copies 12] [--jobs 1 2] \\
        [--kitti ../shared/data/kitti_object] [--work /tmp/kitti_scale] [--model default]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
KINDS = {"image_2": ".png", "velodyne": ".bin", "calib": ".txt", "label_2": ".txt"}


def repeat_frames(source: Path, dest: Path, copies: int) -> int:
    """``dest/training/<kind>/<CCCNNN><suffix>`` symlinks to every labelled frame of
    ``source`` (a KITTI object folder or its training/), ``copies`` times. Returns the number
    of frames."""
    src = source / "training" if (source / "training").is_dir() else source
    frames = sorted(p.stem for p in (src / "label_2").glob("*.txt"))
    frames = [f for f in frames if all((src / k / f"{f}{s}").is_file() for k, s in KINDS.items())]
    if not frames:
        raise SystemExit(f"{src}: no complete labelled frames")
    for kind, suffix in KINDS.items():
        folder = dest / "training" / kind
        folder.mkdir(parents=True, exist_ok=True)
        for old in folder.iterdir():
            old.unlink()
        for c in range(copies):
            for n, frame in enumerate(frames):
                target = (src / kind / f"{frame}{suffix}").resolve()
                (folder / f"{c:03d}{n:03d}{suffix}").symlink_to(target)
    return copies * len(frames)


def _tree(pid: int) -> list[int]:
    """``pid`` and all its descendants (from /proc/<pid>/task/*/children)."""
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            for task in Path(f"/proc/{p}/task").iterdir():
                todo += [int(c) for c in (task / "children").read_text().split()]
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
    return out


TICK_S = 1.0 / os.sysconf("SC_CLK_TCK")


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of one process so far (0 when it is gone)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return 0.0
    fields = stat.rsplit(")", 1)[1].split()  # after "pid (comm)": state is field 3
    return (int(fields[11]) + int(fields[12])) * TICK_S  # utime, stime: fields 14, 15


def _peak_rss_kb(pid: int) -> int:
    """The peak RSS of one process so far (VmHWM) in kB, 0 when it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        pass
    return 0


def _memory_kb(pid: int) -> tuple[int, int]:
    """(RSS, PSS) of one process in kB, 0 when it is gone."""
    try:
        text = Path(f"/proc/{pid}/smaps_rollup").read_text()
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return 0, 0
    values = {}
    for line in text.splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0] in ("Rss:", "Pss:"):
            values[parts[0]] = int(parts[1])
    return values.get("Rss:", 0), values.get("Pss:", 0)


def run_measured(cmd: list[str], log_path: Path) -> dict:
    """Run ``cmd``; wall and CPU time, the peak summed RSS/PSS of its process tree, and the
    largest single process's peak RSS. CPU: ``wait4`` counts the child and the processes it
    reaped; worker processes started through a forkserver are not reaped by it, so the CPU
    time of every process of the tree is also sampled from /proc (its last sample, up to
    50 ms early) and the larger of the two is reported."""
    peak = {"rss_kb": 0, "pss_kb": 0, "processes": 0, "process_kb": 0}
    cpu_by_pid: dict[int, float] = {}
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    with open(log_path, "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=log_path.parent)
        stop = threading.Event()

        def sample():
            while not stop.is_set():
                pids = _tree(proc.pid)
                mem = [_memory_kb(p) for p in pids]
                peak["rss_kb"] = max(peak["rss_kb"], sum(m[0] for m in mem))
                peak["pss_kb"] = max(peak["pss_kb"], sum(m[1] for m in mem))
                peak["processes"] = max(peak["processes"], len(pids))
                for p in pids:
                    cpu_by_pid[p] = max(cpu_by_pid.get(p, 0.0), _cpu_s(p))
                    peak["process_kb"] = max(peak["process_kb"], _peak_rss_kb(p))
                stop.wait(0.05)

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        stop.set()
        sampler.join()
        proc.returncode = os.waitstatus_to_exitcode(status)
    return {
        "exit_status": proc.returncode,
        "wall_s": round(wall, 2),
        "cpu_s": round(max(usage.ru_utime + usage.ru_stime, sum(cpu_by_pid.values())), 2),
        "cpu_s_wait4": round(usage.ru_utime + usage.ru_stime, 2),
        "max_process_rss_mb": round(max(usage.ru_maxrss, peak["process_kb"]) / 1024, 1),
        "peak_tree_rss_mb": round(peak["rss_kb"] / 1024, 1),
        "peak_tree_pss_mb": round(peak["pss_kb"] / 1024, 1),
        "max_processes": peak["processes"],
        "load_avg_1min_before_after": [round(load_before[0], 2), round(os.getloadavg()[0], 2)],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kitti", type=Path, default=REPO.parent / "shared/data/kitti_object")
    parser.add_argument("--copies", type=int, default=12, help="repeats of the shared frames")
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--work", type=Path, default=Path("/tmp/kitti_scale"))
    parser.add_argument("--model", default=None, help="detector boxes instead of the labels")
    args = parser.parse_args()

    n_frames = repeat_frames(args.kitti, args.work / "kitti", args.copies)
    print(f"{n_frames} frames ({args.copies} copies) in {args.work / 'kitti'}")
    runs, summaries = [], {}
    for jobs in args.jobs:
        out = args.work / f"bench_jobs{jobs}"
        cmd = [sys.executable, "-m", "lidarcam.cli", "bench", "kitti", "--kitti"]
        cmd += [str(args.work / "kitti"), "--jobs", str(jobs), "--out", str(out)]
        cmd += ["--model", args.model] if args.model else []
        res = run_measured(cmd, args.work / f"bench_jobs{jobs}.log")
        res.update(jobs=jobs, frames=n_frames, fps=round(n_frames / res["wall_s"], 2))
        res["cpu_ms_per_frame"] = round(1000 * res["cpu_s"] / n_frames, 1)
        runs.append(res)
        if res["exit_status"] == 0:
            summaries[jobs] = json.loads((out / "summary.json").read_text())
        print(
            f"jobs {jobs}: {res['fps']:.2f} frames/s (wall {res['wall_s']:.1f} s, CPU "
            f"{res['cpu_s']:.1f} s = {res['cpu_ms_per_frame']:.0f} ms/frame), peak memory: "
            f"tree RSS {res['peak_tree_rss_mb']:.0f} MB, tree PSS {res['peak_tree_pss_mb']:.0f} MB,"
            f" largest process {res['max_process_rss_mb']:.0f} MB ({res['max_processes']} "
            f"processes), load {res['load_avg_1min_before_after']}, exit {res['exit_status']}"
        )
    same = len({json.dumps(s, sort_keys=True) for s in summaries.values()}) <= 1
    print(f"summaries equal across --jobs: {same}")
    report = {"cpus": os.cpu_count(), "runs": runs, "summaries_equal": same}
    (args.work / "scale.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.work / 'scale.json'}")
    return 0 if same and all(r["exit_status"] == 0 for r in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
