"""``extrinsics.yaml`` and the KITTI / ROS exports of an extrinsic."""

from __future__ import annotations

import numpy as np

from lidarcam.calibration.exports import (
    extrinsics_document,
    kitti_velo_to_cam_text,
    ros_static_transform_lines,
    write_extrinsics,
)
from lidarcam.geometry import invert_transform, make_transform, rotation_from_rpy
from lidarcam.io import read_yaml

T = make_transform(rotation_from_rpy(0.1, -0.2, 0.3), [0.05, -0.12, -0.08])
COV = np.diag([1e-6, 4e-6, 9e-6, 1e-4, 4e-4, 9e-4])


def test_document_round_trip_and_defaults():
    doc = extrinsics_document(T, COV, {"images": "i/"})
    assert np.allclose(doc["T_cam_lidar"], T) and np.allclose(doc["xyz_m"], T[:3, 3])
    assert np.allclose(rotation_from_rpy(*doc["rpy_rad"]), T[:3, :3])
    qx, qy, qz, qw = doc["quat_xyzw"]
    assert np.isclose(qx**2 + qy**2 + qz**2 + qw**2, 1.0)
    assert doc["covariance_method"] == "statistical (Jacobian of the fit)"
    assert np.allclose(doc["std"]["translation_m"], [0.01, 0.02, 0.03])
    assert doc["settings"] == {} and "lidar_ring_corrections" not in doc
    rings = {"ring": [0], "correction_m": [0.01], "std_m": [0.001], "convention": "c"}
    assert extrinsics_document(T, COV, {}, ring_corrections=rings)["lidar_ring_corrections"]


def test_kitti_and_ros_texts():
    text = kitti_velo_to_cam_text(T)
    R = np.array(text.split("R: ")[1].split("\n")[0].split(), float).reshape(3, 3)
    t = np.array(text.split("T: ")[1].split("\n")[0].split(), float)
    assert np.allclose(R, T[:3, :3], atol=1e-6) and np.allclose(t, T[:3, 3], atol=1e-6)
    ros = ros_static_transform_lines(T, "velodyne", "cam")
    nums = ros.splitlines()[1].split()[3:10]  # rosrun tf2_ros static_transform_publisher
    assert np.allclose([float(v) for v in nums[:3]], invert_transform(T)[:3, 3], atol=1e-6)
    assert ros.splitlines()[1].endswith("velodyne cam") and "--child-frame-id cam" in ros


def test_write_extrinsics_with_and_without_exports(tmp_path):
    paths = write_extrinsics(tmp_path / "a", T, COV, {"images": "i/"}, {"jobs": 1})
    assert [p.name for p in paths] == ["extrinsics.yaml"]
    assert read_yaml(paths[0])["settings"] == {"jobs": 1}
    paths = write_extrinsics(tmp_path / "b", T, COV, {}, export_kitti=True, export_ros=True)
    assert [p.name for p in paths] == [
        "extrinsics.yaml",
        "calib_velo_to_cam.txt",
        "calib_Tr_velo_to_cam.txt",
        "static_transform_publisher.txt",
    ]


def test_kitti_exports_read_back_and_calib_time_is_a_date(tmp_path):
    import re
    from datetime import datetime

    from lidarcam.calibration.exports import kitti_calib_time
    from lidarcam.io import read_extrinsics

    paths = write_extrinsics(tmp_path, T, COV, {}, export_kitti=True)
    raw, obj = tmp_path / "calib_velo_to_cam.txt", tmp_path / "calib_Tr_velo_to_cam.txt"
    assert raw in paths and obj in paths
    assert np.allclose(read_extrinsics(raw), T, atol=1e-6)
    assert np.allclose(read_extrinsics(obj), T, atol=1e-6)
    assert obj.read_text().startswith("Tr_velo_to_cam: ") and len(obj.read_text().split()) == 13
    stamp = raw.read_text().splitlines()[0].removeprefix("calib_time: ")
    assert re.fullmatch(r"\d\d-[A-Z][a-z]{2}-\d{4} \d\d:\d\d:\d\d", stamp)
    assert kitti_calib_time(datetime(2012, 3, 15, 11, 37, 16)) == "15-Mar-2012 11:37:16"


def test_frame_names_settable_and_checked(tmp_path):
    import pytest

    from lidarcam.errors import ConfigError

    paths = write_extrinsics(
        tmp_path, T, COV, {}, export_ros=True, parent_frame="velodyne",
        child_frame="camera_color_optical_frame",
    )  # fmt: skip
    text = paths[-1].read_text()
    assert "velodyne camera_color_optical_frame" in text
    assert "--frame-id velodyne --child-frame-id camera_color_optical_frame" in text
    with pytest.raises(ConfigError, match="child_frame must be a ROS frame id"):
        write_extrinsics(tmp_path / "x", T, COV, {}, export_ros=True, child_frame="my cam")
    assert not (tmp_path / "x").exists()  # refused before anything was written
    with pytest.raises(ConfigError, match="parent_frame must be a ROS frame id"):
        ros_static_transform_lines(T, "/lidar", "cam")
