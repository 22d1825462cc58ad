"""What limits dense LiDARs (64 beams) against the perfect-segmentation plane reference?

Simulated captures in memory (the project's simulator, ``pose_fov="common"`` so the board
poses and the images are the same for every LiDAR model of a seed): the image side is
detected once per seed (cached in ``--cache``), the LiDAR side per model (guided, and the
second guided pass, as ``calibrate`` does), then the extrinsic is solved from all captures
and compared with the truth. Beside ours, the ablations of the brief (one change at a time):

- ``ref``: the perfect-segmentation reference (true board points, least squares to the
  image's PnP planes, :func:`solve_planes_reference`);
- ``ref_true_image``: the same with the true board poses (the LiDAR noise alone);
- ``true_seg``: ours with the simulator's true board points instead of ours;
- ``true_image``: ours with the true board poses in place of PnP (corner pixels unchanged);
- ``true_pixels``: ours with the true inner-corner pixels (the joint's image term);
- ``no_edges``, ``no_corners``, ``no_joint``, ``all_points`` (no per-capture cap),
  ``capture_sigmas`` (the joint's per-capture sigmas, or ``capture_sigmas=image:plane``
  for some terms), ``no_edge_offset`` (no common ring-end offset estimated), ``linear``,
  ``no_reestimate``: settings ablations of the solver;
- several joined by ``+`` (``true_image+no_joint``).

``--grow-m G`` emulates a beam footprint: the LiDAR sees the board G larger on every side
than the camera does (same poses), so ring end points lie up to G outside the true edges.

and per case the segmentation (our board points vs the true ones) and the image side (PnP
pose vs the truth) statistics.

Usage:
    nice -n 10 .venv/bin/python scripts/bench_dense_lidar.py --seeds 5 \
        --lidars hdl64,os1-64,vlp16 --camera fisheye --noise 0.01 --poses 20 --out /tmp/h_dense

Writes OUT/bench_dense_lidar.json and OUT/bench_dense_lidar.md and prints the markdown.
"""

from __future__ import annotations

import argparse
import logging
import pickle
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
from lidarcam.calibration.features import ImageBoard
from lidarcam.datasets.sim.simulator import SimSettings, Simulation
from lidarcam.errors import CalibrationError
from lidarcam.geometry import transform_difference

log = logging.getLogger("bench_dense")

VARIANTS = (
    "ours",
    "true_seg",
    "true_image",
    "no_edges",
    "no_corners",
    "no_joint",
    "all_points",
    "true_image+no_joint",
    "true_image+no_joint+no_edges+no_corners",
    "true_seg+true_image+no_joint+no_edges+no_corners+all_points",
)


def sim_settings(seed, lidar, camera, noise_m, n_poses, render):
    return SimSettings(
        lidar=lidar,
        camera=camera,
        n_poses=n_poses,
        seed=seed,
        pose_fov="common",
        range_noise_m=noise_m,
        render_images=render,
    )


def image_sides(seed, camera, n_poses, cache: Path | None):
    """(id, ImageBoard | None, reason) of every pose of a seed (rendered and detected once)."""
    path = None if cache is None else cache / f"images_{camera}_{n_poses}_{seed}.pkl"
    if path is not None and path.exists():
        return pickle.loads(path.read_bytes())
    sim = Simulation.prepare(sim_settings(seed, "vlp16", camera, 0.01, n_poses, True))
    out = []
    for i in range(n_poses):
        cap = sim.capture(i)
        ib, reason = image_side(
            cap.image, sim.camera, sim.board, CalibrationSettings(guide_lidar=False), cap.name
        )
        out.append((cap.name, ib, reason))
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(pickle.dumps(out))
    return out


def true_image_board(ib: ImageBoard, T_cam_board: np.ndarray, board) -> ImageBoard:
    """``ib`` with the true board pose (its corner pixels and RMS kept)."""
    R, t = T_cam_board[:3, :3], T_cam_board[:3, 3]
    return replace(
        ib,
        T_cam_board=T_cam_board.copy(),
        normal_cam=-R[:, 2],
        center_cam=R @ board.board_center + t,
        corners_cam=board.outer_corner_points() @ R.T + t,
    )


def pose_error(T_est, T_true):
    """(tilt of the normal (deg), offset along the normal (m), in-plane shift (m))."""
    n_e, n_t = T_est[:3, 2], T_true[:3, 2]
    tilt = np.degrees(np.arccos(np.clip(n_e @ n_t, -1, 1)))
    d = T_est[:3, 3] - T_true[:3, 3]
    along = float(d @ n_t)
    return float(tilt), along, float(np.linalg.norm(d - along * n_t))


