"""``lidarcam simulate``: synthetic checkerboard captures with ground truth."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

log = logging.getLogger(__name__)


class _Formatter(argparse.ArgumentDefaultsHelpFormatter):
    """Show defaults, except None/False ones (their help says what happens)."""

    def _get_help_string(self, action):
        if action.default is None or action.default is False:
            return action.help
        return super()._get_help_string(action)


def add_simulate(subparsers) -> None:
    from lidarcam.datasets.sim.lidar_models import LIDAR_MODELS

    p = subparsers.add_parser(
        "simulate",
        help="synthetic checkerboard captures (images + LiDAR sweeps) with known ground truth",
        description=(
            "Write a capture folder (images/poseN.png, clouds/poseN.pcd, camera.yaml, "
            "board.yaml) plus ground_truth.yaml (T_cam_lidar and per-pose board poses) and "
            "ground_truth/poseN_board_indices.npy (the points that hit the board)."
        ),
        formatter_class=_Formatter,
    )
    p.add_argument("--lidar", default="vlp16", choices=sorted(LIDAR_MODELS), help="LiDAR model")
    p.add_argument(
        "--camera",
        default="pinhole",
        choices=("pinhole", "fisheye"),
        help="pinhole 1280x960 plumb_bob, or fisheye 1920x1208 (the ACFR camera)",
    )
    p.add_argument("--camera-file", help="camera.yaml to use instead of the default --camera")
    p.add_argument(
        "--extrinsics",
        metavar="YAML",
        help="use the T_cam_lidar of this extrinsics.yaml (e.g. a real calibration) instead of "
        "the default plate with seeded jitter",
    )
    p.add_argument(
        "--board", help="board.yaml (default: the ACFR board, 5x7 corners, 95 mm squares)"
    )
    p.add_argument("--poses", type=int, default=10, help="number of captures")
    p.add_argument(
        "--noise",
        type=float,
        default=None,
        metavar="M",
        help="range noise standard deviation in metres, e.g. 0.02 (default: the data sheet's "
        "accuracy of the model, 0.02-0.03)",
    )
    p.add_argument(
        "--seed", type=int, default=0, help="seeds extrinsic jitter, scene, poses, noise"
    )
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument(
        "--settings",
        metavar="YAML",
        help="repeat a run: the simulation.yaml of an earlier output (the other options except "
        "--out and --overwrite are ignored)",
    )
    p.add_argument(
        "--overwrite", action="store_true", help="replace an earlier simulation in --out"
    )
    p.add_argument(
        "--distance",
        type=float,
        nargs=2,
        default=(2.0, 6.0),
        metavar=("MIN", "MAX"),
        help="board distance range (metres)",
    )
    p.add_argument("--max-tilt", type=float, default=40.0, help="board yaw/pitch/roll limit (deg)")
    p.add_argument("--min-rings", type=int, default=4, help="scan lines that must cross the board")
    p.add_argument(
        "--pose-fov",
        choices=("lidar", "common"),
        default="lidar",
        help="'common': board poses independent of --lidar (same poses for every model at one "
        "seed: use it to compare models)",
    )
    p.add_argument(
        "--beam-sigma",
        type=float,
        default=0.0,
        metavar="DEG",
        help="per-beam elevation offsets (1 sigma, degrees)",
    )
    p.add_argument(
        "--range-bias-sigma",
        type=float,
        default=0.0,
        metavar="M",
        help="per-beam constant range offsets (1 sigma, metres)",
    )
    p.add_argument("--no-stand", action="store_true", help="boards float (no post to the ground)")
    p.add_argument("--no-images", action="store_true", help="LiDAR only (fast)")
    p.add_argument("--blur", type=float, default=0.8, help="image blur sigma (pixels)")
    p.add_argument("--pixel-noise", type=float, default=2.0, help="pixel noise sigma (grey levels)")
    p.add_argument("--supersample", type=int, default=3, help="rays per pixel per axis at edges")
    g = p.add_argument_group(
        "moving plate",
        "with --speed-mps or --yaw-rate-dps: consecutive sweeps of a plate driving down a street "
        "of cars (clouds/sweepK.pcd with per-point time, the camera triggered mid-sweep, the "
        "trajectory and the cars' true boxes in ground_truth.yaml) instead of checkerboard "
        "captures; uses --lidar, --camera, --noise, --seed, --out, --overwrite, --no-images",
    )
    g.add_argument("--speed-mps", type=float, default=None, help="forward speed (m/s), e.g. 15")
    g.add_argument(
        "--yaw-rate-dps", type=float, default=None, help="yaw rate (deg/s, + = left), e.g. 30"
    )
    g.add_argument("--sweeps", type=int, default=3, help="consecutive sweeps (moving plate)")
    g.add_argument(
        "--camera-phase",
        type=float,
        default=0.5,
        help="camera exposure as a fraction of the sweep period after the sweep start",
    )
    p.set_defaults(func=run_simulate)


def run_moving(args) -> int:
    from lidarcam.datasets.sim.moving import MovingSettings, simulate_moving
    from lidarcam.errors import ConfigError
    from lidarcam.outputs import check_out_path, output_folder

    check_out_path(args.out)  # before any work
    if (Path(args.out) / "ground_truth.yaml").exists() and not args.overwrite:
        raise ConfigError(
            f"{args.out}: already holds a simulation (pass --overwrite to replace it)"
        )
    settings = MovingSettings(
        lidar=args.lidar,
        camera=args.camera,
        speed_mps=args.speed_mps or 0.0,
        yaw_rate_dps=args.yaw_rate_dps or 0.0,
        n_sweeps=args.sweeps,
        camera_phase=args.camera_phase,
        range_noise_m=args.noise,
        seed=args.seed,
        render_images=not args.no_images,
    )
    with output_folder(args.out) as tmp:  # --overwrite: the earlier run -> OUT.prev
        truth = simulate_moving(settings, tmp)
    n_boxes = [len(s["cars_in_image"]) for s in truth["sweeps"]]
    print(
        f"simulate: {len(truth['sweeps'])} sweeps of a plate at {settings.speed_mps:g} m/s, "
        f"{settings.yaw_rate_dps:g} deg/s ({settings.lidar}, {settings.camera}) in {args.out}; "
        f"cars in the image per sweep {n_boxes}"
    )
    return 0


def run_simulate(args) -> int:
    from lidarcam.board import Board
    from lidarcam.datasets.sim.simulator import ACFR_BOARD, holds_simulation, simulate_captures
    from lidarcam.errors import ConfigError
    from lidarcam.outputs import check_out_path, output_folder

    check_out_path(args.out)  # before any work
    if (
        getattr(args, "speed_mps", None) is not None
        or getattr(args, "yaw_rate_dps", None) is not None
    ):
        return run_moving(args)
    if args.settings:
        settings = settings_from_file(args.settings)
    else:
        settings = settings_from_args(
            args, Board.from_file(args.board) if args.board else ACFR_BOARD
        )
    camera = Path(settings.camera_file).name if settings.camera_file else settings.camera
    quiet = logging.getLogger().getEffectiveLevel() > logging.INFO
    if holds_simulation(args.out) and not args.overwrite:
        raise ConfigError(f"{args.out}: already holds captures (pass --overwrite to replace them)")
    with output_folder(args.out) as tmp:  # --overwrite: the earlier run -> OUT.prev
        result = simulate_captures(settings, tmp, progress=not quiet)
    rings = [p["n_board_rings"] for p in result.poses]
    points = [p["n_board_points"] for p in result.poses]
    print(
        f"simulate: {len(result.poses)} captures ({settings.lidar}, {camera}, range "
        f"noise {settings.noise_m:.3f} m) in {args.out} in {result.seconds:.1f} s; board "
        f"rings {min(rings)}-{max(rings)}, board points {min(points)}-{max(points)}"
    )
    return 0


def settings_from_file(path):
    """SimSettings from a ``simulation.yaml`` (or a plain mapping of settings)."""
    from lidarcam.datasets.sim.simulator import SimSettings
    from lidarcam.errors import ConfigError
    from lidarcam.io import read_yaml

    data = read_yaml(path)
    if isinstance(data, dict) and isinstance(data.get("settings"), dict):
        data = data["settings"]
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of simulation settings")
    try:
        return SimSettings.from_dict(data)
    except (TypeError, ValueError, ConfigError) as exc:
        raise ConfigError(f"{path}: {exc}") from exc


def extrinsic_from_file(path) -> tuple[tuple[float, ...], ...]:
    """T_cam_lidar (4 rows of 4) from a YAML file with that key (``extrinsics.yaml``)."""
    import numpy as np

    from lidarcam.errors import ConfigError
    from lidarcam.io import read_yaml

    data = read_yaml(path)
    if not isinstance(data, dict) or "T_cam_lidar" not in data:
        raise ConfigError(f"{path}: expected a mapping with T_cam_lidar (4 rows of 4)")
    try:
        T = np.asarray(data["T_cam_lidar"], dtype=float).reshape(4, 4)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: T_cam_lidar is not 4 rows of 4 numbers ({exc})") from exc
    return tuple(tuple(float(v) for v in row) for row in T)


def settings_from_args(args, board):
    from lidarcam.datasets.sim.simulator import SimSettings

    T_cam_lidar = None
    if args.extrinsics:
        T_cam_lidar = extrinsic_from_file(args.extrinsics)
    return SimSettings(
        board=board,
        T_cam_lidar=T_cam_lidar,
        lidar=args.lidar,
        camera=args.camera,
        camera_file=args.camera_file,
        n_poses=args.poses,
        range_noise_m=args.noise,
        seed=args.seed,
        distance_m=tuple(args.distance),
        max_tilt_deg=args.max_tilt,
        min_rings=args.min_rings,
        pose_fov=args.pose_fov,
        beam_elevation_sigma_deg=args.beam_sigma,
        beam_range_bias_sigma_m=args.range_bias_sigma,
        board_stand=not args.no_stand,
        render_images=not args.no_images,
        blur_sigma_px=args.blur,
        pixel_noise=args.pixel_noise,
        supersample=args.supersample,
    )
