"""Transforms, rotations, camera models and projection."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.camera import CameraModel
from lidarcam.errors import ConfigError, DataError
from lidarcam.geometry import (
    check_transform,
    invert_transform,
    make_transform,
    quat_xyzw_from_rotation,
    rotation_from_quat_xyzw,
    rotation_from_rotvec,
    rotation_from_rpy,
    rpy_from_rotation,
    transform_points,
)
from lidarcam.projection import camera_from_projection_matrix, project_points

FISHEYE = {
    "width": 1920,
    "height": 1208,
    "distortion_model": "fisheye",
    "K": [1176.93, 0, 962.275, 0, 1177.72, 612.725, 0, 0, 1],
    "D": [-0.0540096, -0.0784275, 0.0959641, -0.0515253],
}
PINHOLE = {
    "width": 1280,
    "height": 960,
    "distortion_model": "plumb_bob",
    "K": [900, 0, 640, 0, 905, 480, 0, 0, 1],
    "D": [-0.25, 0.08, 0.001, -0.0005, -0.01],
}


def random_transform(rng) -> np.ndarray:
    return make_transform(rotation_from_rotvec(rng.normal(size=3)), rng.normal(size=3))


def test_transform_inverse_round_trip(rng):
    T = random_transform(rng)
    np.testing.assert_allclose(T @ invert_transform(T), np.eye(4), atol=1e-12)
    pts = rng.normal(size=(20, 3))
    back = transform_points(invert_transform(T), transform_points(T, pts))
    np.testing.assert_allclose(back, pts, atol=1e-12)


def test_rotation_conversions_round_trip(rng):
    R = rotation_from_rotvec(rng.normal(size=3) * 0.5)
    np.testing.assert_allclose(rotation_from_rpy(*rpy_from_rotation(R)), R, atol=1e-12)
    np.testing.assert_allclose(rotation_from_quat_xyzw(quat_xyzw_from_rotation(R)), R, atol=1e-12)
    # R = Rz(yaw) Ry(pitch) Rx(roll)
    roll, pitch, yaw = 0.1, -0.2, 0.3
    cz, sz, cy, sy, cx, sx = (
        np.cos(yaw),
        np.sin(yaw),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(roll),
        np.sin(roll),
    )
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    np.testing.assert_allclose(rotation_from_rpy(roll, pitch, yaw), Rz @ Ry @ Rx, atol=1e-12)


def test_check_transform_branches():
    with pytest.raises(DataError, match=r"expected a 4x4 transform, got shape \(3, 4\)"):
        check_transform(np.zeros((3, 4)))
    bad = np.eye(4)
    bad[3, 0] = 1
    with pytest.raises(DataError, match="last row must be"):
        check_transform(bad)
    scaled = np.eye(4) * 2
    scaled[3, 3] = 1
    with pytest.raises(DataError, match="not a rotation"):
        check_transform(scaled)
    nan = np.eye(4)
    nan[0, 3] = np.nan
    with pytest.raises(DataError, match="NaN/inf"):
        check_transform(nan)


@pytest.mark.parametrize("info", [FISHEYE, PINHOLE], ids=["fisheye", "pinhole"])
def test_project_unproject_round_trip(rng, info):
    cam = CameraModel.from_dict(info)
    pts = np.column_stack(
        [rng.uniform(-3, 3, 500), rng.uniform(-2, 2, 500), rng.uniform(2, 20, 500)]
    )
    uv, ok = cam.project(pts)
    ok &= cam.in_image(uv)
    assert ok.sum() > 300
    back = cam.unproject(uv[ok], pts[ok, 2])
    np.testing.assert_allclose(back, pts[ok], atol=1e-6)


def test_points_behind_or_outside_fov_are_not_projected():
    cam = CameraModel.from_dict(PINHOLE)
    uv, ok = cam.project(np.array([[0, 0, -5.0], [50.0, 0, 1.0], [0.1, 0.1, 5.0]]))
    assert ok.tolist() == [False, False, True]
    assert np.isnan(uv[0]).all()


def test_camera_files(tmp_path):
    import cv2
    import yaml

    (tmp_path / "ros.yaml").write_text(yaml.safe_dump(FISHEYE))
    cam = CameraModel.from_file(tmp_path / "ros.yaml")
    assert cam.model == "fisheye" and cam.width == 1920
    # ROS camera_info with nested data lists
    nested = {
        "image_width": 1280,
        "image_height": 960,
        "distortion_model": "plumb_bob",
        "camera_matrix": {"rows": 3, "cols": 3, "data": PINHOLE["K"]},
        "distortion_coefficients": {"rows": 1, "cols": 5, "data": PINHOLE["D"]},
    }
    (tmp_path / "nested.yaml").write_text(yaml.safe_dump(nested))
    assert CameraModel.from_file(tmp_path / "nested.yaml").D.size == 5
    fs = cv2.FileStorage(str(tmp_path / "cv.yaml"), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 1280)
    fs.write("image_height", 960)
    fs.write("camera_matrix", np.array(PINHOLE["K"], dtype=np.float64).reshape(3, 3))
    fs.write("distortion_coefficients", np.array(PINHOLE["D"], dtype=np.float64))
    fs.release()
    cam = CameraModel.from_file(tmp_path / "cv.yaml")
    np.testing.assert_allclose(cam.K.reshape(-1), PINHOLE["K"])
    (tmp_path / "noK.yaml").write_text("width: 10\nheight: 10\n")
    with pytest.raises(DataError, match=r"noK\.yaml: no camera matrix"):
        CameraModel.from_file(tmp_path / "noK.yaml")
    with pytest.raises(DataError, match="unknown distortion_model"):
        CameraModel.from_dict({**PINHOLE, "distortion_model": "kannala"}, "x.yaml")
    with pytest.raises(ConfigError, match="pinhole distortion needs"):
        CameraModel(np.eye(3), np.zeros(3), "pinhole", 10, 10)


def test_image_size_mismatch_is_named():
    cam = CameraModel.from_dict(PINHOLE)
    with pytest.raises(DataError, match=r"img\.png: image is 640x480 but the camera"):
        cam.check_image(np.zeros((480, 640, 3), np.uint8), "img.png")


def test_projection_indices_and_kitti_split(rng):
    P = np.array([[700.0, 0, 600, 45.0], [0, 700, 180, -0.3], [0, 0, 1, 0.005]])
    cam, T_cam_ref = camera_from_projection_matrix(P, 1242, 375)
    pts = np.column_stack(
        [rng.uniform(-20, 20, 2000), rng.uniform(-2, 2, 2000), rng.uniform(-10, 60, 2000)]
    )
    proj = project_points(pts, T_cam_ref, cam)
    h = np.hstack([pts, np.ones((len(pts), 1))]) @ P.T
    expected = h[:, :2] / h[:, 2:3]
    np.testing.assert_allclose(proj.uv, expected[proj.index], atol=1e-9)
    inside = (
        (h[:, 2] > 0.1)
        & (expected[:, 0] >= 0)
        & (expected[:, 0] < 1242)
        & (expected[:, 1] >= 0)
        & (expected[:, 1] < 375)
    )
    assert set(proj.index.tolist()) == set(np.flatnonzero(inside).tolist())
    with pytest.raises(DataError, match=r"points_lidar: expected an \(N, 3\) array"):
        project_points(np.zeros((5, 2)), T_cam_ref, cam)
