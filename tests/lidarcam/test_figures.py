"""Drawing helpers: depth colours, points and labels on an image, the Agg pyplot."""

from __future__ import annotations

import numpy as np

from lidarcam.figures import depth_colours, draw_label, draw_points, pyplot


def test_depth_colours_near_red_far_blue():
    colours = depth_colours(np.array([0.5, 30.0, 60.0]), max_depth_m=60.0)
    assert colours.shape == (3, 3) and colours.dtype == np.uint8
    near_b, _, near_r = colours[0].astype(int)
    far_b, _, far_r = colours[2].astype(int)
    assert near_r > near_b and far_b > far_r  # BGR
    assert depth_colours(np.zeros(0)).shape == (0, 3)


def test_draw_points_returns_a_copy_with_the_dots():
    image = np.zeros((40, 60, 3), np.uint8)
    uv = np.array([[10.0, 10.0], [50.0, 30.0]])
    out = draw_points(image, uv, np.array([2.0, 20.0]), radius=2)
    assert not image.any()  # input untouched
    assert out[10, 10].any() and out[30, 50].any() and not out[20, 30].any()


def test_draw_label_draws_in_place():
    image = np.zeros((40, 120, 3), np.uint8)
    draw_label(image, "car 12.3 m", (2, 20), (255, 255, 255))
    assert image[5:22, 2:60].any() and not image[30:, :].any()


def test_pyplot_is_agg_and_saves(tmp_path):
    plt = pyplot()
    assert plt.get_backend().lower() == "agg"
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    fig.savefig(tmp_path / "f.png")
    plt.close(fig)
    assert (tmp_path / "f.png").stat().st_size > 1000
