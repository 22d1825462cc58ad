"""Upright boards crossed by sparse rings: captures rejected and error from the truth.

Boards held upright (turned about the vertical only, ``--pitch-deg`` of hand wobble about
their horizontal axis), so the LiDAR's rings run parallel to their top and bottom edges: the
board's vertical position is known only to about a ring spacing. Per seed and LiDAR model:
simulate ``--poses`` such boards (in memory, no image rendering: the image side is the true
inner corners with ``--pixel-noise`` px noise through PnP), detect the LiDAR boards as the
pipeline does (guided), solve (:func:`lidarcam.calibration.solve_outcomes`) and compare with
the simulator's truth, with every corner counted (``pinned``: the board size places the
corners no ring reached, as before) and with only the corners the rings determine
(``data``). Prints a Markdown table (median over seeds) of captures used /
rejected, translation (cm) and rotation (deg) error, and the solver's predicted 1-sigma of
the vertical translation (camera y, cm), with the error along it.

Usage:
    .venv/bin/python scripts/bench_upright_boards.py [--seeds 5] [--poses 20]
        [--lidars vlp16,hdl32] [--camera-file camera.yaml] [--out DIR]

Without ``--camera-file`` a 640x480 pinhole camera (f = 520 px) is used.
"""

from __future__ import annotations

import argparse
import logging
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from lidarcam.calibration import (
    CalibrationSettings,
    CaptureOutcome,
    extract_all,
    lidar_side,
    solve_extrinsic,
    solve_outcomes,
)
from lidarcam.calibration.image_board import (
    board_pose_from_corners,
    canonical_board_pose,
    image_board_from_pose,
)
from lidarcam.datasets.sim.simulator import SimSettings, Simulation, count_board_rings
from lidarcam.errors import CalibrationError
from lidarcam.geometry import make_transform, transform_points
from lidarcam.io import write_json

log = logging.getLogger("bench_upright")

CAMERA_640 = """width: 640
height: 480
distortion_model: plumb_bob
K: [520.0, 0.0, 320.0, 0.0, 520.0, 240.0, 0.0, 0.0, 1.0]
D: [0.0, 0.0, 0.0, 0.0, 0.0]
"""
# pinned: every corner counts (before); free: the corners' components along the directions
# the rings leave free get no weight; data: they get the weight of the centre's real
# uncertainty there (LidarBoard.free_sigma_m), the solvers' default
VARIANTS = ("pinned", "free", "data")
DISTANCE_M = {"vlp16": (2.0, 3.5), "hdl32": (2.5, 3.5), "os1-64": (6.0, 7.5)}


def upright_poses(sim: Simulation, n: int, rng, distance_m, pitch_deg: float, min_rings: int):
    """``n`` board poses T_cam_board, turned about the camera's vertical axis only (up to
    +-40 deg) plus +-``pitch_deg`` about the board's horizontal axis, inside the image with a
    20 px margin and crossed by >= ``min_rings`` rings."""
    cam, board = sim.camera, sim.board
    T_lidar_cam = sim.T_lidar_cam
    outline = board.outer_corner_points()
    poses = []
    for _ in range(20000):
        if len(poses) == n:
            break
        yaw = np.radians(rng.uniform(-40, 40))
        pitch = np.radians(rng.uniform(-pitch_deg, pitch_deg))
        cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
        R_yaw = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
        R_pitch = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
        d = rng.uniform(*distance_m)
        t = np.array([rng.uniform(-0.4, 0.4) * d, rng.uniform(-0.08, 0.08) * d, d])
        T = make_transform(R_yaw @ R_pitch, t)
        uv, ok = cam.project(transform_points(T, outline))
        if not ok.all() or uv.min() < 20 or (uv[:, 0].max() > cam.width - 21):
            continue
        if uv[:, 1].max() > cam.height - 21:
            continue
        if count_board_rings(sim.lidar, board, T_lidar_cam @ T) < min_rings:
            continue
        poses.append(T)
    return poses


def image_boards(sim: Simulation, poses, rng, pixel_noise: float):
    """ImageBoard of each pose from noisy true corners (PnP, canonical frame)."""
    out = []
    for T in poses:
        uv, _ = sim.camera.project(transform_points(T, sim.board.inner_corner_points()))
        uv = uv + rng.normal(0.0, pixel_noise, uv.shape)
        T_est, rms = board_pose_from_corners(uv, sim.camera, sim.board)
        T_est, uv = canonical_board_pose(T_est, uv, sim.board)
        out.append(image_board_from_pose(T_est, uv, sim.board, rms))
    return out


