"""What the per-ring LiDAR range corrections do on simulated VLP-16 captures.

For each seed, camera and per-laser range offset sigma: simulate ``--poses`` captures
(``lidarcam simulate`` defaults otherwise: boards 2-6 m, ``--noise`` range noise), calibrate
with ``ring_corrections`` off and on, and compare with the truth: translation (cm) and
rotation (deg) error of the extrinsic, MATLAB mean reprojection error, and how well the
corrections recover the simulated offsets (RMS of correction + offset over the rings
estimated). Prints a Markdown table of medians over seeds; ``--out`` gets the rows as JSON.

Usage:
    .venv/bin/python scripts/bench_ring_corrections.py [--seeds 3] [--poses 20] [--out DIR]
"""

from __future__ import annotations

import argparse
import logging
import tempfile
import time
from pathlib import Path

import numpy as np

from lidarcam.calibration import CalibrationSettings, calibrate
from lidarcam.datasets.sim.simulator import SimSettings, read_ground_truth, simulate_captures
from lidarcam.geometry import transform_difference
from lidarcam.io import write_json

log = logging.getLogger("bench_rings")


def run_one(seed: int, camera: str, bias: float, poses: int, noise: float) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "caps"
        sim = SimSettings(
            n_poses=poses,
            seed=seed,
            camera=camera,
            range_noise_m=noise,
            beam_range_bias_sigma_m=bias,
        )
        simulate_captures(sim, folder, progress=False)
        gt = read_ground_truth(folder)
        offsets = np.array(gt["lidar"].get("range_bias_m", np.zeros(16)))
        row = {"seed": seed, "camera": camera, "bias_sigma_m": bias}
        for mode in ("off", "on"):
            settings = CalibrationSettings(
                figures=False, overlays=False, leave_one_out=False, ring_corrections=mode
            )
            res = calibrate(
                folder / "images",
                folder / "clouds",
                folder / "camera.yaml",
                folder / "board.yaml",
                None,
                settings,
            )
            dt, dr = transform_difference(res.T_cam_lidar, gt["T_cam_lidar"])
            row[f"{mode}_t_m"], row[f"{mode}_r_deg"] = dt, dr
            row[f"{mode}_reproj_px"] = res.report.mean["reprojection_error_px"]
            corr = res.extrinsic.ring_corrections_m
            if corr:
                rings = sorted(corr)
                err = np.array([corr[k] for k in rings]) + offsets[rings]
                row["corrections_rms_err_m"] = float(np.sqrt(np.mean(err**2)))
                row["n_rings"] = len(rings)
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--poses", type=int, default=20)
    ap.add_argument("--noise", type=float, default=0.02, help="range noise sigma (m)")
    ap.add_argument("--biases", default="0,0.015", help="per-laser offset sigmas (m)")
    ap.add_argument("--cameras", default="pinhole,fisheye")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    log.setLevel(logging.INFO)
    rows = []
    t0 = time.perf_counter()
    for camera in args.cameras.split(","):
        for bias in (float(b) for b in args.biases.split(",")):
            for seed in range(1, args.seeds + 1):
                rows.append(run_one(seed, camera, bias, args.poses, args.noise))
                r = rows[-1]
                log.info(
                    "%s offsets %.1f cm seed %d: off %.2f cm %.3f deg, on %.2f cm %.3f deg (%.0f)",
                    camera,
                    100 * bias,
                    seed,
                    100 * r["off_t_m"],
                    r["off_r_deg"],
                    100 * r["on_t_m"],
                    r["on_r_deg"],
                    time.perf_counter() - t0,
                )
    print(
        f"VLP-16, {args.poses} poses, {100 * args.noise:g} cm range noise, median of "
        f"{args.seeds} seeds; error from the truth, translation cm / rotation deg:\n"
    )
    print("| camera | per-laser offsets | off | on | reprojection off / on | corrections error |")
    print("| --- | --- | --- | --- | --- | --- |")
    groups = sorted({(r["camera"], r["bias_sigma_m"]) for r in rows})
    for camera, bias in groups:
        g = [r for r in rows if r["camera"] == camera and r["bias_sigma_m"] == bias]

        def med(key, g=g):
            return float(np.median([r[key] for r in g if r.get(key) is not None]))

        print(
            f"| {camera} | {100 * bias:g} cm | {100 * med('off_t_m'):.2f} / {med('off_r_deg'):.3f} "
            f"| {100 * med('on_t_m'):.2f} / {med('on_r_deg'):.3f} "
            f"| {med('off_reproj_px'):.2f} / {med('on_reproj_px'):.2f} px "
            f"| {1000 * med('corrections_rms_err_m'):.1f} mm RMS |"
        )
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        write_json(args.out / "ring_corrections.json", rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
