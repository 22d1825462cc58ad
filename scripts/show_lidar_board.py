"""Measure detect_lidar_board on the ACFR VLP-16 checkerboard sweeps, and draw figures.

    .venv/bin/python scripts/show_lidar_board.py [--data ../shared/data/acfr_vlp16_checkerboard]
        [--poses 1 2 ...] [--figures out_dir] [--json out.json]

For every pose: board found (no hint) or the rejection reason; agreement with the original
tool's hand-cropped ``poseN_target.pcd`` (share of target points we also selected = recall,
share of ours inside the target = precision); centre and normal differences with
``poses.csv`` (LiDAR-frame rows 7-8 of each 19-line block, millimetres); measured size;
rings; time per sweep (detection only, file reading excluded).
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

import numpy as np

from lidarcam.board import Board
from lidarcam.calibration.features import CaptureRejected
from lidarcam.calibration.lidar_board import LidarBoardSettings, detect_lidar_board
from lidarcam.clouds import read_cloud

REPO = Path(__file__).resolve().parents[1]
DEFAULT_DATA = REPO.parent / "shared" / "data" / "acfr_vlp16_checkerboard"
BOARD = Board((5, 7), 0.095, (0.61, 0.85))  # params.yaml: 610 x 850 mm backing board


def read_poses_csv(path: Path) -> np.ndarray:
    """(n_poses, 19, 3) float64: the original tool's features, 19 rows per pose."""
    rows = np.loadtxt(path, delimiter=",")
    return rows.reshape(-1, 19, 3)


def match(ours: np.ndarray, target: np.ndarray, tol_m: float = 1e-4) -> tuple[float, float]:
    """(recall, precision) of our board points against the target points (same sweep)."""
    from scipy.spatial import cKDTree

    if len(ours) == 0:
        return 0.0, 0.0
    d_t, _ = cKDTree(ours).query(target)
    d_o, _ = cKDTree(target).query(ours)
    return float(np.mean(d_t < tol_m)), float(np.mean(d_o < tol_m))


def figure(path: Path, cloud, target, result, title: str) -> None:
    from lidarcam.figures import pyplot
    from lidarcam.io import save_figure

    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(18, 6))
    xyz = cloud.xyz
    ax = axes[0]
    ax.scatter(xyz[:, 0], xyz[:, 1], s=0.2, c="0.6")
    ax.scatter(target[:, 0], target[:, 1], s=2, c="tab:orange", label="target.pcd")
    if result is not None:
        ax.scatter(result.points[:, 0], result.points[:, 1], s=0.5, c="tab:blue", label="ours")
        ax.plot(*np.vstack([result.corners_lidar, result.corners_lidar[:1]])[:, :2].T, "r-")
    ax.set_xlim(-8, 8)
    ax.set_ylim(-8, 8)
    ax.set_aspect("equal")
    ax.set_title(f"{title}: top view (x fwd, y left)")
    ax.legend(loc="lower left")
    centre = result.center_lidar if result is not None else target.mean(axis=0)
    near = np.linalg.norm(xyz[:, :2] - centre[:2], axis=1) < 1.2
    ax = axes[1]
    ax.scatter(xyz[near, 0], xyz[near, 1], s=1, c="0.6")
    ax.scatter(target[:, 0], target[:, 1], s=4, c="tab:orange")
    if result is not None:
        ax.scatter(result.points[:, 0], result.points[:, 1], s=1, c="tab:blue")
        ax.plot(*np.vstack([result.corners_lidar, result.corners_lidar[:1]])[:, :2].T, "r-")
    ax.set_aspect("equal")
    ax.set_title("top view, zoom")
    ax = axes[2]
    if result is not None:
        from lidarcam.plane import plane_basis

        basis = plane_basis(result.normal_lidar)
        q = (result.points - result.center_lidar) @ basis.T
        qt = (target - result.center_lidar) @ basis.T
        e = (result.edge_points - result.center_lidar) @ basis.T
        c = (result.corners_lidar - result.center_lidar) @ basis.T
        ax.scatter(qt[:, 0], qt[:, 1], s=8, c="tab:orange")
        ax.scatter(q[:, 0], q[:, 1], s=2, c="tab:blue")
        ax.scatter(e[:, 0], e[:, 1], s=12, c="k", marker="x")
        ax.plot(*np.vstack([c, c[:1]]).T, "r-")
        ax.plot(*c[0], "ro")
        ax.set_aspect("equal")
        ax.set_title(
            f"in-plane: {result.n_rings} rings, size {result.size_m[0]:.3f} x "
            f"{result.size_m[1]:.3f} m"
        )
    save_figure(fig, path, dpi=80)
    plt.close(fig)


