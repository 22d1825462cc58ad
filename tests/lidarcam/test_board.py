"""The checkerboard model: corner layout, backing-board geometry, board.yaml, the rectangle
signed distance and its gradient."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.board import Board, box_sdf, box_sdf_gradient
from lidarcam.errors import ConfigError, DataError
from lidarcam.io import write_yaml

ACFR = Board((5, 7), 0.095, (0.610, 0.850), (0.002, 0.0))


def test_inner_corners_are_centred_on_the_pattern_in_opencv_order():
    pts = ACFR.inner_corner_points()
    assert pts.shape == (35, 3) and np.allclose(pts.mean(axis=0), 0.0)
    # x runs fastest (along the width), square size apart
    assert np.allclose(pts[1] - pts[0], [0.095, 0, 0])
    assert np.allclose(pts[5] - pts[0], [0, 0.095, 0])
    assert np.allclose(pts[0], [-2 * 0.095, -3 * 0.095, 0])


def test_backing_board_sits_at_minus_the_pattern_offset():
    assert np.allclose(ACFR.board_center, [-0.002, 0.0, 0.0])
    corners = ACFR.outer_corner_points()
    assert np.allclose(corners.mean(axis=0), ACFR.board_center)
    assert np.allclose(corners[2] - corners[0], [0.610, 0.850, 0.0])


def test_board_yaml_round_trip(tmp_path):
    path = write_yaml(tmp_path / "board.yaml", ACFR.to_dict())
    assert Board.from_file(path) == ACFR
    no_offset = {k: v for k, v in ACFR.to_dict().items() if k != "pattern_offset_m"}
    assert Board.from_dict(no_offset).pattern_offset_m == (0.0, 0.0)


def test_board_validation():
    with pytest.raises(ConfigError, match="inner_corners must be >= 2"):
        Board((1, 7), 0.095, (0.61, 0.85))
    with pytest.raises(ConfigError, match="must be positive"):
        Board((5, 7), -0.095, (0.61, 0.85))
    with pytest.raises(ConfigError, match="does not fit on the board"):
        Board((7, 5), 0.095, (0.61, 0.85))  # width and height swapped
    with pytest.raises(ConfigError, match="missing keys"):
        Board.from_dict({"inner_corners": [5, 7]})


def test_board_file_errors_name_the_file(tmp_path):
    listed = tmp_path / "list.yaml"
    listed.write_text("- 1\n- 2\n")
    with pytest.raises(DataError, match="list.yaml: expected a mapping"):
        Board.from_file(listed)
    bad = tmp_path / "bad.yaml"
    bad.write_text("inner_corners: [5, 7]\nsquare_size_m: 0.095\nboard_size_m: [0.61]\n")
    with pytest.raises(ConfigError, match="bad.yaml"):
        Board.from_file(bad)


def test_box_sdf_inside_outside_and_corner():
    half = np.array([1.0, 0.5])
    q = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, -0.75], [2.0, 1.5], [0.9, 0.0]])
    assert np.allclose(box_sdf(q, half), [-0.5, 1.0, 0.25, np.hypot(1.0, 1.0), -0.1])


def test_box_sdf_gradient_matches_finite_differences(rng):
    half = np.array([0.3, 0.45])
    q = rng.uniform(-0.8, 0.8, size=(200, 2))
    # stay away from the creases (the medial axis inside, the corner rays outside)
    a = np.abs(q) - half
    keep = (np.abs(a[:, 0] - a[:, 1]) > 1e-3) & (np.abs(a).min(axis=1) > 1e-3)
    q = q[keep]
    eps = 1e-6
    numeric = np.stack(
        [(box_sdf(q + eps * e, half) - box_sdf(q - eps * e, half)) / (2 * eps) for e in np.eye(2)],
        axis=1,
    )
    assert np.allclose(box_sdf_gradient(q, half), numeric, atol=1e-5)


# ------------------------------------------------------------- issue 14: bad board.yaml

GOOD = "inner_corners: [5, 7]\nsquare_size_m: 0.095\nboard_size_m: [0.61, 0.85]\n"


@pytest.mark.parametrize(
    "text, message",
    [
        (GOOD.replace("0.095", ".nan"), r"nan\.yaml: square_size_m: nan is not a finite number"),
        (GOOD + "pattern_offset_m: [.nan, 0]\n", r"nan\.yaml: pattern_offset_m: nan is not a"),
        (GOOD + "pattern_offset_m: [100, 0]\n", r"nan\.yaml: .*pattern_offset_m .* off the board"),
        (GOOD.replace("[5, 7]", "[5.5, 7]"), r"nan\.yaml: inner_corners: 5\.5 is not an integer"),
        (GOOD.replace("[5, 7]", "[5, 7, 2]"), r"nan\.yaml: inner_corners: expected \[width, h"),
        (GOOD.replace("[0.61, 0.85]", "[61, 85]"), r"nan\.yaml: .*board_size_m .* metres expected"),
        (GOOD.replace("0.095", "true"), r"nan\.yaml: square_size_m: expected numbers, found bool"),
    ],
)
def test_bad_board_values_are_named(tmp_path, text, message):
    path = tmp_path / "nan.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        Board.from_file(path)


def test_board_fractional_corners_refused_directly():
    with pytest.raises(ConfigError, match="inner_corners must be whole numbers"):
        Board((5.5, 7), 0.095, (0.61, 0.85))
    with pytest.raises(ConfigError, match="NaN/inf"):
        Board((5, 7), 0.095, (0.61, 0.85), (float("nan"), 0.0))
