"""Calibration figures: the overlay drawing, and the figure files of a run."""

from __future__ import annotations

import numpy as np
from synthetic_features import CAMERA, T_TRUE, make_captures

from lidarcam.calibration.extraction import CaptureOutcome
from lidarcam.calibration.figures import overlay_image, write_figures
from lidarcam.calibration.report import CaptureRow


def test_overlay_draws_the_boards_and_scales():
    cap = make_captures(1, seed=2)[0]
    image = np.zeros((CAMERA.height, CAMERA.width, 3), np.uint8)
    out = overlay_image(
        image, cap.lidar.points, T_TRUE, CAMERA, cap.image.corners_cam,
        cap.lidar.corners_lidar, cap.lidar.points, "pose1", 0.5,
    )  # fmt: skip
    assert out.shape == (CAMERA.height // 2, CAMERA.width // 2, 3) and not image.any()
    green = (out[..., 1] == 255) & (out[..., 0] == 0) & (out[..., 2] == 0)
    magenta = (out[..., 0] == 255) & (out[..., 1] == 0) & (out[..., 2] == 255)
    assert green.sum() > 100 and magenta.sum() > 100


def test_write_figures_files(tmp_path):
    caps = make_captures(2, seed=2)
    outs = [CaptureOutcome(c.id, None, None, features=c) for c in caps]
    rows = [CaptureRow(c.id, used=k == 0, reprojection_error_px=1.0) for k, c in enumerate(caps)]
    rings = {"ring": [0, 1], "correction_m": [0.01, -0.01], "std_m": [0.001, 0.002]}
    paths = write_figures(tmp_path, rows, outs, rings)
    assert [p.name for p in paths] == ["errors.png", "coverage.png", "ring_corrections.png"]
    assert all(p.stat().st_size > 1000 for p in paths)
    no_boards = [CaptureOutcome(c.id, None, None) for c in caps]
    assert [p.name for p in write_figures(tmp_path / "b", rows, no_boards, None)] == ["errors.png"]
