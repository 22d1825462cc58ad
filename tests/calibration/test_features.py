"""The feature containers and the per-capture rejection."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from lidarcam.calibration.features import CaptureRejected, ImageBoard, LidarBoard
from lidarcam.errors import DataError, LidarcamError


def test_capture_rejected_is_a_data_error_with_its_reason():
    with pytest.raises(DataError, match="board not found") as info:
        raise CaptureRejected("board not found")
    assert isinstance(info.value, LidarcamError) and info.value.reason == "board not found"
    again = pickle.loads(pickle.dumps(info.value))  # crosses worker processes
    assert again.reason == "board not found"


def test_plane_offsets():
    T = np.eye(4)
    im = ImageBoard(np.zeros((35, 2)), T, np.array([0, 0, -1.0]), np.array([0, 0, 3.0]),
                    np.zeros((4, 3)), 0.1)  # fmt: skip
    assert im.plane_offset_m == -3.0 and np.isnan(im.sharpness)
    li = LidarBoard(np.zeros((0, 3)), np.array([-1.0, 0, 0]), np.array([2.0, 0, 0]),
                    np.zeros((4, 3)), np.zeros((0, 3)), 0, 0.0)  # fmt: skip
    assert li.plane_offset_m == -2.0 and li.indices.size == 0
