"""``lidarcam intrinsics``: camera calibration from checkerboard images -> camera.yaml."""

from __future__ import annotations

import argparse
import glob
import logging
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)


def add_intrinsics(subparsers) -> None:
    p = subparsers.add_parser(
        "intrinsics",
        help="camera intrinsics from checkerboard images (writes camera.yaml)",
        description=(
            "Calibrate a pinhole (plumb_bob / rational_polynomial) or fisheye camera from "
            "checkerboard images. Writes camera.yaml (ROS camera_info style) and a JSON report "
            "listing every image, used or rejected with the reason."
        ),
    )
    p.add_argument("--images", required=True, help="image directory, or a glob ('imgs/*.png')")
    p.add_argument("--board", type=Path, required=True, help="board.yaml")
    p.add_argument("--fisheye", action="store_true", help="OpenCV fisheye (equidistant) model")
    p.add_argument(
        "--rational", action="store_true", help="pinhole: 8-coefficient rational_polynomial model"
    )
    p.add_argument("--fix-k3", action="store_true", help="pinhole plumb_bob: keep k3 = 0")
    p.add_argument(
        "--fix-principal-point", action="store_true", help="keep cx, cy at the image centre"
    )
    out = p.add_mutually_exclusive_group(required=True)
    out.add_argument(
        "--out", type=Path, help="output directory: camera.yaml + intrinsics_report.json"
    )
    out.add_argument(
        "--output",
        type=Path,
        help="camera.yaml path; the report goes beside it (<stem>_report.json)",
    )
    p.add_argument(
        "--max-image-rms-px",
        type=float,
        default=None,
        help="reject images above this RMS after the first solve, then solve again "
        "(default 1.0; 0 = keep all)",
    )
    p.add_argument(
        "--max-edge-width-px",
        type=float,
        default=None,
        help="reject images whose board edges are wider (blurrier) than this (default 5.0)",
    )
    p.add_argument("--min-images", type=int, default=None, help="usable images required (5)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=run_intrinsics)


def resolve_images(spec: str) -> list[Path]:
    """A directory (its images, natural order) or a glob pattern."""
    from lidarcam.errors import DataError

    from .intrinsics import IMAGE_SUFFIXES, list_images, natural_key

    path = Path(spec)
    if path.is_dir():
        return list_images(path)
    if any(ch in spec for ch in "*?["):
        found = [
            Path(p)
            for p in glob.glob(spec)
            if Path(p).is_file() and Path(p).suffix.lower() in IMAGE_SUFFIXES
        ]
        if not found:
            raise DataError(f"{spec}: no images match")
        return sorted(found, key=natural_key)
    raise DataError(f"{spec}: not a directory or a glob pattern")


def run_intrinsics(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from lidarcam.board import Board
    from lidarcam.outputs import check_out_path, output_folder

    from .intrinsics import IntrinsicsSettings, calibrate_intrinsics, write_intrinsics

    if args.out is not None:
        check_out_path(args.out)  # before any work
    board = Board.from_file(args.board)
    images = resolve_images(args.images)
    settings = IntrinsicsSettings(
        rational=args.rational, fix_k3=args.fix_k3, fix_principal_point=args.fix_principal_point
    )
    if args.max_image_rms_px is not None:
        settings = replace(settings, max_image_rms_px=args.max_image_rms_px)
    if args.min_images is not None:
        settings = replace(settings, min_images=args.min_images)
    if args.max_edge_width_px is not None:
        settings = replace(
            settings, image=replace(settings.image, max_edge_width_px=args.max_edge_width_px)
        )
    if args.fisheye and args.rational:
        log.warning("--rational applies to pinhole cameras only; ignored with --fisheye")
    result = calibrate_intrinsics(
        images, board, fisheye=args.fisheye, settings=settings, progress=not args.no_progress
    )
    if args.out is not None:
        camera_yaml, report_json = args.out / "camera.yaml", args.out / "intrinsics_report.json"
        with output_folder(args.out) as tmp:  # OUT whole or not at all; old one -> OUT.prev
            write_intrinsics(result, tmp / camera_yaml.name, tmp / report_json.name)
    else:
        camera_yaml = args.output
        report_json = args.output.with_name(f"{args.output.stem}_report.json")
        write_intrinsics(result, camera_yaml, report_json)
    cam = result.camera
    print(
        f"{cam.to_dict()['distortion_model']} {cam.width}x{cam.height}: "
        f"fx {cam.K[0, 0]:.2f} fy {cam.K[1, 1]:.2f} cx {cam.K[0, 2]:.2f} cy {cam.K[1, 2]:.2f}, "
        f"D {np.array2string(cam.D, precision=5, separator=', ')}"
    )
    print(
        f"RMS {result.rms_px:.3f} px from {len(result.used)} of {len(result.images)} images "
        f"({len(result.rejected)} rejected, see {report_json})"
    )
    for r in result.rejected:
        print(f"  rejected {Path(r.image).name}: {r.reason}")
    print(f"wrote {camera_yaml}")
    return 0
