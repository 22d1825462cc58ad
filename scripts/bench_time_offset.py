"""Time-offset benchmark: the camera-LiDAR offset estimated from the data
(:mod:`lidarcam.datasets.recordings.time_offset`) where the truth is known.

1. ``--kitti``: the shared KITTI raw frames (``../shared/data/kitti_raw/2011_09_26/
   sequence_sfnd``: 10 consecutive image_02 + Velodyne frames) as a stamped folder with the
   first 10 real stamps of drive 0001 (``drive_0001_timestamps``: image_02, velodyne
   forward / start / end), the camera stamps shifted by each ``--shifts-ms``; the day's
   calibration files give the camera and ``T_cam_lidar``. The estimate minus the shift is
   the recovered offset of the unshifted stamps; KITTI triggers the camera when the laser
   faces forward, so that should be near the stamp files' camera - forward difference
   (+10.5 ms in drive 0001; the frames are of another drive of that day).
2. ``--sim``: simulated moving plates (VLP-16, 15 m/s, 30 deg/s, camera mid-sweep, true
   motion, 3 sweeps) whose true offset is 0; camera stamps shifted by ``--shifts-ms``.

Usage:
    .venv/bin/python scripts/bench_time_offset.py --kitti [--shifts-ms 0 33.3 -47.7]
        [--no-point-times] [--sim --seeds 0 1 2 3 4 5 6 7] [--out bench_time_offset.json]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DAY = REPO.parent / "shared" / "data" / "kitti_raw" / "2011_09_26"


def _kitti_stamp(ns: int) -> str:
    s, f = divmod(int(ns), 10**9)
    when = datetime.datetime.fromtimestamp(s, datetime.UTC)
    return when.strftime("%Y-%m-%d %H:%M:%S") + f".{f:09d}"


def kitti_folder(root: Path, shift_s: float, n: int = 10) -> Path:
    """The shared frames as a KITTI raw stamped folder, camera stamps shifted."""
    from lidarcam.datasets.recordings import read_kitti_timestamps

    stamps = DAY / "drive_0001_timestamps"
    for stream in ("image_02", "velodyne_points"):
        (root / stream).mkdir(parents=True, exist_ok=True)
        if not (root / stream / "data").exists():
            os.symlink((DAY / "sequence_sfnd" / stream / "data").resolve(), root / stream / "data")
    img = read_kitti_timestamps(stamps / "image_02_timestamps.txt")[:n] + round(shift_s * 1e9)
    (root / "image_02" / "timestamps.txt").write_text("".join(_kitti_stamp(x) + "\n" for x in img))
    for suffix in ("", "_start", "_end"):
        v = read_kitti_timestamps(stamps / f"velodyne_points_timestamps{suffix}.txt")[:n]
        (root / "velodyne_points" / f"timestamps{suffix}.txt").write_text(
            "".join(_kitti_stamp(x) + "\n" for x in v)
        )
    return root


def bench_kitti(shifts_s, settings, tmp: Path) -> list[dict]:
    from lidarcam.datasets.kitti import KittiRawCalib
    from lidarcam.datasets.recordings import Topics, kitti_stamp_offsets
    from lidarcam.datasets.recordings.time_offset import estimate_time_offset

    calib = KittiRawCalib.from_dir(DAY)
    camera, _ = calib.camera(2)
    T = calib.T_cam_velo(2)
    print("drive 0001 stamp offsets:", kitti_stamp_offsets(DAY / "drive_0001_timestamps"))
    rows = []
    for shift in shifts_s:
        root = kitti_folder(tmp / f"kitti_{shift * 1e3:+.1f}ms", shift)
        t0, c0 = time.perf_counter(), time.process_time()
        est = estimate_time_offset(
            root, Topics("image_02", "velodyne_points"), camera, T, settings=settings
        )
        row = {
            "shift_ms": shift * 1e3,
            "estimate_ms": est.offset_s * 1e3,
            "estimate_minus_shift_ms": (est.offset_s - shift) * 1e3,
            "sigma_ms": est.sigma_s * 1e3,
            "frames": est.frames,
            "flat": est.flat,
            "wall_s": time.perf_counter() - t0,
            "cpu_s": time.process_time() - c0,
            "coarse": est.to_dict()["coarse"],
        }
        print(
            f"KITTI shift {row['shift_ms']:+6.1f} ms: estimate {row['estimate_ms']:+6.2f} ms, "
            f"- shift = {row['estimate_minus_shift_ms']:+6.2f} ms, sigma {row['sigma_ms']:.2f} "
            f"ms, {est.frames} images, {row['wall_s']:.0f} s wall / {row['cpu_s']:.0f} s CPU"
        )
        rows.append(row)
    return rows


def bench_sim(seeds, shifts_s, settings) -> list[dict]:
    from lidarcam.datasets.recordings.motion import ConstantVelocity
    from lidarcam.datasets.recordings.time_offset import (
        OffsetFrame,
        SweepEdges,
        edge_distance_map,
        estimate_offset,
    )
    from lidarcam.datasets.sim.moving import MovingSettings, simulate_moving_scene

    rows = []
    for seed in seeds:
        scene = simulate_moving_scene(MovingSettings(n_sweeps=3, seed=seed))
        m = scene.settings.motion
        motion = ConstantVelocity(m.linear_mps, m.angular_radps)
        sweeps = []
        for s in scene.sweeps:
            f = s.cloud.fields
            sweeps.append(
                SweepEdges.of_sweep(
                    s.stamp_start_s, s.cloud.xyz, f["ring"], f["time"], motion, settings
                )
            )
        maps = [edge_distance_map(s.image, settings) for s in scene.sweeps]
        for shift in shifts_s:
            frames = [OffsetFrame(s.camera_time_s + shift, d) for s, d in zip(scene.sweeps, maps)]
            est = estimate_offset(frames, sweeps, scene.camera, scene.T_cam_lidar, settings)
            err = (est.offset_s - shift) * 1e3
            rows.append(
                {
                    "seed": seed,
                    "shift_ms": shift * 1e3,
                    "error_ms": err,
                    "sigma_ms": est.sigma_s * 1e3,
                    "edges": [len(s.xyz) for s in sweeps],
                }
            )
            print(
                f"sim seed {seed} shift {shift * 1e3:+6.1f} ms: error {err:+7.2f} ms, "
                f"sigma {est.sigma_s * 1e3:.2f} ms"
            )
    errs = np.abs([r["error_ms"] for r in rows])
    print(
        f"sim: |error| median {np.median(errs):.2f} ms, within 5 ms: "
        f"{(errs < 5).sum()} of {errs.size}"
    )
    return rows


def main() -> int:
    from lidarcam.datasets.recordings.time_offset import TimeOffsetSettings

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--kitti", action="store_true")
    ap.add_argument("--sim", action="store_true")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4, 5, 6, 7])
    ap.add_argument("--shifts-ms", type=float, nargs="+", default=[0.0, 33.3, -47.7])
    ap.add_argument("--no-point-times", action="store_true", help="no de-skew within sweeps")
    ap.add_argument("--tmp", type=Path, default=Path("/tmp/lidarcam_bench_time_offset"))
    ap.add_argument("--out", type=Path, default=Path("bench_time_offset.json"))
    a = ap.parse_args()
    settings = TimeOffsetSettings(per_point_times=not a.no_point_times)
    shifts = [s * 1e-3 for s in a.shifts_ms]
    out = {"settings": settings.__dict__}
    if a.kitti:
        out["kitti"] = bench_kitti(shifts, settings, a.tmp)
    if a.sim:
        out["sim"] = bench_sim(a.seeds, shifts, settings)
    a.out.write_text(json.dumps(out, indent=1, default=float))
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
