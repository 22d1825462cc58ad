"""Benchmark ONNX detectors on KITTI labelled frames: recall, precision and latency.

For each model and tiling mode: pooled recall/precision at IoU 0.5 (vehicles + people, box
height >= 25 px, occlusion <= 1; see ``lidarcam.detectors.evaluate``) over the labelled
frames, and the latency of one detector call (pre-processing, inference, decoding, NMS)
on a 1242×375 frame: median and 90th percentile of ``--runs`` timed calls after warm-up,
wall-clock and process CPU time (the CPU time does not grow when other processes load the
machine; wall time does). ``--with-fusion`` also times detection + LiDAR fusion per frame.

    .venv/bin/python scripts/bench_detectors.py                       # models in ../shared
    .venv/bin/python scripts/bench_detectors.py --models default --runs 30 --out bench.json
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
from lidarcam.fusion import fuse_kitti_frame

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
DEFAULT_MODELS = [
    str(SHARED / "models" / "nanodet_m_320.onnx"),
    str(SHARED / "models" / "nanodet_m_416.onnx"),
    str(SHARED / "models" / "yolo_fastestv2_352.onnx"),
]


def evaluate(detector, kitti: KittiObject, frames, images) -> dict:
    results, per_frame = [], {}
    for frame in frames:
        dets = detector(images[frame], source=frame)
        result = match_to_labels(dets, kitti.labels(frame))
        results.append(result)
        per_frame[frame] = result.counts["all"]
    return {"pooled": summarise(results), "frames": per_frame}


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


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kitti", default=str(SHARED / "data" / "kitti_object" / "training"))
    parser.add_argument("--models", nargs="+", default=DEFAULT_MODELS)
    parser.add_argument("--tile", nargs="+", default=["off", "on"], choices=["off", "on", "auto"])
    parser.add_argument(
        "--conf", type=float, nargs="+", default=[None], help="default: the family's"
    )
    parser.add_argument("--runs", type=int, default=20, help="timed runs per configuration")
    parser.add_argument("--latency-frame", default=None, help="frame id (default: first 1242 wide)")
    parser.add_argument("--full-image", action="store_true", help="tiles + a whole-image pass")
    parser.add_argument("--max-tiles", type=int, default=3)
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
    rows = []
    for model in args.models:
        for tile in args.tile:
            for k, conf in enumerate(args.conf):
                tiles = TileSettings(
                    mode=tile, full_image=args.full_image, max_tiles=args.max_tiles
                )
                det = load_detector(model, conf=conf, tile=tiles)
                row = {
                    "model": Path(str(det.path)).name,
                    "tile": tile,
                    "conf": det.settings.conf,
                    "crops_per_frame": max(1, len(det.crops_for((1242, 375)))),
                    **evaluate(det, kitti, frames, images),
                }
                if k == 0 and args.runs > 0:
                    row["latency"] = latency_ms(lambda d=det: d(images[lat_frame]), args.runs)
                if k == 0 and args.runs > 0 and args.with_fusion:
                    row["latency_with_fusion"] = latency_ms(
                        lambda d=det: fuse_kitti_frame(kitti, lat_frame, d), args.runs
                    )
                rows.append(row)
                p = {
                    g: {k: (float("nan") if v is None else v) for k, v in c.items()}
                    for g, c in row["pooled"].items()
                }
                if "latency_with_fusion" in row:
                    fused = row["latency_with_fusion"]
                    print(
                        f"  {row['model']} tile {tile}: read + detect + fuse median "
                        f"{fused['median_ms']:.1f} ms (CPU {fused['cpu_median_ms']:.1f} ms)",
                        file=sys.stderr,
                    )
                lat = row.get("latency", {}).get("median_ms", float("nan"))
                cpu = row.get("latency", {}).get("cpu_median_ms", float("nan"))
                print(
                    f"| {row['model']} | {tile} | {det.settings.conf:.2f} | "
                    f"{row['crops_per_frame']} | "
                    f"{p['all']['recall']:.2f} | {p['all']['precision']:.2f} | "
                    f"{p['vehicles']['recall']:.2f} / {p['vehicles']['precision']:.2f} | "
                    f"{p['people']['recall']:.2f} / {p['people']['precision']:.2f} | "
                    f"{p['all']['tp']}/{p['all']['fp']}/{p['all']['fn']} | {lat:.1f} | {cpu:.1f} |",
                    flush=True,
                )
    if args.out:
        write_json(
            args.out,
            {"kitti": args.kitti, "frames": frames, "latency_frame": lat_frame, "rows": rows},
        )
    return 0


if __name__ == "__main__":
    print(
        "| model | tile | conf | crops | recall | precision | vehicles R/P | people R/P | "
        "tp/fp/fn | latency median ms | CPU ms |\n|---|---|---|---|---|---|---|---|---|---|---|"
    )
    sys.exit(main())
