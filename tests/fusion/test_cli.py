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
    assert "b.txt: box file not found" in capsys.readouterr().err
    both = ["fuse", "--kitti", str(SAMPLES / "kitti"), "--frames", "000134", "--all", *out]
    assert main(both) == 2
    assert "give --frames ID [ID ...] or --all, not both" in capsys.readouterr().err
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


def test_a_bad_frame_is_listed_and_the_others_run(tmp_path, capsys):
    kitti = ["fuse", "--kitti", str(SAMPLES / "kitti"), "--jobs", "1"]
    code = main([*kitti, "--frames", "000134", "999999", "000114", "--out", str(tmp_path)])
    assert code == 1  # some frames failed, the rest written
    captured = capsys.readouterr()
    assert "frame 999999 failed: " in captured.err and "999999.txt: missing" in captured.err
    assert "2 of 3 frames fused; failed: 999999" in captured.out
    assert {p.name for p in tmp_path.glob("*.json")} == {
        "000134.json", "000114.json", "frames.json", "settings.json"
    }  # fmt: skip
    listing = json.loads((tmp_path / "frames.json").read_text())
    assert listing["frames"] == ["000134", "000114"]
    assert [b["frame"] for b in listing["bad_frames"]] == ["999999"]
    assert "calib/999999.txt: missing for frame 999999" in listing["bad_frames"][0]["reason"]
    assert main([*kitti, "--frames", "999998", "999999", "--out", str(tmp_path / "n")]) == 2


def test_all_frames_in_worker_processes_equal_one_process(tmp_path, capsys):
    for jobs in ("1", "2"):
        out = tmp_path / jobs
        args = ["fuse", "--kitti", str(SAMPLES / "kitti"), "--all", "--jobs", jobs]
        assert main([*args, "--out", str(out)]) == 0
    assert "2 frames fused" in capsys.readouterr().out
    for name in ("000114.json", "000134.json", "frames.json"):
        assert json.loads((tmp_path / "1" / name).read_text()) == json.loads(
            (tmp_path / "2" / name).read_text()
        )


def test_kitti_frames_from_a_detections_json(tmp_path):
    """What `lidarcam detect` writes for many images: each frame takes its image's entry."""
    from lidarcam.datasets.kitti import KittiObject
    from lidarcam.fusion import label_boxes

    dataset = KittiObject(SAMPLES / "kitti")
    images = []
    for frame in ("000114", "000134"):
        dets = [
            {"box_xyxy": list(b.box_xyxy), "score": 0.9, "class_id": -1, "label": b.label}
            for b in label_boxes(dataset.labels(frame))
        ]
        images.append({"image": f"elsewhere/{frame}.png", "detections": dets, "error": None})
    (tmp_path / "detections.json").write_text(json.dumps({"images": images, "failed": 0}))
    args = ["fuse", "--kitti", str(SAMPLES / "kitti"), "--jobs", "1", "--all"]
    boxes = ["--boxes", str(tmp_path / "detections.json")]
    assert main([*args, *boxes, "--out", str(tmp_path / "det")]) == 0
    assert main([*args, "--out", str(tmp_path / "lab")]) == 0
    for frame in ("000114", "000134"):
        det = json.loads((tmp_path / "det" / f"{frame}.json").read_text())["objects"]
        lab = json.loads((tmp_path / "lab" / f"{frame}.json").read_text())["objects"]
        assert [o["score"] for o in det] == [0.9] * len(lab)
        assert [o["distance_m"] for o in det] == [o["distance_m"] for o in lab]


def test_fuse_a_plate_frame_from_a_csv_box_file(tmp_path):
    from lidarcam.datasets.kitti import KittiObject
    from lidarcam.io import write_yaml

    kitti = KittiObject(SAMPLES / "kitti")
    calib = kitti.calib("000134")
    height, width = kitti.image("000134").shape[:2]
    camera, _ = calib.camera(2, width, height)
    write_yaml(tmp_path / "camera.yaml", camera.to_dict())
    write_yaml(tmp_path / "extrinsics.yaml", {"T_cam_lidar": calib.T_cam_velo(2).tolist()})
    car = kitti.labels("000134")[0]  # a Car about 11 m away
    x1, y1, x2, y2 = car.box_xyxy
    (tmp_path / "boxes.csv").write_text(f"x1,y1,x2,y2,label,score\n{x1},{y1},{x2},{y2},car,0.7\n")
    args = [
        "fuse",
        "--image", str(ROOT / "image_2" / "000134.png"),
        "--cloud", str(ROOT / "velodyne" / "000134.bin"),
        "--camera", str(tmp_path / "camera.yaml"),
        "--extrinsics", str(tmp_path / "extrinsics.yaml"),
        "--boxes", str(tmp_path / "boxes.csv"),
        "--out", str(tmp_path / "out"),
    ]  # fmt: skip
    assert main(args) == 0
    (obj,) = json.loads((tmp_path / "out" / "000134.json").read_text())["objects"]
    assert (obj["label"], obj["score"]) == ("car", 0.7) and abs(obj["distance_m"] - 11.07) < 0.4


