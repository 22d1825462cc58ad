"""How accurate is the calibration with 16 vs 32 vs 64 beams, 5/10/20/40 poses, 1/2/3 cm range
noise? Simulated captures (in memory), the full pipeline (image board -> LiDAR board ->
solve), error against the simulator's truth, median over seeds; plus the "perfect
segmentation" reference (the simulator's true board points, least squares to the image's
PnP planes) for every case.

Per (seed, camera) the 40 board poses and images are the same for every LiDAR model
(``pose_fov="common"``), so the image side is detected once; per (seed, camera, LiDAR, noise)
the 40 sweeps are simulated and the LiDAR boards detected once (guided as in the pipeline);
the n-pose results solve from the first n captures.

Usage:
    .venv/bin/python scripts/bench_calibration_sim.py [--seeds 3] [--out bench_sim]

Writes OUT/bench_calibration_sim.json and OUT/bench_calibration_sim.md and prints the
markdown. About 15-25 min on 2 shared cores.
"""

from __future__ import annotations

import argparse
import logging
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from lidarcam.calibration import (
    CalibrationSettings,
    CaptureOutcome,
    image_side,
    lidar_outcomes,
    solve_extrinsic,
    solve_outcomes,
    solve_planes_reference,
)
from lidarcam.datasets.sim.simulator import SimSettings, Simulation
from lidarcam.errors import CalibrationError
from lidarcam.geometry import transform_difference

BEAMS = {16: "vlp16", 32: "hdl32", 64: "hdl64"}
POSES = (5, 10, 20, 40)
NOISES_M = (0.01, 0.02, 0.03)

log = logging.getLogger("bench")


def run_case(
    seed: int,
    camera: str,
    beams: int,
    noise_m: float,
    image_sides,
    settings,
    distance_m=(2.0, 6.0),
    compare_off: str | None = None,
):
    """One (seed, camera, LiDAR, noise): errors of ours and of the reference per pose count;
    ``compare_off``: a boolean ``SolverSettings`` field, also solved with it False
    (``off_t_m``, ``off_r_deg``)."""
    sim = Simulation.prepare(
        SimSettings(
            lidar=BEAMS[beams],
            camera=camera,
            n_poses=max(POSES),
            seed=seed,
            pose_fov="common",
            range_noise_m=noise_m,
            render_images=False,
            distance_m=distance_m,
        )
    )
    caps = [sim.capture(i) for i in range(max(POSES))]
    truth = sim.T_cam_lidar

    outcomes = lidar_outcomes(image_sides, [c.cloud for c in caps], sim.camera, sim.board, settings)
    try:  # the second guided pass, as calibrate() does (result discarded: per-n solves below)
        solve_outcomes(outcomes, sim.camera, sim.board, settings)
    except CalibrationError:
        pass
    rows = []
    for n in POSES:
        sub = outcomes[:n]
        feats = [o.features for o in sub if o.features is not None]
        row = {
            "seed": seed,
            "camera": camera,
            "beams": beams,
            "noise_m": noise_m,
            "poses": n,
            "n_used": 0,
            "ours_t_m": None,
            "ours_r_deg": None,
            "ref_t_m": None,
            "ref_r_deg": None,
        }
        try:
            res = solve_extrinsic(feats, sim.camera, sim.board, settings.solver)
            row["ours_t_m"], row["ours_r_deg"] = transform_difference(res.T_cam_lidar, truth)
            row["n_used"] = len(res.used)
        except CalibrationError as exc:
            row["error"] = str(exc)
        if compare_off:
            try:
                off = replace(settings.solver, **{compare_off: False})
                res = solve_extrinsic(feats, sim.camera, sim.board, off)
                row["off_t_m"], row["off_r_deg"] = transform_difference(res.T_cam_lidar, truth)
            except CalibrationError:
                pass
        with_image = [i for i, o in enumerate(sub) if o.image_board is not None]
        if len(with_image) >= 3:
            T_ref = solve_planes_reference(
                [caps[i].cloud.xyz[caps[i].board_indices] for i in with_image],
                [sub[i].image_board.T_cam_board for i in with_image],
                truth,
            )
            row["ref_t_m"], row["ref_r_deg"] = transform_difference(T_ref, truth)
        rows.append(row)
    return rows


def seed_image_sides(seed: int, camera: str, settings, distance_m=(2.0, 6.0)):
    """Render and detect the 40 images of a seed once (shared by every LiDAR and noise)."""
    sim = Simulation.prepare(
        SimSettings(
            lidar="vlp16",
            camera=camera,
            n_poses=max(POSES),
            seed=seed,
            pose_fov="common",
            range_noise_m=0.02,
            distance_m=distance_m,
        )
    )
    out = []
    for i in range(max(POSES)):
        cap = sim.capture(i)
        # only the image side; the LiDAR side is redone per model and noise
        ib, reason = image_side(
            cap.image, sim.camera, sim.board, CalibrationSettings(guide_lidar=False), cap.name
        )
        out.append(CaptureOutcome(cap.name, None, None, reason=reason, image_board=ib))
    return out


def median(rows, key):
    vals = [r[key] for r in rows if r.get(key) is not None]
    return float(np.median(vals)) if vals else None


