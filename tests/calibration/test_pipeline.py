"""Capture pairing, ``lidarcam calibrate`` end to end on simulated captures (truth recovered),
bad input (per-capture reasons, clear errors, report still written), real VLP-16 captures."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_path

from lidarcam.calibration import CalibrationSettings, calibrate
from lidarcam.cli import main
from lidarcam.clouds import read_cloud, write_pcd
from lidarcam.errors import CalibrationError
from lidarcam.geometry import transform_difference
from lidarcam.io import read_json, read_yaml, write_yaml


def touch(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"x")
    return path


# --------------------------------------------------------------------------- pairing
def test_cli_bad_paths_one_line_error(tmp_path, capsys):
    rc = main(
        [
            "calibrate",
            "--images",
            str(tmp_path / "none"),
            "--clouds",
            str(tmp_path),
            "--camera",
            str(tmp_path / "c.yaml"),
            "--board",
            str(tmp_path / "b.yaml"),
            "--out",
            str(tmp_path / "out"),
        ]
    )
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.count("\n") == 0 and "calibrate: error:" in err
    rc = main(["calibrate", "--images", str(tmp_path), "--out", str(tmp_path / "out")])
    assert rc == 2 and "missing --clouds, --camera, --board" in capsys.readouterr().err


# --------------------------------------------------------------------------- simulated
def test_calibrate_cli_recovers_simulated_truth(sim_folder, tmp_path, capsys):
    from lidarcam.datasets.sim.simulator import read_ground_truth

    out = tmp_path / "out"
    rc = main(
        ["calibrate", "--folder", str(sim_folder), "--out", str(out), "--export", "kitti,ros"]
        + ["--parent-frame", "velodyne", "--child-frame", "cam0_optical"]
    )
    assert rc == 0
    printed = capsys.readouterr().out
    assert "used 8 of 8 captures" in printed
    report = read_json(out / "report.json")
    if not report["ring_stage"]["estimated"]:  # and why not, in the report's words
        reason = report["ring_stage"]["reason"]
        assert f"LiDAR ring range corrections: not estimated: {reason}" in printed
    lines = printed.strip().splitlines()
    assert lines[-1].startswith("verdict: ")  # the last line: enough or not, and why
    for name in ("extrinsics.yaml", "report.json", "static_transform_publisher.txt"):
        assert name in lines[-2]  # the line before lists every file written
    ros = (out / "static_transform_publisher.txt").read_text()
    assert "velodyne cam0_optical" in ros and "--child-frame-id cam0_optical" in ros
    truth = read_ground_truth(sim_folder)["T_cam_lidar"]
    ext = read_yaml(out / "extrinsics.yaml")
    dt, dr = transform_difference(np.array(ext["T_cam_lidar"]), truth)
    # measured 0.13 cm / 0.03 deg; tolerance 1 cm / 0.3 deg
    assert dt < 0.01 and dr < 0.3
    assert np.array(ext["covariance"]).shape == (6, 6)
    assert len(ext["xyz_m"]) == 3 and len(ext["quat_xyzw"]) == 4 and len(ext["rpy_rad"]) == 3
    report = json.loads((out / "report.json").read_text())
    assert [c["id"] for c in report["captures"]] == [f"pose{i}" for i in range(1, 9)]
    for c in report["captures"]:
        assert c["used"] and c["reason"] is None
        assert c["reprojection_error_px"] < 5 and c["loo_reprojection_error_px"] < 6
        assert c["translation_error_m"] < 0.03 and c["rotation_error_deg"] < 2
    assert report["mean"]["reprojection_error_px"] < 3
    assert np.array(report["covariance"]).shape == (6, 6)
    # the jackknife over the leave-one-out fits: where the noise model holds (simulated),
    # about the Jacobian's (measured 0.75-1.2x); on real data it is 3-8x wider
    assert report["covariance_method"].startswith("predicted")
    jack = np.sqrt(np.diag(report["covariance_jackknife"]))
    stat = np.sqrt(np.diag(report["covariance_statistical"]))
    assert (jack > stat / 3).all() and (jack < 3 * stat).all() and (jack[3:] < 0.01).all()
    for name in (
        "errors.png",
        "coverage.png",
        "overlays/pose1.jpg",
        "calib_velo_to_cam.txt",
        "static_transform_publisher.txt",
    ):
        assert (out / name).stat().st_size > 100, name
    kitti = (out / "calib_velo_to_cam.txt").read_text()
    R = np.array(kitti.split("R:")[1].split("\n")[0].split(), float).reshape(3, 3)
    assert np.allclose(R, np.array(ext["T_cam_lidar"])[:3, :3], atol=1e-6)


def test_calibrate_bad_captures_reported_not_fatal(sim_folder, tmp_path):
    from lidarcam.datasets.sim.simulator import read_ground_truth

    folder = tmp_path / "caps"
    shutil.copytree(sim_folder, folder)
    (folder / "images" / "pose2.png").write_bytes(b"not a png")  # unreadable image
    (folder / "clouds" / "pose3.pcd").unlink()  # unpaired image
    gt = read_ground_truth(folder)
    cloud = read_cloud(folder / "clouds" / "pose4.pcd")  # board seen by the camera only
    keep = np.setdiff1d(np.arange(len(cloud)), gt["poses"][3]["board_indices"])
    write_pcd(folder / "clouds" / "pose4.pcd", cloud.select(keep))
    (folder / "clouds" / "pose5.pcd").write_text("garbage\n")  # unreadable cloud
    settings = CalibrationSettings(overlays=False, figures=False)
    res = calibrate(
        folder / "images",
        folder / "clouds",
        folder / "camera.yaml",
        folder / "board.yaml",
        tmp_path / "out",
        settings,
    )
    rows = {c.id: c for c in res.report.captures}
    assert not rows["pose2"].used and rows["pose2"].reason.startswith("image:")
    assert rows["pose3"].reason == "no cloud with number 3 for image pose3.png"
    assert not rows["pose4"].used and rows["pose4"].reason.startswith("LiDAR:")
    assert not rows["pose5"].used and rows["pose5"].reason.startswith("cloud:")
    assert res.report.n_used == 4
    assert res.report.reasons == {
        "image": 1,
        "no cloud with number 3 for image pose3.png": 1,
        "LiDAR": 1,
        "cloud": 1,
    }
    dt, dr = transform_difference(res.T_cam_lidar, gt["T_cam_lidar"])
    assert dt < 0.02 and dr < 0.5
    assert json.loads((tmp_path / "out" / "report.json").read_text())["n_used"] == 4


def test_calibrate_wrong_intrinsics_size_raises_and_writes_report(sim_folder, tmp_path):
    camera = read_yaml(sim_folder / "camera.yaml")
    camera["width"], camera["height"] = 640, 480
    write_yaml(tmp_path / "camera.yaml", camera)
    with pytest.raises(
        CalibrationError,
        match=r"needs >= 3 usable captures, got 0.*0 of 8 "
        r"captures usable; failed: pose1, .*image is 1280x960 but the camera "
        r"intrinsics are for 640x480.* \(the captures' files are in .*images\)$",
    ):
        calibrate(
            sim_folder / "images",
            sim_folder / "clouds",
            tmp_path / "camera.yaml",
            sim_folder / "board.yaml",
            tmp_path / "out",
        )
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["n_used"] == 0 and len(report["captures"]) == 8
    assert all("640x480" in c["reason"] for c in report["captures"])


def test_calibrate_board_size_disagreement_is_reported(sim_folder, tmp_path):
    board = read_yaml(sim_folder / "board.yaml")
    board["board_size_m"] = [0.70, 0.95]
    write_yaml(tmp_path / "board.yaml", board)
    settings = CalibrationSettings(overlays=False, figures=False, leave_one_out=False)
    try:  # 5 captures are enough to see it
        res = calibrate(
            str(sim_folder / "images" / "pose[1-5].png"),
            str(sim_folder / "clouds" / "pose[1-5].pcd"),
            sim_folder / "camera.yaml",
            tmp_path / "board.yaml",
            tmp_path / "out",
            settings,
        )
        text = " ".join(res.report.warnings)
    except CalibrationError as exc:
        text = str(exc)
    assert "board size" in text or "board's size" in text


def test_calibrate_estimates_ring_range_offsets(tmp_path):
    """Simulated VLP-16 with per-laser range offsets (sigma 2 cm): the corrections recover
    them and the calibration gets more consistent and nearer the truth."""
    from lidarcam.datasets.sim.simulator import SimSettings, read_ground_truth, simulate_captures

    folder = tmp_path / "caps"
    sim = SimSettings(
        n_poses=14, seed=5, range_noise_m=0.01, distance_m=(1.5, 3.5), beam_range_bias_sigma_m=0.02
    )
    simulate_captures(sim, folder, progress=False)
    gt = read_ground_truth(folder)
    bias = np.array(gt["lidar"]["range_bias_m"])
    results = {}
    for mode in ("off", "on"):
        settings = CalibrationSettings(
            overlays=False, figures=mode == "on", leave_one_out=False, ring_corrections=mode
        )
        results[mode] = calibrate(
            folder / "images",
            folder / "clouds",
            folder / "camera.yaml",
            folder / "board.yaml",
            tmp_path / mode,
            settings,
        )
    assert results["off"].extrinsic.ring_corrections_m is None
    corr = results["on"].extrinsic.ring_corrections_m
    rings = sorted(corr)
    err = np.array([corr[k] for k in rings]) + bias[rings]
    assert len(rings) >= 8 and np.sqrt(np.mean(err**2)) < 0.008
    off, on = (results[m].report.mean for m in ("off", "on"))
    assert on["rotation_error_deg"] < off["rotation_error_deg"]
    assert on["reprojection_error_px"] < off["reprojection_error_px"]
    dt, dr = transform_difference(results["on"].T_cam_lidar, gt["T_cam_lidar"])
    dt0, dr0 = transform_difference(results["off"].T_cam_lidar, gt["T_cam_lidar"])
    assert dt < 0.01 and dr < 0.2 and dt + 0.01 * dr < dt0 + 0.01 * dr0
    doc = read_yaml(tmp_path / "on" / "extrinsics.yaml")["lidar_ring_corrections"]
    assert "corrected range = range + correction" in doc["convention"]
    assert doc["ring"] == rings and np.allclose(doc["correction_m"], [corr[k] for k in rings])
    assert (tmp_path / "on" / "ring_corrections.png").stat().st_size > 1000


# --------------------------------------------------------------------------- real data
def test_calibrate_real_vlp16_few_captures(tmp_path):
    data = shared_path("data", "acfr_vlp16_checkerboard")
    for sub in ("images", "pcd"):
        (tmp_path / sub).mkdir()
    for n in (1, 4, 7, 30):
        (tmp_path / "images" / f"pose{n}.png").symlink_to(data / "images" / f"pose{n}.png")
        for kind in ("full", "target"):
            (tmp_path / "pcd" / f"pose{n}_{kind}.pcd").symlink_to(
                data / "pcd" / f"pose{n}_{kind}.pcd"
            )
    write_yaml(
        tmp_path / "board.yaml",
        {
            "inner_corners": [5, 7],
            "square_size_m": 0.095,
            "board_size_m": [0.61, 0.85],
            "pattern_offset_m": [0.002, 0.0],
        },
    )
    settings = CalibrationSettings(overlays=False, figures=False)
    res = calibrate(
        tmp_path / "images",
        str(tmp_path / "pcd" / "*_full.pcd"),
        data / "camera_info.yaml",
        tmp_path / "board.yaml",
        tmp_path / "out",
        settings,
    )
    assert res.report.n_used >= 3
    assert res.report.mean["reprojection_error_px"] < 10
    # the original tool's result (mean of calibration_quickstart.csv, as T_cam_lidar)
    T_ref = np.array(
        [
            [0.0778, -0.9967, 0.0209, 0.0031],
            [-0.1223, -0.0304, -0.9920, -0.1865],
            [0.9894, 0.0746, -0.1242, -0.0861],
            [0, 0, 0, 1],
        ]
    )
    dt, dr = transform_difference(res.T_cam_lidar, T_ref)
    assert dt < 0.06 and dr < 1.5


# --------------------------------------------------------------------------- output folder
def test_calibrate_out_that_is_a_file_is_refused_before_any_work(sim_folder, tmp_path, capsys):
    (tmp_path / "out").write_text("not a folder")
    assert main(["calibrate", "--folder", str(sim_folder), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("out: exists and is a file, expected an output folder")
    assert err.count("\n") == 0 and (tmp_path / "out").read_text() == "not a folder"


def test_failed_calibrate_leaves_the_previous_results_and_writes_its_report_aside(
    sim_folder, tmp_path, capsys
):
    """A failed run does not touch OUT (no new report.json beside an old extrinsics.yaml):
    its report goes to OUT.failed; the previous results stay whole in OUT."""
    out = tmp_path / "out"
    (out / "overlays").mkdir(parents=True)
    previous = {"extrinsics.yaml": "old: 1\n", "report.json": "{}\n", "overlays/pose1.png": "x"}
    for name, text in previous.items():
        (out / name).write_text(text)
    argv = ["calibrate", "--folder", str(sim_folder), "--out", str(out), "--no-loo"]
    assert main([*argv, "--min-captures", "99", "--no-figures", "--no-overlays"]) == 2
    captured = capsys.readouterr()
    assert "usable captures" in captured.err and "out.failed" in captured.err
    assert {str(p.relative_to(out)): p.read_text() for p in out.rglob("*") if p.is_file()} == (
        previous
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "out.failed"]
    failed = json.loads((tmp_path / "out.failed" / "report.json").read_text())
    assert any("calibration failed" in w for w in failed["warnings"])
    assert [p.name for p in (tmp_path / "out.failed").iterdir()] == ["report.json"]