def test_project_bag_draws_the_deskewed_frames(tmp_path, capsys):
    """A moving-plate recording with an odometry topic: project --bag draws each frame's
    de-skewed sweep; the points in the image are those of the true-motion de-skew."""
    import numpy as np

    from lidarcam import project_points
    from lidarcam.datasets.recordings import RecordingWriter
    from lidarcam.datasets.recordings.deskew import deskew_sweep
    from lidarcam.datasets.recordings.ego_motion import write_odometry
    from lidarcam.datasets.sim.moving import MovingSettings, simulate_moving_scene
    from lidarcam.io import read_json, write_yaml

    scene = simulate_moving_scene(
        MovingSettings(n_sweeps=2, seed=3, render_images=False, n_cars=2, camera_phase=0.3)
    )
    motion, t0 = scene.settings.motion, 1_700_000_000_000_000_000
    bag = tmp_path / "moving_mcap"
    with RecordingWriter(bag, "mcap") as w:
        for t in np.arange(-0.05, scene.sweeps[-1].stamp_end_s + 0.05, 0.01):
            write_odometry(w, "/odom", t0 + round(t * 1e9), motion(t)[0], child_frame_id="lidar")
        for sw in scene.sweeps:
            stamp = t0 + round(sw.camera_time_s * 1e9)
            w.camera_info("/cam/info", stamp, scene.camera)
            blank = np.zeros((scene.camera.height, scene.camera.width, 3), np.uint8)
            w.image("/cam/image", stamp, blank)
            w.cloud("/lidar", t0 + round(sw.stamp_start_s * 1e9), sw.cloud, frame_id="lidar")
    write_yaml(tmp_path / "ext.yaml", {"T_cam_lidar": scene.T_cam_lidar.tolist()})
    args = ["project", "--bag", str(bag), "--image-topic", "/cam/image", "--cloud-topic"]
    args += ["/lidar", "--camera-info-topic", "/cam/info", "--odom-topic", "/odom"]
    code = main(args + ["--extrinsics", str(tmp_path / "ext.yaml"), "--out", str(tmp_path / "p")])
    out = capsys.readouterr().out
    assert code == 0 and "drew 2 of 2 frames" in out and "de-skewed with poses of" in out
    assert sorted(p.name for p in (tmp_path / "p").glob("*.png")) == [
        "frame_000000_points.png",
        "frame_000001_points.png",
    ]
    frames = read_json(tmp_path / "p" / "frames" / "frames.json")["frames"]
    assert all(f["deskewed"] for f in frames)
    for k, sw in enumerate(scene.sweeps):
        true = deskew_sweep(sw.cloud.xyz, sw.times_s, motion, sw.camera_time_s)
        n_true = len(project_points(true, scene.T_cam_lidar, scene.camera))
        line = next(s for s in out.splitlines() if s.startswith(f"frame_{k:06d}:"))
        assert abs(int(line.split()[1]) - n_true) <= 2, line


def test_failed_fuse_leaves_the_previous_outputs_and_no_settings_behind(tmp_path, capsys):
    """Nothing is written before the inputs are read; a failed run leaves OUT as it was; a
    new run moves the previous outputs to OUT.prev; the reports never name the temporary
    folder."""
    out = tmp_path / "out"
    argv = ["fuse", "--kitti", str(SAMPLES / "kitti"), "--boxes", "labels", "--out", str(out)]
    assert main([*argv, "--frame", "000134"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert set(before) == {"000134.json", "000134_fusion.png", "frames.json", "settings.json"}
    assert all(b"tmp-" not in before[n] for n in ("000134.json", "settings.json"))
    capsys.readouterr()
    assert main([*argv, "--kitti", str(tmp_path / "none"), "--frame", "000134"]) == 2
    assert main(["fuse", "--image", "x.png", "--out", str(tmp_path / "o2")]) == 2
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no settings.json, no tmp
    assert main([*argv, "--frame", "999999"]) == 2  # the batch ran: its listing kept aside
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    failed = json.loads((tmp_path / "out.failed" / "frames.json").read_text())
    assert failed["bad_frames"][0]["frame"] == "999999"
    assert main([*argv, "--frame", "000134"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "out.prev"]
    assert (tmp_path / "out.prev" / "000134.json").read_bytes() == before["000134.json"]
    (tmp_path / "file").write_text("x")
    assert main(["project", "--image", "x.png", "--out", str(tmp_path / "file")]) == 2
    assert "file: exists and is a file" in capsys.readouterr().err
