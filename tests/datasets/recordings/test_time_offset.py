"""The camera-LiDAR time offset estimated from the data (projected depth edges vs image
edges), on a simulated moving plate whose true offset is known; the KITTI validation is
scripts/bench_time_offset.py."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.cli import main
from lidarcam.datasets.recordings.time_offset import (
    OffsetFrame,
    SweepEdges,
    TimeOffsetSettings,
    depth_edges,
    edge_distance_map,
    estimate_offset,
)
from lidarcam.errors import ConfigError

SETTINGS = TimeOffsetSettings(bootstrap=50)


@pytest.fixture(scope="module")
def moving():
    """A plate at 15 m/s and 30 deg/s, camera mid-sweep: the sweeps' depth edges with the
    true motion (a constant velocity) and the images with their true exposure times."""
    from lidarcam.datasets.recordings.motion import ConstantVelocity
    from lidarcam.datasets.sim.moving import MovingSettings, simulate_moving_scene

    scene = simulate_moving_scene(MovingSettings(n_sweeps=3))
    m = scene.settings.motion
    motion = ConstantVelocity(m.linear_mps, m.angular_radps)
    sweeps = []
    for s in scene.sweeps:
        f = s.cloud.fields
        sweeps.append(
            SweepEdges.of_sweep(
                s.stamp_start_s, s.cloud.xyz, f["ring"], f["time"], motion, SETTINGS
            )
        )
    maps = [edge_distance_map(s.image, SETTINGS) for s in scene.sweeps]
    return scene, sweeps, maps


def _estimate(moving, shift_s):
    scene, sweeps, maps = moving
    frames = [OffsetFrame(s.camera_time_s + shift_s, d) for s, d in zip(scene.sweeps, maps)]
    return estimate_offset(frames, sweeps, scene.camera, scene.T_cam_lidar, SETTINGS)


def test_a_known_offset_is_recovered(moving):
    """The camera stamps 33.3 ms late (not on the grid): the estimate is that, within a few
    ms (3 images; scripts/bench_time_offset.py --sim gives the spread over scenes)."""
    est = _estimate(moving, 0.0333)
    assert abs(est.offset_s - 0.0333) < 0.005
    assert 0 < est.sigma_s < 0.01 and est.frames == 3 and not est.flat
    # the cost is lowest there: 30 ms either side it is clearly higher
    c = dict(zip(np.round(est.coarse["offsets_s"], 3), est.coarse["cost_px"]))
    assert min(c[0.005], c[0.065]) > 1.2 * np.nanmin(est.cost_px)
    # re-pairing follows the stamps: a 50 ms earlier camera clock moves the estimate by 50 ms
    other = _estimate(moving, 0.0333 - 0.05)
    assert abs((est.offset_s - other.offset_s) - 0.05) < 0.001


def test_depth_edges_are_the_near_side_of_a_jump():
    az = np.radians(np.arange(-30, 30, 0.2))
    r = np.where(np.abs(np.degrees(az)) < 5, 6.0, 20.0)  # a pole 6 m away before a wall
    xyz = np.c_[r * np.cos(az), r * np.sin(az), np.zeros_like(az)]
    idx, w = depth_edges(xyz, np.zeros(len(az), np.uint16))
    assert len(idx) == 2 and np.allclose(r[idx], 6.0)  # the pole's two border points
    assert np.allclose(w, np.sqrt(5.0))  # the 14 m jump, capped at 5 m
    # without a ring field the point order is the scan line (a new line where it wraps)
    idx2, _ = depth_edges(xyz, None)
    assert sorted(idx2) == sorted(idx)


def test_edge_distances_are_capped():
    img = np.zeros((60, 80), np.uint8)
    img[:, 40:] = 200
    d = edge_distance_map(img, TimeOffsetSettings(edge_cap_px=10))
    assert d[30, 39:41].min() == 0 and d[30, 0] == 10 and d[30, 30] == pytest.approx(9, abs=1)


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"coarse_step_s": 0.2}, "coarse_step_s <= search_s"),
        ({"min_jump_m": 0}, "min_jump_m and edge_cap_px must be > 0"),
        ({"max_frames": 0}, "max_frames >= 1"),
    ],
)
def test_settings_are_checked(kw, match):
    with pytest.raises(ConfigError, match=match):
        TimeOffsetSettings(**kw)


def test_cli_needs_the_extrinsics_and_frames_mode(small_bags, tmp_path, capsys):
    base = ["extract", str(small_bags["mcap"]), "--image-topic", "/cam/image"]
    base += ["--cloud-topic", "/lidar", "--estimate-time-offset"]
    assert main([*base, "--mode", "frames", "--out", str(tmp_path / "a")]) == 2
    assert "needs --extrinsics" in capsys.readouterr().err
    assert main([*base, "--mode", "calibration", "--out", str(tmp_path / "b")]) == 2
    assert "works with --mode frames" in capsys.readouterr().err
