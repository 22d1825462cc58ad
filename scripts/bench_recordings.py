"""Recordings benchmark: the 40 ACFR captures as bags, extracted and calibrated, and the
streaming cost (peak memory, MB/s) of reading a bag of several GB.

1. Writes the 40 real ACFR VLP-16 captures (``../shared/data/acfr_vlp16_checkerboard``) as a
   ROS 1 bag (``sensor_msgs/Image`` bgr8) and a ROS 2 mcap bag (mono8) with rosbags'
   writers: each pose held ``--hold-s`` with a 10 Hz LiDAR and a 15 Hz camera, independent
   stamp jitter (2 ms) and transport delays, moving frames between poses (the image shifted,
   the board's points -- ACFR's ``poseN_target.pcd`` -- sliding away in the cloud). The bags
   go to ``--tmp`` (default /tmp), never into the repository.
2. ``lidarcam info`` and ``lidarcam extract --mode calibration`` on each, as child
   processes: wall / CPU time, peak resident memory (``wait4`` rusage), MB/s.
   With ``--frames``, also ``extract --mode frames --no-deskew`` (every image paired, PNG +
   PCD written).
3. ``lidarcam calibrate`` on each extracted folder and on the original folder, same
   options: the number of captures used, the mean reprojection error, the difference of the
   extrinsics.

Usage:
    .venv/bin/python scripts/bench_recordings.py [--tmp /tmp/lidarcam_bench] [--hold-s 1.0]
        [--keep] [--frames] [--out bench_recordings.json]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data" / "acfr_vlp16_checkerboard"
LIDARCAM = [sys.executable, "-m", "lidarcam.cli"]
BOARD = {
    "inner_corners": [5, 7],
    "square_size_m": 0.095,
    "board_size_m": [0.61, 0.85],
    "pattern_offset_m": [0.002, 0.0],
}
TOPICS = [
    "--image-topic",
    "/camera/image",
    "--cloud-topic",
    "/velodyne_points",
    "--camera-info-topic",
    "/camera/camera_info",
]
CALIB = ["--beam-divergence", "0.003", "--no-figures", "--no-overlays", "--no-loo"]


def run(cmd: list[str]) -> dict:
    """Run a child process; wall and CPU seconds, peak RSS (MB), exit code, output tail.

    The peak RSS comes from ``/usr/bin/time`` when it is there (a small forking parent);
    ``wait4``'s ``ru_maxrss`` would also count the pages of this script at the fork, so it
    is only an upper bound (``peak_rss_is_upper_bound``).
    """
    gnu_time = Path("/usr/bin/time")
    full = [str(gnu_time), "-f", "MAXRSS_KB %M", *cmd] if gnu_time.is_file() else cmd
    t0 = time.time()
    proc = subprocess.Popen(full, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    lines = out.strip().splitlines()
    rss = [ln for ln in lines if ln.startswith("MAXRSS_KB ")]
    lines = [ln for ln in lines if not ln.startswith("MAXRSS_KB ")]
    peak_kb = int(rss[-1].split()[1]) if rss else usage.ru_maxrss
    res = {
        "cmd": " ".join(cmd),
        "rc": os.waitstatus_to_exitcode(status),
        "wall_s": round(time.time() - t0, 2),
        "cpu_s": round(usage.ru_utime + usage.ru_stime, 2),
        "peak_rss_mb": round(peak_kb / 1024, 1),
        "peak_rss_is_upper_bound": not rss,
        "tail": lines[-6:],
    }
    print(json.dumps(res, indent=1), flush=True)
    return res


def size_mb(path: Path) -> float:
    files = [path] if path.is_file() else [p for p in path.rglob("*") if p.is_file()]
    return sum(p.stat().st_size for p in files) / 1e6


def write_bags(tmp: Path, hold_s: float) -> dict[str, Path]:
    from lidarcam.camera import CameraModel
    from lidarcam.datasets.recordings.from_captures import HoldSettings, write_hold_recording

    ids = sorted(int(p.stem[4:]) for p in (DATA / "images").glob("pose*.png"))
    images = [DATA / "images" / f"pose{i}.png" for i in ids]
    clouds = [DATA / "pcd" / f"pose{i}_full.pcd" for i in ids]
    targets = [DATA / "pcd" / f"pose{i}_target.pcd" for i in ids]
    camera = CameraModel.from_file(DATA / "camera_info.yaml")
    bags = {"ros1_bgr8": tmp / "acfr.bag", "mcap_mono8": tmp / "acfr_mcap"}
    for (name, path), enc, seed in zip(bags.items(), ("bgr8", "mono8"), (1, 2)):
        if path.exists():
            print(f"{path} exists: reused", flush=True)
            continue
        t0 = time.time()
        settings = HoldSettings(hold_s=hold_s, move_s=0.4, encoding=enc, seed=seed)
        write_hold_recording(
            path,
            images,
            clouds,
            camera,
            targets,
            settings,
            storage="ros1" if name.startswith("ros1") else "mcap",
        )
        print(f"wrote {path}: {size_mb(path):.0f} MB in {time.time() - t0:.0f} s", flush=True)
    return bags


def extrinsic_difference(a: Path, b: Path) -> dict:
    from lidarcam.geometry import transform_difference
    from lidarcam.io import read_extrinsics

    Ta, Tb = read_extrinsics(a), read_extrinsics(b)
    diff = transform_difference(Ta, Tb)
    return {
        "max_abs_element": float(np.abs(Ta - Tb).max()),
        "translation_m": diff[0],
        "rotation_deg": diff[1],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tmp", type=Path, default=Path("/tmp/lidarcam_bench_recordings"))
    ap.add_argument("--hold-s", type=float, default=1.0)
    ap.add_argument("--keep", action="store_true", help="keep the bags")
    ap.add_argument(
        "--frames", action="store_true", help="also time `extract --mode frames --no-deskew`"
    )
    ap.add_argument("--out", type=Path, default=Path("bench_recordings.json"))
    args = ap.parse_args()
    if not DATA.is_dir():
        print(f"needs {DATA}", file=sys.stderr)
        return 2
    from lidarcam.io import read_json, write_json, write_yaml

    args.tmp.mkdir(parents=True, exist_ok=True)
    board = args.tmp / "board.yaml"
    write_yaml(board, BOARD)
    results: dict = {"hold_s": args.hold_s, "bags": {}}
    folder_out = args.tmp / "calib_folder"
    shutil.rmtree(folder_out, ignore_errors=True)
    results["folder_calibrate"] = run(
        [
            *LIDARCAM,
            "calibrate",
            "--images",
            str(DATA / "images"),
            "--clouds",
            str(DATA / "pcd" / "*_full.pcd"),
            "--camera",
            str(DATA / "camera_info.yaml"),
            "--board",
            str(board),
            "--out",
            str(folder_out),
            *CALIB,
        ]
    )
    folder_rep = read_json(folder_out / "report.json")
    results["folder_mean"] = folder_rep["mean"]
    for name, bag in write_bags(args.tmp, args.hold_s).items():
        mb = size_mb(bag)
        entry = {"path": str(bag), "size_mb": round(mb, 1)}
        info = run([*LIDARCAM, "info", str(bag)])
        entry["info"] = {**info, "mb_per_s": round(mb / info["wall_s"], 1)}
        cap = args.tmp / f"captures_{name}"
        shutil.rmtree(cap, ignore_errors=True)
        ext = run(
            [
                *LIDARCAM,
                "extract",
                str(bag),
                *TOPICS,
                "--mode",
                "calibration",
                "--board",
                str(board),
                "--out",
                str(cap),
            ]
        )
        entry["extract"] = {**ext, "mb_per_s": round(mb / ext["wall_s"], 1)}
        if args.frames:
            frames_dir = args.tmp / f"frames_{name}"
            shutil.rmtree(frames_dir, ignore_errors=True)
            fr = run(
                [
                    *LIDARCAM,
                    "extract",
                    str(bag),
                    *TOPICS,
                    "--mode",
                    "frames",
                    "--no-deskew",
                    "--out",
                    str(frames_dir),
                ]
            )
            entry["extract_frames"] = {**fr, "mb_per_s": round(mb / fr["wall_s"], 1)}
            shutil.rmtree(frames_dir, ignore_errors=True)
        rep = read_json(cap / "extract_report.json")
        entry["still_periods"] = len(rep["captures"])
        entry["skipped_reasons"] = sorted({s["reason"].split(":")[0] for s in rep["skipped"]})
        out = args.tmp / f"calib_{name}"
        shutil.rmtree(out, ignore_errors=True)
        entry["calibrate"] = run(
            [*LIDARCAM, "calibrate", "--folder", str(cap), "--out", str(out), *CALIB]
        )
        crep = read_json(out / "report.json")
        entry["n_used"] = crep["n_used"]
        entry["mean"] = crep["mean"]
        entry["reprojection_difference_px"] = (
            crep["mean"]["reprojection_error_px"] - folder_rep["mean"]["reprojection_error_px"]
        )
        entry["extrinsic_vs_folder"] = extrinsic_difference(
            folder_out / "extrinsics.yaml", out / "extrinsics.yaml"
        )
        results["bags"][name] = entry
        write_json(args.out, results)
        if not args.keep:
            shutil.rmtree(bag, ignore_errors=True) if bag.is_dir() else bag.unlink()
    write_json(args.out, results)
    print(
        json.dumps(
            {
                k: {
                    kk: v[kk]
                    for kk in ("size_mb", "still_periods", "n_used", "reprojection_difference_px")
                }
                for k, v in results["bags"].items()
            },
            indent=1,
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
