"""Simulation runs: reproducibility, common random numbers, per-beam errors, rendered images
OpenCV detects, recovery of the true extrinsic, the capture folder and ground-truth files,
the ``lidarcam simulate`` CLI."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from lidarcam.board import Board
from lidarcam.camera import CameraModel
from lidarcam.clouds import read_cloud
from lidarcam.datasets.sim.lidar_models import get_lidar_model
from lidarcam.datasets.sim.scene import R_CAM_LIDAR_AXES
from lidarcam.datasets.sim.settings import SimSettings
from lidarcam.datasets.sim.simulator import (
    board_features,
    holds_simulation,
    read_ground_truth,
    simulate_captures,
    simulate_scene,
)
from lidarcam.errors import ConfigError, DataError
from lidarcam.geometry import (
    invert_transform,
    make_transform,
    rotation_angle_deg,
    transform_difference,
)
from lidarcam.io import write_yaml

SB_FLAGS = cv2.CALIB_CB_ACCURACY | cv2.CALIB_CB_NORMALIZE_IMAGE


def test_same_seed_same_captures_other_seed_other_captures():
    settings = SimSettings(camera="pinhole", n_poses=2, seed=21)
    a, b = simulate_scene(settings), simulate_scene(settings)
    for ca, cb in zip(a.captures, b.captures):
        np.testing.assert_array_equal(ca.cloud.xyz, cb.cloud.xyz)
        np.testing.assert_array_equal(ca.cloud.fields["intensity"], cb.cloud.fields["intensity"])
        np.testing.assert_array_equal(ca.board_indices, cb.board_indices)
        np.testing.assert_array_equal(ca.image, cb.image)
        np.testing.assert_array_equal(ca.T_cam_board, cb.T_cam_board)
    c = simulate_scene(SimSettings(n_poses=2, seed=22, render_images=False))
    assert not np.allclose(c.T_cam_lidar, a.T_cam_lidar)
    assert not np.allclose(c.captures[0].T_cam_board, a.captures[0].T_cam_board)


def test_fewer_poses_are_a_prefix_and_noise_levels_share_their_draws():
    five = simulate_scene(SimSettings(n_poses=5, seed=17, render_images=False))
    two = simulate_scene(SimSettings(n_poses=2, seed=17, render_images=False))
    for a, b in zip(two.captures, five.captures):
        np.testing.assert_array_equal(a.cloud.xyz, b.cloud.xyz)
    quiet, loud = (
        simulate_scene(SimSettings(n_poses=1, seed=17, range_noise_m=s, render_images=False))
        for s in (0.01, 0.02)
    )
    r_quiet = np.linalg.norm(quiet.captures[0].cloud.xyz, axis=1)
    r_loud = np.linalg.norm(loud.captures[0].cloud.xyz, axis=1)
    r_true = np.linalg.norm(
        simulate_scene(SimSettings(n_poses=1, seed=17, range_noise_m=0.0, render_images=False))
        .captures[0]
        .cloud.xyz,
        axis=1,
    )
    np.testing.assert_allclose(r_loud - r_true, 2 * (r_quiet - r_true), atol=1e-9)


def test_per_beam_elevation_offsets_are_recorded_and_used(tmp_path):
    settings = SimSettings(n_poses=1, seed=6, beam_elevation_sigma_deg=0.2, range_noise_m=0.0)
    settings = dataclasses.replace(settings, render_images=False)
    result = simulate_captures(settings, tmp_path / "beams", progress=False)
    truth = read_ground_truth(result.out_dir)
    elevations = np.asarray(truth["lidar"]["elevations_deg"])
    nominal = np.asarray(get_lidar_model("vlp16").elevations_deg)
    assert 0.05 < np.abs(elevations - nominal).max() < 1.0
    cloud = read_cloud(result.out_dir / truth["poses"][0]["cloud"])
    elevation = np.degrees(np.arctan2(cloud.xyz[:, 2], np.hypot(cloud.xyz[:, 0], cloud.xyz[:, 1])))
    np.testing.assert_allclose(elevation, elevations[cloud.fields["ring"]], atol=1e-3)


def test_per_beam_range_biases_shift_each_ring():
    base = SimSettings(n_poses=1, seed=6, range_noise_m=0.0, render_images=False)
    biased = dataclasses.replace(base, beam_range_bias_sigma_m=0.02)
    a, b = simulate_scene(base), simulate_scene(biased)
    bias = b.simulation.range_bias_m
    assert bias.shape == (16,) and 0.005 < np.abs(bias).max() < 0.1
    ring = a.captures[0].cloud.fields["ring"]
    shift = np.linalg.norm(b.captures[0].cloud.xyz, axis=1) - np.linalg.norm(
        a.captures[0].cloud.xyz, axis=1
    )
    np.testing.assert_allclose(shift, bias[ring], atol=1e-9)
    assert b.simulation.ground_truth([])["lidar"]["range_bias_m"][0] == round(bias[0], 6)


# ---------------------------------------------------------------- images


def _match_order(found: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """OpenCV's corners in the ground-truth order (the board is 180-degree symmetric)."""
    direct = np.linalg.norm(found - truth, axis=1).max()
    reverse = np.linalg.norm(found[::-1] - truth, axis=1).max()
    return found if direct <= reverse else found[::-1]


