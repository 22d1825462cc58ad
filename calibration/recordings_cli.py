"""``lidarcam extract BAG|FOLDER --mode calibration|frames``: capture folders out of a
recording (here, beside the board detection the calibration mode needs)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_extract(subparsers) -> None:
    from lidarcam.datasets.recordings.cli import add_ego_motion_options, add_recording_options

    p = subparsers.add_parser(
        "extract",
        help="captures (calibration) or synchronised frames (fusion) out of a bag or folder",
        description=(
            "calibration: one capture per period the board is held still (image corners "
            "moving < 1 px between images, the LiDAR range grid and board plane stable: "
            "<= 1 deg / 2 cm), in the folder format "
            "`lidarcam calibrate --folder` reads (images/, clouds/, camera.yaml from "
            "CameraInfo, board.yaml); OUT/extract_report.json lists each still period and "
            "why other stretches were skipped. frames: every image paired with the nearest "
            "sweep within the tolerance, de-skewed to the image's stamp (unless "
            "--no-deskew); OUT/frames.json and OUT/pairing.png (residual histogram)."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("recording", type=Path, help="BAG (.bag, .db3, .mcap, ROS 2 folder) or FOLDER")
    add_recording_options(p)
    p.add_argument("--mode", choices=("calibration", "frames"), required=True)
    p.add_argument("--board", type=Path, help="board.yaml (calibration mode)")
    p.add_argument("--no-deskew", action="store_true", help="frames: write the sweeps as they are")
    add_ego_motion_options(p)
    p.add_argument(
        "--max-corner-motion-px", type=float, default=1.0, help="calibration: still threshold"
    )
    p.add_argument(
        "--min-still-s", type=float, default=0.5, help="calibration: shortest still period"
    )
    p.add_argument(
        "--estimate-time-offset",
        action="store_true",
        help="frames: first estimate the camera-LiDAR time offset from the data (projected "
        "LiDAR depth edges vs image edges over +-100 ms; needs --extrinsics and a camera), "
        "write OUT/time_offset.json and add it to --camera-latency-s",
    )
    p.add_argument("--extrinsics", type=Path, help="--estimate-time-offset: T_cam_lidar file")
    p.add_argument(
        "--camera", type=Path, help="--estimate-time-offset: camera.yaml (else the CameraInfo)"
    )
    p.add_argument("--out", type=Path, required=True, help="output folder")
    p.set_defaults(func=run_extract)


def run_extract(args) -> int:
    from lidarcam.datasets.recordings.cli import recording_settings
    from lidarcam.errors import ConfigError
    from lidarcam.outputs import check_out_path, output_folder

    check_out_path(args.out)  # before any work
    topics, pairing = recording_settings(args)
    if args.mode == "frames":
        from lidarcam.datasets.recordings import extract_frames
        from lidarcam.datasets.recordings.cli import deskew_hook, print_deskew_notes

        offset = _time_offset(args, topics, pairing) if args.estimate_time_offset else None
        if offset is not None:
            from dataclasses import replace

            pairing = replace(pairing, camera_latency_s=pairing.camera_latency_s + offset.offset_s)
        hook = deskew_hook(args, args.recording)
        with output_folder(args.out) as tmp:  # OUT whole or not at all; old one -> OUT.prev
            rep = extract_frames(args.recording, topics, tmp, pairing, hook, progress=True)
            if offset is not None:
                from lidarcam.io import write_json

                write_json(tmp / "time_offset.json", offset.to_dict())
        written = sum(f["written"] for f in rep["frames"])
        s = rep["pairing"]
        med = s["residual_median_s"]
        print(
            f"{written} frames written ({s['unpaired_images']} images unpaired; tolerance "
            f"{s['tolerance_s'] * 1e3:.1f} ms; median residual "
            f"{'n/a' if med is None else f'{med * 1e3:+.1f} ms'})"
        )
        print_deskew_notes(rep)
    else:
        if args.estimate_time_offset:
            raise ConfigError("--estimate-time-offset works with --mode frames")
        if args.board is None:
            raise ConfigError("extract --mode calibration needs --board board.yaml")
        from lidarcam.datasets.recordings import StillSettings

        from .recordings import extract_calibration

        still = StillSettings(
            max_corner_motion_px=args.max_corner_motion_px, min_still_s=args.min_still_s
        )
        with output_folder(args.out) as tmp:  # OUT whole or not at all; old one -> OUT.prev
            rep = extract_calibration(
                args.recording, topics, tmp, args.board, still, pairing, progress=True
            )
        t0 = min([c["start_s"] for c in rep["captures"]] + [s["start_s"] for s in rep["skipped"]])
        print(
            f"{len(rep['captures'])} still periods -> captures ({rep['images']} images, "
            f"{rep['sweeps']} sweeps)"
        )
        for c in rep["captures"]:
            print(
                f"  {c['id']}: {c['start_s'] - t0:8.2f} .. {c['end_s'] - t0:8.2f} s, "
                f"{c['images']} images, image - sweep {c['residual_s'] * 1e3:+.1f} ms"
            )
        for s in rep["skipped"]:
            print(f"  skipped {s['start_s'] - t0:8.2f} .. {s['end_s'] - t0:8.2f} s: {s['reason']}")
    for p in rep.get("problems", [])[:10]:
        print(f"warning: {p}")
    if rep.get("broken"):
        print(f"warning: {rep['broken']}")
    print(f"wrote {args.out}")
    return 0


def _time_offset(args, topics, pairing):
    """The time-offset estimate of ``extract --estimate-time-offset`` (printed)."""
    from lidarcam.camera import CameraModel
    from lidarcam.datasets.recordings import open_recording
    from lidarcam.datasets.recordings.extract import camera_of, read_stamps
    from lidarcam.datasets.recordings.time_offset import estimate_time_offset
    from lidarcam.errors import ConfigError
    from lidarcam.io import read_extrinsics

    if args.extrinsics is None:
        raise ConfigError("--estimate-time-offset needs --extrinsics")
    camera = CameraModel.from_file(args.camera) if args.camera else None
    if camera is None and topics.camera_info:
        with open_recording(args.recording) as rec:
            table = read_stamps(rec, topics)
            camera = camera_of(rec, topics, table.camera_info_index)
    if camera is None:
        raise ConfigError("--estimate-time-offset needs --camera or --camera-info-topic")
    est = estimate_time_offset(
        args.recording, topics, camera, read_extrinsics(args.extrinsics), pairing, progress=True
    )
    print(
        f"time offset (camera stamp - exposure, LiDAR clock): {est.offset_s * 1e3:+.1f} ms "
        f"(sigma {est.sigma_s * 1e3:.1f} ms, {est.frames} images); added to the camera latency"
    )
    for note in est.notes[:5]:
        print(f"  note: {note}")
    return est
