"""``lidarcam fuse`` and ``lidarcam project``: KITTI frames, any plate from files, errors."""

from __future__ import annotations

import json

from conftest import SAMPLES

from lidarcam.cli import main

ROOT = SAMPLES / "kitti" / "training"


def test_fuse_command_on_the_bundled_frame(tmp_path, capsys):
    kitti = SAMPLES / "kitti"
    code = main(
        [
            "fuse",
            "--kitti",
            str(kitti),
            "--frame",
            "000134",
            "--boxes",
            "labels",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 0
    out = json.loads((tmp_path / "000134.json").read_text())
    assert out["frame"] == "000134" and out["frame_of_reference"] == "cam0_rect"
    assert len(out["objects"]) == 15
    assert set(out["objects"][0]) >= {
        "box_xyxy",
        "label",
        "score",
        "n_points",
        "distance_m",
        "center_m",
        "reliable",
    }
    car = out["objects"][0]  # label: Car at 11.07 m (nearest point of its 3-D box)
    assert car["label"] == "Car" and abs(car["distance_m"] - 11.07) < 0.35
    assert (tmp_path / "000134_fusion.png").stat().st_size > 10000
    assert "wrote" in capsys.readouterr().out


def test_fuse_command_errors_are_one_line(tmp_path, capsys):
    code = main(
        ["fuse", "--kitti", str(SAMPLES / "kitti"), "--frame", "999999", "--out", str(tmp_path)]
    )
    assert code == 2
    err = capsys.readouterr().err
    assert "999999.txt: missing for frame 999999" in err and "Traceback" not in err


def test_project_command_draws_the_sweep(tmp_path, capsys):
    assert (
        main(
            [
                "project",
                "--kitti",
                str(SAMPLES / "kitti"),
                "--frame",
                "000134",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    assert (tmp_path / "000134_points.png").stat().st_size > 10000
    assert "points in the image" in capsys.readouterr().out
    assert main(["project", "--image", "x.png", "--out", str(tmp_path)]) == 2


def test_fuse_any_plate_from_files(tmp_path):
    """The non-KITTI path: image, sweep, camera.yaml, extrinsics.yaml and a box file."""
    from lidarcam.datasets.kitti import KittiObject
    from lidarcam.io import write_yaml

    kitti = KittiObject(SAMPLES / "kitti")
    calib = kitti.calib("000134")
    height, width = kitti.image("000134").shape[:2]
    camera, _ = calib.camera(2, width, height)
    write_yaml(tmp_path / "camera.yaml", camera.to_dict())
    write_yaml(tmp_path / "extrinsics.yaml", {"T_cam_lidar": calib.T_cam_velo(2).tolist()})
    root = SAMPLES / "kitti" / "training"
    args = [
        "fuse",
        "--image",
        str(root / "image_2" / "000134.png"),
        "--cloud",
        str(root / "velodyne" / "000134.bin"),
        "--camera",
        str(tmp_path / "camera.yaml"),
        "--extrinsics",
        str(tmp_path / "extrinsics.yaml"),
        "--boxes",
        str(root / "label_2" / "000134.txt"),
        "--out",
        str(tmp_path / "out"),
    ]
    assert main(args) == 0
    plate = json.loads((tmp_path / "out" / "000134.json").read_text())
    assert plate["frame_of_reference"] == "camera"
    assert (
        main(
            [
                "fuse",
                "--kitti",
                str(SAMPLES / "kitti"),
                "--frame",
                "000134",
                "--out",
                str(tmp_path / "k"),
            ]
        )
        == 0
    )
    kit = json.loads((tmp_path / "k" / "000134.json").read_text())
    for a, b in zip(plate["objects"], kit["objects"], strict=True):
        # Same points; cam2_rect and cam0_rect are ~6 cm apart along x.
        assert a["n_points"] == b["n_points"]
        assert abs(a["distance_m"] - b["distance_m"]) < 0.1
    (tmp_path / "extrinsics.yaml").write_text("T_cam_lidar: [[1, 0, 0]]\n")
    assert main(args) == 2


def test_plate_mode_names_the_missing_flag(tmp_path, capsys):
    image = str(ROOT / "image_2" / "000134.png")
    out = ["--out", str(tmp_path)]
    assert main(["fuse", "--image", image, *out]) == 2
    assert "fuse --image needs --model or --boxes FILE" in capsys.readouterr().err
    assert main(["fuse", "--image", image, "--boxes", "b.txt", *out]) == 2
    assert "without --kitti, --cloud is needed" in capsys.readouterr().err
    assert main(["fuse", "--kitti", str(SAMPLES / "kitti"), *out]) == 2
    assert "--kitti needs --frame" in capsys.readouterr().err
    assert (
        main(
            ["fuse", "--kitti", str(SAMPLES / "kitti"), "--frame", "000134"]
            + ["--boxes", "b.txt", *out]
        )
        == 2
    )
    assert "with --kitti, --boxes must be 'labels'" in capsys.readouterr().err
    assert (
        main(
            ["fuse", "--kitti", str(SAMPLES / "kitti"), "--frame", "000134"]
            + ["--shrink", "0.6", *out]
        )
        == 2
    )
    assert "--shrink 0.6: expected a fraction in [0, 0.5)" in capsys.readouterr().err


def test_fuse_keeps_road_classes_and_merges_cyclists_unless_all():
    import argparse

    from lidarcam.fusion.cli import add_box_source, detector_from_args

    parser = argparse.ArgumentParser()
    add_box_source(parser)
    road = detector_from_args(parser.parse_args(["--model", "default"]))
    kept = sorted(road.names[c] for c in road.settings.classes)
    assert kept == ["bicycle", "bus", "car", "motorbike", "person", "truck"]
    assert road.settings.cyclists
    everything = detector_from_args(parser.parse_args(["--model", "default", "--classes", "all"]))
    assert everything.settings.classes is None
    cars = detector_from_args(parser.parse_args(["--model", "default", "--classes", "car"]))
    assert [cars.names[c] for c in cars.settings.classes] == ["car"]
