"""Camera rendering: pixel rays through the distortion, the board pattern, the static
background, edge-supersampled objects, vignetting, noise and blur, the default cameras."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.datasets.sim.raycast import BOARD, WALL, Ground, rectangle
from lidarcam.datasets.sim.render import (
    BOARD_BLACK,
    BOARD_WHITE,
    SKY_GREY,
    PixelRays,
    Texture,
    board_pattern_grey,
    default_camera,
    finish_image,
    is_black_square,
    projected_box,
    render_objects,
    render_static,
    vignetting_gain,
)
from lidarcam.datasets.sim.settings import ACFR_BOARD
from lidarcam.errors import ConfigError


@pytest.mark.parametrize("kind, tol_px", [("pinhole", 0.001), ("fisheye", 0.03)])
def test_pixel_rays_round_trip_through_the_distortion(kind, tol_px, rng):
    camera = default_camera(kind)
    rays = PixelRays(camera)
    uv = rng.uniform([0, 0], [camera.width - 1, camera.height - 1], (500, 2))
    x, y = rays.normalised(uv[:, 0], uv[:, 1])
    back, ok = camera.project(np.column_stack([x, y, np.ones_like(x)]))
    assert ok.all()
    assert np.abs(back - uv).max() < tol_px


def test_default_cameras():
    pinhole, fisheye = default_camera("pinhole"), default_camera("fisheye")
    assert (pinhole.width, pinhole.height) == (1280, 960) and not pinhole.is_fisheye
    assert (fisheye.width, fisheye.height) == (1920, 1208) and fisheye.is_fisheye
    with pytest.raises(ConfigError, match="unknown camera 'stereo'"):
        default_camera("stereo")


def test_board_pattern_corner_square_is_black_margin_white():
    board = ACFR_BOARD  # 5 x 7 inner corners: 6 x 8 squares of 95 mm
    s = board.square_size_m
    x0, y0 = -3 * s + s / 2, -4 * s + s / 2  # centre of the square at the pattern's -x, -y
    grey = board_pattern_grey(
        np.array([x0, x0 + s, x0 + s, 0.29]), np.array([y0, y0, y0 + s, 0.0]), board
    )
    assert grey.dtype == np.float32
    assert grey.tolist() == [BOARD_BLACK, BOARD_WHITE, BOARD_BLACK, BOARD_WHITE]  # 0.29: margin
    assert is_black_square(np.array([x0, x0 + s]), np.array([y0, y0]), board).tolist() == [
        True,
        False,
    ]


def test_texture_is_smooth_and_bounded(rng):
    texture = Texture.random(rng)
    points = rng.uniform(-5, 5, (1000, 3))
    values = texture(points)
    assert values.dtype == np.float32 and np.abs(values).max() < 2.5
    step = texture(points + 1e-3) - values
    assert np.abs(step).max() < 0.05


def test_static_background_sky_ground_and_wall(rng):
    camera = default_camera("pinhole")
    rays = PixelRays(camera, step=8)
    wall = rectangle([0.0, -1.0, 8.0], [1, 0, 0], [0, 1, 0], 2.0, 1.0, WALL)  # camera frame
    ground = Ground(np.array([0.0, -1.0, 0.0]), -1.5)  # y down: the ground 1.5 m below
    image = render_static(rays, np.eye(4), wall, ground, Texture.random(rng))
    assert image.shape == (camera.height, camera.width) and image.dtype == np.float32
    assert image[5, 5] == pytest.approx(SKY_GREY, abs=1.0)  # top corner: nothing hit
    assert abs(image[-5, camera.width // 2] - 95.0) < 40.0  # bottom: ground, textured
    assert 100.0 < image[int(camera.K[1, 2]) - 60, camera.width // 2] < 200.0  # the wall


def test_board_is_drawn_with_anti_aliased_edges():
    camera = default_camera("pinhole")
    rays = PixelRays(camera)
    board = ACFR_BOARD
    w, h = board.board_size_m
    planes = rectangle(
        board.board_center + [0.0, 0.0, 3.0], [1, 0, 0], [0, 1, 0], w / 2, h / 2, BOARD
    )
    outline = planes.centre[0] + np.array(
        [[sx * w / 2, sy * h / 2, 0.0] for sx in (-1, 1) for sy in (-1, 1)]
    )
    box = projected_box(camera, outline)
    u0, v0, u1, v1 = box
    assert 0 <= u0 < u1 <= camera.width and 0 <= v0 < v1 <= camera.height
    sharp, smooth = (np.full((camera.height, camera.width), 50.0, np.float32) for _ in range(2))
    render_objects(sharp, rays, planes, board, box, supersample=1)
    render_objects(smooth, rays, planes, board, box, supersample=3)
    levels = np.unique(sharp[v0:v1, u0:u1])
    assert len(levels) == 3 and 50.0 in levels  # background, white and black (shaded) only
    white, black = levels.max(), levels[levels != 50.0].min()
    assert white / black == pytest.approx(BOARD_WHITE / BOARD_BLACK, rel=1e-5)
    inside = smooth[v0:v1, u0:u1]
    between = (inside > 0.5 * BOARD_BLACK) & (inside < 0.9 * BOARD_WHITE)
    assert between.sum() > sharp[v0:v1, u0:u1].size * 0.001  # mixed pixels along the edges
    assert (smooth[:v0] == 50.0).all() and (smooth[v1:] == 50.0).all()  # nothing outside the box
    assert projected_box(camera, np.array([[0.0, 0.0, -3.0]])) is None  # behind the camera


def test_vignetting_and_finishing():
    camera = default_camera("pinhole")
    gain = vignetting_gain(camera, 0.25)
    cx, cy = int(camera.K[0, 2]), int(camera.K[1, 2])
    assert gain[cy, cx] == pytest.approx(1.0, abs=1e-5)
    assert gain.min() == pytest.approx(0.75, abs=0.01) and gain.dtype == np.float32
    grey = np.full((20, 30), 100.0, np.float32)
    a = finish_image(grey, np.random.default_rng(1), 0.8, 2.0, 0.5)
    b = finish_image(grey, np.random.default_rng(1), 0.8, 2.0, 0.5)
    assert a.shape == (20, 30, 3) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, b)
    assert (a[..., 0] == a[..., 1]).all()  # a monochrome camera as BGR
    assert abs(a[..., 0].mean() - 50.0) < 1.0 and a[..., 0].std() > 0.5
    clean = finish_image(grey, np.random.default_rng(1), 0.0, 0.0)
    assert (clean == 100).all()
