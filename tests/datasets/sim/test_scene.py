"""The simulated scene: the plate's extrinsic, the room, boards on stands, board poses."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.datasets.sim.lidar_models import get_lidar_model
from lidarcam.datasets.sim.raycast import BOARD, BOX, STAND, WALL
from lidarcam.datasets.sim.render import default_camera
from lidarcam.datasets.sim.scene import (
    R_CAM_LIDAR_AXES,
    board_planes,
    build_static_scene,
    count_board_rings,
    nominal_extrinsic,
    sample_board_poses,
)
from lidarcam.datasets.sim.settings import SimSettings
from lidarcam.datasets.sim.simulator import Simulation, simulate_scene
from lidarcam.errors import ConfigError
from lidarcam.geometry import check_transform, make_transform, rotation_angle_deg


def test_default_extrinsic_is_a_realistic_plate():
    for seed in range(5):
        sim = Simulation.prepare(SimSettings(n_poses=1, seed=seed, render_images=False))
        T = check_transform(sim.T_cam_lidar)
        assert 0.10 <= np.linalg.norm(T[:3, 3]) <= 0.30
        assert 1.0 < rotation_angle_deg(T[:3, :3], R_CAM_LIDAR_AXES) < 8.0


def test_an_explicit_extrinsic_is_used_as_given():
    T = make_transform(R_CAM_LIDAR_AXES, [0.05, -0.2, 0.0])
    settings = SimSettings(T_cam_lidar=tuple(tuple(row) for row in T))
    np.testing.assert_array_equal(nominal_extrinsic(settings), T)


def test_room_walls_and_boxes_stay_out_of_the_front_sector():
    settings = SimSettings(seed=11, n_boxes=6)
    scene = build_static_scene(settings)
    materials = scene.planes.material
    assert (materials == WALL).sum() == 4 and (materials == BOX).sum() == 6 * 5
    box_centres = scene.planes.centre[materials == BOX]
    azimuth = np.degrees(np.arctan2(box_centres[:, 1], box_centres[:, 0]))
    assert np.abs(azimuth).min() > 50.0  # boxes never hide the board in front
    np.testing.assert_allclose(scene.ground.normal, [0.0, 0.0, 1.0])
    assert scene.ground.offset == -settings.lidar_height_m
    again = build_static_scene(settings)
    np.testing.assert_array_equal(again.planes.centre, scene.planes.centre)


def test_board_on_a_stand_down_to_the_ground():
    board = SimSettings().board
    T = make_transform(R_CAM_LIDAR_AXES.T, [4.0, 0.0, 0.0])  # board facing the LiDAR
    planes = board_planes(board, T, 1.3, stand=True)
    assert planes.material.tolist() == [BOARD, STAND]
    np.testing.assert_allclose(planes.half_size[0], np.asarray(board.board_size_m) / 2)
    stand_bottom = planes.centre[1, 2] - planes.half_size[1, 1]
    assert stand_bottom == pytest.approx(-1.3)
    assert planes.centre[1, 0] > planes.centre[0, 0]  # behind the board
    assert len(board_planes(board, T, 1.3, stand=False)) == 1


def test_vlp16_sees_at_least_four_rings_on_every_board(vlp16_scene):
    model = get_lidar_model("vlp16")
    for cap in vlp16_scene.captures:
        assert cap.n_board_rings >= 4
        assert count_board_rings(model, vlp16_scene.board, cap.T_lidar_board) >= 4
        rings = cap.cloud.fields["ring"][cap.board_indices]
        assert rings.dtype == np.uint16
        xyz = cap.cloud.xyz[cap.board_indices]
        elevation = np.degrees(np.arctan2(xyz[:, 2], np.hypot(xyz[:, 0], xyz[:, 1])))
        np.testing.assert_allclose(elevation, np.asarray(model.elevations_deg)[rings], atol=0.5)


def test_common_pose_fov_gives_the_same_poses_for_every_model():
    poses = {}
    for name in ("vlp16", "hdl32", "hdl64", "os1-64"):
        settings = SimSettings(lidar=name, n_poses=4, seed=3, pose_fov="common")
        poses[name] = Simulation.prepare(settings).poses_T_cam_board
    for name in poses:
        for a, b in zip(poses["vlp16"], poses[name]):
            np.testing.assert_array_equal(a, b)
    scene = simulate_scene(
        SimSettings(lidar="hdl64", n_poses=4, seed=3, pose_fov="common", render_images=False)
    )
    assert min(c.n_board_rings for c in scene.captures) >= 10  # 64 beams, all on the board


def test_board_normals_are_diverse(vlp16_scene):
    normals = np.array([c.T_cam_board[:3, 2] for c in vlp16_scene.captures])
    angles = np.degrees(np.arccos(np.clip(normals @ normals.T, -1, 1)))
    assert angles[np.triu_indices(len(normals), 1)].min() >= 4.0 - 1e-9
    distances = [np.linalg.norm(c.T_cam_board[:3, 3]) for c in vlp16_scene.captures]
    assert 2.0 <= min(distances) and max(distances) <= 6.0


def test_ground_truth_board_frame_is_canonical(vlp16_scene):
    """x towards the image right, y down, z away from the camera (as image_board picks)."""
    for cap in vlp16_scene.captures:
        R, t = cap.T_cam_board[:3, :3], cap.T_cam_board[:3, 3]
        assert R[:, 2] @ t > 0 and R[0, 0] + R[1, 1] > 0
        assert cap.corners_px[4, 0] > cap.corners_px[0, 0]  # +x to the right
        assert cap.corners_px[30, 1] > cap.corners_px[0, 1]  # +y down


def test_impossible_pose_constraints_raise():
    settings = SimSettings(n_poses=1, max_view_angle_deg=0.0)  # never exactly face-on
    camera = default_camera("pinhole")
    with pytest.raises(ConfigError, match="could only place 0 of 1 board poses"):
        sample_board_poses(settings, camera, nominal_extrinsic(settings))
