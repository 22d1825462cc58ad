"""``lidarcam fuse`` and ``lidarcam project``; the box-source and fusion options that
``lidarcam bench kitti`` shares."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from lidarcam import ConfigError, draw_points, project_points, write_image, write_json
from lidarcam.datasets.kitti import KittiObject
from lidarcam.fusion import FusionSettings, fuse_files, load_plate_frame
from lidarcam.fusion.kitti import DetectorSpec, fuse_kitti_frames

log = logging.getLogger(__name__)


def add_frame_source(p: argparse.ArgumentParser) -> None:
    """KITTI frames (--kitti, --frames | --all) or one capture of any plate (--image, ...)."""
    p.add_argument("--kitti", type=Path, help="KITTI object folder (training/ or its parent)")
    p.add_argument(
        "--frames",
        "--frame",
        dest="frame",
        nargs="+",
        metavar="ID",
        help="KITTI frame id(s), e.g. 000134",
    )
    p.add_argument(
        "--all", dest="all_frames", action="store_true", help="every frame of the KITTI folder"
    )
    p.add_argument("--image", type=Path, help="an image (non-KITTI mode)")
    p.add_argument("--cloud", type=Path, help="its LiDAR sweep (.pcd .ply .bin .npy)")
    p.add_argument("--camera", type=Path, help="camera.yaml of the image")
    p.add_argument("--extrinsics", type=Path, help="extrinsics.yaml with T_cam_lidar")


def kitti_frames(args, dataset: KittiObject) -> list[str]:
    """The frame ids of --frames, or every frame of the folder with --all."""
    if args.all_frames and args.frame:
        raise ConfigError("give --frames ID [ID ...] or --all, not both")
    if args.all_frames:
        frames = dataset.frames()
        if not frames:
            raise ConfigError(f"--all: no frames in {dataset.root} (calib/*.txt)")
        return frames
    if not args.frame:
        raise ConfigError("--kitti needs --frames ID [ID ...] or --all")
    return list(dict.fromkeys(args.frame))  # a frame given twice is fused once


def add_jobs_option(p: argparse.ArgumentParser) -> None:
    """``--jobs N``: worker processes over frames (default: the CPU count)."""
    p.add_argument(
        "--jobs",
        type=int,
        default=None,
        metavar="N",
        help="worker processes over the frames (default: the CPU count; 1: this process)",
    )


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
        help="'labels' (KITTI label_2 boxes) or a box file: the detections.json of "
        "'lidarcam detect' (each image's entry found by file name), a CSV "
        "x1,y1,x2,y2[,label[,score]], or KITTI label lines",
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


def detector_spec_from_args(args) -> DetectorSpec | None:
    """The detector of --model and its options as a :class:`DetectorSpec` (it loads in each
    worker process), or None without --model."""
    if args.model is None:
        return None
    classes = args.classes[0] if args.classes in (["road"], ["all"]) else args.classes
    kwargs = {"iou": args.iou, "tile": args.tile, "classes": classes, "cyclists": True}
    if args.conf is not None:
        kwargs["conf"] = args.conf
    return DetectorSpec.of(args.model, **kwargs)


def detector_from_args(args):
    """The loaded detector of --model, or None."""
    spec = detector_spec_from_args(args)
    return None if spec is None else spec.load()


def add_fuse(subparsers) -> None:
    p = subparsers.add_parser(
        "fuse",
        help="LiDAR distances for the 2-D boxes of an image (labels or a detector)",
        description="Project a LiDAR sweep into an image, find each box's object points and "
        "estimate its distance and 3-D position. KITTI mode: --kitti DIR --frames ID [ID ...]"
        " or --all; a frame that fails is listed with its reason and the others still run "
        "(exit status 0: every frame fused, 1: some failed, 2: none). Any sensor plate: "
        "--image, --cloud, --camera, --extrinsics.",
    )
    add_frame_source(p)
    from lidarcam.datasets.recordings.cli import add_bag_option

    add_bag_option(p, "its synchronised, de-skewed frames (`extract --mode frames`) are fused")
    add_box_source(p)
    add_fusion_options(p)
    add_jobs_option(p)
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.set_defaults(func=run_fuse)


def run_fuse(args) -> int:
    from lidarcam.outputs import check_out_path, output_folder

    check_out_path(args.out)  # before any work
    settings = fusion_settings_from_args(args)
    detector = detector_spec_from_args(args)
    if args.kitti is not None:
        frames = kitti_frames(args, KittiObject(args.kitti))
    run = {"fusion": settings, "boxes": "labels" if detector is None else "detector"}
    if detector is not None:
        run["detector"] = detector.describe()
    # settings.json: what it takes to repeat the run; written with the results, after the
    # inputs were read, into the run's own folder (lidarcam.outputs)
    if args.kitti is not None:
        boxes = detector if detector is not None else (args.boxes or "labels")
        with output_folder(args.out) as tmp:
            code = _fuse_kitti(args, frames, boxes, settings, tmp)
            write_json(tmp / "settings.json", run)
        return code
    if detector is None and args.boxes is None:
        raise ConfigError("fuse --image needs --model or --boxes FILE")
    if getattr(args, "bag", None) is not None:
        with output_folder(args.out) as tmp:
            code = _fuse_bag(args, detector, settings, tmp)
            write_json(tmp / "settings.json", run)
        return code
    check_plate_args(args)
    with output_folder(args.out) as tmp:
        result_json, png_path, json_path = fuse_files(
            args.image,
            args.cloud,
            args.camera,
            args.extrinsics,
            boxes=detector if detector is not None else args.boxes,
            settings=settings,
            out_dir=tmp,
        )
        write_json(tmp / "settings.json", run)
    _print_objects(result_json["frame"], result_json["objects"])
    print(f"wrote {args.out / Path(json_path).name} and {args.out / Path(png_path).name}")
    return 0


def _fuse_bag(args, detector, settings, tmp: Path) -> int:
    """``fuse --bag``: extract the frames (``extract --mode frames``) into ``tmp/frames``,
    fuse each one into ``tmp`` (the run's folder, renamed to ``args.out`` at the end)."""
    from lidarcam.datasets.recordings.cli import extract_bag_frames

    if args.extrinsics is None:
        raise ConfigError("fuse --bag needs --extrinsics")
    frames_dir = tmp / "frames"
    rep = extract_bag_frames(args, frames_dir)
    camera = args.camera or frames_dir / "camera.yaml"
    if not Path(camera).is_file():
        raise ConfigError("fuse --bag: give --camera-info-topic or --camera")
    done = 0
    for f in rep["frames"]:
        if not f["written"]:
            print(f"  {f['frame']}: not written: {f.get('reason', 'incomplete')}")
            continue
        result_json, png_path, json_path = fuse_files(
            frames_dir / f["image"],
            frames_dir / f["cloud"],
            camera,
            args.extrinsics,
            boxes=detector if detector is not None else args.boxes,
            settings=settings,
            out_dir=tmp,
        )
        _print_objects(result_json["frame"], result_json["objects"])
        done += 1
    if not done:
        from lidarcam.errors import DataError

        raise DataError(f"{args.bag}: no frame could be fused ({len(rep['frames'])} paired)")
    print(f"fused {done} of {len(rep['frames'])} frames; wrote {args.out}")
    return 0


def _fuse_kitti(args, frames: list[str], boxes, settings, tmp: Path) -> int:
    """Fuse the frames into ``tmp`` (the run's folder, renamed to ``args.out`` at the end),
    print each, list the failed ones; exit status 0 / 1 (all / some fused); none fused
    raises DataError (``args.out`` is then left as it was)."""
    from lidarcam.errors import DataError

    results = fuse_kitti_frames(
        args.kitti, frames, boxes, settings, tmp, args.jobs, progress=len(frames) > 1
    )
    for r in results:
        if r.ok:
            _print_objects(r.item, r.value["report"]["objects"])
            print(
                f"wrote {args.out / Path(r.value['json']).name} and "
                f"{args.out / Path(r.value['png']).name}"
            )
    failed = [r for r in results if not r.ok]
    listing = {
        "frames": [r.item for r in results if r.ok],
        "bad_frames": [{"frame": r.item, "reason": r.error} for r in failed],
    }
    write_json(tmp / "frames.json", listing)
    path = args.out / "frames.json"
    if failed:
        for r in failed:
            print(f"lidarcam fuse: frame {r.item} failed: {r.error}", file=sys.stderr)
        if len(failed) == len(results):
            raise DataError(f"none of the {len(results)} frames fused (listed in frames.json)")
        print(
            f"{len(results) - len(failed)} of {len(results)} frames fused; failed: "
            + ", ".join(r.item for r in failed)
            + f" (listed in {path})"
        )
        return 1
    if len(results) > 1:
        print(f"{len(results)} frames fused (listed in {path})")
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
        "KITTI mode: --kitti DIR --frames ID [ID ...] or --all. Any plate: --image, --cloud, "
        "--camera, --extrinsics. A recording: --bag with --image-topic, --cloud-topic, "
        "--extrinsics (and --camera-info-topic or --camera).",
    )
    add_frame_source(p)
    from lidarcam.datasets.recordings.cli import add_bag_option

    add_bag_option(p, "its synchronised, de-skewed frames (`extract --mode frames`) are drawn")
    p.add_argument(
        "--max-depth",
        type=float,
        default=None,
        help="depth of the far end of the colour scale (m; default: 98th percentile)",
    )
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.set_defaults(func=run_project)


