"""Test helper: checkerboard images rendered by ray casting every pixel through a camera
model (pinhole or fisheye) onto the board plane, 2x2 supersampled, independent of the
simulator. Used by the image-board and intrinsics tests."""

from __future__ import annotations

import cv2
import numpy as np

from lidarcam.board import Board
from lidarcam.camera import CameraModel
from lidarcam.geometry import make_transform, rotation_from_rpy

ACFR_BOARD = Board((5, 7), 0.095, (0.610, 0.850), (0.002, 0.0))
ACFR_K = np.array([[1176.93, 0.0, 962.275], [0.0, 1177.72, 612.725], [0.0, 0.0, 1.0]])
ACFR_D = np.array([-0.0540096, -0.0784275, 0.0959641, -0.0515253])


def pinhole_camera(distorted: bool = False) -> CameraModel:
    K = np.array([[480.0, 0.0, 238.0], [0.0, 481.0, 182.0], [0.0, 0.0, 1.0]])
    D = np.array([-0.12, 0.05, 0.0008, -0.0005, 0.0]) if distorted else np.zeros(5)
    return CameraModel(K, D, "pinhole", 480, 360)


def fisheye_camera() -> CameraModel:
    """The ACFR camera at a third of its resolution (640x402)."""
    K = ACFR_K.copy()
    K[:2] /= 3.0
    K[:2, 2] = (ACFR_K[:2, 2] + 0.5) / 3.0 - 0.5
    return CameraModel(K, ACFR_D, "fisheye", 640, 402)


def board_pose(rpy_deg=(0.0, 0.0, 0.0), xyz_m=(0.0, 0.0, 2.5)) -> np.ndarray:
    """T_cam_board for a board facing the camera (board +z away from it), tilted by rpy."""
    R = rotation_from_rpy(*np.radians(rpy_deg))
    return make_transform(R, xyz_m)


_RAYS: dict[tuple, np.ndarray] = {}


def _subpixel_rays(camera: CameraModel, supersample: int) -> np.ndarray:
    """(S*S, H*W, 3) rays (z = 1) through the sub-pixel sample points, cached per camera."""
    key = (camera.model, camera.width, camera.height, *camera.K.ravel(), *camera.D, supersample)
    if key not in _RAYS:
        w, h = camera.width, camera.height
        offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
        u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        uv = np.concatenate(
            [
                np.stack([(u + du).ravel(), (v + dv).ravel()], axis=1)
                for du in offsets
                for dv in offsets
            ]
        )
        xy = camera.normalised_from_pixels(uv)
        rays = np.hstack([xy, np.ones((xy.shape[0], 1))])
        _RAYS[key] = rays.reshape(supersample**2, h * w, 3).astype(np.float32)
    return _RAYS[key]


def render_board(
    camera: CameraModel, T_cam_board: np.ndarray, board: Board, supersample: int = 2
) -> np.ndarray:
    """(H, W, 3) uint8 BGR image of the board (white backing, black squares) on grey."""
    rays = _subpixel_rays(camera, supersample)
    R, t = T_cam_board[:3, :3], T_cam_board[:3, 3]
    n = R[:, 2]
    nx, ny = board.inner_corners
    s = board.square_size_m
    bw, bh = board.board_size_m
    cx, cy = board.board_center[:2]
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = (n @ t) / (rays @ n.astype(np.float32))
    x = depth * (rays @ R[:, 0].astype(np.float32)) - t @ R[:, 0]
    y = depth * (rays @ R[:, 1].astype(np.float32)) - t @ R[:, 1]
    on_board = (depth > 0) & (np.abs(x - cx) <= bw / 2) & (np.abs(y - cy) <= bh / 2)
    qx = np.floor((x + (nx + 1) * s / 2) / s)
    qy = np.floor((y + (ny + 1) * s / 2) / s)
    in_pattern = (qx >= 0) & (qx <= nx) & (qy >= 0) & (qy <= ny)
    black = in_pattern & ((qx + qy) % 2 == 0)
    grey = np.where(on_board, np.where(black, 30.0, 220.0), 110.0).mean(axis=0)
    img = cv2.GaussianBlur(grey.reshape(camera.height, camera.width), (0, 0), 0.7)
    rng = np.random.default_rng(7)
    img = np.clip(img + rng.normal(0.0, 1.0, img.shape), 0, 255).astype(np.uint8)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
