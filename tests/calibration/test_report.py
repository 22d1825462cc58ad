"""The typed report: capture rows from outcomes, the report mapping (today's
``report.json`` schema), failed runs, means, the per-ring corrections document."""

from __future__ import annotations

import json

import numpy as np
from synthetic_features import make_captures

from lidarcam.calibration.capture_errors import CaptureError
from lidarcam.calibration.extraction import CaptureOutcome
from lidarcam.calibration.extrinsic import ExtrinsicResult
from lidarcam.calibration.report import (
    CalibrationReport,
    CaptureRow,
    capture_rows,
    mean_of,
    ring_corrections_document,
    write_report,
)

ROW_KEYS = [
    "id", "used", "reason", "image", "cloud", "translation_error_m", "rotation_error_deg",
    "reprojection_error_px", "plane_rms_m", "loo_translation_error_m", "loo_rotation_error_deg",
    "loo_reprojection_error_px", "lidar_points", "lidar_board_size_m", "image_rms_px", "note",
]  # fmt: skip


def outcomes_and_result():
    feats = make_captures(3, seed=1)
    outs = [CaptureOutcome(f.id, None, None, features=f) for f in feats]
    outs.append(CaptureOutcome("pose9", None, None, reason="image: board not found"))
    errors = {k: CaptureError(0.01 * (k + 1), 0.1, 1.0 + k, 0.002) for k in range(3)}
    result = ExtrinsicResult(
        np.eye(4), np.eye(6) * 1e-4, used=[0, 2], rejected={1: "inconsistent"}, errors=errors
    )
    return outs, result


def test_rows_of_used_rejected_and_failed_captures():
    outs, result = outcomes_and_result()
    outs[2].note = "whole-sweep board (the guided search: no board where expected)"
    loo = {0: CaptureError(0.5, 0.6, 7.0, 0.1)}
    rows = capture_rows(outs, result, {o.id: k for k, o in enumerate(outs[:3])}, loo)
    used, rejected, kept, failed = rows
    assert list(used.to_dict()) == ROW_KEYS
    assert used.used and used.reason is None and used.reprojection_error_px == 1.0
    assert used.loo_reprojection_error_px == 7.0 and used.loo_translation_error_m == 0.5
    assert used.lidar_points == len(outs[0].features.lidar.points)
    assert isinstance(used.to_dict()["lidar_board_size_m"], list)
    # not used: its errors under the fit are left-out errors
    assert not rejected.used and rejected.reason == "inconsistent"
    assert rejected.loo_reprojection_error_px == rejected.reprojection_error_px == 2.0
    assert kept.used and kept.loo_reprojection_error_px is None  # no leave-one-out given
    assert kept.note.startswith("whole-sweep board") and used.note is None
    assert failed == CaptureRow("pose9", reason="image: board not found")
    assert capture_rows(outs)[0] == CaptureRow(
        "pose1",
        lidar_points=used.lidar_points,
        lidar_board_size_m=used.lidar_board_size_m,
        image_rms_px=used.image_rms_px,
    )


def test_mean_of_used_rows_skips_none_and_nan():
    rows = [
        CaptureRow("a", used=True, reprojection_error_px=1.0, translation_error_m=float("nan")),
        CaptureRow("b", used=True, reprojection_error_px=3.0),
        CaptureRow("c", used=False, reprojection_error_px=100.0),
    ]
    mean = mean_of(rows)
    assert mean["reprojection_error_px"] == 2.0 and mean["translation_error_m"] is None
    assert mean_of(rows, used_only=False)["reprojection_error_px"] == 104 / 3
    assert set(mean) == {
        "translation_error_m", "rotation_error_deg", "reprojection_error_px",
        "loo_translation_error_m", "loo_rotation_error_deg", "loo_reprojection_error_px",
    }  # fmt: skip


def test_report_mapping_of_a_solved_and_of_a_failed_run(tmp_path):
    outs, result = outcomes_and_result()
    rows = tuple(capture_rows(outs, result, {o.id: k for k, o in enumerate(outs[:3])}))
    cov = np.diag([1e-6, 4e-6, 9e-6, 1e-4, 4e-4, 9e-4])
    base = {"n_captures": 4, "camera": "camera.yaml", "board": {"inner_corners": [5, 7]}}
    rep = CalibrationReport(
        **base,
        captures=rows,
        warnings=("w",),
        n_used=2,
        T_cam_lidar=np.eye(4),
        covariance=cov,
        covariance_method="jackknife",
        covariance_statistical=cov / 2,
        sigmas={"plane": 0.01},
        reduced_chi2=1.2,
    ).with_timing({"total_s": 1.0})
    d = rep.to_dict()
    assert list(d) == [
        "tool", "n_captures", "n_used", "camera", "board", "captures", "mean", "T_cam_lidar",
        "covariance", "covariance_method", "covariance_statistical", "std", "sigmas",
        "reduced_chi2", "reasons", "warnings", "lidar_ring_corrections", "timing_s",
    ]  # fmt: skip
    assert d["tool"].startswith("lidarcam ") and d["warnings"] == ["w"]
    assert rep.warnings == ("w",) and rep.to_dict()["mean"] == rep.mean
    assert np.allclose(d["std"]["translation_m"], [0.01, 0.02, 0.03])
    assert np.allclose(d["std"]["rotation_deg"], np.degrees([0.001, 0.002, 0.003]))
    assert d["reasons"] == {"inconsistent": 1, "image": 1}
    assert d["mean"]["reprojection_error_px"] == 2.0  # rows 0 and 2 used: (1 + 3) / 2
    written = json.loads(write_report(tmp_path / "report.json", rep).read_text())
    assert written["T_cam_lidar"] == np.eye(4).tolist() and written["timing_s"] == {"total_s": 1.0}
    failed = CalibrationReport(**base, captures=rows[3:], warnings=("calibration failed: x",))
    assert list(failed.to_dict()) == [
        "tool", "n_captures", "n_used", "camera", "board", "captures", "mean", "covariance",
        "warnings",
    ]  # fmt: skip
    assert failed.to_dict()["covariance"] is None and failed.to_dict()["n_used"] == 0


def test_ring_corrections_document_sorted_with_std():
    assert (
        ring_corrections_document(None, None) is None and ring_corrections_document({}, {}) is None
    )
    doc = ring_corrections_document({3: 0.01, 1: -0.02}, {1: 0.001})
    assert doc["ring"] == [1, 3] and doc["correction_m"] == [-0.02, 0.01]
    assert doc["std_m"][0] == 0.001 and np.isnan(doc["std_m"][1])
    assert doc["convention"].startswith("corrected range = range + correction")