def run_project(args) -> int:
    from lidarcam.outputs import check_out_path, output_folder

    check_out_path(args.out)  # before any work
    if getattr(args, "bag", None) is not None and args.kitti is None:
        return _project_bag(args)
    jobs = []
    if args.kitti is not None:
        ds = KittiObject(args.kitti)
        for frame in kitti_frames(args, ds):
            calib, image = ds.calib(frame), ds.image(frame, 2)
            camera, _ = calib.camera(2, image.shape[1], image.shape[0])
            jobs.append((frame, image, ds.velodyne(frame), calib.T_cam_velo(2), camera))
    else:
        check_plate_args(args)
        image, cloud, camera, T_cam_lidar = load_plate_frame(
            args.image, args.cloud, args.camera, args.extrinsics
        )
        jobs.append((args.image.stem, image, cloud.xyz, T_cam_lidar, camera))
    with output_folder(args.out) as tmp:  # OUT whole or not at all; the old one -> OUT.prev
        for frame, image, points, T_cam_lidar, camera in jobs:
            proj = project_points(points, T_cam_lidar, camera)
            out = draw_points(image, proj.uv, proj.depth, radius=2, max_depth_m=args.max_depth)
            path = write_image(tmp / f"{frame}_points.png", out)
            print(
                f"{frame}: {len(proj)} of {len(points)} points in the image -> "
                f"{args.out / path.name}"
            )
    return 0


