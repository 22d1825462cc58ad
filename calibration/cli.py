"""``lidarcam calibrate``: checkerboard captures -> ``extrinsics.yaml``, ``report.json``,
figures."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

log = logging.getLogger(__name__)


def add_calibrate(subparsers) -> None:
    p = subparsers.add_parser(
        "calibrate",
        help="LiDAR-to-camera extrinsic from checkerboard captures",
        description=(
            "Calibrate the LiDAR-to-camera extrinsic from image + point-cloud pairs of a "
            "checkerboard, paired by the number in the file names (pose12.png <-> "
            "pose12_full.pcd). Writes OUT/extrinsics.yaml, OUT/report.json (per-capture "
            "translation / rotation / reprojection errors, leave-one-out errors, rejected "
            "captures with reasons) and figures."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument(
        "--folder",
        type=Path,
        help="capture folder: images/, clouds/ (or pcd/), "
        "camera.yaml, board.yaml; the other options override its parts",
    )
    p.add_argument(
        "--bag",
        type=Path,
        help="a recording (ROS 1/2 bag or stamped folder): its still periods are extracted "
        "to a temporary capture folder (as `lidarcam extract --mode calibration`), then "
        "calibrated; needs --image-topic, --cloud-topic, --board and --camera-info-topic "
        "or --camera",
    )
    from lidarcam.datasets.recordings.cli import add_recording_options

    add_recording_options(p, required=False)
    p.add_argument("--images", help="image directory, glob or file")
    p.add_argument("--clouds", help="cloud directory or quoted glob (e.g. 'pcd/*_full.pcd')")
    p.add_argument("--camera", type=Path, help="camera.yaml (ROS camera_info or OpenCV YAML)")
    p.add_argument("--board", type=Path, help="board.yaml")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    p.add_argument(
        "--export",
        default="",
        help="comma list of extra exports: kitti (calib_velo_to_cam.txt with R:/T: lines and "
        "calib_Tr_velo_to_cam.txt with the object benchmark's Tr_velo_to_cam: line), ros "
        "(static_transform_publisher.txt)",
    )
    p.add_argument(
        "--parent-frame",
        default="lidar",
        help="ROS export: the LiDAR's frame id (the parent of the published transform)",
    )
    p.add_argument(
        "--child-frame",
        default="camera",
        help="ROS export: the camera's frame id; T_cam_lidar's camera frame is the OpenCV "
        "optical frame (x right, y down, z forward), e.g. camera_color_optical_frame",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the charts")
    p.add_argument("--no-overlays", action="store_true", help="skip the per-image overlays")
    p.add_argument("--no-loo", action="store_true", help="skip leave-one-out errors")
    p.add_argument(
        "--no-reject",
        action="store_true",
        help="keep captures that are inconsistent with the others",
    )
    p.add_argument("--min-captures", type=int, default=3, help="usable captures required")
    p.add_argument(
        "--beam-divergence",
        type=float,
        default=0.0,
        metavar="RAD",
        help="LiDAR beam divergence (rad) from the data sheet, e.g. 0.003 for a VLP-16: ring "
        "end points on the board are moved in by half the beam footprint (0 = thin rays)",
    )
    p.add_argument(
        "--jobs", type=int, default=0, help="processes for the image side (0: CPU count, max 4)"
    )
    p.add_argument(
        "--ring-corrections",
        choices=("auto", "on", "off"),
        default="auto",
        help="estimate one range correction per LiDAR ring with the extrinsic (needs a 'ring' "
        "field in the clouds); auto: when a held-out test on >= 6 captures says they help",
    )
    p.add_argument(
        "--no-joint",
        action="store_true",
        help="skip the joint refinement of the board poses with the extrinsic "
        "(faster; the image's PnP planes are then taken as exact)",
    )
    p.add_argument(
        "--plan",
        type=int,
        default=0,
        metavar="K",
        help="also propose the K next board poses (OUT/next_poses.json, OUT/next_poses.png; "
        "as `lidarcam plan`)",
    )
    from .settings import CalibrationSettings

    defaults = CalibrationSettings.__dataclass_fields__
    p.add_argument(
        "--target-translation-m",
        type=float,
        default=defaults["target_translation_m"].default,
        metavar="M",
        help="the verdict's target: predicted 1-sigma of every translation axis (m)",
    )
    p.add_argument(
        "--target-rotation-deg",
        type=float,
        default=defaults["target_rotation_deg"].default,
        metavar="DEG",
        help="the verdict's target: predicted 1-sigma of every rotation axis (deg)",
    )
    from .plan_cli import add_plan_options

    add_plan_options(p, n_default=None)
    p.set_defaults(func=run_calibrate)


def _capture_paths(args):
    """(images, clouds, camera, board) of ``calibrate``: the flags, else ``--folder``'s."""
    from lidarcam.errors import ConfigError

    images, clouds, camera, board = args.images, args.clouds, args.camera, args.board
    if args.folder is not None:
        from lidarcam.datasets.captures import find_capture_folder

        folder = find_capture_folder(args.folder)
        images = images or folder.images
        clouds = clouds or folder.clouds
        camera = camera or folder.camera
        board = board or folder.board
    missing = [
        n
        for n, v in (
            ("--images", images),
            ("--clouds", clouds),
            ("--camera", camera),
            ("--board", board),
        )
        if v is None
    ]
    if missing:
        raise ConfigError(f"missing {', '.join(missing)} (or give --folder)")
    return images, clouds, camera, board