def test_opencv_finds_the_corners_where_the_truth_projects(vlp16_scene):
    errors, refined = [], []
    for cap in vlp16_scene.captures:
        gray = cv2.cvtColor(cap.image, cv2.COLOR_BGR2GRAY)
        ok, corners = cv2.findChessboardCornersSB(gray, vlp16_scene.board.inner_corners, SB_FLAGS)
        assert ok, f"{cap.name}: corners not found"
        corners = _match_order(corners.reshape(-1, 2), cap.corners_px)
        errors.append(np.linalg.norm(corners - cap.corners_px, axis=1))
        sub = cv2.cornerSubPix(
            gray,
            corners.astype(np.float32).reshape(-1, 1, 2),
            (5, 5),
            (-1, -1),
            (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-4),
        ).reshape(-1, 2)
        refined.append(np.linalg.norm(sub - cap.corners_px, axis=1))
    errors, refined = np.array(errors), np.array(refined)
    assert np.median(errors) < 0.15 and np.median(errors, axis=1).max() < 0.3
    assert errors.max() < 1.0
    assert refined.max() < 0.5 and np.median(refined) < 0.1


def test_fisheye_image_has_the_acfr_size_and_detectable_corners():
    scene = simulate_scene(SimSettings(camera="fisheye", n_poses=2, seed=8))
    assert scene.camera.is_fisheye and (scene.camera.width, scene.camera.height) == (1920, 1208)
    for cap in scene.captures:
        assert cap.image.shape == (1208, 1920, 3) and cap.image.dtype == np.uint8
        gray = cv2.cvtColor(cap.image, cv2.COLOR_BGR2GRAY)
        ok, corners = cv2.findChessboardCornersSB(gray, scene.board.inner_corners, SB_FLAGS)
        assert ok
        corners = _match_order(corners.reshape(-1, 2), cap.corners_px)
        assert np.median(np.linalg.norm(corners - cap.corners_px, axis=1)) < 0.3


# ---------------------------------------------------------------- recovering the truth


def _fit_plane(points: np.ndarray) -> tuple[np.ndarray, float]:
    centroid = points.mean(axis=0)
    normal = np.linalg.svd(points - centroid)[2][2]
    if normal @ centroid > 0:  # towards the sensor origin
        normal = -normal
    return normal, float(normal @ centroid)


