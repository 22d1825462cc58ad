"""Benchmark ONNX detectors on KITTI labelled frames: recall, precision and latency.

For each model, tiling mode and way of running the tiles (one batch, batch-1 runs on
threads, one by one): pooled recall/precision at IoU 0.5 (vehicles + people, box height
>= 25 px, occlusion <= 1, truncation <= 0.5, DontCare ignored; see
``lidarcam.detectors.evaluate``) over the labelled frames, and the latency of one detector
call (pre-processing, inference, decoding, NMS) on a 1242×375 frame: median and 90th
percentile of ``--runs`` timed calls after warm-up, wall-clock and process CPU time (the CPU
time grows much less than wall time when other processes load the machine).
``--with-fusion`` also times detection + LiDAR fusion per frame.

``--sweep T1 T2 ...`` also scores each model at these score thresholds (detections of one
run at the lowest threshold, filtered: the same as a run at each threshold except where a
tile merge involved a box below it) to choose a family's default threshold.

    .venv/bin/python scripts/bench_detectors.py          # every model in ../shared + default
    .venv/bin/python scripts/bench_detectors.py --models default --runs 30 --out bench.json
    .venv/bin/python scripts/bench_detectors.py --tile on --batch-mode batch sequential
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from pathlib import Path

import numpy as np

from lidarcam import write_json
from lidarcam.datasets.kitti import KittiObject
from lidarcam.detectors import TileSettings, load_detector, match_to_labels, summarise

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


def default_models() -> list[str]:
    """The bundled default, then every .onnx in ../shared/models."""
    return ["default", *sorted(str(p) for p in (SHARED / "models").glob("*.onnx"))]


def evaluate(detector, kitti: KittiObject, frames, images) -> dict:
    results, per_frame = [], {}
    for frame in frames:
        dets = detector(images[frame], source=frame)
        result = match_to_labels(dets, kitti.labels(frame))
        results.append(result)
        per_frame[frame] = result.counts["all"]
    return {"pooled": summarise(results), "frames": per_frame}


def sweep(detector, kitti: KittiObject, frames, images, thresholds) -> list[dict]:
    """Pooled recall/precision at each threshold (detections of one run, filtered)."""
    dets = {f: detector(images[f], source=f) for f in frames}
    rows = []
    for t in thresholds:
        results = [
            match_to_labels([d for d in dets[f] if d.score >= t], kitti.labels(f)) for f in frames
        ]
        pooled = summarise(results)["all"]
        r, p = pooled["recall"] or 0.0, pooled["precision"] or 0.0
        f1 = 2 * r * p / (r + p) if r + p else 0.0
        rows.append({"conf": t, **pooled, "f1": f1})
    return rows


def latency_ms(call, runs: int, warmup: int = 3) -> dict:
    """Wall and process-CPU time of ``call()`` (ms): median, p90, min over ``runs``."""
    for _ in range(warmup):
        call()
    times, cpu = [], []
    load_before = os.getloadavg()[0]
    for _ in range(runs):
        start, start_cpu = time.perf_counter(), time.process_time()
        call()
        times.append((time.perf_counter() - start) * 1000.0)
        cpu.append((time.process_time() - start_cpu) * 1000.0)
    return {
        "median_ms": float(np.median(times)),
        "cpu_median_ms": float(np.median(cpu)),
        "load_average_1min": [load_before, os.getloadavg()[0]],
        "p90_ms": float(np.percentile(times, 90)),
        "min_ms": float(np.min(times)),
        "runs": runs,
    }


def _fmt(v) -> str:
    return "nan" if v is None else f"{v:.2f}"


def bench_row(model, tile, conf, batch_mode, args, kitti, frames, images, lat_frame) -> dict:
    tiles = TileSettings(
        mode=tile, full_image=args.full_image, max_tiles=args.max_tiles, overlap=args.overlap
    )
    det = load_detector(model, conf=conf, tile=tiles, batch_mode=batch_mode, cyclists=args.cyclists)
    row = {
        "model": Path(str(det.path)).name if model != "default" else f"default ({det.path.name})",
        "layout": det.layout.name,
        "tile": tile,
        "conf": det.settings.conf,
        "batch_mode": det.batch_mode,
        "crops_per_frame": max(1, len(det.crops_for((1242, 375)))),
        **evaluate(det, kitti, frames, images),
    }
    if args.runs > 0:
        row["latency"] = latency_ms(lambda: det(images[lat_frame]), args.runs)
    if args.runs > 0 and args.with_fusion:
        from lidarcam.fusion.kitti import fuse_kitti_frame

        row["latency_with_fusion"] = latency_ms(
            lambda: fuse_kitti_frame(kitti, lat_frame, det), args.runs
        )
    if args.sweep:
        low = load_detector(
            model, conf=min(args.sweep), tile=tiles, batch_mode=batch_mode, cyclists=args.cyclists
        )
        row["sweep"] = sweep(low, kitti, frames, images, sorted(args.sweep))
    return row


def print_row(row) -> None:
    p = row["pooled"]
    lat = row.get("latency", {})
    print(
        f"| {row['model']} | {row['tile']} | {row['batch_mode']} | {row['conf']:.2f} | "
        f"{row['crops_per_frame']} | {_fmt(p['all']['recall'])} | {_fmt(p['all']['precision'])} | "
        f"{_fmt(p['vehicles']['recall'])} / {_fmt(p['vehicles']['precision'])} | "
        f"{_fmt(p['people']['recall'])} / {_fmt(p['people']['precision'])} | "
        f"{p['all']['tp']}/{p['all']['fp']}/{p['all']['fn']} | "
        f"{lat.get('median_ms', np.nan):.1f} | {lat.get('cpu_median_ms', np.nan):.1f} |",
        flush=True,
    )
    if "latency_with_fusion" in row:
        fused = row["latency_with_fusion"]
        print(
            f"  {row['model']} tile {row['tile']}: read + detect + fuse median "
            f"{fused['median_ms']:.1f} ms (CPU {fused['cpu_median_ms']:.1f} ms)",
            file=sys.stderr,
        )
    for s in row.get("sweep", []):
        print(
            f"    conf {s['conf']:.2f}: recall {_fmt(s['recall'])} precision "
            f"{_fmt(s['precision'])} F1 {s['f1']:.3f} (tp {s['tp']} fp {s['fp']} fn {s['fn']})",
            file=sys.stderr,
        )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kitti", default=str(SHARED / "data" / "kitti_object" / "training"))
    parser.add_argument("--models", nargs="+", default=None, help="default: all (see above)")
    parser.add_argument("--tile", nargs="+", default=["off", "on"], choices=["off", "on", "auto"])
    parser.add_argument(
        "--conf", type=float, nargs="+", default=[None], help="default: the family's"
    )
    parser.add_argument(
        "--batch-mode",
        nargs="+",
        default=["auto"],
        choices=["auto", "batch", "concurrent", "sequential"],
        help="how the tiles of one image run (compare latencies)",
    )
    parser.add_argument("--sweep", type=float, nargs="+", default=None, help="thresholds")
    parser.add_argument("--cyclists", action="store_true", help="merge person over bicycle")
    parser.add_argument("--runs", type=int, default=20, help="timed runs per configuration")
    parser.add_argument("--latency-frame", default=None, help="frame id (default: first 1242 wide)")
    parser.add_argument("--full-image", action="store_true", help="tiles + a whole-image pass")
    parser.add_argument("--max-tiles", type=int, default=3)
    parser.add_argument("--overlap", type=float, default=0.2, help="tile overlap fraction")
    parser.add_argument(
        "--with-fusion",
        action="store_true",
        help="also time lidarcam.fusion.kitti.fuse_kitti_frame with the detector (reads the "
        "frame's image and sweep, detects, fuses)",
    )
    parser.add_argument("--out", default=None, help="write the results as JSON here")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)

    kitti = KittiObject(args.kitti)
    frames = [f for f in kitti.frames() if kitti.has("label_2", f)]
    images = {f: kitti.image(f) for f in frames}
    wide = [f for f in frames if images[f].shape[:2] == (375, 1242)]
    lat_frame = args.latency_frame or (wide[0] if wide else frames[0])
    print(
        f"{len(frames)} frames; latency on {lat_frame}, {args.runs} runs; {os.cpu_count()} "
        f"cores, load average {os.getloadavg()[0]:.1f}\n"
        "| model | tile | crops run | conf | crops | recall | precision | vehicles R/P | "
        "people R/P | tp/fp/fn | wall median ms | CPU median ms |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|"
    )
    rows = []
    for model in args.models or default_models():
        for tile in args.tile:
            for conf in args.conf:
                for mode in args.batch_mode:
                    row = bench_row(model, tile, conf, mode, args, kitti, frames, images, lat_frame)
                    rows.append(row)
                    print_row(row)
    if args.out:
        write_json(
            args.out,
            {"kitti": args.kitti, "frames": frames, "latency_frame": lat_frame, "rows": rows},
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
