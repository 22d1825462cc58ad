"""Ego motion from a recording's odometry / IMU topic: ``extract --mode frames`` de-skew
against the true-motion de-skew, on moving-plate simulator recordings.

Per seed: a ROS 2 mcap bag written with ``RecordingWriter`` (VLP-16 sweeps with per-point
times, an image 30 ms after each sweep start, 100 Hz ``nav_msgs/Odometry`` of a
``base_link`` 1.5 m off the LiDAR and yawed 10 deg linked by ``/tf_static``, a 200 Hz gyro
rolled 90 deg), extracted with ``--odom-topic`` and with ``--imu-topic``; per written sweep,
the distance of every point from the de-skew with the simulator's true motion.

    .venv/bin/python scripts/bench_ego_motion.py --seeds 0 1 2 [--sweeps 3] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from lidarcam.clouds import read_cloud
from lidarcam.datasets.recordings import PairingSettings, RecordingWriter, Topics, extract_frames
from lidarcam.datasets.recordings.deskew import deskew_sweep
from lidarcam.datasets.recordings.ego_motion import ego_motion_deskew, write_odometry
from lidarcam.datasets.sim.moving import MovingSettings, simulate_moving_scene
from lidarcam.geometry import invert_transform, make_transform

T0 = 1_700_000_000_000_000_000
c, s = np.cos(np.radians(10)), np.sin(np.radians(10))
T_BASE_LIDAR = make_transform(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]), [1.2, 0.1, 1.5])
T_LIDAR_IMU = make_transform(np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]), [0.0, 0.2, -0.1])


def ns(t_s: float) -> int:
    return T0 + int(round(t_s * 1e9))


def write_bag(path: Path, scene) -> Path:
    motion = scene.settings.motion
    yaw = np.radians(scene.settings.yaw_rate_dps)
    with RecordingWriter(path, "mcap") as w:
        w.tf_static(T0, {("base_link", "lidar"): T_BASE_LIDAR, ("lidar", "imu"): T_LIDAR_IMU})
        for t in np.arange(-0.05, scene.sweeps[-1].stamp_end_s + 0.05, 0.01):
            write_odometry(w, "/odom", ns(t), motion(t)[0] @ invert_transform(T_BASE_LIDAR))
            for dt in (0.0, 0.005):
                omega = T_LIDAR_IMU[:3, :3].T @ np.array([0.0, 0.0, yaw])
                w.imu("/imu", ns(t + dt), omega, [0.0, 0.0, 9.81], frame_id="imu")
        for sw in scene.sweeps:
            w.image("/cam/image", ns(sw.camera_time_s), np.zeros((24, 32, 3), np.uint8))
            w.cloud("/lidar", ns(sw.stamp_start_s), sw.cloud, frame_id="lidar")
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--sweeps", type=int, default=3)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    rows = []
    for seed in args.seeds:
        scene = simulate_moving_scene(
            MovingSettings(
                n_sweeps=args.sweeps, seed=seed, render_images=False, n_cars=3, camera_phase=0.3
            )
        )
        motion = scene.settings.motion
        with tempfile.TemporaryDirectory() as tmp:
            bag = write_bag(Path(tmp) / "bag_mcap", scene)
            for kind in ("odom", "imu"):
                cpu, wall = time.process_time(), time.time()
                hook = ego_motion_deskew(bag, **{f"{kind}_topic": f"/{kind}"})
                out = Path(tmp) / kind
                extract_frames(
                    bag, Topics("/cam/image", "/lidar"), out, PairingSettings(), hook, figures=False
                )
                cpu, wall = time.process_time() - cpu, time.time() - wall
                for k, sw in enumerate(scene.sweeps):
                    true = deskew_sweep(sw.cloud.xyz, sw.times_s, motion, sw.camera_time_s)
                    got = read_cloud(out / "clouds" / f"frame_{k:06d}.pcd").xyz
                    gap = np.linalg.norm(got - true, axis=1)
                    raw = np.linalg.norm(sw.cloud.xyz - true, axis=1)
                    row = {
                        "seed": seed,
                        "ego_motion": kind,
                        "sweep": k,
                        "median_mm": float(np.median(gap) * 1e3),
                        "max_mm": float(gap.max() * 1e3),
                        "raw_median_mm": float(np.median(raw) * 1e3),
                        "wall_s": wall,
                        "cpu_s": cpu,
                    }
                    rows.append(row)
                    print(
                        f"seed {seed} {kind:4s} sweep {k}: median {row['median_mm']:8.2f} mm, "
                        f"max {row['max_mm']:8.2f} mm (raw median {row['raw_median_mm']:.0f} mm)"
                        f"  [run {wall:.1f} s wall, {cpu:.1f} s CPU]"
                    )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
