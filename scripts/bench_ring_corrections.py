"""What the per-ring LiDAR range corrections do on simulated VLP-16 captures.

For each seed, camera and per-laser range offset sigma: simulate ``--poses`` captures
(``lidarcam simulate`` defaults otherwise: boards 2-6 m, ``--noise`` range noise), calibrate
with ``ring_corrections`` off and on, and compare with the truth: translation (cm) and
rotation (deg) error of the extrinsic, MATLAB mean reprojection error, and how well the
corrections recover the simulated offsets (RMS of correction + offset over the rings
estimated). Prints a Markdown table of medians over seeds; ``--out`` gets the rows as JSON.

``--modes`` adds ``auto`` (the held-out test decides:
:func:`lidarcam.calibration.ring_corrections.ring_gate`); ``--in-memory`` skips the files
and the image rendering (the image side is the true inner corners with 0.15 px noise
through PnP), much faster, for many seeds. The ``--in-memory`` table has no reprojection.

Usage:
    .venv/bin/python scripts/bench_ring_corrections.py [--seeds 3] [--poses 20] [--out DIR]
    .venv/bin/python scripts/bench_ring_corrections.py --in-memory --modes off,on,auto \
        --seeds 10 --cameras pinhole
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


def run_in_memory(seed: int, camera: str, bias: float, poses: int, noise: float, modes) -> dict:
    """As :func:`run_one`, in memory: no files, no rendered images."""
    from lidarcam.calibration import CaptureOutcome, extract_all, lidar_side, solve_outcomes
    from lidarcam.calibration.image_board import (
        board_pose_from_corners,
        canonical_board_pose,
        image_board_from_pose,
    )
    from lidarcam.datasets.sim.simulator import Simulation
    from lidarcam.geometry import transform_points

    sim = Simulation.prepare(
        SimSettings(
            n_poses=poses,
            seed=seed,
            camera=camera,
            range_noise_m=noise,
            beam_range_bias_sigma_m=bias,
            render_images=False,
        )
    )
    caps = [sim.capture(i) for i in range(poses)]
    rng = np.random.default_rng(seed)
    images = []
    for T in sim.poses_T_cam_board:
        uv, _ = sim.camera.project(transform_points(T, sim.board.inner_corner_points()))
        uv = uv + rng.normal(0.0, 0.15, uv.shape)
        T_est, rms = board_pose_from_corners(uv, sim.camera, sim.board)
        T_est, uv = canonical_board_pose(T_est, uv, sim.board)
        images.append(image_board_from_pose(T_est, uv, sim.board, rms))
    offsets = sim.range_bias_m
    row = {"seed": seed, "camera": camera, "bias_sigma_m": bias}
    for mode in modes:
        settings = CalibrationSettings(
            figures=False, overlays=False, leave_one_out=False, ring_corrections=mode
        )

        def make(i, settings=settings):
            def f(guess):
                c = caps[i]
                out = CaptureOutcome(c.name, None, None, cloud=c.cloud, image_board=images[i])
                lidar_side(out, sim.board, settings, guess)
                return out

            return f

        outcomes = extract_all([make(i) for i in range(poses)], sim.camera, sim.board, settings)
        t0 = time.process_time()
        res, _ = solve_outcomes(outcomes, sim.camera, sim.board, settings)
        row[f"{mode}_solve_cpu_s"] = time.process_time() - t0
        dt, dr = transform_difference(res.T_cam_lidar, sim.T_cam_lidar)
        row[f"{mode}_t_m"], row[f"{mode}_r_deg"] = dt, dr
        row[f"{mode}_reproj_px"] = None
        stage = res.ring_stage or {}
        row[f"{mode}_estimated"] = bool(stage.get("estimated", False))
        if "test" in stage:
            row[f"{mode}_gain"] = stage["test"]["gain"]
            row[f"{mode}_t_stat"] = stage["test"]["t_stat"]
        corr = res.ring_corrections_m
        if corr and mode == "on":
            rings = sorted(corr)
            err = np.array([corr[k] for k in rings]) + offsets[rings]
            row["corrections_rms_err_m"] = float(np.sqrt(np.mean(err**2)))
            row["n_rings"] = len(rings)
    return row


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


def modes_table(rows, modes) -> str:
    """Markdown: per camera and offset sigma, the median error of each mode, how often auto
    estimated the corrections, and auto's worst ratio to off (translation, per seed)."""
    lines = [
        "| camera | per-laser offsets | "
        + " | ".join(modes)
        + " | auto estimated | auto / off worst (t) | corrections error |",
        "| --- | --- | " + " | ".join("---" for _ in modes) + " | --- | --- | --- |",
    ]
    for camera, bias in sorted({(r["camera"], r["bias_sigma_m"]) for r in rows}):
        g = [r for r in rows if r["camera"] == camera and r["bias_sigma_m"] == bias]

        def med(key, g=g):
            vals = [r[key] for r in g if r.get(key) is not None]
            return float(np.median(vals)) if vals else float("nan")

        cells = [f"{100 * med(f'{m}_t_m'):.2f} / {med(f'{m}_r_deg'):.3f}" for m in modes]
        auto = "auto" in modes and "off" in modes
        n_on = sum(r.get("auto_estimated", False) for r in g) if auto else 0
        worst = max(r["auto_t_m"] / r["off_t_m"] for r in g) if auto else float("nan")
        lines.append(
            f"| {camera} | {100 * bias:g} cm | "
            + " | ".join(cells)
            + f" | {n_on} of {len(g)} | {worst:.2f} | "
            + f"{1000 * med('corrections_rms_err_m'):.1f} mm RMS |"
        )
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--poses", type=int, default=20)
    ap.add_argument("--noise", type=float, default=0.02, help="range noise sigma (m)")
    ap.add_argument("--biases", default="0,0.015", help="per-laser offset sigmas (m)")
    ap.add_argument("--cameras", default="pinhole,fisheye")
    ap.add_argument("--modes", default="off,on", help="ring_corrections modes to compare")
    ap.add_argument("--in-memory", action="store_true", help="no files, no rendered images")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    log.setLevel(logging.INFO)
    modes = args.modes.split(",")
    rows = []
    t0, c0 = time.perf_counter(), time.process_time()
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    for camera in args.cameras.split(","):
        for bias in (float(b) for b in args.biases.split(",")):
            for seed in seeds:
                if args.in_memory:
                    r = run_in_memory(seed, camera, bias, args.poses, args.noise, modes)
                else:
                    r = run_one(seed, camera, bias, args.poses, args.noise)
                rows.append(r)
                log.info(
                    "%s offsets %.1f cm seed %d: %s (%.0f s)",
                    camera,
                    100 * bias,
                    seed,
                    ", ".join(
                        f"{m} {100 * r[f'{m}_t_m']:.2f} cm {r[f'{m}_r_deg']:.3f} deg"
                        for m in modes
                        if f"{m}_t_m" in r
                    )
                    + (
                        f", auto gain {100 * r['auto_gain']:+.1f} % t {r['auto_t_stat']:.1f}"
                        if "auto_gain" in r
                        else ""
                    ),
                    time.perf_counter() - t0,
                )
    print(
        f"VLP-16, {args.poses} poses, {100 * args.noise:g} cm range noise, median of "
        f"{args.seeds} seeds; error from the truth, translation cm / rotation deg:\n"
    )
    if args.in_memory:
        print(modes_table(rows, modes))
    else:
        print_off_on(rows)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    print(f"\n({wall:.0f} s wall, {cpu:.0f} s CPU, shared machine)")
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        write_json(args.out / "ring_corrections.json", rows)
    return 0


def print_off_on(rows) -> None:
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


if __name__ == "__main__":
    raise SystemExit(main())