def _project_bag(args) -> int:
    """``project --bag``: extract the frames (``extract --mode frames``, de-skewed), draw
    each; OUT/frames/ holds the extracted frames."""
    from lidarcam.datasets.recordings.cli import extract_bag_frames
    from lidarcam.outputs import output_folder

    if args.extrinsics is None:
        raise ConfigError("project --bag needs --extrinsics")
    done = 0
    with output_folder(args.out) as tmp:  # OUT whole or not at all; the old one -> OUT.prev
        rep = extract_bag_frames(args, tmp / "frames")
        camera = args.camera or tmp / "frames" / "camera.yaml"
        if not Path(camera).is_file():
            raise ConfigError("project --bag: give --camera-info-topic or --camera")
        for f in rep["frames"]:
            if not f["written"]:
                print(f"  {f['frame']}: not written: {f.get('reason', 'incomplete')}")
                continue
            image, cloud, cam, T_cam_lidar = load_plate_frame(
                tmp / "frames" / f["image"], tmp / "frames" / f["cloud"], camera, args.extrinsics
            )
            proj = project_points(cloud.xyz, T_cam_lidar, cam)
            out = draw_points(image, proj.uv, proj.depth, radius=2, max_depth_m=args.max_depth)
            path = write_image(tmp / f"{f['frame']}_points.png", out)
            state = "de-skewed" if f.get("deskewed") else "raw"
            print(
                f"{f['frame']}: {len(proj)} of {len(cloud)} {state} points in the image -> "
                f"{args.out / path.name}"
            )
            done += 1
    print(f"drew {done} of {len(rep['frames'])} frames; wrote {args.out}")
    return 0 if done else 2
