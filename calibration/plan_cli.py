"""``lidarcam plan``: the next board poses to capture, from the captures so far ->
``OUT/next_poses.json``, ``OUT/next_poses.png``."""

from __future__ import annotations

import argparse
from pathlib import Path


def _default(name: str):
    """A :class:`.settings.PlanSettings` field's default (the defaults' one place)."""
    from .settings import PlanSettings

    return PlanSettings.__dataclass_fields__[name].default


def add_plan_options(p, n_default: int | None) -> None:
    """The planning options shared by ``plan`` and ``calibrate --plan``."""
    if n_default is not None:
        p.add_argument("--n", type=int, default=n_default, help="board poses to propose")
    p.add_argument(
        "--range-m",
        type=float,
        nargs=2,
        default=_default("range_m"),
        metavar=("MIN", "MAX"),
        help="distance of the proposed boards' centres from the camera (m)",
    )
    p.add_argument(
        "--max-tilt-deg",
        type=float,
        default=_default("max_tilt_deg"),
        help="largest angle between a proposed board's normal and the line of sight",
    )
    p.add_argument(
        "--candidates",
        type=int,
        default=_default("max_candidates"),
        help="feasible poses the plan chooses from (more: slower, a little better)",
    )


def add_plan(subparsers) -> None:
    p = subparsers.add_parser(
        "plan",
        help="the next board poses to capture (most reduce the predicted uncertainty)",
        description=(
            "Calibrate from the captures so far, then propose the board poses that most "
            "reduce the extrinsic's predicted uncertainty (the worst axis against its target "
            "first), among poses the user can hold: whole board in the image, inside the "
            "LiDAR's vertical field of view and crossed by enough rings, within the range "
            "and tilt limits. Writes OUT/next_poses.json and OUT/next_poses.png."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--images", required=True, help="image directory, glob or file")
    p.add_argument("--clouds", required=True, help="cloud directory or glob")
    p.add_argument("--camera", type=Path, required=True, help="camera.yaml")
    p.add_argument("--board", type=Path, required=True, help="board.yaml")
    p.add_argument("--out", type=Path, required=True, help="output directory")
    add_plan_options(p, n_default=_default("n_poses"))
    p.add_argument(
        "--target-translation-m",
        type=float,
        default=_default("target_translation_m"),
        help="1-sigma target per axis (m)",
    )
    p.add_argument(
        "--target-rotation-deg",
        type=float,
        default=_default("target_rotation_deg"),
        help="1-sigma target per axis (deg)",
    )
    p.add_argument("--no-figure", action="store_true", help="skip next_poses.png")
    p.add_argument(
        "--jobs", type=int, default=0, help="processes for the image side (0: CPU count, max 4)"
    )
    p.set_defaults(func=run_plan)


def plan_settings(args, n: int):
    """PlanSettings from the parsed options (ConfigError naming the bad value)."""
    from .settings import PlanSettings

    return PlanSettings(
        n_poses=n,
        range_m=tuple(args.range_m),
        max_tilt_deg=args.max_tilt_deg,
        max_candidates=args.candidates,
        target_translation_m=args.target_translation_m,
        target_rotation_deg=args.target_rotation_deg,
    )


def run_plan(args) -> int:
    from lidarcam.board import Board
    from lidarcam.camera import CameraModel
    from lidarcam.outputs import check_out_path, output_folder

    from .pipeline import calibrate
    from .plan import plan_from_result, plan_lines
    from .plan_figures import write_plan
    from .settings import CalibrationSettings

    check_out_path(args.out)
    settings = plan_settings(args, args.n)  # bad limits fail before any work
    camera = CameraModel.from_file(args.camera)
    board = Board.from_file(args.board)
    calib = CalibrationSettings(figures=False, overlays=False, leave_one_out=False, jobs=args.jobs)
    result = calibrate(args.images, args.clouds, camera, board, None, calib)
    print(f"calibrated from {result.report.n_used} of {result.report.n_captures} captures")
    plan, feats, image = plan_from_result(result, camera, board, settings)
    with output_folder(args.out) as tmp:
        paths = write_plan(
            tmp, plan, feats, result.T_cam_lidar, camera, board, image, not args.no_figure
        )
    for line in plan_lines(plan):
        print(line)
    print(f"wrote {', '.join(p.name for p in paths)} in {args.out}")
    return 0
