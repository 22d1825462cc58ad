"""Camera models: projection and unprojection (pinhole, fisheye), the camera.yaml forms."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.camera import CameraModel
from lidarcam.errors import ConfigError, DataError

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
