"""The starting extrinsic of a calibration (``initial_T_cam_lidar``, e.g. a recording's
/tf_static) and the LiDAR board-plane comparison of ``extract --mode calibration``."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic_features import BOARD, CAMERA, FIXED, T_TRUE, make_captures

from lidarcam.calibration.extrinsic import solve_extrinsic
from lidarcam.calibration.features import LidarBoard
from lidarcam.calibration.recordings_board import board_plane_change
from lidarcam.calibration.settings import CalibrationSettings
from lidarcam.errors import ConfigError
from lidarcam.geometry import make_transform, rotation_from_rpy, transform_difference


def test_the_solve_starts_from_the_given_extrinsic():
    caps = make_captures(6, seed=1)
    start = make_transform(rotation_from_rpy(0.03, -0.02, 0.04), [0.05, -0.03, 0.02]) @ T_TRUE
    res = solve_extrinsic(caps, CAMERA, BOARD, FIXED, T_init=start)
    np.testing.assert_allclose(res.T_initial, start)
    dt, dr = transform_difference(res.T_cam_lidar, T_TRUE)
    assert dt < 1e-6 and dr < 1e-5  # 6 cm / 3 deg off: the solve still finds the truth


def test_initial_extrinsic_setting_is_stored_and_dumped():
    s = CalibrationSettings(initial_T_cam_lidar=T_TRUE.tolist())
    assert isinstance(s.initial_T_cam_lidar, tuple)
    np.testing.assert_allclose(np.array(s.initial_T_cam_lidar), T_TRUE)
    assert s.to_dict()["initial_T_cam_lidar"] == T_TRUE.tolist()
    assert CalibrationSettings().to_dict()["initial_T_cam_lidar"] is None


@pytest.mark.parametrize(
    "value, match",
    [
        ("abc", "expected a 4x4 matrix of numbers"),
        (np.eye(3), "expected a finite 4x4 matrix"),
        (np.diag([2.0, 1, 1, 1]), "not a rigid transform"),
    ],
)
def test_initial_extrinsic_setting_is_checked(value, match):
    with pytest.raises(ConfigError, match=match):
        CalibrationSettings(initial_T_cam_lidar=value)


def _board(normal, centre) -> LidarBoard:
    z = np.zeros((0, 3))
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    return LidarBoard(z, n, np.asarray(centre, float), np.zeros((4, 3)), z, 8, 0.01)


def test_board_plane_change_angle_and_offset():
    a = _board([-1, 0, 0], [3.0, 0, 0])
    turned = np.radians(2.0)
    b = _board([-np.cos(turned), np.sin(turned), 0], [3.0, 0.0, 0])
    angle, offset = board_plane_change(a, b)
    assert angle == pytest.approx(2.0) and offset == pytest.approx(0.0, abs=1e-12)
    c = _board([1, 0, 0], [3.04, 0.3, 0])  # the normal flipped, 4 cm back, slid sideways
    angle, offset = board_plane_change(a, c)
    assert angle == pytest.approx(0.0, abs=1e-6) and offset == pytest.approx(0.04)


def test_board_check_tries_the_middle_sweep_and_says_when_the_board_is_missing():
    from lidarcam.calibration.lidar_settings import LidarBoardSettings
    from lidarcam.calibration.recordings_board import BoardCheck
    from lidarcam.clouds import PointCloud

    rng = np.random.default_rng(0)
    check = BoardCheck.for_sweeps([4, 5, 6, 7], board=BOARD, settings=LidarBoardSettings())
    assert check.sweeps == {4: "first", 6: "middle", 7: "last"}
    done = [check.add(i, PointCloud(rng.uniform(-20, 20, (300, 3)))) for i in (4, 5, 6, 7)]
    assert done == [False, False, False, True]
    reason, info = check.decide(1.0, 0.02)
    assert reason.startswith("board not found in the LiDAR (first sweep: ")
    assert "last sweep: " in reason and "middle sweep: " in reason  # the middle one tried
    assert info == {"lidar_board_sweeps": 0}
