"""Board and camera files a user gets right (issue 12 section 5): board.yaml unit and count
mistakes, the ACFR params.yaml, the squares-vs-corners hint on the images, the
plumb_bob-on-a-fisheye warning, and the hint for an unquoted glob the shell expanded."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from lidarcam.board import Board, acfr_board_dict
from lidarcam.calibration.features import CaptureRejected
from lidarcam.calibration.file_checks import (
    distortion_model_warning,
    file_warnings,
    squares_counted_warning,
)
from lidarcam.calibration.image_board import ImageBoardSettings, find_board_corners
from lidarcam.camera import CameraModel
from lidarcam.cli import expanded_glob_hint, main
from lidarcam.errors import ConfigError

ACFR_PARAMS = """\
camera_topic: "/gmsl/A0/image_color"
feature_extraction:
  x_min: -10.0
chessboard:
  pattern_size:
    height: 7
    width: 5
  square_length: 95
  board_dimension:
    width: 610
    height: 850
  translation_error:
    x: 2
    y: 0
"""


# ------------------------------------------------------------------ board.yaml checks
@pytest.mark.parametrize(
    "args, message",
    [
        (((5, 7), 95, (0.61, 0.85)), r"square_size_m 95 is not a size in metres.*95 mm = 0\.095 m"),
        (((5, 7), 0.095, (610, 850)), r"board_size_m 610 x 850 .*610 x 850 mm = 0\.61 x 0\.85 m"),
        (((5, 7), 0.095, (61, 85)), r"centimetres\? 61 x 85 cm = 0\.61 x 0\.85 m"),
        (((6, 8), 0.095, (0.61, 0.85)), r"number of squares \(6 x 8\).*\[5, 7\]"),
        (((6, 8), 0.095, (0.57, 0.76)), r"number of squares \(6 x 8\).*\[5, 7\]"),  # no margin
        (((8, 6), 0.095, (0.61, 0.85)), r"squares as \(height, width\).*\[5, 7\]"),
        (((7, 5), 0.095, (0.61, 0.85)), r"does not fit on the board.*\(height, width\).*\[5, 7\]"),
        (((5, 7), 0.095, (0.61, 0.85), (2, 0)), r"off the board.*millimetres\? 2 x 0 mm"),
        (((5, 7), 0.095, (0.61, 0.85), (0.05, 0)), r"at most 0\.020 m along the width"),
    ],
)
def test_board_mistakes_are_named(args, message):
    with pytest.raises(ConfigError, match=message):
        Board(*args)


def test_board_file_mistake_names_the_file(tmp_path):
    path = tmp_path / "board.yaml"
    path.write_text("inner_corners: [6, 8]\nsquare_size_m: 0.095\nboard_size_m: [0.61, 0.85]\n")
    with pytest.raises(ConfigError, match=r"board\.yaml: .*number of squares"):
        Board.from_file(path)


# ------------------------------------------------------------------ ACFR params.yaml
def test_acfr_params_yaml_is_read_directly(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text(ACFR_PARAMS)
    board = Board.from_file(path)
    # translation_error as the ACFR code uses it: board centre at -e/2 from the pattern's
    assert board == Board((5, 7), 0.095, (0.61, 0.85), (0.001, 0.0))


def test_acfr_params_yaml_missing_key_is_named(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text(ACFR_PARAMS.replace("  square_length: 95\n", ""))
    with pytest.raises(ConfigError, match=r"params\.yaml: chessboard\.square_length: missing"):
        Board.from_file(path)
    with pytest.raises(ConfigError, match=r"chessboard\.pattern_size\.width: expected a number"):
        acfr_board_dict({"chessboard": {"pattern_size": {"width": "five", "height": 7}}})


# ------------------------------------------------------------------ squares vs corners
def _checkerboard_image(squares=(6, 8), square_px=40, margin=60) -> np.ndarray:
    """A grey checkerboard of ``squares`` (so squares - 1 inner corners) on white."""
    nx, ny = squares
    img = np.full((ny * square_px + 2 * margin, nx * square_px + 2 * margin), 255, np.uint8)
    for i in range(nx):
        for j in range(ny):
            if (i + j) % 2 == 0:
                y0, x0 = margin + j * square_px, margin + i * square_px
                img[y0 : y0 + square_px, x0 : x0 + square_px] = 0
    return cv2.GaussianBlur(img, (3, 3), 0.8)


def test_image_showing_one_fewer_corner_says_squares_were_counted():
    image = _checkerboard_image((6, 8))  # 5x7 inner corners
    board = Board((6, 8), 0.095, (0.8, 1.0))  # the squares, counted as corners
    with pytest.raises(CaptureRejected, match=r"board.yaml says 6x8 .* the image shows 5x7"):
        find_board_corners(image, board, ImageBoardSettings(detect_max_side_px=0))


def test_squares_counted_warning_once_for_all_images():
    board = Board((6, 8), 0.095, (0.8, 1.0))
    hint = "image: board.yaml says 6x8 inner corners; the image shows 5x7: inner_corners counts "
    hint += "the corners where 4 squares meet, not the squares (or the board is cut by the ...)"
    outcomes = [SimpleNamespace(image_board=None, reason=hint) for _ in range(3)]
    outcomes.append(SimpleNamespace(image_board=None, reason="image: checkerboard not found"))
    warning = squares_counted_warning(outcomes, board, "my_board.yaml")
    assert warning.startswith("my_board.yaml says 6x8 inner corners; the images show 5x7")
    assert "(3 of 4 images)" in warning
    assert squares_counted_warning(outcomes[3:], board) == ""


# ------------------------------------------------------------------ distortion model
@pytest.fixture(scope="module")
def fisheye_sim(tmp_path_factory):
    """4 simulated captures of the ACFR fisheye lens on a half-size (960x604) sensor."""
    from lidarcam.datasets.sim.simulator import SimSettings, simulate_captures
    from lidarcam.io import write_yaml

    tmp = tmp_path_factory.mktemp("fisheye")
    K = [588.465, 0.0, 480.89, 0.0, 588.86, 306.11, 0.0, 0.0, 1.0]
    D = [-0.0540096, -0.0784275, 0.0959641, -0.0515253]
    camera = {"width": 960, "height": 604, "distortion_model": "equidistant", "K": K, "D": D}
    settings = SimSettings(n_poses=4, seed=1, camera_file=write_yaml(tmp / "cam.yaml", camera))
    simulate_captures(settings, tmp / "captures", progress=False)
    return tmp / "captures"


def _image_sides(folder, camera, board):
    from lidarcam.calibration.extraction import image_side
    from lidarcam.calibration.settings import CalibrationSettings
    from lidarcam.io import read_image

    outcomes = []
    for path in sorted((folder / "images").glob("*.png")):
        found, reason = image_side(read_image(path), camera, board, CalibrationSettings(), "x")
        outcomes.append(SimpleNamespace(image_board=found, reason=reason, image_path=path))
    return outcomes


def test_fisheye_labelled_plumb_bob_is_said_once_with_its_cause(fisheye_sim):
    board = Board.from_file(fisheye_sim / "board.yaml")
    right = CameraModel.from_file(fisheye_sim / "camera.yaml")
    relabelled = CameraModel(right.K, np.pad(right.D, (0, 1)), "pinhole", right.width, right.height)
    wrong = _image_sides(fisheye_sim, relabelled, board)
    warnings = file_warnings(wrong, relabelled, board, camera_source="cam.yaml")
    assert len(warnings) == 1
    assert warnings[0].startswith("cam.yaml: distortion_model plumb_bob does not fit the images")
    assert "with distortion_model equidistant and the same K and D" in warnings[0]
    assert distortion_model_warning(_image_sides(fisheye_sim, right, board), right, board) == ""


# ------------------------------------------------------------------ the shell's glob
def test_expanded_glob_hint_names_the_option_and_the_quoted_glob(tmp_path):
    files = [tmp_path / f"pose{k}_full.pcd" for k in (1, 2, 10)]
    for f in files:
        f.write_text("")
    argv = ["calibrate", "--clouds", *map(str, files), "--out", "o"]
    hint = expanded_glob_hint(argv, [str(f) for f in files[1:]])
    assert hint.startswith("--clouds got 3 paths")
    assert hint.endswith(f"quote it: --clouds '{tmp_path}/pose*_full.pcd'")
    # a stray word that is no file is argparse's business
    assert expanded_glob_hint(["calibrate", "--out", "o", "extra"], ["extra"]) is None


def test_cli_gives_the_glob_hint(tmp_path, capsys):
    files = [tmp_path / f"pose{k}.pcd" for k in (1, 2)]
    for f in files:
        f.write_text("")
    argv = ["calibrate", "--images", "i", "--clouds", *map(str, files), "--out", str(tmp_path)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "lidarcam calibrate: error: --clouds got 2 paths" in err and "quote it" in err
