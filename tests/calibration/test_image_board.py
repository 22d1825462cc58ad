"""Image-side board detection: pose recovery from rendered boards, canonical frame, rejections.

Boards are rendered here by ray casting every pixel through the camera model (pinhole or
fisheye) onto the board plane, 2x2 supersampled, so the tests do not depend on the simulator.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from board_images import ACFR_BOARD, board_pose, fisheye_camera, pinhole_camera, render_board
from conftest import shared_path

from lidarcam.board import Board
from lidarcam.calibration.features import CaptureRejected
from lidarcam.calibration.image_board import (
    ImageBoardSettings,
    _grid_permutations,
    _search,
    board_pose_from_corners,
    canonical_board_pose,
    detect_image_board,
    find_board_corners,
)
from lidarcam.camera import CameraModel
from lidarcam.errors import DataError
from lidarcam.geometry import (
    make_transform,
    rotation_angle_deg,
    rotation_from_rpy,
    transform_points,
)


def pose_errors(T_est: np.ndarray, T_true: np.ndarray) -> tuple[float, float]:
    """(rotation error deg, translation error m)."""
    return (
        rotation_angle_deg(T_est[:3, :3], T_true[:3, :3]),
        float(np.linalg.norm(T_est[:3, 3] - T_true[:3, 3])),
    )


# ---------------------------------------------------------------------- pose recovery
@pytest.mark.parametrize(
    ("camera_kind", "rpy_deg", "xyz_m"),
    [
        ("pinhole", (20.0, -25.0, 8.0), (0.1, -0.05, 1.8)),
        ("pinhole_distorted", (-15.0, 30.0, -12.0), (-0.2, 0.1, 1.7)),
        ("fisheye", (25.0, 20.0, 15.0), (-0.5, 0.15, 1.6)),
    ],
)
def test_recovers_known_pose(camera_kind, rpy_deg, xyz_m):
    camera = {
        "pinhole": pinhole_camera,
        "pinhole_distorted": lambda: pinhole_camera(True),
        "fisheye": fisheye_camera,
    }[camera_kind]()
    T_true = board_pose(rpy_deg, xyz_m)
    image = render_board(camera, T_true, ACFR_BOARD)
    found = detect_image_board(image, camera, ACFR_BOARD, source=camera_kind)
    rot_deg, trans_m = pose_errors(found.T_cam_board, T_true)
    assert rot_deg < 0.3, rot_deg
    assert trans_m < 0.003, trans_m
    assert found.reprojection_rms_px < 0.3
    # plane features follow from the pose
    assert found.normal_cam @ found.center_cam < 0  # normal points to the camera
    np.testing.assert_allclose(np.linalg.norm(found.normal_cam), 1.0, atol=1e-12)
    true_center = transform_points(T_true, ACFR_BOARD.board_center[None])[0]
    assert np.linalg.norm(found.center_cam - true_center) < 0.004
    true_corners = transform_points(T_true, ACFR_BOARD.outer_corner_points())
    assert np.abs(found.corners_cam - true_corners).max() < 0.006
    # corners_px[k] is the image of inner corner k
    uv, _ = camera.project(transform_points(T_true, ACFR_BOARD.inner_corner_points()))
    assert np.abs(found.corners_px - uv).max() < 0.5


def test_canonical_frame_resolves_180_degree_turn():
    """The 6x8-square pattern looks the same turned by 180 degrees: both poses give the
    canonical frame, whose x axis points right and y down in the image."""
    camera = pinhole_camera()
    T_upright = board_pose((10.0, -15.0, 5.0), (0.0, 0.0, 2.5))
    turn = make_transform(rotation_from_rpy(0.0, 0.0, np.pi), [0.0, 0.0, 0.0])
    T_turned = T_upright @ turn  # same pattern, board turned about its normal
    for T_true in (T_upright, T_turned):
        found = detect_image_board(render_board(camera, T_true, ACFR_BOARD), camera, ACFR_BOARD)
        rot_deg, trans_m = pose_errors(found.T_cam_board, T_upright)
        assert rot_deg < 0.3 and trans_m < 0.005
        R = found.T_cam_board[:3, :3]
        assert R[0, 0] > 0.8 and R[1, 1] > 0.8
        assert R[:, 2] @ found.T_cam_board[:3, 3] > 0


RATIONAL = CameraModel(
    pinhole_camera().K, [-0.2, 0.08, 0.001, -0.001, 0.01, 0.05, 0.01, 0.002], "pinhole", 480, 360
)


@pytest.mark.parametrize("camera", [pinhole_camera(), RATIONAL, fisheye_camera()])
def test_canonical_pose_is_independent_of_corner_order(camera, rng):
    """Algebraic check, for plumb_bob, rational and fisheye models: exact corners in every
    symmetric re-ordering give the true pose with zero residual."""
    for _ in range(3):
        T_true = board_pose(rng.uniform(-35, 35, 3), (rng.uniform(-0.3, 0.3), 0.1, 2.5))
        uv, _ = camera.project(transform_points(T_true, ACFR_BOARD.inner_corner_points()))
        poses = []
        for _, perm in _grid_permutations(ACFR_BOARD):
            T, rms = board_pose_from_corners(uv[perm], camera, ACFR_BOARD)
            assert rms < 1e-6
            T_c, corners = canonical_board_pose(T, uv[perm], ACFR_BOARD)
            np.testing.assert_allclose(corners, uv, atol=1e-9)
            poses.append(T_c)
        for T_c in poses:
            np.testing.assert_allclose(T_c, T_true, atol=1e-7)


def test_square_grid_has_eight_symmetries():
    board = Board((4, 4), 0.05, (0.3, 0.3))
    perms = _grid_permutations(board)
    assert len(perms) == 8
    pts = board.inner_corner_points()
    for M, perm in perms:
        np.testing.assert_allclose(pts[perm], pts @ M.T, atol=1e-12)
        assert np.isclose(np.linalg.det(M), 1.0)


def test_transposed_search_returns_board_layout():
    camera = pinhole_camera()
    image = render_board(camera, board_pose((10.0, 10.0, 0.0)), ACFR_BOARD)
    gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    flags = ImageBoardSettings().sb_flags
    normal, _ = _search(gray, ACFR_BOARD, flags, transposed=False)
    transposed, method = _search(gray, ACFR_BOARD, flags, transposed=True)
    assert method == "transposed"
    errors = [np.abs(transposed[perm] - normal).max() for _, perm in _grid_permutations(ACFR_BOARD)]
    assert min(errors) < 0.05


# ---------------------------------------------------------------------- rejections
def test_rejects_image_without_board():
    camera = pinhole_camera()
    image = np.full((360, 480, 3), 120, np.uint8)
    with pytest.raises(CaptureRejected, match="not found"):
        detect_image_board(image, camera, ACFR_BOARD)


def test_rejects_partial_board():
    camera = pinhole_camera()
    image = render_board(camera, board_pose((0.0, 0.0, 0.0), (1.15, 0.0, 2.5)), ACFR_BOARD)
    with pytest.raises(CaptureRejected, match="partial"):
        detect_image_board(image, camera, ACFR_BOARD)


def test_rejects_blurry_board():
    camera = pinhole_camera()
    image = render_board(camera, board_pose((10.0, 10.0, 0.0), (0.0, 0.0, 2.0)), ACFR_BOARD)
    blurred = cv2.GaussianBlur(image, (0, 0), 2.5)
    sharp = find_board_corners(image, ACFR_BOARD)
    assert sharp.edge_width_px < ImageBoardSettings().max_edge_width_px
    with pytest.raises(CaptureRejected, match="too blurry"):
        detect_image_board(blurred, camera, ACFR_BOARD)


def test_rejects_large_pnp_residual():
    """A fisheye image solved with a pinhole model cannot fit the corners."""
    fisheye = fisheye_camera()
    image = render_board(fisheye, board_pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.8)), ACFR_BOARD)
    wrong = CameraModel(fisheye.K, np.zeros(5), "pinhole", fisheye.width, fisheye.height)
    with pytest.raises(CaptureRejected, match="large PnP residual"):
        detect_image_board(image, wrong, ACFR_BOARD)


def test_image_size_mismatch_is_a_data_error():
    camera = pinhole_camera()
    with pytest.raises(DataError, match="480x360"):
        detect_image_board(np.zeros((240, 320, 3), np.uint8), camera, ACFR_BOARD, source="x.png")


def test_not_an_image_is_a_data_error():
    with pytest.raises(DataError, match="expected"):
        find_board_corners(np.zeros((480, 640, 2), np.uint8), ACFR_BOARD)


# ---------------------------------------------------------------------- real data
def test_real_fisheye_capture_matches_original_tool():
    """pose2 of the ACFR captures: centre and normal as the original tool measured them."""
    folder = shared_path("data", "acfr_vlp16_checkerboard")
    from lidarcam.io import read_image

    camera = CameraModel.from_file(folder / "camera_info.yaml")
    found = detect_image_board(read_image(folder / "images" / "pose2.png"), camera, ACFR_BOARD)
    rows = np.loadtxt(folder / "poses.csv", delimiter=",").reshape(-1, 19, 3)
    ref = {int(r[18, 0]): r for r in rows}[2]
    assert found.reprojection_rms_px < 0.5
    assert np.linalg.norm(found.center_cam - ref[0] / 1000) < 0.006
    normal_ref = ref[1] / np.linalg.norm(ref[1])
    assert np.degrees(np.arccos(found.normal_cam @ normal_ref)) < 0.5
