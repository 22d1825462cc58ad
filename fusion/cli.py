"""``lidarcam fuse`` and ``lidarcam project``; the box-source and fusion options that
``lidarcam bench kitti`` shares."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from lidarcam import ConfigError, draw_points, project_points, write_image, write_json
from lidarcam.datasets.kitti import KittiObject
from lidarcam.detectors import load_detector
from lidarcam.fusion import (
    FusionSettings,
    fuse_files,
    fuse_kitti_frame,
    load_plate_frame,
    write_frame_outputs,
)

log = logging.getLogger(__name__)


def add_frame_source(p: argparse.ArgumentParser) -> None:
    """A KITTI frame (--kitti, --frame) or one capture of any plate (--image, --cloud, ...)."""
    p.add_argument("--kitti", type=Path, help="KITTI object folder (training/ or its parent)")
    p.add_argument("--frame", nargs="+", help="KITTI frame id(s), e.g. 000134")
    p.add_argument("--image", type=Path, help="an image (non-KITTI mode)")
    p.add_argument("--cloud", type=Path, help="its LiDAR sweep (.pcd .ply .bin .npy)")
    p.add_argument("--camera", type=Path, help="camera.yaml of the image")
    p.add_argument("--extrinsics", type=Path, help="extrinsics.yaml with T_cam_lidar")


def check_plate_args(args) -> None:
    """Without --kitti, the four files of a sensor-plate frame are all needed."""
    for flag in ("image", "cloud", "camera", "extrinsics"):
        if getattr(args, flag) is None:
            raise ConfigError(
                f"without --kitti, --{flag} is needed (with --image, --cloud, "
                "--camera and --extrinsics)"
            )


def add_box_source(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group()
    src.add_argument(
        "--boxes",
        default=None,
        help="'labels' (KITTI label_2 boxes) or, with --image, a KITTI-format "
        "label/detection file of 2-D boxes",
    )
    src.add_argument(
        "--model",
        default=None,
        help="ONNX detector: 'default' (bundled YOLOX-Nano) or a path to .onnx",
    )
    p.add_argument("--conf", type=float, default=None, help="detector score threshold")
    p.add_argument("--iou", type=float, default=0.5, help="detector NMS IoU threshold")
    p.add_argument(
        "--classes",
        nargs="+",
        default=["road"],
        help="detector classes kept: 'road' (default: person, bicycle, car, motorcycle, bus, "
        "truck and any cone class; a person riding a bicycle becomes one 'cyclist'), 'all', "
        "or names/ids",
    )
    p.add_argument(
        "--tile",
        choices=("auto", "on", "off"),
        default="auto",
        help="tile wide images for the detector (default: auto)",
    )


def add_fusion_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--method",
        choices=("cluster", "shrink"),
        default="cluster",
        help="point-to-box association: clustering (default) or the shrunk-box baseline",
    )
    p.add_argument(
        "--shrink",
        type=float,
        default=None,
        help="box shrink factor per side (default 0 for cluster, 0.1 for shrink)",
    )


def fusion_settings_from_args(args):
    shrink = args.shrink if args.shrink is not None else (0.1 if args.method == "shrink" else 0.0)
    if not 0.0 <= shrink < 0.5:
        raise ConfigError(f"--shrink {shrink}: expected a fraction in [0, 0.5)")
    return FusionSettings(method=args.method, shrink=shrink)


def detector_from_args(args):
    if args.model is None:
        return None
    classes = args.classes[0] if args.classes in (["road"], ["all"]) else args.classes
    kwargs = {"iou": args.iou, "tile": args.tile, "classes": classes, "cyclists": True}
    if args.conf is not None:
        kwargs["conf"] = args.conf
    return load_detector(args.model, **kwargs)


def add_fuse(subparsers) -> None:
    p = subparsers.add_parser(
        "fuse",
        help="LiDAR distances for the 2-D boxes of an image (labels or a detector)",
        description="Project a LiDAR sweep into an image, find each box's object points and "
        "estimate its distance and 3-D position. KITTI mode: --kitti DIR --frame ID."
        " Any sensor plate: --image, --cloud, --camera, --extrinsics.",
    )
    add_frame_source(p)
    add_box_source(p)
    add_fusion_options(p)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.set_defaults(func=run_fuse)


def run_fuse(args) -> int:
    settings = fusion_settings_from_args(args)
    detector = detector_from_args(args)
    run = {"fusion": settings, "boxes": "labels" if detector is None else "detector"}
    if detector is not None and hasattr(detector, "describe"):
        run["detector"] = detector.describe()
    write_json(args.out / "settings.json", run)  # what it takes to repeat the run
    if args.kitti is not None:
        if not args.frame:
            raise ConfigError("--kitti needs --frame ID [ID ...]")
        boxes = detector if detector is not None else (args.boxes or "labels")
        if isinstance(boxes, str) and boxes != "labels":
            raise ConfigError("with --kitti, --boxes must be 'labels' (or use --model)")
        dataset = KittiObject(args.kitti)
        for frame in args.frame:
            fused = fuse_kitti_frame(dataset, frame, boxes, settings)
            json_path, png_path = write_frame_outputs(fused, args.out)
            _print_objects(frame, fused.result.objects)
            print(f"wrote {json_path} and {png_path}")
        return 0
    if detector is None and args.boxes is None:
        raise ConfigError("fuse --image needs --model or --boxes FILE")
    check_plate_args(args)
    result_json, png_path, json_path = fuse_files(
        args.image,
        args.cloud,
        args.camera,
        args.extrinsics,
        boxes=detector if detector is not None else args.boxes,
        settings=settings,
        out_dir=args.out,
    )
    _print_objects(result_json["frame"], result_json["objects"])
    print(f"wrote {json_path} and {png_path}")
    return 0


def _print_objects(frame: str, objects) -> None:
    print(f"frame {frame}: {len(objects)} objects")
    for o in objects:
        o = o if isinstance(o, dict) else o.to_json()
        d = "   -   " if o["distance_m"] is None else f"{o['distance_m']:6.2f} m"
        flag = "" if o["reliable"] else f"  (unreliable: {o.get('reason')})"
        print(f"  {o['label'][:14]:14s} {d}  {o['n_points']:5d} pts{flag}")


def add_project(subparsers) -> None:
    p = subparsers.add_parser(
        "project",
        help="draw a LiDAR sweep on its image, coloured by depth (check an extrinsic)",
        description="Project every LiDAR point into the image and draw it coloured by depth. "
        "KITTI mode: --kitti DIR --frame ID. Any plate: --image, --cloud, --camera, "
        "--extrinsics.",
    )
    add_frame_source(p)
    p.add_argument(
        "--max-depth",
        type=float,
        default=None,
        help="depth of the far end of the colour scale (m; default: 98th percentile)",
    )
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.set_defaults(func=run_project)


def run_project(args) -> int:
    jobs = []
    if args.kitti is not None:
        if not args.frame:
            raise ConfigError("--kitti needs --frame ID [ID ...]")
        ds = KittiObject(args.kitti)
        for frame in args.frame:
            calib, image = ds.calib(frame), ds.image(frame, 2)
            camera, _ = calib.camera(2, image.shape[1], image.shape[0])
            jobs.append((frame, image, ds.velodyne(frame), calib.T_cam_velo(2), camera))
    else:
        check_plate_args(args)
        image, cloud, camera, T_cam_lidar = load_plate_frame(
            args.image, args.cloud, args.camera, args.extrinsics
        )
        jobs.append((args.image.stem, image, cloud.xyz, T_cam_lidar, camera))
    for frame, image, points, T_cam_lidar, camera in jobs:
        proj = project_points(points, T_cam_lidar, camera)
        out = draw_points(image, proj.uv, proj.depth, radius=2, max_depth_m=args.max_depth)
        path = write_image(args.out / f"{frame}_points.png", out)
        print(f"{frame}: {len(proj)} of {len(points)} points in the image -> {path}")
    return 0
