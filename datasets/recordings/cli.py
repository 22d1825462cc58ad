"""``lidarcam info BAG|FOLDER``: topics, types, counts, rates and the time span of a
recording; the recording options other commands share (``add_recording_options``)."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_info(subparsers) -> None:
    p = subparsers.add_parser(
        "info",
        help="topics, types, counts, rates and time span of a bag or stamped folder",
        description=(
            "List a recording's topics (ROS 1 .bag, ROS 2 .db3/.mcap or bag folder, or a "
            "stamped folder such as a KITTI raw drive) with message types, counts, rates (from "
            "the log times: one pass over the file) and the time span."
        ),
    )
    p.add_argument("recording", type=Path, help="BAG or FOLDER")
    p.add_argument("--json", type=Path, help="also write the table as JSON here")
    p.set_defaults(func=run_info)


def add_recording_options(p: argparse.ArgumentParser, required: bool = True) -> None:
    """--image-topic, --cloud-topic, --camera-info-topic, latencies and tolerance."""
    p.add_argument("--image-topic", required=required, help="image topic (or folder stream)")
    p.add_argument("--cloud-topic", required=required, help="PointCloud2 topic (or stream)")
    p.add_argument("--camera-info-topic", default="", help="CameraInfo topic -> camera.yaml")
    p.add_argument(
        "--tolerance-s",
        type=float,
        default=0.0,
        help="largest image-sweep stamp difference of a pair (0: half the slower period)",
    )
    p.add_argument(
        "--camera-latency-s", type=float, default=0.0, help="subtracted from image stamps"
    )
    p.add_argument(
        "--lidar-latency-s", type=float, default=0.0, help="subtracted from sweep stamps"
    )


def recording_settings(args):
    """(Topics, PairingSettings) from the options of :func:`add_recording_options`."""
    from lidarcam.datasets.recordings import PairingSettings, Topics

    topics = Topics(args.image_topic, args.cloud_topic, args.camera_info_topic or "")
    pairing = PairingSettings(args.tolerance_s, args.camera_latency_s, args.lidar_latency_s)
    return topics, pairing


def run_info(args) -> int:
    from lidarcam.datasets.recordings import open_recording
    from lidarcam.io import write_json

    with open_recording(args.recording) as rec:
        topics = rec.scan(progress=True)
        broken, recovered = rec.broken, rec.recovered
    starts = [t.start_ns for t in topics.values() if t.start_ns is not None]
    ends = [t.end_ns for t in topics.values() if t.end_ns is not None]
    print(f"{args.recording}")
    if starts:
        span = (max(ends) - min(starts)) * 1e-9
        print(f"  time span {min(starts) * 1e-9:.3f} .. {max(ends) * 1e-9:.3f} s ({span:.2f} s)")
    width = max([len(n) for n in topics] + [5])
    print(f"  {'topic':<{width}}  {'type':<34} {'count':>7} {'rate':>9}")
    for name, t in topics.items():
        rate = "-" if t.rate_hz is None else f"{t.rate_hz:.2f} Hz"
        print(f"  {name:<{width}}  {t.msgtype:<34} {t.count:>7} {rate:>9}")
    if recovered:
        print(f"warning: {args.recording}: {recovered}; read without the index")
    if broken:
        print(f"warning: {broken.describe(str(args.recording))}")
    if args.json:
        write_json(
            args.json,
            {
                "recording": str(args.recording),
                "topics": {
                    n: {
                        "msgtype": t.msgtype,
                        "count": t.count,
                        "rate_hz": t.rate_hz,
                        "start_ns": t.start_ns,
                        "end_ns": t.end_ns,
                    }
                    for n, t in topics.items()
                },
                "broken": broken.describe(str(args.recording)) if broken else None,
            },
        )
    return 0


def add_bag_option(p: argparse.ArgumentParser, what: str) -> None:
    """``--bag`` with the recording options (not required: the command has other inputs)."""
    p.add_argument(
        "--bag",
        type=Path,
        help=f"a recording (ROS 1/2 bag or stamped folder): {what}; needs --image-topic and "
        "--cloud-topic",
    )
    add_recording_options(p, required=False)
    add_ego_motion_options(p)


def add_ego_motion_options(p: argparse.ArgumentParser) -> None:
    """--odom-topic, --imu-topic: where the de-skew of the frames takes the ego motion."""
    p.add_argument(
        "--odom-topic",
        default="",
        help="nav_msgs/Odometry or geometry_msgs/PoseStamped topic: de-skew with its poses "
        "(T_body_lidar from /tf_static, else identity)",
    )
    p.add_argument(
        "--imu-topic",
        default="",
        help="sensor_msgs/Imu topic: the rotation from its gyro, the velocity from LiDAR "
        "odometry (without either topic: LiDAR odometry alone)",
    )


def deskew_hook(args, recording: Path):
    """The de-skew hook of the options (None with --no-deskew)."""
    if getattr(args, "no_deskew", False):
        return None
    from lidarcam.datasets.recordings.ego_motion import ego_motion_deskew

    return ego_motion_deskew(
        recording,
        getattr(args, "odom_topic", "") or "",
        getattr(args, "imu_topic", "") or "",
        progress=True,
    )


def print_deskew_notes(rep: dict, limit: int = 5) -> None:
    """The ego motion used and the first de-skew notes of an ``extract_frames`` report."""
    if rep.get("ego_motion"):
        print(f"  de-skewed with {rep['ego_motion']}")
    notes = rep.get("deskew_notes", [])
    for note in notes[:limit]:
        print(f"  note: {note}")
    if len(notes) > limit:
        print(f"  ... {len(notes) - limit} more notes in frames.json")


def extract_bag_frames(args, out: Path, deskew: bool = True) -> dict:
    """``extract --mode frames`` of ``args.bag`` into ``out`` (for ``fuse --bag``)."""
    from lidarcam.datasets.recordings import extract_frames
    from lidarcam.errors import ConfigError

    if not args.image_topic or not args.cloud_topic:
        raise ConfigError("--bag needs --image-topic and --cloud-topic")
    topics, pairing = recording_settings(args)
    hook = deskew_hook(args, args.bag) if deskew else None
    rep = extract_frames(args.bag, topics, out, pairing, hook, progress=True)
    print_deskew_notes(rep)
    return rep