def run_calibrate(args) -> int:
    from dataclasses import replace

    from lidarcam.errors import ConfigError
    from lidarcam.outputs import check_out_path, output_folder

    from .pipeline import calibrate
    from .settings import CalibrationSettings

    check_out_path(args.out)  # before any work
    bag = getattr(args, "bag", None)
    if bag is not None:  # calibrate --bag: the still captures are extracted first
        if not args.image_topic or not args.cloud_topic or args.board is None:
            raise ConfigError("calibrate --bag needs --image-topic, --cloud-topic and --board")
        images = clouds = None
        camera, board = args.camera, args.board
    else:
        images, clouds, camera, board = _capture_paths(args)
    exports = {e.strip().lower() for e in args.export.split(",") if e.strip()}
    unknown = exports - {"kitti", "ros"}
    if unknown:
        raise ConfigError(f"--export: unknown {sorted(unknown)}, expected kitti and/or ros")
    if args.plan:  # bad planning limits fail before any work
        from .plan_cli import plan_settings

        plan_settings(args, args.plan)
    from .exports import check_frame_id

    check_frame_id(args.parent_frame, "--parent-frame")
    check_frame_id(args.child_frame, "--child-frame")
    settings = CalibrationSettings(
        ros_parent_frame=args.parent_frame,
        ros_child_frame=args.child_frame,
        leave_one_out=not args.no_loo,
        figures=not args.no_figures,
        overlays=not args.no_overlays,
        export_kitti="kitti" in exports,
        export_ros="ros" in exports,
        ring_corrections=args.ring_corrections,
        jobs=args.jobs,
        target_translation_m=args.target_translation_m,
        target_rotation_deg=args.target_rotation_deg,
    )
    solver = replace(
        settings.solver,
        reject_outliers=not args.no_reject,
        min_captures=args.min_captures,
        joint=not args.no_joint,
    )
    settings = replace(
        settings, solver=solver, initial_T_cam_lidar=getattr(args, "initial_T_cam_lidar", None)
    )
    if args.beam_divergence:
        from .lidar_board import LidarBoardSettings

        lidar = settings.lidar if settings.lidar is not None else LidarBoardSettings()
        settings = replace(settings, lidar=replace(lidar, beam_divergence_rad=args.beam_divergence))
    import contextlib
    import tempfile

    extract_report = None
    # --bag: the captures go to a temporary folder (OUT gets the calibration and the report)
    captures = (
        tempfile.TemporaryDirectory(prefix="lidarcam_captures_")
        if bag is not None
        else contextlib.nullcontext()
    )
    with captures as workdir, output_folder(args.out) as tmp:  # OUT whole or not at all
        if bag is None:
            result = calibrate(images, clouds, camera, board, tmp, settings)
        else:
            from lidarcam.datasets.recordings.cli import recording_settings

            from .recordings import calibrate_recording

            topics, pairing = recording_settings(args)
            result, extract_report = calibrate_recording(
                bag, topics, board, tmp, settings, workdir, camera, pairing=pairing, progress=True
            )
            print(f"{bag}: {len(extract_report['captures'])} still periods extracted")
            camera = camera or Path(workdir) / "camera.yaml"
        outputs = list(result.outputs)
        plan = _plan(args, result, camera, board, tmp, outputs) if args.plan else None
        if extract_report is not None:  # calibrate --bag: the extraction's report beside
            from lidarcam.io import write_json

            outputs.append(write_json(tmp / "extract_report.json", extract_report))
    start = (extract_report or {}).get("starting_extrinsic")  # set from a /tf_static
    import numpy as np

    rep = result.report
    mean = rep.mean

    def fmt(v, mult=1.0, unit=""):
        return "n/a" if v is None else f"{v * mult:.2f}{unit}"

    print(f"used {rep.n_used} of {rep.n_captures} captures")
    for row in rep.captures:
        if not row.used:
            print(f"  {row.id}: not used: {row.reason}")
    print(
        "mean errors (used): translation "
        f"{fmt(mean['translation_error_m'], 100, ' cm')}, rotation "
        f"{fmt(mean['rotation_error_deg'], 1, ' deg')}, reprojection "
        f"{fmt(mean['reprojection_error_px'], 1, ' px')}; leave-one-out reprojection "
        f"{fmt(mean['loo_reprojection_error_px'], 1, ' px')}"
    )
    std = rep.std
    print(
        f"std ({rep.covariance_method}): rotation ["
        + ", ".join(f"{v:.3f}" for v in std["rotation_deg"])
        + "] deg, "
        "translation [" + ", ".join(f"{v * 100:.2f}" for v in std["translation_m"]) + "] cm"
    )
    if rep.covariance_jackknife is not None:
        jack = np.sqrt(np.clip(np.diag(rep.covariance_jackknife), 0, None))
        print(
            "  cross-check, jackknife over the leave-one-out fits: rotation ["
            + ", ".join(f"{np.degrees(v):.3f}" for v in jack[:3])
            + "] deg, translation ["
            + ", ".join(f"{v * 100:.2f}" for v in jack[3:])
            + "] cm"
        )
    rings = rep.lidar_ring_corrections
    stage = rep.ring_stage or {}
    if not rings and stage.get("mode") != "off" and stage.get("reason"):
        print(f"LiDAR ring range corrections: not estimated: {stage['reason']}")
    if rings:
        print(
            f"LiDAR ring range corrections ({len(rings['ring'])} rings, in extrinsics.yaml): "
            + ", ".join(
                f"{k}: {v * 1000:+.0f}" for k, v in zip(rings["ring"], rings["correction_m"])
            )
            + " mm"
        )
    if start is not None:
        print(
            f"started from {start['source']}: the result is "
            f"{start['result_difference_m'] * 100:.1f} cm / "
            f"{start['result_difference_deg']:.2f} deg from it"
        )
    for w in rep.warnings:
        print(f"warning: {w}")
    if plan is not None:
        from .plan import plan_lines

        for line in plan_lines(plan):
            print(line)
    names = []
    for p in outputs:
        try:
            names.append(str(Path(p).relative_to(tmp)))
        except ValueError:
            names.append(str(p))
    print(f"wrote {len(names)} files in {args.out}: {', '.join(names)}")
    if rep.verdict_line:  # the last line: is it good enough, and if not what is missing
        print(rep.verdict_line)
    return 0


def _plan(args, result, camera, board, tmp, outputs):
    """``calibrate --plan K``: the next poses after this calibration, into its OUT."""
    from lidarcam.board import Board
    from lidarcam.camera import CameraModel

    from .plan import plan_from_result
    from .plan_cli import plan_settings
    from .plan_figures import write_plan

    settings = plan_settings(args, args.plan)
    camera = camera if isinstance(camera, CameraModel) else CameraModel.from_file(camera)
    board = board if isinstance(board, Board) else Board.from_file(board)
    plan, feats, image = plan_from_result(result, camera, board, settings)
    outputs += write_plan(
        tmp, plan, feats, result.T_cam_lidar, camera, board, image, not args.no_figures
    )
    return plan