def ablate(mod, fs, sv, caps, idx, board):
    """Features and solver settings with one ablation ``mod`` applied."""
    if mod == "true_seg":
        fs = [
            replace(f, lidar=replace(f.lidar, points=caps[i].cloud.xyz[caps[i].board_indices]))
            for f, i in zip(fs, idx)
        ]
    elif mod == "true_image":
        fs = [
            replace(f, image=true_image_board(f.image, caps[i].T_cam_board, board))
            for f, i in zip(fs, idx)
        ]
    elif mod == "true_pixels":  # the true inner-corner pixels (the joint's image term)
        fs = [
            replace(f, image=replace(f.image, corners_px=caps[i].corners_px))
            for f, i in zip(fs, idx)
        ]
    elif mod == "no_edges":
        sv = replace(sv, use_edges=False)
    elif mod == "no_corners":
        sv = replace(sv, use_corners=False)
    elif mod == "no_joint":
        sv = replace(sv, joint=False)
    elif mod == "all_points":
        sv = replace(sv, max_points_per_capture=10**6)
    elif mod == "capture_sigmas":  # the joint's per-capture sigmas, every term
        sv = replace(sv, capture_sigma_terms=("image", "plane", "edge", "corner"))
    elif mod.startswith("capture_sigmas="):  # some terms: capture_sigmas=image:plane
        sv = replace(sv, capture_sigma_terms=tuple(mod.split("=")[1].split(":")))
    elif mod in ("edge_offset", "no_edge_offset"):
        sv = replace(sv, edge_offset=mod == "edge_offset")
    elif mod == "linear":
        sv = replace(sv, loss="linear")
    elif mod == "no_reestimate":
        sv = replace(sv, reestimate_sigmas=False)
    elif mod != "ours":
        raise SystemExit(f"unknown ablation {mod!r}")
    return fs, sv


def run_case(seed, lidar, camera, noise_m, n_poses, images, settings, variants, grow_m=0.0):
    sim = Simulation.prepare(sim_settings(seed, lidar, camera, noise_m, n_poses, False))
    board = sim.board
    if grow_m > 0:  # same poses; the LiDAR sees a board grow_m larger on every side (a beam
        # footprint: beams whose centre just misses the board still return from it)
        w, h = board.board_size_m
        sim.board = replace(board, board_size_m=(w + 2 * grow_m, h + 2 * grow_m))
    caps = [sim.capture(i) for i in range(n_poses)]
    truth = sim.T_cam_lidar

    sides = [CaptureOutcome(c, None, None, reason=r, image_board=ib) for c, ib, r in images]
    t0 = time.process_time()
    outcomes = lidar_outcomes(sides, [c.cloud for c in caps], sim.camera, board, settings)
    try:
        solve_outcomes(outcomes, sim.camera, board, settings)
    except CalibrationError:
        pass
    cpu_extract = time.process_time() - t0
    idx = [i for i, o in enumerate(outcomes) if o.features is not None]
    feats = [outcomes[i].features for i in idx]
    row = {"seed": seed, "lidar": lidar, "camera": camera, "noise_m": noise_m}
    row["n_features"] = len(feats)
    # segmentation and image-side statistics
    seg = []
    img = []
    for i in idx:
        ours = set(outcomes[i].features.lidar.indices.tolist())
        true = set(caps[i].board_indices.tolist())
        seg.append((len(true), len(ours & true), len(ours - true)))
        img.append(pose_error(outcomes[i].features.image.T_cam_board, caps[i].T_cam_board))
    seg, img = np.array(seg, float), np.array(img, float)
    row["true_points_median"] = float(np.median(seg[:, 0]))
    row["missed_fraction"] = float(1 - seg[:, 1].sum() / seg[:, 0].sum())
    row["extra_fraction"] = float(seg[:, 2].sum() / max(seg[:, 1].sum() + seg[:, 2].sum(), 1))
    row["edge_points_median"] = float(np.median([len(f.lidar.edge_points) for f in feats]))
    row["pnp_tilt_deg_rms"] = float(np.sqrt(np.mean(img[:, 0] ** 2)))
    row["pnp_offset_m_rms"] = float(np.sqrt(np.mean(img[:, 1] ** 2)))
    row["pnp_inplane_m_rms"] = float(np.sqrt(np.mean(img[:, 2] ** 2)))
    with_image = [i for i in range(n_poses) if images[i][1] is not None]
    pts_true = [caps[i].cloud.xyz[caps[i].board_indices] for i in with_image]
    T_ref = solve_planes_reference(pts_true, [images[i][1].T_cam_board for i in with_image], truth)
    row["ref"] = transform_difference(T_ref, truth)
    T_ref2 = solve_planes_reference(pts_true, [caps[i].T_cam_board for i in with_image], truth)
    row["ref_true_image"] = transform_difference(T_ref2, truth)
    s = settings.solver
    for v in variants:
        fs, sv = feats, s
        for mod in v.split("+"):  # one ablation, or several joined by "+"
            fs, sv = ablate(mod, fs, sv, caps, idx, board)
        t1 = time.process_time()
        try:
            res = solve_extrinsic(fs, sim.camera, board, sv)
            row[v] = transform_difference(res.T_cam_lidar, truth)
            if v == "ours":
                row["n_used"] = len(res.used)
                row["sigmas"] = {k: float(x) for k, x in res.sigmas.items()}
                row["cpu_solve_s"] = time.process_time() - t1
        except CalibrationError as exc:
            row[v] = None
            log.warning("%s seed %d %s: %s", lidar, seed, v, exc)
    row["cpu_extract_s"] = cpu_extract
    return row


