"""extract --mode frames / calibration on recordings written from the shared data, and the
one-step `calibrate --bag`."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lidarcam.cli import main
from lidarcam.clouds import read_cloud
from lidarcam.datasets.recordings import PairingSettings, RecordingWriter, Topics, extract_frames
from lidarcam.errors import DataError

SMALL = Topics("/cam/image", "/lidar", "/cam/info")
ACFR = Topics("/camera/image", "/velodyne_points", "/camera/camera_info")


@pytest.mark.parametrize("storage", ["ros1", "mcap"])
def test_frames(small_bags, tmp_path, storage):
    rep = extract_frames(small_bags[storage], SMALL, tmp_path / "f", PairingSettings())
    written = [f for f in rep["frames"] if f["written"]]
    assert len(written) == 4  # every sweep paired once
    assert all(abs(f["residual_s"]) <= rep["pairing"]["tolerance_s"] for f in written)
    assert rep["pairing"]["tolerance_s"] == pytest.approx(0.05, abs=0.003)
    assert len(rep["unpaired_images"]) == 2
    cloud = read_cloud(tmp_path / "f" / "clouds" / "frame_000000.pcd")
    assert len(cloud) == 200 and {"ring", "time_s"} <= set(cloud.fields)
    assert (tmp_path / "f" / "camera.yaml").is_file()
    assert json.loads((tmp_path / "f" / "frames.json").read_text())["frames"][0]["written"]


def test_frames_with_the_deskew_hook(small_bags, tmp_path):
    from lidarcam.datasets.recordings.frame_deskew import OdometryDeskew

    hook = OdometryDeskew()
    rep = extract_frames(small_bags["ros1"], SMALL, tmp_path / "f", deskew=hook, figures=False)
    assert rep["deskewed"] and sum(f["written"] for f in rep["frames"]) == 4
    assert "no previous sweep" in hook.notes[0]
    # random points do not register: the frames are written raw, with the reason
    assert all("not de-skewed: registration failed" in n for n in hook.notes[1:])


def test_camera_info_size_disagreeing_with_images(tmp_path):
    from lidarcam.camera import CameraModel
    from lidarcam.clouds import PointCloud

    cam = CameraModel.pinhole(np.diag([300.0, 300.0, 1.0]), 640, 480)
    path = tmp_path / "mismatch.bag"
    with RecordingWriter(path) as w:
        for k in range(3):
            t = 10**18 + k * 100_000_000
            w.camera_info("/cam/info", t, cam)
            w.image("/cam/image", t, np.zeros((240, 320, 3), np.uint8))
            w.cloud("/lidar", t, PointCloud(np.ones((5, 3))))
    with pytest.raises(DataError, match=r"image is 320x240 but the camera_info says 640x480"):
        extract_frames(path, SMALL, tmp_path / "f")


def test_cli_info_and_errors(small_bags, tmp_path, capsys):
    assert main(["info", str(small_bags["sqlite3"])]) == 0
    out = capsys.readouterr().out
    assert "/lidar" in out and "sensor_msgs/msg/PointCloud2" in out and "Hz" in out
    code = main(
        [
            "extract",
            str(small_bags["ros1"]),
            "--image-topic",
            "/cam/image",
            "--cloud-topic",
            "/points",
            "--mode",
            "frames",
            "--out",
            str(tmp_path / "x"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "no topic /points; the bag has: /cam/image" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    code = main(
        [
            "extract",
            str(small_bags["ros1"]),
            "--image-topic",
            "/cam/image",
            "--cloud-topic",
            "/lidar",
            "--mode",
            "calibration",
            "--out",
            str(tmp_path / "x"),
        ]
    )
    assert code == 2 and "needs --board" in capsys.readouterr().err


@pytest.mark.parametrize("storage", ["ros1", "mcap"])
def test_calibration_mode_finds_every_still_pose(acfr_bags, acfr_half, tmp_path, storage):
    from lidarcam.calibration.recordings import extract_calibration

    rep = extract_calibration(acfr_bags[storage], ACFR, tmp_path / "c", acfr_half / "board.yaml")
    assert len(rep["captures"]) == 4  # the four held poses
    assert all(s["reason"].startswith("moving") for s in rep["skipped"])
    # each capture is the pose's own image and cloud
    from lidarcam.io import read_image

    for cap, pose in zip(rep["captures"], (2, 3, 4, 5)):
        got = read_image(tmp_path / "c" / "images" / f"{cap['id']}.png")
        want = read_image(acfr_half / "images" / f"pose{pose}.png")
        np.testing.assert_array_equal(got, want)
        cloud = read_cloud(tmp_path / "c" / "clouds" / f"{cap['id']}.pcd")
        ref = read_cloud(acfr_half / "clouds" / f"pose{pose}.pcd")
        np.testing.assert_allclose(cloud.xyz, ref.xyz, atol=1e-6)
    assert (tmp_path / "c" / "camera.yaml").is_file() and (tmp_path / "c" / "board.yaml").is_file()


def test_calibrate_bag_in_one_step(acfr_bags, acfr_half, acfr_tf_start, tmp_path, capsys):
    """`calibrate --bag`: the still captures extracted (the same pixels and points as the
    folder's, see above), then calibrated from the bag's /tf_static as the starting
    extrinsic; the full-size 40-pose comparison with the folder run is
    scripts/bench_recordings.py --acfr."""
    from lidarcam.io import read_json

    common = [
        "--no-loo",
        "--no-figures",
        "--no-overlays",
        "--no-joint",
        "--beam-divergence",
        "0.003",
    ]
    assert (
        main(
            [
                "-q",
                "calibrate",
                "--bag",
                str(acfr_bags["mcap"]),
                "--image-topic",
                ACFR.image,
                "--cloud-topic",
                ACFR.cloud,
                "--camera-info-topic",
                ACFR.camera_info,
                "--board",
                str(acfr_half / "board.yaml"),
                "--out",
                str(tmp_path / "bag"),
                *common,
            ]
        )
        == 0
    )
    rep = read_json(tmp_path / "bag" / "report.json")
    assert rep["n_used"] == 4
    assert rep["mean"]["reprojection_error_px"] < 3.0
    ext = read_json(tmp_path / "bag" / "extract_report.json")
    assert len(ext["captures"]) == 4
    # /tf_static: the solve's start, and how far the result is from it (the start is ~2.4 cm
    # and ~1 deg off the 40-capture result)
    start = ext["starting_extrinsic"]
    assert start["source"].endswith("/tf_static, camera <- lidar")
    np.testing.assert_allclose(start["T_cam_lidar"], acfr_tf_start, atol=1e-9)
    assert 0.005 < start["result_difference_m"] < 0.15
    assert 0.1 < start["result_difference_deg"] < 5.0
    out = capsys.readouterr().out
    assert "started from" in out and "/tf_static, camera <- lidar" in out
    assert all(c["lidar_board_sweeps"] == 2 for c in ext["captures"])  # guided by the start


def test_fuse_bag_in_one_step(small_bags, tmp_path, capsys):
    ext = tmp_path / "extrinsics.yaml"
    ext.write_text(
        "T_cam_lidar:\n- [0, -1, 0, 0]\n- [0, 0, -1, 0]\n- [1, 0, 0, 0]\n- [0, 0, 0, 1]\n"
    )
    boxes = tmp_path / "boxes.csv"
    boxes.write_text("100,80,220,160,car\n")
    code = main(
        [
            "fuse",
            "--bag",
            str(small_bags["mcap"]),
            "--image-topic",
            "/cam/image",
            "--cloud-topic",
            "/lidar",
            "--camera-info-topic",
            "/cam/info",
            "--extrinsics",
            str(ext),
            "--boxes",
            str(boxes),
            "--out",
            str(tmp_path / "f"),
        ]
    )
    assert code == 0 and "fused 4 of 4 frames" in capsys.readouterr().out
    assert len(list((tmp_path / "f").glob("frame_*.json"))) == 4
    assert (tmp_path / "f" / "frames" / "frames.json").is_file()


def test_frames_write_the_tf_static_extrinsic(tmp_path):
    from lidarcam.clouds import PointCloud
    from lidarcam.geometry import make_transform
    from lidarcam.io import read_extrinsics

    R = np.array([[0.0, -1, 0], [0, 0, -1], [1, 0, 0]])
    T_cam_lidar = make_transform(R, [0.1, -0.2, 0.05])
    path = tmp_path / "tf_mcap"
    with RecordingWriter(path, "mcap") as w:
        w.tf_static(10**18, {("camera", "lidar"): T_cam_lidar})
        for k in range(2):
            t = 10**18 + k * 100_000_000
            w.image("/cam/image", t, np.zeros((24, 32, 3), np.uint8), frame_id="camera")
            w.cloud("/lidar", t, PointCloud(np.ones((5, 3))), frame_id="lidar")
    extract_frames(path, Topics("/cam/image", "/lidar"), tmp_path / "f", figures=False)
    got = read_extrinsics(tmp_path / "f" / "tf_static_extrinsics.yaml")
    np.testing.assert_allclose(got, T_cam_lidar, atol=1e-9)


def test_calibrate_recording_without_a_camera_model(tmp_path):
    """No CameraInfo topic and no camera file, or a camera file that is not there: the
    library says what is missing before any work (the recording is not even opened)."""
    from lidarcam.calibration.recordings import calibrate_recording

    topics = Topics(image=ACFR.image, cloud=ACFR.cloud)
    bag, board = tmp_path / "none.bag", tmp_path / "board.yaml"
    with pytest.raises(DataError, match="none.bag: no camera model: give the CameraInfo topic"):
        calibrate_recording(bag, topics, board, tmp_path / "o")
    with pytest.raises(DataError, match="missing.yaml: camera file not found"):
        calibrate_recording(bag, topics, board, tmp_path / "o", camera=tmp_path / "missing.yaml")
