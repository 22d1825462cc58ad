"""Is the predicted 1-sigma of the extrinsic (:mod:`lidarcam.calibration.predicted`) honest?
On simulated captures (in memory): VLP-16 and OS1-64, pinhole and fisheye, the first 4 / 6 /
10 / 20 board poses of every seed; per case the RMS over seeds of error / sigma per axis
(rx, ry, rz, tx, ty, tz; camera axes), for the predicted sigma and, for comparison, the
fit's statistical one and the jackknife (>= 4 used captures). Calibrated: 0.7-1.5.

Per (seed, camera) the 20 board poses and images are the same for both LiDARs
(``pose_fov="common"``): the images are rendered and detected once; per LiDAR the sweeps are
simulated and the boards detected once (guided as in the pipeline), then every n solves from
the first n captures. The detected features and the fits are cached (``--cache DIR``:
``seedS_CAMERA.pkl``, ``seedS_CAMERA_solved.pkl``) so that a second run (other prediction
settings) only re-predicts; after a change of the detectors delete the folder, after a
change of the solver pass ``--resolve`` (the fits are redone, the features kept).

Usage:
    .venv/bin/python scripts/bench_predicted_sigma.py [--seeds 20] [--out bench_pred]
        [--cache DIR] [--resolve] [--half even|odd|all]

Writes OUT/bench_predicted_sigma.json and OUT/bench_predicted_sigma.md and prints the
markdown. Measured on the shared 2-core machine: rendering and detection ~21 s CPU per seed
and camera (``--detect-only`` fills the cache and stops: 858 s CPU, 1207 s wall for 20
seeds); the table from a full cache: 22-24 s CPU (27-61 s wall) for 20 seeds.
"""

from __future__ import annotations

import argparse
import logging
import pickle
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from lidarcam.calibration import (
    CalibrationSettings,
    CaptureOutcome,
    extrinsic_uncertainty,
    image_side,
    lidar_outcomes,
    solve_extrinsic,
    solve_outcomes,
)
from lidarcam.calibration.predicted import estimate_noise, predict_std
from lidarcam.calibration.settings import PredictionSettings
from lidarcam.datasets.sim.simulator import SimSettings, Simulation
from lidarcam.errors import CalibrationError

LIDARS = ("vlp16", "os1-64")
CAMERAS = ("pinhole", "fisheye")
POSES = (4, 6, 10, 20)
AXES = ("rx", "ry", "rz", "tx", "ty", "tz")

log = logging.getLogger("bench")


def _sim(seed: int, camera: str, lidar: str, render: bool) -> Simulation:
    return Simulation.prepare(
        SimSettings(
            lidar=lidar,
            camera=camera,
            n_poses=max(POSES),
            seed=seed,
            pose_fov="common",
            render_images=render,
        )
    )


def image_sides(seed: int, camera: str, settings) -> list[CaptureOutcome]:
    """Render and detect the images of a seed once (shared by both LiDARs)."""
    sim = _sim(seed, camera, LIDARS[0], True)
    out = []
    for i in range(max(POSES)):
        cap = sim.capture(i)
        ib, reason = image_side(cap.image, sim.camera, sim.board, settings, cap.name)
        out.append(CaptureOutcome(cap.name, None, None, reason=reason, image_board=ib))
    return out


def features(seed: int, camera: str, lidar: str, images, settings):
    """(features of the first 20 poses (None: no board), camera, board, true T_cam_lidar)."""
    sim = _sim(seed, camera, lidar, False)
    caps = [sim.capture(i) for i in range(max(POSES))]

    outcomes = lidar_outcomes(images, [c.cloud for c in caps], sim.camera, sim.board, settings)
    try:  # the second guided pass, as calibrate() does
        solve_outcomes(outcomes, sim.camera, sim.board, settings)
    except CalibrationError:
        pass
    for o in outcomes:
        o.cloud = None
    return [o.features for o in outcomes], sim.camera, sim.board, sim.T_cam_lidar