def test_planes_from_both_sensors_recover_the_true_extrinsic(vlp16_scene):
    """Camera: SB corners + PnP; LiDAR: plane fit of the true board points; then rotation from
    the normals (Kabsch) and translation from the plane offsets (least squares)."""
    camera, board = vlp16_scene.camera, vlp16_scene.board
    n_cam, d_cam, n_lidar, d_lidar = [], [], [], []
    for cap in vlp16_scene.captures:
        gray = cv2.cvtColor(cap.image, cv2.COLOR_BGR2GRAY)
        ok, corners = cv2.findChessboardCornersSB(gray, board.inner_corners, SB_FLAGS)
        corners = _match_order(corners.reshape(-1, 2), cap.corners_px)
        ok, rvec, tvec = cv2.solvePnP(board.inner_corner_points(), corners, camera.K, camera.D)
        R = cv2.Rodrigues(rvec)[0]
        assert rotation_angle_deg(R, cap.T_cam_board[:3, :3]) < 1.0
        assert np.linalg.norm(tvec.ravel() - cap.T_cam_board[:3, 3]) < 0.03
        normal = -R[:, 2]  # towards the camera
        n_cam.append(normal)
        d_cam.append(float(normal @ tvec.ravel()))
        n, d = _fit_plane(cap.cloud.xyz[cap.board_indices])
        n_lidar.append(n)
        d_lidar.append(d)
    n_cam, n_lidar = np.array(n_cam), np.array(n_lidar)
    u, _, vt = np.linalg.svd(n_lidar.T @ n_cam)
    R_cam_lidar = vt.T @ np.diag([1, 1, np.linalg.det(vt.T @ u.T)]) @ u.T
    # n_cam . (R p_l + t) = d_cam  with  n_lidar . p_l = d_lidar  =>  n_cam . t = d_cam - d_lidar
    t = np.linalg.lstsq(n_cam, np.array(d_cam) - np.array(d_lidar), rcond=None)[0]
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R_cam_lidar, t
    dt, dr = transform_difference(T, vlp16_scene.T_cam_lidar)
    assert dr < 1.0 and dt < 0.05, (dt, dr)


# ---------------------------------------------------------------- files and CLI


def test_capture_folder_round_trip(tmp_path):
    settings = SimSettings(lidar="os1-64", camera="pinhole", n_poses=2, seed=4)
    result = simulate_captures(settings, tmp_path / "sim", progress=False)
    out = result.out_dir
    camera = CameraModel.from_file(out / "camera.yaml")
    board = Board.from_file(out / "board.yaml")
    assert board == settings.board
    truth = read_ground_truth(out)
    np.testing.assert_allclose(truth["T_cam_lidar"], result.T_cam_lidar, atol=1e-12)
    assert truth["lidar"]["name"] == "os1-64" and truth["seed"] == 4
    assert truth["range_noise_m"] == 0.03
    scene = simulate_scene(settings)  # the files hold what the in-memory run gives
    np.testing.assert_allclose(camera.K, scene.camera.K)
    np.testing.assert_allclose(camera.D, scene.camera.D)
    for pose, cap in zip(truth["poses"], scene.captures):
        assert pose["name"] == cap.name
        cloud = read_cloud(out / pose["cloud"])
        assert set(cloud.fields) == {"intensity", "ring", "time"}
        np.testing.assert_allclose(cloud.xyz, cap.cloud.xyz, atol=1e-5)  # float32 on disk
        np.testing.assert_array_equal(cloud.fields["ring"], cap.cloud.fields["ring"])
        np.testing.assert_array_equal(pose["board_indices"], cap.board_indices)
        np.testing.assert_allclose(pose["T_cam_board"], cap.T_cam_board, atol=1e-12)
        np.testing.assert_allclose(
            pose["T_lidar_board"], invert_transform(truth["T_cam_lidar"]) @ pose["T_cam_board"]
        )
        normal, centre = np.asarray(pose["board_normal_lidar"]), pose["board_center_lidar"]
        assert normal @ np.asarray(centre) < 0  # points towards the LiDAR
        board_pts = cap.cloud.xyz[cap.board_indices]
        assert np.abs((board_pts - centre) @ normal).max() < 5 * 0.03
        corners_cam = np.asarray(pose["board_corners_cam"])
        np.testing.assert_allclose(corners_cam.mean(axis=0), pose["board_center_cam"], atol=1e-9)
        image = cv2.imread(str(out / pose["image"]), cv2.IMREAD_GRAYSCALE)
        camera.check_image(image)
        np.testing.assert_array_equal(image, cap.image[:, :, 0])
    assert (out / "simulation.yaml").is_file()
    with pytest.raises(ConfigError, match="already holds captures"):
        simulate_captures(settings, out, progress=False)
    again = simulate_captures(
        SimSettings(n_poses=1, seed=4, render_images=False), out, overwrite=True, progress=False
    )
    assert len(again.poses) == 1 and not (out / "clouds" / "pose2.pcd").exists()
    assert not list((out / "images").glob("*.png"))