def markdown(rows, n_seeds: int, distance_m=(2.0, 6.0)) -> str:
    lines = [
        f"Translation (cm) / rotation (deg) error from the truth, median over {n_seeds} seeds, "
        f"pinhole camera (1280x960), ACFR board, board {distance_m[0]:g}-{distance_m[1]:g} m "
        "away:",
        "",
        "| beams | noise | " + " | ".join(f"{n} poses" for n in POSES) + " |",
        "| --- | --- | " + " | ".join("---" for _ in POSES) + " |",
    ]
    for beams in sorted({r["beams"] for r in rows}):
        for noise in sorted({r["noise_m"] for r in rows if r["camera"] == "pinhole"}):
            cells = []
            for n in POSES:
                sel = [
                    r
                    for r in rows
                    if r["camera"] == "pinhole"
                    and r["beams"] == beams
                    and r["noise_m"] == noise
                    and r["poses"] == n
                ]
                t, r_ = median(sel, "ours_t_m"), median(sel, "ours_r_deg")
                cells.append("n/a" if t is None else f"{t * 100:.2f} / {r_:.3f}")
            lines.append(f"| {beams} | {noise * 100:.0f} cm | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Ours vs the perfect-segmentation reference (true board points, least squares to the "
        "image's PnP planes), 20 poses, median over seeds; ratio = ours / reference:",
        "",
        "| camera | beams | noise | ours t (cm) | ref t (cm) | ratio t | ours r (deg) | "
        "ref r (deg) | ratio r |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    cases = sorted({(r["camera"], r["beams"], r["noise_m"]) for r in rows})
    for camera, beams, noise in cases:
        sel = [
            r
            for r in rows
            if (r["camera"], r["beams"], r["noise_m"]) == (camera, beams, noise)
            and r["poses"] == 20
        ]
        ot, rt = median(sel, "ours_t_m"), median(sel, "ref_t_m")
        orr, rr = median(sel, "ours_r_deg"), median(sel, "ref_r_deg")
        if None in (ot, rt, orr, rr):
            continue
        lines.append(
            f"| {camera} | {beams} | {noise * 100:.0f} cm | {ot * 100:.2f} | {rt * 100:.2f} | "
            f"{ot / rt:.2f} | {orr:.3f} | {rr:.3f} | {orr / rr:.2f} |"
        )
    if any(r.get("off_t_m") is not None for r in rows):
        lines += [
            "",
            "Translation (cm) / rotation (deg) with the compared setting on | off "
            "(``--compare-off``), median over seeds:",
            "",
            "| camera | beams | noise | " + " | ".join(f"{n} poses" for n in POSES) + " |",
            "| --- | --- | --- | " + " | ".join("---" for _ in POSES) + " |",
        ]
        for camera, beams, noise in cases:
            cells = []
            for n in POSES:
                sel = [
                    r
                    for r in rows
                    if (r["camera"], r["beams"], r["noise_m"], r["poses"])
                    == (camera, beams, noise, n)
                ]
                v = [median(sel, k) for k in ("ours_t_m", "ours_r_deg", "off_t_m", "off_r_deg")]
                cells.append(
                    "n/a"
                    if None in v
                    else f"{v[0] * 100:.2f} / {v[1]:.3f} \\| {v[2] * 100:.2f} / {v[3]:.3f}"
                )
            lines.append(
                f"| {camera} | {beams} | {noise * 100:.0f} cm | " + " | ".join(cells) + " |"
            )
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path("bench_sim"))
    ap.add_argument("--fisheye-noises", default="0.02", help="noises (m) run with fisheye too")
    ap.add_argument("--beams", default="16,32,64", help="beam counts to run")
    ap.add_argument("--noises", default="0.01,0.02,0.03", help="range noises (m), pinhole")
    ap.add_argument(
        "--distance",
        type=float,
        nargs=2,
        default=(2.0, 6.0),
        help="board distance range (m), the simulator's default 2-6",
    )
    ap.add_argument(
        "--compare-off",
        default=None,
        help="a boolean solver setting (e.g. capture_sigmas) also solved with it off",
    )
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    log.setLevel(logging.INFO)
    # the simulated LiDARs have no per-laser range offsets here: no ring-correction stage
    settings = CalibrationSettings(ring_corrections="off")
    fisheye_noises = tuple(float(v) for v in args.fisheye_noises.split(",") if v)
    pinhole_noises = tuple(float(v) for v in args.noises.split(",") if v)
    beam_list = [int(v) for v in args.beams.split(",") if v]
    distance = tuple(args.distance)
    rows = []
    t0 = time.perf_counter()
    for seed in range(args.seeds):
        for camera in ("pinhole", "fisheye"):
            noises = pinhole_noises if camera == "pinhole" else fisheye_noises
            if not noises:
                continue
            images = seed_image_sides(seed, camera, settings, distance)
            n_img = sum(o.image_board is not None for o in images)
            log.info(
                "seed %d %s: %d/%d images with a board (%.0f s)",
                seed,
                camera,
                n_img,
                len(images),
                time.perf_counter() - t0,
            )
            for beams in beam_list:
                for noise in noises:
                    case = run_case(
                        seed, camera, beams, noise, images, settings, distance, args.compare_off
                    )
                    rows += case
                    r20 = next(r for r in case if r["poses"] == 20)
                    log.info(
                        "seed %d %s %d beams %.0f cm: 20 poses ours %s / ref %s (%.0f s)",
                        seed,
                        camera,
                        beams,
                        noise * 100,
                        None
                        if r20["ours_t_m"] is None
                        else f"{r20['ours_t_m'] * 100:.2f} cm {r20['ours_r_deg']:.3f} deg",
                        None
                        if r20["ref_t_m"] is None
                        else f"{r20['ref_t_m'] * 100:.2f} cm {r20['ref_r_deg']:.3f} deg",
                        time.perf_counter() - t0,
                    )
    args.out.mkdir(parents=True, exist_ok=True)
    from lidarcam.io import write_json, write_text_atomic

    md = markdown(rows, args.seeds, distance)
    write_json(
        args.out / "bench_calibration_sim.json",
        {"rows": rows, "distance_m": distance, "seconds": time.perf_counter() - t0},
    )
    write_text_atomic(args.out / "bench_calibration_sim.md", md)
    print(md)
    print(f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
