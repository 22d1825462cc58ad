"""Shared camera-range parts: class sizes, the result record, cam2_rect in cam0_rect, the
face-to-centre distance, box and image checks."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.errors import DataError
from lidarcam.fusion.camera_range.common import (
    DEFAULT_CLASS_SIZES,
    CameraRangeEstimate,
    ClassSize,
    cam2_rect,
    check_boxes,
    check_image,
    class_size,
    face_to_centre_m,
    no_estimate,
)


def test_class_size_by_kitti_or_coco_name():
    car = class_size("Car", DEFAULT_CLASS_SIZES)
    assert car is class_size("car", DEFAULT_CLASS_SIZES)
    assert 1.3 < car.height_m < 1.8 and car.length_m > car.width_m
    assert class_size("Person sitting", DEFAULT_CLASS_SIZES) == class_size(
        "person_sitting", DEFAULT_CLASS_SIZES
    )
    assert class_size("giraffe", DEFAULT_CLASS_SIZES) is None
    own = (("robot", ClassSize(0.5, 0.4, 0.6)),)
    assert class_size("Robot", own).height_m == 0.5 and class_size("car", own) is None


def test_estimate_to_dict_is_plain():
    est = CameraRangeEstimate(10.5, np.array([1.0, 1.5, 12.0]), "auto", 0, True, 11.0, 0.4)
    d = est.to_dict()
    assert d == {
        "distance_m": 10.5,
        "center_m": [1.0, 1.5, 12.0],
        "method": "auto",
        "n_pixels": 0,
        "reliable": True,
        "depth_m": 11.0,
        "sd_m": 0.4,
        "note": "",
    }
    assert type(d["center_m"][0]) is float
    none = no_estimate("stereo", "no right image", 3).to_dict()
    assert none["distance_m"] is None and none["center_m"] is None
    assert none["reliable"] is False and none["n_pixels"] == 3 and none["note"] == "no right image"


def test_cam2_rect_maps_pixels_and_points_into_cam0(make_calib):
    calib = make_calib(400.0, 160.0, 80.0, t2_x=0.06)
    cam = cam2_rect(calib, 320, 160)
    assert cam.f == 400.0 and (cam.width, cam.height) == (320, 160)
    xn, yn = cam.normalised(np.array([160.0, 560.0]), np.array([80.0, 480.0]))
    np.testing.assert_allclose(xn, [0.0, 1.0])
    np.testing.assert_allclose(yn, [0.0, 1.0])
    # P2 = K [I | (0.06, 0, 0)]: the cam0_rect origin is at x = +0.06 in cam2_rect, so the
    # cam2_rect origin is at x = -0.06 in cam0_rect
    np.testing.assert_allclose(cam.t_cam0_in_cam2, [0.06, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(cam.to_cam0(np.zeros((1, 3))), [[-0.06, 0.0, 0.0]], atol=1e-12)


class RotatedCam2:
    """A calibration whose cam2 is rotated against cam0_rect (not a rectified rig)."""

    source = "rot.txt"

    def __init__(self, calib):
        self.calib = calib

    def camera(self, index, width, height):
        camera, T = self.calib.camera(index, width, height)
        T = T.copy()
        T[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
        return camera, T


def test_cam2_rect_needs_a_rectified_p2(make_calib):
    rotated = RotatedCam2(make_calib(400.0, 160.0, 80.0))
    with pytest.raises(DataError, match="rot.txt: cam2 is not a translation"):
        cam2_rect(rotated, 320, 160)


def test_face_to_centre_follows_the_viewing_direction():
    size = ClassSize(1.5, 2.0, 4.0)
    assert face_to_centre_m(size, 0.0, 10.0, "road") == pytest.approx(2.0)  # half the length
    assert face_to_centre_m(size, 10.0, 0.0, "road") == pytest.approx(1.0)  # half the width
    diagonal = 2.0 * np.cos(np.pi / 4) + 1.0 * np.sin(np.pi / 4)
    assert face_to_centre_m(size, 5.0, 5.0, "road") == pytest.approx(diagonal)
    assert face_to_centre_m(size, 3.0, 7.0, "uniform") == pytest.approx(6.0 / np.pi)


def test_check_boxes_accepts_lists_and_empty():
    boxes, labels = check_boxes([[1, 2, 3, 4]], ["Car"])
    assert boxes.dtype == np.float64 and boxes.shape == (1, 4) and labels == ["Car"]
    boxes, labels = check_boxes([], [])
    assert boxes.shape == (0, 4) and labels == []


@pytest.mark.parametrize(
    "boxes, labels, match",
    [
        ([[1, 2, 3]], ["Car"], r"cam.txt: boxes_xyxy must have shape \(N, 4\), got \(1, 3\)"),
        ([[1, 2, np.inf, 4]], ["Car"], "non-finite"),
        ([[1, 2, 3, 4], [3, 2, 3, 4]], ["Car", "Van"], r"box 1 .* is empty"),
        ([[1, 2, 3, 4]], [], "1 boxes but 0 labels"),
    ],
)
def test_check_boxes_rejects(boxes, labels, match):
    with pytest.raises(DataError, match=match):
        check_boxes(boxes, labels, "cam.txt")


def test_check_image():
    grey = np.zeros((4, 5), np.uint8)
    assert check_image(grey, "left") is not None
    assert check_image(np.zeros((4, 5, 3), np.uint8), "left").shape == (4, 5, 3)
    with pytest.raises(DataError, match=r"left: expected an \(H, W\) or \(H, W, 3\) image"):
        check_image(np.zeros((4, 5, 2), np.uint8), "left")
    with pytest.raises(DataError, match="right: expected uint8 pixels, got float32"):
        check_image(np.zeros((4, 5), np.float32), "right")