def markdown(rows, variants) -> str:
    lidars = list(dict.fromkeys(r["lidar"] for r in rows))
    lines = [
        "Translation error (cm) from the truth, median over seeds; ratio = ours / ref:",
        "",
        "| LiDAR | seeds | ref | ref, true image | " + " | ".join(variants) + " | ratio ours/ref |",
        "| --- | --- | --- | --- | " + " | ".join("---" for _ in variants) + " | --- |",
    ]

    def med(sel, key, j=0):
        vals = [r[key][j] for r in sel if r.get(key) is not None]
        return float(np.median(vals)) if vals else float("nan")

    for lid in lidars:
        sel = [r for r in rows if r["lidar"] == lid]
        cells = [f"{med(sel, k) * 100:.3f}" for k in ("ref", "ref_true_image", *variants)]
        ratio = med(sel, "ours") / med(sel, "ref")
        lines.append(f"| {lid} | {len(sel)} | " + " | ".join(cells) + f" | {ratio:.2f} |")
    lines += [
        "",
        "Rotation error (deg), median over seeds:",
        "",
        "| LiDAR | ref | ref, true image | " + " | ".join(variants) + " |",
        "| --- | --- | --- | " + " | ".join("---" for _ in variants) + " |",
    ]
    for lid in lidars:
        sel = [r for r in rows if r["lidar"] == lid]
        cells = [f"{med(sel, k, 1):.4f}" for k in ("ref", "ref_true_image", *variants)]
        lines.append(f"| {lid} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "Per case (medians over seeds): true board points per capture, fraction of them we "
        "miss, fraction of ours not on the board, edge points per capture, PnP error RMS "
        "(normal tilt deg, offset along the normal mm, in-plane mm), re-estimated sigmas "
        "(plane / edge / corner mm):",
        "",
        "| LiDAR | points | missed | extra | edges | PnP tilt | PnP offset | PnP in-plane | "
        "sigmas |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for lid in lidars:
        sel = [r for r in rows if r["lidar"] == lid]

        def m(k, sel=sel):
            return float(np.median([r[k] for r in sel]))

        sig = {
            k: np.median([r["sigmas"][k] for r in sel if "sigmas" in r and k in r["sigmas"]])
            for k in ("plane", "edge", "corner")
        }
        lines.append(
            f"| {lid} | {m('true_points_median'):.0f} | {m('missed_fraction'):.3f} | "
            f"{m('extra_fraction'):.3f} | {m('edge_points_median'):.0f} | "
            f"{m('pnp_tilt_deg_rms'):.3f} | {m('pnp_offset_m_rms') * 1000:.1f} | "
            f"{m('pnp_inplane_m_rms') * 1000:.1f} | "
            + " / ".join(f"{sig[k] * 1000:.1f}" for k in ("plane", "edge", "corner"))
            + " |"
        )
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--lidars", default="hdl64,os1-64,vlp16")
    ap.add_argument("--camera", default="fisheye")
    ap.add_argument("--noise", type=float, default=0.01, help="range noise (m)")
    ap.add_argument("--poses", type=int, default=20)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument(
        "--grow-m",
        type=float,
        default=0.0,
        help="the LiDAR sees the board this much larger on every side (a beam footprint)",
    )
    ap.add_argument("--cache", type=Path, default=None, help="folder caching the image sides")
    ap.add_argument("--out", type=Path, default=Path("bench_dense"))
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    log.setLevel(logging.INFO)
    settings = CalibrationSettings(ring_corrections="off")
    variants = [v for v in args.variants.split(",") if v]
    rows = []
    t0 = time.perf_counter()
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        images = image_sides(seed, args.camera, args.poses, args.cache)
        for lid in args.lidars.split(","):
            row = run_case(
                seed,
                lid,
                args.camera,
                args.noise,
                args.poses,
                images,
                settings,
                variants,
                args.grow_m,
            )
            rows.append(row)
            log.info(
                "seed %d %s: ours %.3f cm / ref %.3f cm, %d/%d features (%.0f s)",
                seed,
                lid,
                (row["ours"] or (np.nan,))[0] * 100,
                row["ref"][0] * 100,
                row["n_features"],
                args.poses,
                time.perf_counter() - t0,
            )
    args.out.mkdir(parents=True, exist_ok=True)
    from lidarcam.io import write_json, write_text_atomic

    md = markdown(rows, variants)
    write_json(
        args.out / "bench_dense_lidar.json",
        {"rows": rows, "args": vars(args) | {"cache": str(args.cache), "out": str(args.out)}},
    )
    write_text_atomic(args.out / "bench_dense_lidar.md", md)
    print(md)
    print(f"({time.perf_counter() - t0:.0f} s wall)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
