"""Pre-processing: ultralytics' letterbox, plain resize, channel order and normalisation,
image checks, and the map back to image pixels."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.detectors.preprocess import (
    NANODET,
    ULTRALYTICS,
    YOLO_FASTEST,
    ImageMap,
    PreprocessSpec,
    check_image,
    letterbox_geometry,
    preprocess,
)
from lidarcam.errors import ConfigError, DataError


def test_letterbox_geometry_matches_ultralytics():
    assert letterbox_geometry((375, 1242), (640, 640)) == (193, 640, 223, 0)
    assert letterbox_geometry((320, 640), (320, 320)) == (160, 320, 80, 0)
    m = ImageMap(0.5, 0.5, 0, 80, origin_x=100)
    np.testing.assert_allclose(m.boxes_to_image([[10, 90, 20, 100]]), [[120, 20, 140, 40]])


def test_letterbox_tensor_pads_and_maps_back():
    image = np.zeros((100, 200, 3), np.uint8)
    image[..., 2] = 255  # red in BGR
    tensor, image_map = preprocess(image, (64, 64), ULTRALYTICS)
    assert tensor.shape == (3, 64, 64) and tensor.dtype == np.float32
    assert tensor[0, 32, 32] == 1.0 and tensor[2, 32, 32] == 0.0  # RGB planes, / 255
    assert tensor[0, 0, 0] == pytest.approx(114 / 255)  # the pad row above the image
    corners = image_map.boxes_to_image([[0, 16, 64, 48]])
    np.testing.assert_allclose(corners, [[0, 0, 200, 100]])


def test_stretch_bgr_and_mean_std():
    image = np.full((30, 40, 3), (10, 20, 30), np.uint8)
    tensor, image_map = preprocess(image, (60, 80), YOLO_FASTEST, origin_xy=(100.0, 5.0))
    assert tensor[:, 0, 0].tolist() == pytest.approx([10 / 255, 20 / 255, 30 / 255])  # BGR
    assert image_map == ImageMap(2.0, 2.0, 0.0, 0.0, 100.0, 5.0)
    tensor, _ = preprocess(image, (30, 40), NANODET)
    expected = [(10 - 103.53) / 57.375, (20 - 116.28) / 57.12, (30 - 123.675) / 58.395]
    assert tensor[:, 0, 0].tolist() == pytest.approx(expected, rel=1e-5)


def test_spec_validation():
    with pytest.raises(ConfigError, match="preprocess resize 'crop'"):
        PreprocessSpec(resize="crop")
    with pytest.raises(ConfigError, match="preprocess channels 'gray'"):
        PreprocessSpec(channels="gray")
    with pytest.raises(ConfigError, match="preprocess mean/std"):
        PreprocessSpec(std=(255.0, 0.0, 255.0))


@pytest.mark.parametrize(
    ("image", "message"),
    [
        ([[1, 2]], "expected a numpy BGR image, got list"),
        (np.zeros((0, 4, 3), np.uint8), "empty image"),
        (np.zeros((4, 4), np.uint8), "grayscale image"),
        (np.zeros((4, 4, 4), np.uint8), "expected a 3-channel BGR image"),
        (np.zeros((4, 4, 3), np.float32), "dtype float32; expected uint8"),
    ],
)
def test_check_image(image, message):
    with pytest.raises(DataError, match=f"cam.png: .*{message}"):
        check_image(image, "cam.png")
    assert check_image(np.zeros((4, 4, 3), np.uint8)).shape == (4, 4, 3)
