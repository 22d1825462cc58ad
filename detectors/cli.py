"""``lidarcam detect``: run an ONNX detector (or the bundled one) on images."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

log = logging.getLogger(__name__)


def add_detector_options(p: argparse.ArgumentParser, model_default: str | None = "default") -> None:
    """The detector flags shared by ``detect`` (and usable by ``fuse``/``bench``)."""
    p.add_argument(
        "--model",
        default=model_default,
        help="ONNX detector: 'default' (bundled YOLOX-Nano 416, COCO), 'nanodet_m_320' or a "
        "path (ultralytics YOLOv5/v8/11/v10/26, YOLOX, YOLO-FastestV2, FastestDet, NanoDet, "
        "PP-PicoDet)",
    )
    p.add_argument("--layout", default="auto", help="output layout (default: from the shapes)")
    p.add_argument("--conf", type=float, default=None, help="score threshold (default: family's)")
    p.add_argument("--iou", type=float, default=0.5, help="NMS IoU threshold")
    p.add_argument(
        "--classes",
        nargs="+",
        default=None,
        help="keep only these class names/ids (default: every class; fuse --model keeps "
        "the road-scene ones)",
    )
    p.add_argument("--names", type=Path, default=None, help="class names file (.names/.yaml)")
    p.add_argument("--tile", choices=["auto", "on", "off"], default="auto", help="tile wide images")
    p.add_argument("--input-size", type=int, default=None, help="for dynamic-size models")


def detector_from_args(args):
    from lidarcam.detectors import load_detector

    return load_detector(
        args.model,
        layout=args.layout,
        conf=args.conf,
        iou=args.iou,
        classes=args.classes,
        tile=args.tile,
        names=args.names,
        input_size=args.input_size,
    )


def add_detect(subparsers) -> None:
    p = subparsers.add_parser(
        "detect",
        help="2-D detections of an ONNX detector on images (JSON + drawings)",
        description="Run an ONNX detector on images; write detections.json (and with --draw "
        "one PNG per image with the boxes).",
    )
    p.add_argument("images", nargs="+", type=Path, help="image files")
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.add_argument("--draw", action="store_true", help="also write <image>_detections.png")
    add_detector_options(p)
    p.set_defaults(func=run_detect)


def run_detect(args) -> int:
    from lidarcam.detectors.files import detect_files
    from lidarcam.io import write_json
    from lidarcam.outputs import check_out_path, output_folder

    check_out_path(args.out)  # before any work
    detector = detector_from_args(args)
    with output_folder(args.out) as tmp:  # OUT whole or not at all; the old one -> OUT.prev
        report = detect_files(detector, args.images, tmp if args.draw else None)
        write_json(tmp / "detections.json", report)
        if report["images"] and report["failed"] == len(report["images"]):
            from lidarcam.errors import DataError

            first = next(e["error"] for e in report["images"] if e.get("error"))
            raise DataError(f"no image could be read ({report['failed']}): first: {first}")
    path = args.out / "detections.json"
    n = sum(len(e["detections"]) for e in report["images"])
    log.info("%d detections in %d images -> %s", n, len(report["images"]), path)
    if report["failed"]:
        log.warning(
            "%d of %d images skipped (see 'error' in %s)",
            report["failed"],
            len(report["images"]),
            path,
        )
    # as fuse over frames: 0 every image done, 1 some skipped (listed); none read: error, 2
    return 1 if report["failed"] else 0
