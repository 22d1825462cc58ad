"""Intrinsic calibration: recover known pinhole / fisheye intrinsics, rejections, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from board_images import (
    ACFR_BOARD,
    board_pose,
    fisheye_camera,
    pinhole_camera,
    render_board,
)

from lidarcam.calibration.intrinsics import (
    IntrinsicsSettings,
    _solve,
    calibrate_intrinsics,
    list_images,
    model_difference_px,
)
from lidarcam.camera import CameraModel
from lidarcam.cli import main
from lidarcam.errors import CalibrationError, ConfigError, DataError
from lidarcam.geometry import transform_points
from lidarcam.io import write_image, write_yaml

# Board poses spread over the view with tilts up to ~35 degrees (rpy deg, xyz m). With
# eight views (SB corner errors ~0.15 px RMS on these renders, correlated within a view) the
# focal length comes out ~1 % off (it trades against k1, k2 and the board distances), so K
# is checked to 2 % and the fit by its RMS.
POSES = [
    ((25.0, 0.0, 5.0), (-0.3, -0.12, 1.7)),
    ((-25.0, 10.0, -5.0), (0.3, -0.12, 1.7)),
    ((0.0, 30.0, 10.0), (-0.3, 0.15, 1.8)),
    ((10.0, -30.0, -10.0), (0.3, 0.15, 1.8)),
    ((-30.0, -20.0, 0.0), (0.0, 0.0, 1.6)),
    ((30.0, 25.0, 15.0), (0.0, 0.05, 1.9)),
    ((15.0, 15.0, -20.0), (-0.15, -0.1, 1.5)),
    ((-15.0, -35.0, 20.0), (0.15, 0.1, 2.0)),
]


@pytest.fixture(scope="module")
def pinhole_images(tmp_path_factory):
    """Eight rendered views of the board through a distorted pinhole camera, plus one image
    without a board and one of the wrong size."""
    folder = tmp_path_factory.mktemp("intrinsics_images")
    camera = pinhole_camera(distorted=True)
    for i, (rpy, xyz) in enumerate(POSES):
        write_image(
            folder / f"view{i + 1}.png", render_board(camera, board_pose(rpy, xyz), ACFR_BOARD)
        )
    write_image(folder / "view20.png", np.full((360, 480, 3), 128, np.uint8))
    write_image(folder / "view30.png", np.full((100, 100, 3), 128, np.uint8))
    return folder, camera


def test_recovers_pinhole_intrinsics(pinhole_images):
    folder, truth = pinhole_images
    images = list_images(folder)
    assert [p.name for p in images][-3:] == ["view8.png", "view20.png", "view30.png"]
    result = calibrate_intrinsics(images, ACFR_BOARD, settings=IntrinsicsSettings(fix_k3=True))
    cam = result.camera
    assert cam.model == "pinhole" and (cam.width, cam.height) == (480, 360)
    np.testing.assert_allclose(np.diag(cam.K)[:2], np.diag(truth.K)[:2], rtol=0.02)
    np.testing.assert_allclose(cam.K[:2, 2], truth.K[:2, 2], atol=3.0)
    assert result.rms_px < 0.3
    assert len(result.used) == 8
    reasons = {r.image.rsplit("/", 1)[-1]: r.reason for r in result.rejected}
    assert "not found" in reasons["view20.png"]
    assert "100x100" in reasons["view30.png"]
    report = result.report()
    assert report["n_images"] == 10 and report["n_used"] == 8
    assert report["camera"]["distortion_model"] == "plumb_bob"
    json.dumps(report)  # serialisable


def test_fisheye_solver_recovers_known_model(rng):
    """The fisheye path on exact projected corners (plus 0.05 px noise) of 10 views."""
    truth = fisheye_camera()
    views = [
        *POSES,
        ((20.0, -20.0, 30.0), (-0.5, 0.2, 1.8)),
        ((-20.0, 20.0, -30.0), (0.5, -0.2, 1.8)),
    ]
    corners = []
    for rpy, xyz in views:
        uv, ok = truth.project(
            transform_points(board_pose(rpy, xyz), ACFR_BOARD.inner_corner_points())
        )
        assert ok.all() and truth.in_image(uv).all()
        corners.append(uv + rng.normal(0.0, 0.05, uv.shape))
    cam, _ = _solve(corners, ACFR_BOARD, (truth.width, truth.height), True, IntrinsicsSettings())
    assert cam.is_fisheye
    np.testing.assert_allclose(
        cam.K[[0, 1, 0, 1], [0, 1, 2, 2]], truth.K[[0, 1, 0, 1], [0, 1, 2, 2]], atol=2.0
    )
    diff = model_difference_px(cam, truth, uv_px=np.concatenate(corners))
    # the principal point trades against a small camera rotation; the model shape agrees
    assert diff["rotation_aligned_max_px"] < 0.3 and diff["rotation_deg"] < 0.5, diff


def test_too_few_images_is_a_calibration_error(pinhole_images):
    folder, _ = pinhole_images
    images = [folder / "view1.png", folder / "view20.png", folder / "view30.png"]
    with pytest.raises(CalibrationError, match="only 1 usable images"):
        calibrate_intrinsics(images, ACFR_BOARD, settings=IntrinsicsSettings(min_images=3))


def test_settings_and_input_validation(tmp_path):
    with pytest.raises(ConfigError, match="min_images"):
        IntrinsicsSettings(min_images=1)
    with pytest.raises(DataError, match="no images given"):
        calibrate_intrinsics([], ACFR_BOARD)
    with pytest.raises(DataError, match="no images"):
        list_images(tmp_path)
    with pytest.raises(DataError, match="not found"):
        list_images(tmp_path / "missing")
    a = CameraModel.pinhole(np.eye(3) * 100 + np.diag([0, 0, -99]), 64, 48)
    b = CameraModel.pinhole(np.eye(3) * 100 + np.diag([0, 0, -99]), 32, 48)
    with pytest.raises(DataError, match="sizes differ"):
        model_difference_px(a, b)


def test_cli_writes_camera_yaml_and_report(pinhole_images, tmp_path, capsys):
    folder, truth = pinhole_images
    board_yaml = write_yaml(tmp_path / "board.yaml", ACFR_BOARD.to_dict())
    out = tmp_path / "out"
    code = main(
        ["intrinsics", "--images", str(folder / "view[1-6].png"), "--board", str(board_yaml),
         "--out", str(out), "--no-progress", "--fix-k3"]
    )  # fmt: skip
    assert code == 0
    cam = CameraModel.from_file(out / "camera.yaml")
    np.testing.assert_allclose(cam.K[0, 0], truth.K[0, 0], rtol=0.02)
    report = json.loads((out / "intrinsics_report.json").read_text())
    assert report["n_used"] == 6 and report["rms_px"] < 0.3
    assert "RMS" in capsys.readouterr().out
    # --output: camera file path, report beside it
    target = tmp_path / "cams" / "front.yaml"
    code = main(
        ["intrinsics", "--images", str(folder / "view[1-5].png"), "--board", str(board_yaml),
         "--output", str(target), "--no-progress", "--max-image-rms-px", "0", "--rational",
         "--min-images", "5"]
    )  # fmt: skip
    assert code == 0 and (tmp_path / "cams" / "front_report.json").is_file()
    rational = CameraModel.from_file(target)
    assert rational.D.size == 8 and rational.to_dict()["distortion_model"] == "rational_polynomial"


def test_cli_errors_are_one_line(tmp_path, capsys):
    board_yaml = write_yaml(tmp_path / "board.yaml", ACFR_BOARD.to_dict())
    code = main(
        ["intrinsics", "--images", str(tmp_path / "nothing"), "--board", str(board_yaml),
         "--out", str(tmp_path / "o")]
    )  # fmt: skip
    assert code == 2
    assert "not a directory or a glob" in capsys.readouterr().err
