"""Calibrate the 40 real ACFR VLP-16 captures and compare with the original tool's result.

Runs ``calibrate`` (the library call behind ``lidarcam calibrate``) on
``../shared/data/acfr_vlp16_checkerboard`` (``images/poseN.png`` + ``pcd/poseN_full.pcd``,
fisheye ``camera_info.yaml``, board written to ``OUT/board.yaml``) and compares with
``calibration_quickstart.csv`` (50 rows of roll, pitch, yaw, x, y, z: the camera frame's pose
in the LiDAR frame, ``T_lidar_cam``, R = Rz(yaw) Ry(pitch) Rx(roll)):

- difference in translation (cm) and rotation (deg), to the rows' mean and per row;
- how closely the LiDAR board points, moved into the camera frame, lie on the board planes
  the images alone give (PnP): RMS point-to-plane distance with our extrinsic vs theirs, for
  our board points and for the original tool's own ``poseN_target.pcd`` points; each
  extrinsic on the points as its tool uses them (ours with our per-ring range corrections,
  theirs raw);
- the MATLAB errors of both extrinsics (theirs on our detector's boards in the raw clouds);
- with ``--two-fold``: calibrated on the odd captures, scored on the even ones, and back.

Usage:
    .venv/bin/python scripts/calibrate_acfr.py [--out acfr_out] [--two-fold] [--no-joint]
        [--ring-corrections auto|on|off] [--camera camera.yaml] [--jobs N]

Equivalent CLI run (without the comparison)::

    lidarcam calibrate --images ../shared/data/acfr_vlp16_checkerboard/images \\
        --clouds '../shared/data/acfr_vlp16_checkerboard/pcd/*_full.pcd' \\
        --camera ../shared/data/acfr_vlp16_checkerboard/camera_info.yaml \\
        --board OUT/board.yaml --beam-divergence 0.003 --out OUT --export kitti,ros
"""

from __future__ import annotations

import argparse
import logging
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from lidarcam.board import Board
from lidarcam.calibration import (
    CalibrationSettings,
    CaptureRejected,
    LidarBoardSettings,
    calibrate,
    capture_error,
    detect_lidar_side,
    mean_errors,
)
from lidarcam.camera import CameraModel
from lidarcam.clouds import correct_ring_ranges, read_cloud
from lidarcam.geometry import (
    invert_transform,
    make_transform,
    rotation_from_rpy,
    transform_difference,
    transform_points,
)
from lidarcam.io import write_json, write_yaml

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "acfr_vlp16_checkerboard"
# the board as the original tool's own params.yaml gives it (Board.from_file reads that file;
# its translation_error of 2 mm puts the pattern centre 1 mm off the board centre)
BOARD_FILE = DATA / "params.yaml"
# VLP-16 datasheet: horizontal beam divergence 3.0 mrad. The ring end points on the board are
# then not inside its edges (thin-ray model) but about on them: the footprint growth nearly
# cancels the half azimuth step (3.5 mrad at 10 Hz). Measured: the LiDAR board extent drops
# from 0.632 x 0.867 m (median) to 0.625 x 0.862 m (true 0.61 x 0.85).
VLP16_BEAM_DIVERGENCE_RAD = 3.0e-3
log = logging.getLogger("calibrate_acfr")


def quickstart_transforms(path: Path) -> list[np.ndarray]:
    """The original tool's 50 results as T_cam_lidar."""
    rows = np.loadtxt(path, delimiter=",", skiprows=1)
    return [invert_transform(make_transform(rotation_from_rpy(*r[:3]), r[3:])) for r in rows]


def mean_transform(transforms: list[np.ndarray]) -> np.ndarray:
    R = Rotation.from_matrix([T[:3, :3] for T in transforms]).mean().as_matrix()
    return make_transform(R, np.mean([T[:3, 3] for T in transforms], axis=0))


