"""Fixtures of the camera-range tests: KITTI-like rectified calibrations, a synthetic stereo
pair with known disparities, boxes of cars standing on a level road."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from lidarcam.datasets.kitti import KittiCalib, KittiLabel
from lidarcam.fusion.camera_range import (
    DEFAULT_CLASS_SIZES,
    StereoSettings,
    class_size,
    stereo_disparity,
)

# velo (x fwd, y left, z up) -> camera (x right, y down, z fwd), no offset: a level rig
R_CAM_VELO = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])

# KITTI object image size and P2 intrinsics (pixels)
KITTI_W, KITTI_H, KITTI_F, KITTI_CX, KITTI_CY = 1242, 375, 721.5377, 609.5593, 172.854


def _make_calib(f, cx, cy, baseline_m=0.5, t2_x=0.06, pitch_deg=0.0) -> KittiCalib:
    """A rectified KITTI-like calibration: cam2 at +t2_x of cam0_rect, cam3 a baseline left;
    the camera pitched down by ``pitch_deg`` against the level LiDAR."""
    K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])

    def P(tx):
        return np.hstack([K, (K @ np.array([tx, 0.0, 0.0]))[:, None]])

    a = np.radians(pitch_deg)  # camera pitched down by a: the road normal tilts towards +z
    R_pitch = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    T = np.eye(4)
    T[:3, :3] = R_pitch @ R_CAM_VELO
    return KittiCalib(
        {0: P(0.0), 1: P(-baseline_m), 2: P(t2_x), 3: P(t2_x - baseline_m)},
        np.eye(3),
        T,
        np.eye(4),
        "synthetic",
    )


def _project_label(calib, label: KittiLabel) -> tuple[float, float, float, float]:
    """The image_2 box (x1, y1, x2, y2 pixels) of a label's 3-D box."""
    corners = label.corners_m()
    h = np.hstack([corners, np.ones((8, 1))]) @ calib.P[2].T
    uv = h[:, :2] / h[:, 2:3]
    return (uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max())


def _car_on_ground(x, z, height_m=1.65, ry=-np.pi / 2) -> KittiLabel:
    """A car of the class's typical size standing on the road at (x, z), cam0_rect."""
    size = class_size("Car", DEFAULT_CLASS_SIZES)
    return KittiLabel(
        "Car",
        0.0,
        0,
        0.0,
        (0, 0, 0, 0),
        (size.height_m, size.width_m, size.length_m),
        (x, height_m, z),
        ry,
    )


@pytest.fixture
def make_calib():
    return _make_calib


@pytest.fixture
def project_label():
    return _project_label


@pytest.fixture
def car_on_ground():
    return _car_on_ground


@pytest.fixture
def level_rig():
    """A level KITTI-sized rig: ``calib`` and the image ``width``, ``height``, ``f``,
    ``cx``, ``cy`` (pixels)."""
    return SimpleNamespace(
        calib=_make_calib(KITTI_F, KITTI_CX, KITTI_CY),
        width=KITTI_W,
        height=KITTI_H,
        f=KITTI_F,
        cx=KITTI_CX,
        cy=KITTI_CY,
    )


def _texture(rng, height, width):
    noise = rng.random((height, width)).astype(np.float32)
    noise = cv2.GaussianBlur(noise, (0, 0), 1.2)
    noise = (noise - noise.min()) / (noise.max() - noise.min())
    return cv2.cvtColor((noise * 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)


@pytest.fixture(scope="session")
def stereo_scene():
    """A 320 x 160 rectified pair (f = 400 px, baseline 0.5 m): a background plane at
    disparity 10 px (20 m) and a fronto-parallel patch ``box`` at 25 px (8 m)."""
    width, height, f, d_bg, d_fg = 320, 160, 400.0, 10, 25
    box = (140, 50, 220, 120)  # x1 y1 x2 y2 in the left image
    rng = np.random.default_rng(7)
    bg = _texture(rng, height, width + d_bg)
    fg = _texture(rng, height, width)
    left = bg[:, :width].copy()
    right = bg[:, d_bg : d_bg + width].copy()  # right(u - d) = left(u)
    x1, y1, x2, y2 = box
    left[y1:y2, x1:x2] = fg[y1:y2, x1:x2]
    right[y1:y2, x1 - d_fg : x2 - d_fg] = fg[y1:y2, x1:x2]
    calib = _make_calib(f, width / 2, height / 2)
    settings = StereoSettings(num_disparities=48, block_size=5)
    return SimpleNamespace(
        left=left,
        right=right,
        calib=calib,
        settings=settings,
        disparity=stereo_disparity(left, right, settings),
        box=box,
        width=width,
        height=height,
        f=f,
        d_bg=d_bg,
        d_fg=d_fg,
    )