def _settings(args) -> LidarBoardSettings:
    if args.edge_compensation is None:
        return LidarBoardSettings()
    return LidarBoardSettings(edge_compensation=args.edge_compensation)


def simulated(args) -> int:
    """Detection on simulated captures against the simulator's true board pose."""
    from lidarcam.clouds import PointCloud
    from lidarcam.datasets.sim.simulator import SimSettings, Simulation

    sim = Simulation.prepare(
        SimSettings(lidar=args.sim, n_poses=args.sim_poses, seed=args.sim_seed, render_images=False)
    )
    settings = _settings(args)
    rows = []
    for i in range(args.sim_poses):
        cap = sim.capture(i)
        cloud = cap.cloud
        if args.no_ring:
            fields = {k: v for k, v in cloud.fields.items() if k != "ring"}
            cloud = PointCloud(cloud.xyz, fields, cloud.source)
        R, t = cap.T_lidar_board[:3, :3], cap.T_lidar_board[:3, 3]
        centre = R @ sim.board.board_center + t
        c0 = time.process_time()
        try:
            res = detect_lidar_board(cloud, sim.board, settings, source=cap.name)
        except CaptureRejected as exc:
            print(f"{cap.name:<7s} REJECTED {exc.reason} (true rings {cap.n_board_rings})")
            rows.append(None)
            continue
        cpu = time.process_time() - c0
        dc = float(np.linalg.norm(res.center_lidar - centre))
        dn = float(np.degrees(np.arccos(np.clip(-res.normal_lidar @ R[:, 2], -1, 1))))
        share = float(np.isin(res.indices, cap.board_indices).mean())
        rows.append((dc, dn, res.n_rings, res.size_m, cpu, share))
        print(
            f"{cap.name:<7s} rings {res.n_rings:2d} dc {dc * 100:5.1f} cm dn {dn:5.2f} deg "
            f"size {res.size_m[0]:.3f} x {res.size_m[1]:.3f} on-board {share:.3f} "
            f"cpu {cpu * 1000:.0f} ms"
        )
    ok = [r for r in rows if r is not None]
    print(
        f"\n{args.sim}{' (no ring field)' if args.no_ring else ''}: found {len(ok)} / {len(rows)}"
    )
    if ok:
        dc, dn = np.array([r[0] for r in ok]), np.array([r[1] for r in ok])
        print(
            f"centre error median {np.median(dc) * 100:.1f} cm (max {dc.max() * 100:.1f}), "
            f"normal error median {np.median(dn):.2f} deg (max {dn.max():.2f}), rings "
            f"{min(r[2] for r in ok)}-{max(r[2] for r in ok)}, share of our points on the "
            f"board min {min(r[5] for r in ok):.3f}, cpu median "
            f"{np.median([r[4] for r in ok]) * 1000:.0f} ms"
        )
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--poses", type=int, nargs="*", default=list(range(1, 41)))
    parser.add_argument("--figures", type=Path, default=None)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument(
        "--sim",
        default=None,
        help="instead of the real data: simulated captures of this LiDAR model (vlp16, ...)",
    )
    parser.add_argument("--sim-poses", type=int, default=20)
    parser.add_argument("--sim-seed", type=int, default=1)
    parser.add_argument(
        "--no-ring", action="store_true", help="drop the ring field (rings from elevation)"
    )
    parser.add_argument("--edge-compensation", type=float, default=None)
    parser.add_argument(
        "--guided",
        action="store_true",
        help="region box (+0.3 m) and hint at poses.csv's centre, as calibrate's guided pass",
    )
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    if args.sim:
        return simulated(args)
    csv = read_poses_csv(args.data / "poses.csv")
    settings = _settings(args)
    rows = []
    for n in args.poses:
        cloud = read_cloud(args.data / "pcd" / f"pose{n}_full.pcd")
        if args.no_ring:
            from lidarcam.clouds import PointCloud

            fields = {k: v for k, v in cloud.fields.items() if k != "ring"}
            cloud = PointCloud(cloud.xyz, fields, cloud.source)
        target = read_cloud(args.data / "pcd" / f"pose{n}_target.pcd").xyz
        hint = {}
        run_settings = settings
        if args.guided:  # as calibrate's guided pass: a box around the expected centre + hint
            from dataclasses import replace

            centre = csv[n - 1, 6] / 1000.0
            r = 0.5 * float(np.hypot(*BOARD.board_size_m)) + 0.3
            run_settings = replace(settings, region_lidar=(tuple(centre - r), tuple(centre + r)))
            hint = {"board_hint_lidar": centre}
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            res = detect_lidar_board(cloud, BOARD, run_settings, source=f"pose{n}", **hint)
            reason = ""
        except CaptureRejected as exc:
            res, reason = None, exc.reason
        dt, cpu = time.perf_counter() - t0, time.process_time() - c0
        row = {"pose": n, "found": res is not None, "reason": reason, "time_s": dt, "cpu_s": cpu}
        if res is not None:
            recall, precision = match(res.points, target)
            c_ref, n_ref = csv[n - 1, 6] / 1000.0, csv[n - 1, 7]
            n_ref = n_ref / np.linalg.norm(n_ref)
            row.update(
                recall=recall,
                precision=precision,
                centre_diff_m=float(np.linalg.norm(res.center_lidar - c_ref)),
                normal_diff_deg=float(
                    np.degrees(np.arccos(np.clip(abs(res.normal_lidar @ n_ref), 0, 1)))
                ),
                width_m=res.size_m[0],
                height_m=res.size_m[1],
                n_rings=res.n_rings,
                n_points=len(res.points),
                fit_rms_m=res.fit_rms_m,
            )
        rows.append(row)
        if res is None:
            print(f"pose{n:<3d} REJECTED {reason}  ({dt * 1000:.0f} ms)")
        else:
            print(
                f"pose{n:<3d} rings {row['n_rings']:2d} pts {row['n_points']:4d} "
                f"recall {row['recall']:.3f} precision {row['precision']:.3f} "
                f"dc {row['centre_diff_m'] * 100:5.1f} cm dn {row['normal_diff_deg']:5.2f} deg "
                f"size {row['width_m']:.3f} x {row['height_m']:.3f}  "
                f"{dt * 1000:.0f} ms (cpu {cpu * 1000:.0f})"
            )
        if args.figures is not None:
            figure(args.figures / f"lidar_board_pose{n}.png", cloud, target, res, f"pose{n}")
    found = [r for r in rows if r["found"]]
    print(f"\nfound {len(found)} / {len(rows)} ({'guided' if args.guided else 'no hint'})")
    if found:

        def med(key):
            return float(np.median([r[key] for r in found]))

        print(
            f"median recall {med('recall'):.3f}  precision {med('precision'):.3f}  "
            f"centre diff {med('centre_diff_m') * 100:.1f} cm  normal diff "
            f"{med('normal_diff_deg'):.2f} deg  size {med('width_m'):.3f} x "
            f"{med('height_m'):.3f} m  rings {med('n_rings'):.0f} "
            f"(min {min(r['n_rings'] for r in found)}, max {max(r['n_rings'] for r in found)})"
        )
    for key in ("time_s", "cpu_s"):
        times = [r[key] for r in rows]
        print(
            f"{key[:-2]} per sweep: median {np.median(times) * 1000:.0f} ms, "
            f"max {max(times) * 1000:.0f} ms"
        )
    if args.json is not None:
        from lidarcam.io import write_json

        write_json(args.json, {"settings": settings.to_dict(), "poses": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