def plane_rms_m(T_cam_lidar, points_per_capture, image_boards) -> float:
    """RMS distance (m) of the LiDAR points, moved into the camera frame, to the PnP planes."""
    d = [
        transform_points(T_cam_lidar, p) @ ib.normal_cam - ib.plane_offset_m
        for p, ib in zip(points_per_capture, image_boards)
    ]
    return float(np.sqrt(np.mean(np.concatenate(d) ** 2)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=DATA)
    ap.add_argument("--out", type=Path, default=Path("acfr_out"))
    ap.add_argument(
        "--camera", type=Path, default=None, help="intrinsics (default: DATA/camera_info.yaml)"
    )
    ap.add_argument("--no-joint", action="store_true")
    ap.add_argument("--ring-corrections", choices=("auto", "on", "off"), default="auto")
    ap.add_argument("--jobs", type=int, default=0, help="image-side processes (0: CPU count)")
    ap.add_argument(
        "--two-fold",
        action="store_true",
        help="also calibrate on the odd and on the even captures and score each result "
        "(extrinsic and ring corrections) on the other half",
    )
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    args.out.mkdir(parents=True, exist_ok=True)
    write_yaml(args.out / "board.yaml", Board.from_file(BOARD_FILE).to_dict())
    camera_file = args.camera or args.data / "camera_info.yaml"
    settings = CalibrationSettings(
        export_kitti=True,
        export_ros=True,
        figures=not args.no_figures,
        overlays=not args.no_figures,
        lidar=LidarBoardSettings(beam_divergence_rad=VLP16_BEAM_DIVERGENCE_RAD),
    )
    settings = replace(settings, ring_corrections=args.ring_corrections, jobs=args.jobs)
    settings = replace(settings, solver=replace(settings.solver, joint=not args.no_joint))
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    res = calibrate(
        args.data / "images",
        str(args.data / "pcd" / "*_full.pcd"),
        camera_file,
        args.out / "board.yaml",
        args.out,
        settings,
    )
    wall, cpu = time.perf_counter() - t_wall, time.process_time() - t_cpu
    rep = res.report.to_dict()
    good = [o for o in res.outcomes if o.features is not None]
    used = [good[i] for i in res.extrinsic.used]
    camera = CameraModel.from_file(camera_file)
    board = Board.from_file(args.out / "board.yaml")
    theirs = quickstart_transforms(args.data / "calibration_quickstart.csv")
    T_theirs = mean_transform(theirs)
    T_ours = res.T_cam_lidar
    dt, dr = transform_difference(T_ours, T_theirs)
    per_row = np.array([transform_difference(T_ours, T) for T in theirs])
    spread = np.array([transform_difference(T, T_theirs) for T in theirs])
    ibs = [o.features.image for o in used]
    rings = res.extrinsic.ring_corrections_m or {}
    # Each extrinsic is scored on the points as its tool uses them: ours on the clouds with
    # our ring corrections (the extrinsic was fitted to those), theirs on the raw clouds.
    raw_clouds = {o.id: read_cloud(o.cloud_path, nonfinite="drop") for o in used}
    ours_pts = [o.features.lidar.points for o in used]
    ours_pts_raw = [raw_clouds[o.id].xyz[o.features.lidar.indices] for o in used]
    target = [read_cloud(args.data / "pcd" / f"{o.id}_target.pcd", nonfinite="drop") for o in used]
    target_raw = [c.xyz for c in target]
    target_ours = [correct_ring_ranges(c, rings).xyz if rings else c.xyz for c in target]

    def scored(ours_points, their_points):
        return {
            "ours_m": plane_rms_m(T_ours, ours_points, ibs),
            "theirs_mean_m": plane_rms_m(T_theirs, their_points, ibs),
            "theirs_rows_median_m": float(
                np.median([plane_rms_m(T, their_points, ibs) for T in theirs])
            ),
        }

    planes = {
        "our_points": scored(ours_pts, ours_pts_raw),
        "their_target_points": scored(target_ours, target_raw),
    }
    # the original tool's MATLAB errors on our detector's boards in the raw clouds
    T_lidar_cam = invert_transform(T_ours)
    raw_lidar = [
        detect_lidar_side(raw_clouds[o.id], board, o.image_board, settings, o.id, T_lidar_cam)
        for o in used
    ]
    theirs_errors = mean_errors(
        [capture_error(T_theirs, o.features.image, li, camera) for o, li in zip(used, raw_lidar)]
    )
    summary = {
        "n_captures": rep["n_captures"],
        "n_used": rep["n_used"],
        "not_used": {c["id"]: c["reason"] for c in rep["captures"] if not c["used"]},
        "mean_errors_ours": rep["mean"],
        "mean_errors_theirs_on_our_features": theirs_errors,
        "T_cam_lidar_ours": T_ours,
        "T_cam_lidar_theirs_mean": T_theirs,
        "difference_to_theirs_mean": {"translation_cm": dt * 100, "rotation_deg": dr},
        "difference_to_their_rows": {
            "translation_cm_median": float(np.median(per_row[:, 0]) * 100),
            "rotation_deg_median": float(np.median(per_row[:, 1])),
        },
        "their_rows_spread_about_their_mean": {
            "translation_cm_median": float(np.median(spread[:, 0]) * 100),
            "rotation_deg_median": float(np.median(spread[:, 1])),
        },
        "plane_rms": planes,
        "lidar_ring_corrections": rep.get("lidar_ring_corrections"),
        "two_fold": two_fold(settings, camera, board, res) if args.two_fold else None,
        "std": rep["std"],
        "time_s": {"wall": wall, "cpu": cpu, "stages_wall": rep.get("timing_s")},
        "joint": not args.no_joint,
    }
    write_json(args.out / "acfr_comparison.json", summary)
    m = rep["mean"]
    print(
        f"used {rep['n_used']} of {rep['n_captures']} captures; wall {wall:.1f} s, CPU {cpu:.1f} s"
    )
    for cid, reason in summary["not_used"].items():
        print(f"  {cid}: {reason}")
    print(
        f"mean errors (ours): translation {m['translation_error_m'] * 100:.2f} cm, rotation "
        f"{m['rotation_error_deg']:.2f} deg, reprojection {m['reprojection_error_px']:.2f} px; "
        f"leave-one-out reprojection {m['loo_reprojection_error_px']:.2f} px"
    )
    if rings:
        print(
            "LiDAR ring range corrections (mm): "
            + ", ".join(f"{k}: {v * 1000:+.1f}" for k, v in sorted(rings.items()))
        )
    if summary["two_fold"]:
        f = summary["two_fold"]["held_out_mean"]
        print(
            f"two-fold (calibrated on one half, scored on the other): translation "
            f"{f['translation_error_m'] * 100:.2f} cm, rotation {f['rotation_error_deg']:.2f} deg,"
            f" reprojection {f['reprojection_error_px']:.2f} px"
        )
    print(
        f"mean errors (original tool's mean result, raw clouds): translation "
        f"{theirs_errors['translation_error_m'] * 100:.2f} cm, rotation "
        f"{theirs_errors['rotation_error_deg']:.2f} deg, reprojection "
        f"{theirs_errors['reprojection_error_px']:.2f} px"
    )
    print(
        f"difference to the original tool's mean result: {dt * 100:.2f} cm, {dr:.3f} deg "
        f"(their 50 rows spread {summary['their_rows_spread_about_their_mean']})"
    )
    for key, v in planes.items():
        print(
            f"plane RMS ({key}): ours {v['ours_m'] * 100:.2f} cm, theirs (mean) "
            f"{v['theirs_mean_m'] * 100:.2f} cm, theirs (median of rows) "
            f"{v['theirs_rows_median_m'] * 100:.2f} cm"
        )
    return 0


def two_fold(settings, camera, board, full) -> dict:
    """Calibrate on the odd and on the even captures (extrinsic and ring corrections); score
    each on the other half's captures: their raw clouds with this half's ring corrections,
    boards found guided by this half's extrinsic, MATLAB errors under it."""
    import tempfile

    outcomes = {o.id: o for o in full.outcomes if o.image_board is not None}
    ids = sorted(outcomes, key=lambda i: int("".join(ch for ch in i if ch.isdigit())))
    halves = [ids[0::2], ids[1::2]]
    errors, per_half = [], []
    quiet = replace(settings, figures=False, overlays=False, leave_one_out=False)
    for k, (fit, held) in enumerate([(halves[0], halves[1]), (halves[1], halves[0])]):
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            (tmp / "images").mkdir()
            (tmp / "pcd").mkdir()
            for i in fit:
                o = outcomes[i]
                (tmp / "images" / o.image_path.name).symlink_to(o.image_path.resolve())
                (tmp / "pcd" / o.cloud_path.name).symlink_to(o.cloud_path.resolve())
            half = calibrate(tmp / "images", tmp / "pcd", camera, board, None, quiet)
        rings = half.extrinsic.ring_corrections_m or {}
        T_lidar_cam = invert_transform(half.T_cam_lidar)
        errs = []
        for i in held:
            o = outcomes[i]
            cloud = read_cloud(o.cloud_path, nonfinite="drop")
            cloud = correct_ring_ranges(cloud, rings) if rings else cloud
            try:
                li = detect_lidar_side(cloud, board, o.image_board, settings, i, T_lidar_cam)
            except CaptureRejected:
                continue
            errs.append(capture_error(half.T_cam_lidar, o.image_board, li, camera))
        errors += errs
        per_half.append({"fitted_on": fit, "scored_on": len(errs), **mean_errors(errs)})
        log.info("two-fold %d: %s", k + 1, per_half[-1])
    return {"halves": per_half, "held_out_mean": mean_errors(errors), "n_scored": len(errors)}


if __name__ == "__main__":
    raise SystemExit(main())