def run_one(seed: int, lidar: str, args, camera_file: str) -> dict:
    sim = Simulation.prepare(
        SimSettings(
            lidar=lidar,
            camera_file=camera_file,
            n_poses=1,
            seed=seed,
            range_noise_m=args.noise,
            render_images=False,
            min_rings=0,
            distance_m=DISTANCE_M[lidar],
        )
    )
    rng = np.random.default_rng(1000 + seed)
    poses = upright_poses(sim, args.poses, rng, DISTANCE_M[lidar], args.pitch_deg, 4)
    sim = replace(sim, poses_T_cam_board=poses)
    caps = [sim.capture(i) for i in range(len(poses))]
    ims = image_boards(sim, poses, rng, args.pixel_noise)
    settings = CalibrationSettings(
        figures=False, overlays=False, leave_one_out=False, ring_corrections="off"
    )

    def make(i):
        def f(guess):
            out = CaptureOutcome(caps[i].name, None, None, cloud=caps[i].cloud, image_board=ims[i])
            lidar_side(out, sim.board, settings, guess)
            return out

        return f

    outcomes = extract_all([make(i) for i in range(len(caps))], sim.camera, sim.board, settings)
    rings = [c.n_board_rings for c in caps]
    row = {"seed": seed, "lidar": lidar, "n": len(caps), "rings_median": float(np.median(rings))}
    try:  # the guided second LiDAR pass, as calibrate() does (its solution is not used)
        solve_outcomes(outcomes, sim.camera, sim.board, settings)
    except CalibrationError as exc:
        row["error"] = str(exc)
        return row
    feats = [o.features for o in outcomes if o.features is not None]
    row["extent_determined"] = int(sum(f.lidar.extent_determined for f in feats))
    for variant in VARIANTS:
        if variant == "pinned":  # as before: every corner counts, no free direction
            use = [pinned(f) for f in feats]
        elif variant == "free":  # no weight at all along the free directions
            use = [replace(f, lidar=replace(f.lidar, free_sigma_m=np.inf)) for f in feats]
        else:
            use = feats
        try:
            res = solve_extrinsic(use, sim.camera, sim.board, settings.solver)
        except CalibrationError as exc:
            row[f"{variant}_error"] = str(exc)
            continue
        T, truth = res.T_cam_lidar, sim.T_cam_lidar
        # error of the LiDAR origin in the camera frame (camera axes: y is down)
        err = (
            transform_points(T, np.zeros((1, 3)))[0] - transform_points(truth, np.zeros((1, 3)))[0]
        )
        dR = T[:3, :3] @ truth[:3, :3].T
        row.update(
            {
                f"{variant}_used": len(res.used),
                f"{variant}_rejected": len(res.rejected),
                f"{variant}_reasons": list(res.rejected.values()),
                f"{variant}_t_m": float(np.linalg.norm(err)),
                f"{variant}_r_deg": float(
                    np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1)))
                ),
                f"{variant}_err_vertical_m": float(err[1]),
                f"{variant}_std_vertical_m": float(np.sqrt(res.covariance[4, 4])),
            }
        )
    return row


def pinned(f):
    """The features as the LiDAR side gave them before the rule: all corners determined."""
    lidar = replace(f.lidar, corners_determined=np.ones(4, bool))
    lidar = replace(lidar, free_directions_lidar=np.zeros((0, 3)))
    return replace(f, lidar=lidar)


def table(rows) -> str:
    lines = [
        "| LiDAR | rings/board | boards placed vertically | corners | used / rejected (all seeds) "
        "| translation cm | rotation deg | vertical err RMS / predicted std cm |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for lidar in dict.fromkeys(r["lidar"] for r in rows):
        for v in VARIANTS:
            g = [r for r in rows if r["lidar"] == lidar and f"{v}_t_m" in r]
            if not g:
                continue

            def med(k, g=g):
                return float(np.median([r[k] for r in g]))

            vert = float(np.sqrt(np.mean([r[f"{v}_err_vertical_m"] ** 2 for r in g])))
            lines.append(
                f"| {lidar} | {med('rings_median'):.0f} | {sum(r['extent_determined'] for r in g)}"
                f" of {sum(r['n'] for r in g)} | {v} | {sum(r[f'{v}_used'] for r in g)} / "
                f"{sum(r[f'{v}_rejected'] for r in g)} | {100 * med(f'{v}_t_m'):.2f} "
                f"| {med(f'{v}_r_deg'):.3f} | {100 * vert:.2f} / "
                f"{100 * med(f'{v}_std_vertical_m'):.2f} |"
            )
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--poses", type=int, default=20)
    ap.add_argument("--lidars", default="vlp16,hdl32")
    ap.add_argument("--noise", type=float, default=0.02, help="range noise sigma (m)")
    ap.add_argument("--pixel-noise", type=float, default=0.15)
    ap.add_argument("--pitch-deg", type=float, default=0.0)
    ap.add_argument("--camera-file", default=None)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    log.setLevel(logging.INFO)
    t0, c0 = time.perf_counter(), time.process_time()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        camera_file = args.camera_file
        if camera_file is None:
            camera_file = str(Path(tmp) / "camera.yaml")
            Path(camera_file).write_text(CAMERA_640)
        for lidar in args.lidars.split(","):
            for seed in range(1, args.seeds + 1):
                r = run_one(seed, lidar, args, camera_file)
                rows.append(r)
                log.info("%s", {k: v for k, v in r.items() if not k.endswith("reasons")})
    print(
        f"Upright boards ({args.poses} poses, pitch +-{args.pitch_deg:g} deg, "
        f"{100 * args.noise:g} cm range noise), median of {args.seeds} seeds:\n"
    )
    print(table(rows))
    print(f"\n({time.perf_counter() - t0:.0f} s wall, {time.process_time() - c0:.0f} s CPU)")
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        write_json(args.out / "upright_boards.json", rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