def error_vector(T: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(6,) rotation vector of R R_true^T (rad) and t - t_true (m): the covariance's axes."""
    rot = Rotation.from_matrix(T[:3, :3] @ truth[:3, :3].T).as_rotvec()
    return np.r_[rot, T[:3, 3] - truth[:3, 3]]


def solve_all(feats, camera, board, settings) -> dict:
    """{n: the fit of the first n poses (used features' indices, T, sigmas, covariance,
    jackknife covariance or None)} (no prediction: cached apart from it)."""
    out = {}
    for n in POSES:
        sub = [f for f in feats[:n] if f is not None]
        try:
            res = solve_extrinsic(sub, camera, board, settings.solver)
        except CalibrationError as exc:
            out[n] = {"error": str(exc), "n_features": len(sub)}
            continue
        unc = extrinsic_uncertainty(
            sub, res.used, res.T_cam_lidar, res.covariance, camera, board,
            settings.solver, res.sigmas, res.loo_transforms,
        )  # fmt: skip
        out[n] = {
            "n_features": len(sub),
            "used": list(res.used),
            "T": res.T_cam_lidar,
            "sigmas": dict(res.sigmas),
            "covariance": res.covariance,
            "jackknife": unc.covariance if len(res.used) >= 4 else None,
        }
    return out


def evaluate(feats, camera, board, truth, solved, prediction) -> list[dict]:
    rows = []
    for n in POSES:
        fit = solved[n]
        row = {"poses": n, "n_features": fit["n_features"]}
        if "error" in fit:
            rows.append({**row, "error": fit["error"]})
            continue
        sub = [f for f in feats[:n] if f is not None]
        used = [sub[i] for i in fit["used"]]
        t0 = time.process_time()
        noise = estimate_noise(used, fit["T"], camera, board, prediction, fit["sigmas"])
        pred = predict_std(used, fit["T"], camera, board, prediction, noise)
        cpu = time.process_time() - t0
        jack = fit["jackknife"]
        row.update(
            n_used=len(used),
            error=error_vector(fit["T"], truth).tolist(),
            predicted=np.sqrt(np.diag(pred.covariance)).tolist(),
            statistical=np.sqrt(np.clip(np.diag(fit["covariance"]), 0, None)).tolist(),
            jackknife=None if jack is None else np.sqrt(np.clip(np.diag(jack), 0, None)).tolist(),
            predict_cpu_s=cpu,
            noise=noise.to_dict(),
        )
        rows.append(row)
    return rows


def rms_ratio(rows, key: str) -> np.ndarray | None:
    z = [np.array(r["error"]) / np.array(r[key]) for r in rows if r.get(key) is not None]
    return np.sqrt(np.mean(np.square(z), axis=0)) if z else None


def markdown(rows, seeds_label: str, command: str) -> str:
    lines = [
        f"RMS over seeds of error / predicted 1-sigma per axis ({seeds_label}); target 0.7-1.5. "
        "In brackets: the same for the fit's statistical sigma | the jackknife "
        "(>= 4 used captures). Axes: rotation about the camera's x, y, z, translation along "
        "them.",
        "",
        f"Command: `{command}`",
        "",
        "| LiDAR | camera | poses | seeds | " + " | ".join(AXES) + " | worst (stat / jack) |",
        "| --- | --- | --- | --- | " + " | ".join("---" for _ in AXES) + " | --- |",
    ]
    for lidar in LIDARS:
        for camera in CAMERAS:
            for n in POSES:
                sel = [
                    r
                    for r in rows
                    if r["lidar"] == lidar and r["camera"] == camera and r["poses"] == n
                    and "predicted" in r
                ]  # fmt: skip
                if not sel:
                    continue
                p, s, j = (rms_ratio(sel, k) for k in ("predicted", "statistical", "jackknife"))

                def worst(v):
                    return "n/a" if v is None else f"{v.max():.2f}"

                lines.append(
                    f"| {lidar} | {camera} | {n} | {len(sel)} | "
                    + " | ".join(f"{v:.2f}" for v in p)
                    + f" | {worst(s)} / {worst(j)} |"
                )
    return "\n".join(lines) + "\n"


def _write_atomic(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_bytes(data)
    tmp.replace(path)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("bench_pred"))
    ap.add_argument("--cache", type=Path, default=None, help="folder of cached features")
    ap.add_argument("--half", choices=("all", "even", "odd"), default="all")
    ap.add_argument("--resolve", action="store_true", help="redo the cached fits")
    ap.add_argument("--lidars", default=",".join(LIDARS))
    ap.add_argument("--cameras", default=",".join(CAMERAS))
    ap.add_argument(
        "--detect-only", action="store_true", help="fill the cache (features, fits) only"
    )
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    log.setLevel(logging.INFO)
    # the simulated LiDARs have no per-laser range offsets: no ring-correction stage
    settings = CalibrationSettings(ring_corrections="off")
    prediction = PredictionSettings(solver=settings.solver)
    seeds = [
        s
        for s in range(args.first_seed, args.first_seed + args.seeds)
        if args.half == "all" or (s % 2 == 0) == (args.half == "even")
    ]
    lidars = [v for v in args.lidars.split(",") if v]
    cameras = [v for v in args.cameras.split(",") if v]
    rows = []
    t0 = time.perf_counter()
    c0 = time.process_time()
    for seed in seeds:
        for camera in cameras:
            cached = {}
            path = args.cache / f"seed{seed}_{camera}.pkl" if args.cache else None
            if path is not None and path.exists():
                cached = pickle.loads(path.read_bytes())
            if any(lidar not in cached for lidar in lidars):
                images = image_sides(seed, camera, settings)
                for lidar in lidars:
                    if lidar not in cached:
                        cached[lidar] = features(seed, camera, lidar, images, settings)
                if path is not None:
                    _write_atomic(path, pickle.dumps(cached))
            solved = {}
            spath = args.cache / f"seed{seed}_{camera}_solved.pkl" if args.cache else None
            if spath is not None and spath.exists() and not args.resolve:
                solved = pickle.loads(spath.read_bytes())
            if any(lidar not in solved for lidar in lidars):
                for lidar in lidars:
                    if lidar not in solved:
                        feats, cam, board, _ = cached[lidar]
                        solved[lidar] = solve_all(feats, cam, board, settings)
                if spath is not None:
                    _write_atomic(spath, pickle.dumps(solved))
            if args.detect_only:
                continue
            for lidar in lidars:
                for r in evaluate(*cached[lidar], solved[lidar], prediction):
                    rows.append({"seed": seed, "camera": camera, "lidar": lidar, **r})
            log.info(
                "seed %d %s done (%.0f s wall, %.0f s CPU)",
                seed,
                camera,
                time.perf_counter() - t0,
                time.process_time() - c0,
            )
    command = (
        f"nice -n 10 .venv/bin/python scripts/bench_predicted_sigma.py --seeds {args.seeds}"
        + (f" --first-seed {args.first_seed}" if args.first_seed else "")
        + (f" --half {args.half}" if args.half != "all" else "")
    )
    label = f"{len(seeds)} seeds" + (f", the {args.half} ones" if args.half != "all" else "")
    md = markdown(rows, label, command)
    from lidarcam.io import write_json, write_text_atomic

    args.out.mkdir(parents=True, exist_ok=True)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    write_json(
        args.out / "bench_predicted_sigma.json",
        {"rows": rows, "seconds": wall, "cpu_seconds": cpu, "prediction": repr(prediction)},
    )
    write_text_atomic(args.out / "bench_predicted_sigma.md", md)
    print(md)
    print(f"({wall:.0f} s wall, {cpu:.0f} s CPU, shared machine)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
