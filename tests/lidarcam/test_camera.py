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


# ------------------------------------------------------------- issue 14: bad camera.yaml


def _camera_yaml(tmp_path, name, **changes):
    from lidarcam.io import write_yaml

    return write_yaml(tmp_path / name, {**FISHEYE, **changes})


@pytest.mark.parametrize("bad", [".nan", ".inf", "-.inf"])
def test_nonfinite_distortion_is_named(tmp_path, bad):
    path = tmp_path / "d.yaml"
    path.write_text(
        f"width: 640\nheight: 480\nK: [500, 0, 320, 0, 500, 240, 0, 0, 1]\nD: [{bad}]\n"
    )
    with pytest.raises(DataError, match=r"d\.yaml: D: .* is not a finite number"):
        CameraModel.from_file(path)


def test_huge_distortion_and_7_value_fisheye(tmp_path):
    with pytest.raises(DataError, match=r"big\.yaml: camera distortion D = .*beyond 10000"):
        CameraModel.from_file(_camera_yaml(tmp_path, "big.yaml", D=[1e30, 0, 0, 0]))
    seven = _camera_yaml(tmp_path, "seven.yaml", D=[-0.05, -0.07, 0.09, -0.05, 0.1, 0.2, 0.3])
    with pytest.raises(DataError, match=r"seven\.yaml: fisheye \(equidistant\) distortion has 4"):
        CameraModel.from_file(seven)
    padded = _camera_yaml(tmp_path, "pad.yaml", D=[-0.05, -0.07, 0.09, -0.05, 0.0])
    assert CameraModel.from_file(padded).D.tolist() == [-0.05, -0.07, 0.09, -0.05]


def test_k22_zero_and_fractional_width(tmp_path):
    K = list(FISHEYE["K"])
    K[8] = 0
    with pytest.raises(DataError, match=r"k22\.yaml: camera matrix K must be \[\[fx, s, cx\]"):
        CameraModel.from_file(_camera_yaml(tmp_path, "k22.yaml", K=K))
    with pytest.raises(DataError, match=r"w\.yaml: width: 1224\.7 is not an integer"):
        CameraModel.from_file(_camera_yaml(tmp_path, "w.yaml", width=1224.7))
    with pytest.raises(DataError, match=r"h\.yaml: height \(or image_height\) missing"):
        _missing_height(tmp_path)
    with pytest.raises(DataError, match=r"s\.yaml: K: expected numbers, found dict"):
        CameraModel.from_file(_camera_yaml(tmp_path, "s.yaml", K=[{"a": 1}] * 9))


def _missing_height(tmp_path):
    from lidarcam.io import write_yaml

    data = {k: v for k, v in FISHEYE.items() if k != "height"}
    CameraModel.from_file(write_yaml(tmp_path / "h.yaml", data))


def test_equidistant_written_for_fisheye_and_both_names_read(tmp_path):
    cam = CameraModel.from_dict(FISHEYE)
    assert cam.to_dict()["distortion_model"] == "equidistant"
    again = CameraModel.from_file(_camera_yaml(tmp_path, "eq.yaml", **cam.to_dict()))
    assert again.is_fisheye and np.allclose(again.D, cam.D)
    assert CameraModel.from_dict({**FISHEYE, "distortion_model": "fisheye"}).is_fisheye


def test_ros2_camera_info_echo_and_opencv_filestorage(tmp_path):
    echo = tmp_path / "echo.yaml"
    echo.write_text(
        "header:\n  stamp:\n    sec: 1\n    nanosec: 2\n  frame_id: camera\nheight: 480\n"
        "width: 640\ndistortion_model: plumb_bob\nd:\n- -0.1\n- 0.01\n- 0.0\n- 0.0\n- 0.0\n"
        "k:\n- 500.0\n- 0.0\n- 320.0\n- 0.0\n- 500.0\n- 240.0\n- 0.0\n- 0.0\n- 1.0\n"
        "r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]\nbinning_x: 0\n"
        "roi:\n  x_offset: 0\n  do_rectify: false\n---\n"
    )
    cam = CameraModel.from_file(echo)
    assert (cam.width, cam.height) == (640, 480) and cam.K[0, 2] == 320 and cam.D[0] == -0.1
    cv = tmp_path / "cv.yaml"
    cv.write_text(
        "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\ncamera_matrix: !!opencv-matrix\n"
        "   rows: 3\n   cols: 3\n   dt: d\n   data: [ 5.0e+02, 0., 3.2e+02, 0., 5.0e+02, "
        "2.4e+02, 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n"
        "   cols: 5\n   dt: d\n   data: [ -0.1, 0.01, 0., 0., 0. ]\n"
    )
    assert np.allclose(CameraModel.from_file(cv).K, cam.K)
    bad = tmp_path / "cvbad.yaml"
    bad.write_text("%YAML:1.0\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   data: [1, 2,\n")
    with pytest.raises(DataError, match=r"cvbad\.yaml: not valid YAML at line 5"):
        CameraModel.from_file(bad)


def test_matrix_header_fields_are_cross_checked(tmp_path):
    path = tmp_path / "rc.yaml"
    path.write_text(
        "image_width: 640\nimage_height: 480\ncamera_matrix:\n  rows: 3\n  cols: 3\n"
        "  data: [500, 0, 320, 0, 500, 240, 0, 0]\n"
    )
    with pytest.raises(DataError, match=r"rc\.yaml: camera_matrix: rows x cols = 3 x 3 but 8"):
        CameraModel.from_file(path)
    path.write_text(path.read_text().replace("0, 0]", "0, 0, 1]"))
    assert CameraModel.from_file(path).K[2, 2] == 1


def test_implausible_focal_length_principal_point_and_short_fisheye_d(tmp_path):
    K = list(FISHEYE["K"])
    K[0] = 1e30
    with pytest.raises(DataError, match=r"fx\.yaml: K: fx 1e\+30, fy 1177\.72 .* implausible"):
        CameraModel.from_file(_camera_yaml(tmp_path, "fx.yaml", K=K))
    K = list(FISHEYE["K"])
    K[5] = 1e5
    with pytest.raises(DataError, match=r"cy\.yaml: K: principal point \(962\.275, 100000\)"):
        CameraModel.from_file(_camera_yaml(tmp_path, "cy.yaml", K=K))
    with pytest.raises(DataError, match=r"d3\.yaml: fisheye \(equidistant\) distortion has 4"):
        CameraModel.from_file(_camera_yaml(tmp_path, "d3.yaml", D=[-0.05, -0.07, 0.09]))
