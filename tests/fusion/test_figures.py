"""The fusion overlay: the image darkened, the points, the boxes and their distances."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import SAMPLES

from lidarcam.datasets.kitti import KittiObject
from lidarcam.fusion import fuse_kitti_frame, fusion_overlay, label_boxes
from lidarcam.io import read_image, write_image


@pytest.fixture(scope="module")
def fused():
    """The bundled frame fused with one car's label box."""
    dataset = KittiObject(SAMPLES / "kitti")
    return fuse_kitti_frame(dataset, "000134", label_boxes(dataset.labels("000134"))[:1])


def test_overlay_is_the_darkened_image_with_drawings(fused, tmp_path):
    out = fusion_overlay(fused.image, fused.result)
    assert out.shape == fused.image.shape and out.dtype == np.uint8
    assert not np.array_equal(out, fused.image)
    # Away from every box and point the image is darkened to 60 %.
    assert out[5, 5].tolist() == (fused.image[5, 5] * 0.6).astype(np.uint8).tolist()
    # The box is drawn in the colour of a reliable estimate (green); its points large.
    (car,) = fused.result.objects
    assert car.reliable and car.n_points > 100
    x1, y1, x2, y2 = (int(round(v)) for v in car.box_xyxy)
    edge = out[y1 + 4 : y2 - 4, x2].reshape(-1, 3).tolist()
    assert edge.count([80, 220, 80]) > 0.8 * len(edge)
    path = write_image(tmp_path / "overlay.png", out)
    assert path.stat().st_size > 10000
    assert np.array_equal(read_image(path), out)
