"""Fusion for any sensor plate: loading and checking a frame's four files, box files,
fusing in the camera frame."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import SAMPLES

from lidarcam.clouds import PointCloud, write_pcd
from lidarcam.datasets.kitti import KittiObject
from lidarcam.errors import ConfigError, DataError
from lidarcam.fusion import fuse_files, fuse_kitti_frame, load_plate_frame, read_box_file
from lidarcam.io import write_image, write_yaml

ROOT = SAMPLES / "kitti" / "training"


@pytest.fixture
def plate(tmp_path):
    """A bundled KITTI frame as a plate capture: image, sweep, camera.yaml, extrinsics.yaml."""
    kitti = KittiObject(SAMPLES / "kitti")
    calib = kitti.calib("000134")
    height, width = kitti.image("000134").shape[:2]
    camera, _ = calib.camera(2, width, height)
    write_yaml(tmp_path / "camera.yaml", camera.to_dict())
    write_yaml(tmp_path / "extrinsics.yaml", {"T_cam_lidar": calib.T_cam_velo(2).tolist()})
    return [
        ROOT / "image_2" / "000134.png",
        ROOT / "velodyne" / "000134.bin",
        tmp_path / "camera.yaml",
        tmp_path / "extrinsics.yaml",
    ]


def test_plate_frame_applies_the_calibrations_ring_corrections(tmp_path):
    camera = {
        "width": 64,
        "height": 48,
        "distortion_model": "plumb_bob",
        "K": [50, 0, 32, 0, 50, 24, 0, 0, 1],
        "D": [0, 0, 0, 0, 0],
    }
    write_yaml(tmp_path / "camera.yaml", camera)
    write_image(tmp_path / "f.png", np.zeros((48, 64, 3), np.uint8))
    xyz = np.array([[5.0, 0, 0], [0, 4.0, 0]])
    write_pcd(tmp_path / "f.pcd", PointCloud(xyz, {"ring": np.array([3, 7], np.uint16)}))
    ext = {
        "T_cam_lidar": np.eye(4).tolist(),
        "lidar_ring_corrections": {"ring": [3, 7], "correction_m": [0.02, -0.01]},
    }
    write_yaml(tmp_path / "extrinsics.yaml", ext)
    files = [tmp_path / n for n in ("f.png", "f.pcd", "camera.yaml", "extrinsics.yaml")]
    _, cloud, _, T = load_plate_frame(*files)
    assert np.allclose(cloud.xyz, [[5.02, 0, 0], [0, 3.99, 0]], atol=1e-6)
    assert np.allclose(T, np.eye(4))
    write_pcd(tmp_path / "f.pcd", PointCloud(xyz))  # no ring field: left as it is
    assert np.allclose(load_plate_frame(*files)[1].xyz, xyz)


def test_missing_files_and_size_mismatch(plate, tmp_path):
    for k, name in enumerate(("image", "cloud", "camera", "extrinsics")):
        files = list(plate)
        files[k] = None
        with pytest.raises(ConfigError, match=f"a sensor-plate frame needs its {name} file"):
            load_plate_frame(*files)
    write_image(tmp_path / "small.png", np.zeros((10, 10, 3), np.uint8))
    with pytest.raises(DataError, match=r"small\.png: image is 10x10 but the camera"):
        load_plate_frame(tmp_path / "small.png", *plate[1:])


def test_box_file_keeps_scores_and_skips_dontcare(tmp_path):
    (tmp_path / "det.txt").write_text(
        "Car 0 0 0 100 120 200 180 0 0 0 0 0 0 0 0.8\n"
        "DontCare -1 -1 -10 300 100 320 120 -1 -1 -1 -1000 -1000 -1000 -10\n"
        "Pedestrian 0 0 0 400 100 430 190 0 0 0 0 0 0 0\n"
    )
    car, person = read_box_file(tmp_path / "det.txt")
    assert (car.label, car.score, car.box_xyxy) == ("Car", 0.8, (100.0, 120.0, 200.0, 180.0))
    assert (person.label, person.score) == ("Pedestrian", 1.0)


def test_fuse_files_is_the_kitti_fusion_in_the_camera_frame(plate, tmp_path):
    boxes = ROOT / "label_2" / "000134.txt"
    report, png, json_path = fuse_files(*plate, boxes=boxes)
    assert png is None and json_path is None
    assert report["frame"] == "000134" and report["frame_of_reference"] == "camera"
    kitti = fuse_kitti_frame(KittiObject(SAMPLES / "kitti"), "000134").to_json()
    assert len(report["objects"]) == len(kitti["objects"]) == 15
    for a, b in zip(report["objects"], kitti["objects"], strict=True):
        assert a["n_points"] == b["n_points"] and a["box_xyxy"] == b["box_xyxy"]
    again, png, json_path = fuse_files(*plate, boxes=boxes, out_dir=tmp_path / "out")
    assert json.loads(json_path.read_text()) == again == report
    assert png.name == "000134_fusion.png" and png.stat().st_size > 10000
    with pytest.raises(ConfigError, match="boxes: expected a detector, a box file or a list"):
        fuse_files(*plate, boxes=None)


def test_fuse_files_takes_the_images_entry_of_a_detections_json(plate, tmp_path):
    label_boxes_file = ROOT / "label_2" / "000134.txt"
    from_labels, _, _ = fuse_files(*plate, boxes=label_boxes_file)
    dets = [
        {"box_xyxy": list(b.box_xyxy), "score": 1.0, "class_id": -1, "label": b.label}
        for b in read_box_file(label_boxes_file)
    ]
    report = {"images": [{"image": "other.png", "detections": []}]}
    report["images"].append({"image": "some/where/000134.png", "detections": dets})
    (tmp_path / "detections.json").write_text(json.dumps(report))
    from_json, _, _ = fuse_files(*plate, boxes=tmp_path / "detections.json")
    assert from_json == from_labels
