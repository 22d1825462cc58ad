"""The moving-plate simulator: skewed sweeps with per-point times, the static reference, the
true boxes, the ``lidarcam simulate --speed-mps`` command, and fusion on de-skewed sweeps."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.cli import main
from lidarcam.clouds import read_cloud
from lidarcam.datasets.recordings.deskew import deskew_sweep, point_times_from_azimuth
from lidarcam.datasets.sim.moving import (
    MovingSettings,
    cuboid_corners,
    simulate_moving_scene,
)
from lidarcam.errors import ConfigError
from lidarcam.geometry import invert_transform, transform_points
from lidarcam.io import read_yaml


@pytest.fixture(scope="module")
def scene():
    return simulate_moving_scene(MovingSettings(n_sweeps=2, seed=4, render_images=False))


def _inside_margin_m(points, car, T_lidar_world):
    """Distance (m) by which each point lies outside the car's cuboid (0 inside)."""
    corners = transform_points(
        T_lidar_world, cuboid_corners(car["center_world"], car["size_lwh_m"], car["yaw_rad"])
    )
    centre = corners.mean(axis=0)
    ex = corners[4] - corners[0]
    ey = corners[2] - corners[0]
    ez = corners[1] - corners[0]
    out = np.zeros(len(points))
    for axis in (ex, ey, ez):
        half = np.linalg.norm(axis) / 2
        u = axis / (2 * half)
        out = np.maximum(out, np.abs((points - centre) @ u) - half)
    return out


def test_sweep_times_and_camera_mid_sweep(scene):
    period = 1.0 / 10.0
    for k, sweep in enumerate(scene.sweeps):
        t = sweep.cloud.fields["time"]
        assert t.dtype == np.float32 and 0 <= t.min() and t.max() < period
        assert np.allclose(sweep.times_s, k * period + t, atol=1e-6)
        assert np.isclose(sweep.camera_time_s, (k + 0.5) * period)
        # The head turns clockwise from the rear: a raw point's azimuth (its own firing
        # frame) gives its time back, to within the azimuth phase of the sweep.
        t_az = point_times_from_azimuth(sweep.cloud.xyz, k * period, (k + 1) * period)
        assert np.abs(t_az - sweep.times_s).max() < 1e-4  # one azimuth step = 56 us


def test_deskewed_car_points_fall_in_the_true_cuboids():
    scene = simulate_moving_scene(
        MovingSettings(n_sweeps=2, seed=4, render_images=False, range_noise_m=0.0, camera_phase=0.0)
    )  # noise-free; the camera at the sweep start, 50 ms before the LiDAR faces forward
    truth = scene.settings.motion
    for sweep in scene.sweeps:
        T_lidar_world = invert_transform(sweep.T_world_lidar_camera)
        xyz = sweep.cloud.xyz
        fixed = deskew_sweep(xyz, sweep.times_s, truth, sweep.camera_time_s)
        for box in sweep.boxes:
            car = scene.cars[box["car"]]
            above_ground = fixed[:, 2] > -scene.settings.lidar_height_m + 0.2
            out_fixed = _inside_margin_m(fixed, car, T_lidar_world)
            on_car = (out_fixed < 0.5) & above_ground
            assert on_car.sum() > 20
            assert np.percentile(out_fixed[on_car], 99) < 0.005  # 0.1 ms time bins
            out_raw = _inside_margin_m(xyz[on_car], car, T_lidar_world)
            assert np.median(out_raw) > 0.3  # the plate drove 0.75 m in 50 ms
        ground = fixed[:, 2] < -1.5
        assert np.median(np.abs(fixed[ground, 2] + scene.settings.lidar_height_m)) < 1e-3


def test_at_rest_raw_equals_static():
    rest = simulate_moving_scene(
        MovingSettings(speed_mps=0.0, yaw_rate_dps=0.0, n_sweeps=1, render_images=False, n_cars=2)
    )
    sweep = rest.sweeps[0]
    assert np.allclose(sweep.cloud.xyz, sweep.static_xyz)


def test_settings_validation():
    with pytest.raises(ConfigError, match="speed_mps must be within"):
        MovingSettings(speed_mps=100.0)
    with pytest.raises(ConfigError, match="camera_phase must be in"):
        MovingSettings(camera_phase=1.5)
    with pytest.raises(ConfigError, match="n_sweeps must be >= 1"):
        MovingSettings(n_sweeps=0)
    with pytest.raises(ConfigError, match="unknown moving-plate settings"):
        MovingSettings.from_dict({"speed": 3})
    s = MovingSettings(seed=3)
    assert MovingSettings.from_dict(s.to_dict()) == s


def test_fusion_distances_deskewed_match_the_static_plate(scene):
    from lidarcam.fusion import fuse_boxes

    truth = scene.settings.motion
    raw_d, fixed_d = [], []
    for sweep in scene.sweeps:
        boxes = [(*b["box_xyxy"], "Car") for b in sweep.boxes]
        ok = np.isfinite(sweep.static_xyz).all(axis=1)
        fixed = deskew_sweep(sweep.cloud.xyz, sweep.times_s, truth, sweep.camera_time_s)
        dist = [
            np.array(
                [
                    o.distance_m
                    for o in fuse_boxes(p, boxes, scene.camera, scene.T_cam_lidar).objects
                ],
                float,
            )
            for p in (sweep.static_xyz[ok], sweep.cloud.xyz, fixed)
        ]
        raw_d.extend(np.abs(dist[1] - dist[0]))
        fixed_d.extend(np.abs(dist[2] - dist[0]))
    assert np.nanmedian(fixed_d) < 0.05
    assert np.nanmedian(raw_d) > np.nanmedian(fixed_d)


def test_simulate_command_writes_a_moving_run(tmp_path, capsys):
    out = tmp_path / "moving"
    argv = ["simulate", "--speed-mps", "10", "--yaw-rate-dps", "-20", "--sweeps", "2"]
    assert main([*argv, "--seed", "2", "--out", str(out)]) == 0
    assert "2 sweeps of a plate at 10 m/s" in capsys.readouterr().out
    truth = read_yaml(out / "ground_truth.yaml")
    assert len(truth["sweeps"]) == 2
    first = truth["sweeps"][1]
    cloud = read_cloud(out / first["cloud"])
    assert {"time", "ring", "intensity"} <= set(cloud.fields)
    assert (out / first["image"]).is_file() and (out / "extrinsics.yaml").is_file()
    T = np.asarray(first["T_world_lidar_camera"], float)
    expected = MovingSettings(speed_mps=10, yaw_rate_dps=-20).motion([first["camera_time_s"]])[0]
    assert np.allclose(T, expected, atol=1e-9)
    labels = (out / first["boxes"]).read_text().splitlines()
    assert len(labels) == len(first["cars_in_image"]) and labels[0].startswith("Car ")
    assert main([*argv, "--seed", "2", "--out", str(out)]) == 2  # no --overwrite
    assert "already holds a simulation" in capsys.readouterr().err
