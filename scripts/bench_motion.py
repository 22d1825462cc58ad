"""Motion compensation benchmark: de-skewed vs raw sweeps on the moving-plate simulator and on
real Argoverse 2 sweeps.

Simulation (``lidarcam simulate``'s moving plate): per sweep, the cars' distances from
``lidarcam.fusion.fuse_boxes`` with the true 2-D boxes, on (a) the static sweep cast from
the exposure pose (reference), (b) the raw skewed sweep, (c) the sweep de-skewed to the
exposure with the true motion, (d) de-skewed with LiDAR odometry; and the odometry's speed
and yaw rate against the truth.

Real data (``../shared/data/recordings/av2_sensor_7fab2350``, needs pyarrow): LiDAR odometry
between the two sweeps against the true relative ego pose (200 Hz poses, interpolated), and
the sweep de-skewed with odometry against the sweep de-skewed with the true poses.

    .venv/bin/python scripts/bench_motion.py --seeds 0 1 2 3 4 [--lidar vlp16] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from lidarcam.datasets.recordings.deskew import deskew_sweep
from lidarcam.datasets.recordings.motion import PoseTrajectory, relative_motion, se3_log
from lidarcam.datasets.recordings.odometry import OdometrySettings, lidar_odometry
from lidarcam.datasets.sim.moving import MovingSettings, simulate_moving_scene
from lidarcam.fusion import fuse_boxes

AV2 = Path(__file__).resolve().parents[1] / (
    "../shared/data/recordings/av2_sensor_7fab2350/tests/unit/test_data/sensor/val/"
    "7fab2350-7eaf-3b7e-a39d-6937a4c1bede"
)


def _distances(points, sweep, scene):
    boxes = [(*b["box_xyxy"], "Car") for b in sweep.boxes]
    if not boxes:
        return np.zeros(0)
    result = fuse_boxes(points, boxes, scene.camera, scene.T_cam_lidar)
    return np.array([o.distance_m if o.distance_m is not None else np.nan for o in result.objects])


def sim_run(
    seed: int, lidar: str, speed: float, yaw_rate: float, n_sweeps: int, phase: float = 0.5
) -> dict:
    settings = MovingSettings(
        lidar=lidar,
        speed_mps=speed,
        yaw_rate_dps=yaw_rate,
        n_sweeps=n_sweeps,
        camera_phase=phase,
        seed=seed,
        render_images=False,
    )
    scene = simulate_moving_scene(settings)
    t0, c0 = time.perf_counter(), time.process_time()
    odo = lidar_odometry(
        [s.cloud.xyz for s in scene.sweeps],
        [s.times_s for s in scene.sweeps],
        [s.camera_time_s for s in scene.sweeps],
        OdometrySettings(),
    )
    odo_wall, odo_cpu = time.perf_counter() - t0, time.process_time() - c0
    truth = settings.motion
    rows = []
    for k, sw in enumerate(scene.sweeps):
        ok = np.isfinite(sw.static_xyz).all(axis=1)
        static = _distances(sw.static_xyz[ok], sw, scene)
        raw = _distances(sw.cloud.xyz, sw, scene)
        true_deskew = deskew_sweep(sw.cloud.xyz, sw.times_s, truth, sw.camera_time_s)
        odo_deskew = deskew_sweep(sw.cloud.xyz, sw.times_s, odo.velocities[k], sw.camera_time_s)
        rows.append(
            {
                "sweep": k,
                "static_m": static.tolist(),
                "raw_m": raw.tolist(),
                "deskew_true_m": _distances(true_deskew, sw, scene).tolist(),
                "deskew_odometry_m": _distances(odo_deskew, sw, scene).tolist(),
            }
        )
    speed_err, yaw_err = [], []
    for v in odo.velocities[1:]:
        speed_err.append(abs(np.linalg.norm(v.linear_mps) - abs(speed)) / max(abs(speed), 1e-9))
        yaw_err.append(
            abs(v.angular_radps[2] - np.radians(yaw_rate)) / max(abs(np.radians(yaw_rate)), 1e-9)
        )
    return {
        "seed": seed,
        "frames": rows,
        "odometry_speed_rel_error": speed_err,
        "odometry_yaw_rate_rel_error": yaw_err,
        "odometry_speed_mps": [float(np.linalg.norm(v.linear_mps)) for v in odo.velocities[1:]],
        "odometry_yaw_rate_dps": [
            float(np.degrees(v.angular_radps[2])) for v in odo.velocities[1:]
        ],
        "odometry_wall_s": odo_wall,
        "odometry_cpu_s": odo_cpu,
    }


def summarise(runs: list[dict]) -> dict:
    diffs = {"raw_m": [], "deskew_true_m": [], "deskew_odometry_m": []}
    for run in runs:
        for row in run["frames"]:
            ref = np.array(row["static_m"], float)
            for key in diffs:
                d = np.abs(np.array(row[key], float) - ref)
                diffs[key].extend(d[np.isfinite(d)].tolist())
    out = {}
    for key, d in diffs.items():
        d = np.array(d)
        out[key] = {
            "n_objects": int(d.size),
            "median_abs_diff_to_static_m": float(np.median(d)) if d.size else None,
            "p90_abs_diff_to_static_m": float(np.percentile(d, 90)) if d.size else None,
            "max_abs_diff_to_static_m": float(d.max()) if d.size else None,
            "share_within_0.05_m": float((d <= 0.05).mean()) if d.size else None,
        }
    se = np.concatenate([r["odometry_speed_rel_error"] for r in runs])
    ye = np.concatenate([r["odometry_yaw_rate_rel_error"] for r in runs])
    out["odometry"] = {
        "n_pairs": int(se.size),
        "speed_rel_error_median": float(np.median(se)),
        "speed_rel_error_max": float(se.max()),
        "yaw_rate_rel_error_median": float(np.median(ye)),
        "yaw_rate_rel_error_max": float(ye.max()),
        "cpu_s_per_pair": float(sum(r["odometry_cpu_s"] for r in runs) / se.size),
        "wall_s_per_pair": float(sum(r["odometry_wall_s"] for r in runs) / se.size),
    }
    return out


def _read_av2(root: Path):
    import pyarrow.feather as feather

    t0 = 315966265.0  # subtracted from the stamps (seconds) to keep float64 resolution
    poses = feather.read_table(root / "city_SE3_egovehicle.feather")
    traj = PoseTrajectory.from_xyz_quat(
        np.asarray(poses["timestamp_ns"], np.int64) * 1e-9 - t0,
        np.stack([np.asarray(poses[k]) for k in ("tx_m", "ty_m", "tz_m")], 1),
        np.stack([np.asarray(poses[k]) for k in ("qx", "qy", "qz", "qw")], 1),
    )
    sweeps, times, stamps = [], [], []
    for path in sorted((root / "sensors" / "lidar").glob("*.feather")):
        t = feather.read_table(path)
        sweeps.append(np.stack([np.asarray(t[k]).astype(np.float64) for k in "xyz"], 1))
        stamps.append(int(path.stem) * 1e-9 - t0)
        times.append(stamps[-1] + np.asarray(t["offset_ns"], np.float64) * 1e-9)
    return traj, sweeps, times, stamps


def _rel_errors(T_est, T_true, dt):
    cos = (np.trace(T_est[:3, :3].T @ T_true[:3, :3]) - 1) / 2
    est, true = se3_log(T_est) / dt, se3_log(T_true) / dt
    return {
        "true_translation_m": float(np.linalg.norm(T_true[:3, 3])),
        "translation_error_m": float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3])),
        "rotation_error_deg": float(np.degrees(np.arccos(np.clip(cos, -1, 1)))),
        "true_speed_mps": float(np.linalg.norm(true[:3])),
        "odometry_speed_mps": float(np.linalg.norm(est[:3])),
        "true_yaw_rate_dps": float(np.degrees(true[5])),
        "odometry_yaw_rate_dps": float(np.degrees(est[5])),
    }


def av2_check(root: Path = AV2) -> dict | None:
    """Odometry and de-skew on the two real Argoverse 2 sweeps (None without the data).

    AV2 distributes its sweeps already motion-compensated to the file-name stamp (av2-api
    ``Sweep``: "egomotion-compensated ... to the egovehicle reference timestamp"), in the
    ego-vehicle frame, with each point's real firing time (``offset_ns``). So the raw sweeps
    are rebuilt from the true 200 Hz poses (each point back into the ego frame at its firing
    time); then LiDAR odometry on the raw sweeps is compared with the true relative pose of
    the two stamps, and the raw sweep de-skewed with the odometry with AV2's own
    compensation.
    """
    if not root.exists():
        return None
    traj, comp, times, stamps = _read_av2(root)
    raw = []
    for pts, t, stamp in zip(comp, times, stamps):
        T_i = traj(t)  # (N, 4, 4) ego poses at the firing times
        T_ego_i_stamp = np.linalg.inv(T_i) @ traj(stamp)[0]
        raw.append(np.einsum("nij,nj->ni", T_ego_i_stamp[:, :3, :3], pts) + T_ego_i_stamp[:, :3, 3])
    # A raw sweep's pose is best constrained mid-sweep: odometry estimates the motion
    # between the sweeps' median firing times (the ego accelerates here: the motion between
    # the two file stamps is 15 % shorter than between the two mid-sweep times).
    mid = [float(np.median(t)) for t in times]
    T_true = relative_motion(*traj(mid))
    dt = mid[1] - mid[0]
    out = {"sweep_stamps_s_minus_315966265": stamps, "mid_sweep_times_s": mid}
    t0, c0 = time.perf_counter(), time.process_time()
    odo = lidar_odometry(raw, times, mid, OdometrySettings())
    out["odometry_wall_s"], out["odometry_cpu_s"] = (
        time.perf_counter() - t0,
        time.process_time() - c0,
    )
    out["odometry_raw_sweeps"] = {
        **_rel_errors(odo.T_prev_cur[0], T_true, dt),
        "fitness": odo.registrations[0].fitness,
    }
    odo_c = lidar_odometry(comp, None, stamps, OdometrySettings())
    out["odometry_av2_compensated_sweeps"] = _rel_errors(
        odo_c.T_prev_cur[0], relative_motion(*traj(stamps)), stamps[1] - stamps[0]
    )
    deskewed = deskew_sweep(raw[1], times[1], odo.velocities[1], stamps[1])
    gap = np.linalg.norm(deskewed - comp[1], axis=1)
    skew = np.linalg.norm(raw[1] - comp[1], axis=1)
    true_deskew = deskew_sweep(raw[1], times[1], traj, stamps[1])
    out["deskew"] = {
        "raw_vs_av2_median_m": float(np.median(skew)),
        "raw_vs_av2_max_m": float(skew.max()),
        "odometry_deskew_vs_av2_median_m": float(np.median(gap)),
        "odometry_deskew_vs_av2_p99_m": float(np.percentile(gap, 99)),
        "odometry_deskew_vs_av2_max_m": float(gap.max()),
        "true_pose_deskew_roundtrip_max_m": float(
            np.linalg.norm(true_deskew - comp[1], axis=1).max()
        ),
    }
    return out


LUMINAR = (
    Path(__file__).resolve().parents[1] / "../shared/data/recordings/embag_luminar/test/test.bag"
)
_PC2_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


def luminar_check(bag: Path = LUMINAR) -> dict | None:
    """LiDAR odometry over the 5 real Luminar sweeps of the embag test bag (a truck on a
    road; no ground truth: the pair velocities must agree). None without the data."""
    if not bag.exists():
        return None
    from rosbags.highlevel import AnyReader

    sweeps, times = [], []
    with AnyReader([bag]) as reader:
        cons = [c for c in reader.connections if c.topic == "/luminar_pointcloud"]
        for con, _, data in reader.messages(connections=cons):
            msg = reader.deserialize(data, con.msgtype)
            order = ">" if msg.is_bigendian else "<"
            dtype = np.dtype(
                {
                    "names": [f.name for f in msg.fields],
                    "formats": [order + _PC2_TYPES[f.datatype] for f in msg.fields],
                    "offsets": [f.offset for f in msg.fields],
                    "itemsize": msg.point_step,
                }
            )
            a = np.frombuffer(msg.data, dtype, count=msg.width * msg.height)
            sweeps.append(np.stack([a["x"], a["y"], a["z"]], 1).astype(np.float64))
            times.append(a["time_sec"] + a["time_nsec"] * 1e-9)
    t0 = min(t.min() for t in times)
    c0 = time.process_time()
    odo = lidar_odometry(sweeps, [t - t0 for t in times], None, OdometrySettings())
    speeds = [float(np.linalg.norm(v.linear_mps)) for v in odo.velocities[1:]]
    return {
        "n_sweeps": len(sweeps),
        "pair_speeds_mps": speeds,
        "pair_velocity_mps": [list(v.linear_mps) for v in odo.velocities[1:]],
        "pair_yaw_rate_dps": [float(np.degrees(v.angular_radps[2])) for v in odo.velocities[1:]],
        "speed_spread_rel": float(np.ptp(speeds) / np.mean(speeds)),
        "fitness": [r.fitness for r in odo.registrations],
        "odometry_cpu_s": time.process_time() - c0,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--lidar", default="vlp16")
    p.add_argument("--speed-mps", type=float, default=15.0)
    p.add_argument("--yaw-rate-dps", type=float, default=30.0)
    p.add_argument("--sweeps", type=int, default=3)
    p.add_argument(
        "--camera-phase", type=float, default=0.5, help="exposure, fraction of the sweep period"
    )
    p.add_argument("--no-av2", action="store_true", help="skip the real-data checks")
    p.add_argument("--json", help="write the full results here")
    args = p.parse_args(argv)
    runs = [
        sim_run(s, args.lidar, args.speed_mps, args.yaw_rate_dps, args.sweeps, args.camera_phase)
        for s in args.seeds
    ]
    result = {"simulation": summarise(runs), "settings": vars(args)}
    if not args.no_av2:
        result["av2"] = av2_check()
        result["luminar"] = luminar_check()
    print(json.dumps(result, indent=2))
    if args.json:
        result["runs"] = runs
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
