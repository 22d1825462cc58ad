"""Calibrate the 40 real ACFR VLP-16 captures and compare with the original tool's result.

Runs ``calibrate`` (the library call behind ``lidarcam calibrate``) on
``../shared/data/acfr_vlp16_checkerboard`` (``images/poseN.png`` + ``pcd/poseN_full.pcd``,
fisheye ``camera_info.yaml``, board written to ``OUT/board.yaml``) and compares with
``calibration_quickstart.csv`` (50 rows of roll, pitch, yaw, x, y, z: the camera frame's pose
in the LiDAR frame, ``T_lidar_cam``, R = Rz(yaw) Ry(pitch) Rx(roll)):

- difference in translation (cm) and rotation (deg), to the rows' mean and per row;
- how closely the LiDAR board points, moved into the camera frame, lie on the board planes
  the images alone give (PnP): RMS point-to-plane distance with our extrinsic vs theirs, for
  our board points and for the original tool's own ``poseN_target.pcd`` points;
- the MATLAB errors of both extrinsics on our features.

Usage:
    .venv/bin/python scripts/calibrate_acfr.py [--out acfr_out] [--no-joint]

Equivalent CLI run (without the comparison)::

    lidarcam calibrate --images ../shared/data/acfr_vlp16_checkerboard/images \\
        --clouds '../shared/data/acfr_vlp16_checkerboard/pcd/*_full.pcd' \\
        --camera ../shared/data/acfr_vlp16_checkerboard/camera_info.yaml \\
        --board OUT/board.yaml --out OUT --export kitti,ros
"""

from __future__ import annotations

import argparse
import logging
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from lidarcam.calibration.capture_errors import capture_error, mean_errors
from lidarcam.calibration.lidar_board import LidarBoardSettings
from lidarcam.calibration.pipeline import CalibrationSettings, calibrate
from lidarcam.clouds import read_cloud
from lidarcam.geometry import (
    invert_transform,
    make_transform,
    rotation_from_rpy,
    transform_difference,
    transform_points,
)
from lidarcam.io import write_json, write_yaml

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "acfr_vlp16_checkerboard"
BOARD = {
    "inner_corners": [5, 7],
    "square_size_m": 0.095,
    "board_size_m": [0.61, 0.85],
    "pattern_offset_m": [0.002, 0.0],
}
# VLP-16 datasheet: horizontal beam divergence 3.0 mrad. The ring end points on the board are
# then not inside its edges (thin-ray model) but about on them: the footprint growth nearly
# cancels the half azimuth step (3.5 mrad at 10 Hz). Measured: the LiDAR board extent drops
# from 0.632 x 0.867 m (median) to 0.625 x 0.862 m (true 0.61 x 0.85).
VLP16_BEAM_DIVERGENCE_RAD = 3.0e-3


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
    ap.add_argument("--no-joint", action="store_true")
    ap.add_argument("--no-figures", action="store_true")
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    args.out.mkdir(parents=True, exist_ok=True)
    write_yaml(args.out / "board.yaml", BOARD)
    settings = CalibrationSettings(
        export_kitti=True,
        export_ros=True,
        figures=not args.no_figures,
        overlays=not args.no_figures,
        lidar=LidarBoardSettings(beam_divergence_rad=VLP16_BEAM_DIVERGENCE_RAD),
    )
    settings = replace(settings, solver=replace(settings.solver, joint=not args.no_joint))
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    res = calibrate(
        args.data / "images",
        str(args.data / "pcd" / "*_full.pcd"),
        args.data / "camera_info.yaml",
        args.out / "board.yaml",
        args.out,
        settings,
    )
    wall, cpu = time.perf_counter() - t_wall, time.process_time() - t_cpu
    rep = res.report
    good = [o for o in res.outcomes if o.features is not None]
    used = [good[i] for i in res.extrinsic.used]
    from lidarcam.camera import CameraModel

    camera = CameraModel.from_file(args.data / "camera_info.yaml")
    theirs = quickstart_transforms(args.data / "calibration_quickstart.csv")
    T_theirs = mean_transform(theirs)
    T_ours = res.T_cam_lidar
    dt, dr = transform_difference(T_ours, T_theirs)
    per_row = np.array([transform_difference(T_ours, T) for T in theirs])
    spread = np.array([transform_difference(T, T_theirs) for T in theirs])
    ibs = [o.features.image for o in used]
    ours_pts = [o.features.lidar.points for o in used]
    target_pts = [
        read_cloud(args.data / "pcd" / f"{o.id}_target.pcd", nonfinite="drop").xyz for o in used
    ]
    planes = {
        "our_points": {
            "ours_m": plane_rms_m(T_ours, ours_pts, ibs),
            "theirs_mean_m": plane_rms_m(T_theirs, ours_pts, ibs),
            "theirs_rows_median_m": float(
                np.median([plane_rms_m(T, ours_pts, ibs) for T in theirs])
            ),
        },
        "their_target_points": {
            "ours_m": plane_rms_m(T_ours, target_pts, ibs),
            "theirs_mean_m": plane_rms_m(T_theirs, target_pts, ibs),
            "theirs_rows_median_m": float(
                np.median([plane_rms_m(T, target_pts, ibs) for T in theirs])
            ),
        },
    }
    theirs_errors = mean_errors(
        [capture_error(T_theirs, o.features.image, o.features.lidar, camera) for o in used]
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
    print(
        f"mean errors (original tool's mean result on our features): translation "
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


if __name__ == "__main__":
    raise SystemExit(main())
