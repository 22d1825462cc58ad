"""extract --mode calibration's LiDAR side (the board plane stable through a still period)
and the /tf_static starting extrinsic of calibrate --bag."""

from __future__ import annotations

from dataclasses import replace

import pytest

from lidarcam.datasets.recordings import Topics

ACFR = Topics("/camera/image", "/velodyne_points", "/camera/camera_info")
N_POSES = 4  # conftest.ACFR_POSES
DRIFT = 1  # the second pose's board turns and moves back in the LiDAR, its images stay still


@pytest.fixture(scope="module")
def drift_bag(acfr_half, make_acfr_recording, tmp_path_factory):
    from lidarcam.datasets.recordings.from_captures import HoldSettings

    path = tmp_path_factory.mktemp("drift") / "drift_mcap"
    hold = HoldSettings(hold_s=0.8, move_s=0.3, seed=3)  # as the other ACFR recordings
    hold = replace(hold, lidar_drift_pose=DRIFT, lidar_drift_deg=1.5, lidar_drift_m=0.03)
    return path, make_acfr_recording(acfr_half, path, "mcap", hold)


def test_board_moving_in_the_lidar_only_is_skipped(drift_bag, acfr_half, tmp_path):
    from lidarcam.calibration.recordings import extract_calibration

    path, truth = drift_bag
    rep = extract_calibration(path, ACFR, tmp_path / "c", acfr_half / "board.yaml")
    # the drifting pose is skipped, the three held ones kept and renumbered
    assert [c["id"] for c in rep["captures"]] == ["pose1", "pose2", "pose3"]
    assert sorted(p.name for p in (tmp_path / "c" / "images").iterdir()) == [
        "pose1.png",
        "pose2.png",
        "pose3.png",
    ]
    moved = [s for s in rep["skipped"] if s["reason"].startswith("LiDAR board moved")]
    assert len(moved) == 1
    start, end = truth["poses"][DRIFT]
    assert start - 0.1 < moved[0]["start_s"] - truth["start_ns"] * 1e-9 < end
    # the turn (1.5 deg by the hold's end) and the move (3 cm) are seen, though the range
    # grid passed the period
    angle, cm = moved[0]["reason"].split(": ")[1].split(" between")[0].split(" / ")
    assert 1.0 < float(angle.rstrip("°")) <= 1.5
    assert 2.0 < float(cm.rstrip(" cm")) <= 3.0
    assert moved[0]["lidar_changed_fraction_max"] <= 0.002  # max_lidar_changed_fraction
    for c in rep["captures"]:  # the held poses: the same plane in every sweep
        assert c["lidar_board_sweeps"] == 2
        assert c["lidar_board_angle_deg"] < 0.01 and c["lidar_board_offset_m"] < 1e-4
    assert "starting_extrinsic" not in rep  # no /tf_static: the check ran unguided


def test_board_thresholds_are_checked():
    from lidarcam.datasets.recordings import StillSettings
    from lidarcam.errors import ConfigError

    with pytest.raises(ConfigError, match="max_board_angle_deg and max_board_offset_m"):
        StillSettings(max_board_offset_m=0)