def test_cli_simulate_smoke(tmp_path, capsys):
    from lidarcam.cli import main

    out = tmp_path / "cli"
    code = main(
        ["-q", "simulate", "--lidar", "rs16", "--poses", "2", "--noise", "0.01"]
        + ["--seed", "1", "--no-images", "--out", str(out)]
    )
    assert code == 0
    assert "2 captures (rs16" in capsys.readouterr().out
    truth = read_ground_truth(out)
    assert truth["range_noise_m"] == 0.01 and len(truth["poses"]) == 2
    assert main(["-q", "simulate", "--noise", "3", "--out", str(tmp_path / "bad")]) == 2
    assert "standard deviation in metres" in capsys.readouterr().err
    # A given extrinsic is used as the truth.
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R_CAM_LIDAR_AXES, [0.05, -0.2, 0.0]
    write_yaml(tmp_path / "extrinsics.yaml", {"T_cam_lidar": T})
    given = tmp_path / "given"
    argv = ["-q", "simulate", "--extrinsics", str(tmp_path / "extrinsics.yaml"), "--no-images"]
    assert main(argv + ["--poses", "1", "--out", str(given)]) == 0
    np.testing.assert_allclose(read_ground_truth(given)["T_cam_lidar"], T)
    # The dumped settings repeat the run exactly.
    again = tmp_path / "again"
    assert (
        main(["-q", "simulate", "--settings", str(out / "simulation.yaml"), "--out", str(again)])
        == 0
    )
    for name in ("pose1", "pose2"):
        a = read_cloud(out / "clouds" / f"{name}.pcd")
        b = read_cloud(again / "clouds" / f"{name}.pcd")
        np.testing.assert_array_equal(a.xyz, b.xyz)
    (tmp_path / "bad.yaml").write_text("settings: {lidar: vlp16, beams: 3}\n")
    assert (
        main(
            [
                "-q",
                "simulate",
                "--settings",
                str(tmp_path / "bad.yaml"),
                "--out",
                str(tmp_path / "x"),
            ]
        )
        == 2
    )
    assert "unknown simulation settings ['beams']" in capsys.readouterr().err


def test_board_features_in_a_sensor_frame():
    board = SimSettings().board
    T = make_transform(np.eye(3), [0.0, 0.0, 3.0])  # board 3 m ahead, facing the sensor
    f = board_features(board, T, "cam")
    np.testing.assert_allclose(f["board_center_cam"], board.board_center + [0.0, 0.0, 3.0])
    np.testing.assert_allclose(f["board_normal_cam"], [0.0, 0.0, -1.0])  # towards the sensor
    assert f["board_corners_cam"].shape == (4, 3)
    np.testing.assert_allclose(f["board_corners_cam"].mean(axis=0), f["board_center_cam"])


def test_holds_simulation_and_malformed_ground_truth(tmp_path):
    assert not holds_simulation(tmp_path)
    (tmp_path / "images").mkdir()
    assert holds_simulation(tmp_path)
    with pytest.raises(DataError, match="ground_truth.yaml"):
        read_ground_truth(tmp_path)
    write_yaml(tmp_path / "ground_truth.yaml", {"poses": []})
    with pytest.raises(DataError, match="expected a mapping with T_cam_lidar and poses"):
        read_ground_truth(tmp_path)
    write_yaml(tmp_path / "ground_truth.yaml", {"T_cam_lidar": [1, 2], "poses": []})
    with pytest.raises(DataError, match="malformed ground truth"):
        read_ground_truth(tmp_path)
