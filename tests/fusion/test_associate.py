"""Fusion: points into boxes on a ray-cast scene with known truth, the bundled KITTI frames,
the commands, and bad input."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from conftest import SAMPLES, shared_path

from lidarcam.bench.kitti import run_kitti_bench
from lidarcam.camera import CameraModel
from lidarcam.cli import main
from lidarcam.errors import DataError
from lidarcam.fusion.associate import FusionSettings, fuse_boxes
from lidarcam.geometry import make_transform, transform_points

# LiDAR x forward, y left, z up -> camera x right, y down, z forward.
R_CAM_LIDAR = np.array([[0.0, -1, 0], [0, 0, -1], [1, 0, 0]])
T_CAM_LIDAR = make_transform(R_CAM_LIDAR, [0.0, -0.1, -0.2])
CAMERA = CameraModel.pinhole([[800, 0, 640], [0, 800, 240], [0, 0, 1]], 1280, 480)
LIDAR_HEIGHT = 1.7


def ray_cast(boxes_lidar, rng, noise_m=0.01):
    """A 32-beam sweep over the front 100 deg of a scene: ground, a wall at 40 m, and
    axis-aligned boxes ``(lo, hi)`` in the LiDAR frame. Returns points and the id of what each
    point hit (-1 ground, -2 wall, k box k)."""
    elev = np.radians(np.linspace(-16, 6, 32))
    azim = np.radians(np.arange(-50, 50, 0.15))
    E, A = np.meshgrid(elev, azim)
    d = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
    t_best = np.full(len(d), np.inf)
    hit = np.full(len(d), -3)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ground = np.where(d[:, 2] < 0, -LIDAR_HEIGHT / d[:, 2], np.inf)
        t_wall = np.where(d[:, 0] > 0, 40.0 / d[:, 0], np.inf)
        for t, label in ((t_ground, -1), (t_wall, -2)):
            better = t < t_best
            t_best[better], hit[better] = t[better], label
        for k, (lo, hi) in enumerate(boxes_lidar):
            t1, t2 = (np.asarray(lo) - 0) / d, (np.asarray(hi) - 0) / d
            t_near = np.nanmax(np.minimum(t1, t2), axis=1)
            t_far = np.nanmin(np.maximum(t1, t2), axis=1)
            ok = (t_near <= t_far) & (t_near > 0) & (t_near < t_best)
            t_best[ok], hit[ok] = t_near[ok], k
    keep = np.isfinite(t_best) & (t_best < 80)
    r = t_best[keep] + rng.normal(0, noise_m, keep.sum())
    return d[keep] * r[:, None], hit[keep]


def box_2d(lo, hi, pad=6.0):
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    uv, _ = CAMERA.project(transform_points(T_CAM_LIDAR, corners))
    return (uv[:, 0].min() - pad, uv[:, 1].min() - pad, uv[:, 0].max() + pad, uv[:, 1].max() + pad)


def nearest_distance_cam(lo, hi):
    corners = np.array(
        [
            [x, y, z]
            for x in np.linspace(lo[0], hi[0], 30)
            for y in np.linspace(lo[1], hi[1], 30)
            for z in (lo[2], hi[2])
        ]
    )
    return float(np.linalg.norm(transform_points(T_CAM_LIDAR, corners), axis=1).min())


CAR = ((15.0, -1.2, -1.7), (18.9, 0.4, -0.2))  # 3.9 x 1.6 x 1.5 m, 15 m ahead
PERSON = ((11.0, -0.1, -1.7), (11.5, 0.5, 0.05))  # in front of the car, overlapping it


def test_recovers_distances_and_keeps_the_occluder_points_out(rng):
    points, hit = ray_cast([CAR, PERSON], rng)
    boxes = [(*box_2d(*CAR), "Car", 0.9), (*box_2d(*PERSON), "Pedestrian", 0.8)]
    result = fuse_boxes(points, boxes, CAMERA, T_CAM_LIDAR)
    car, person = result.objects
    assert abs(car.distance_m - nearest_distance_cam(*CAR)) < 0.05
    assert abs(person.distance_m - nearest_distance_cam(*PERSON)) < 0.05
    assert np.all(hit[car.point_index] == 0), "the car used points of something else"
    assert np.all(hit[person.point_index] == 1)
    assert car.n_points > 100 and person.n_points > 30
    true_car_centre = transform_points(T_CAM_LIDAR, (np.add(*CAR) / 2)[None])[0]
    assert np.linalg.norm(np.array(car.center_m) - true_car_centre) < 0.3
    assert car.reliable and person.reliable


def test_shrink_baseline_is_fooled_by_the_occluder(rng):
    points, hit = ray_cast([CAR, PERSON], rng)
    boxes = [(*box_2d(*CAR), "Car", 0.9), (*box_2d(*PERSON), "Pedestrian", 0.8)]
    settings = FusionSettings(method="shrink", shrink=0.1)
    shrink_car = fuse_boxes(points, boxes, CAMERA, T_CAM_LIDAR, settings=settings).objects[0]
    ours_car = fuse_boxes(points, boxes, CAMERA, T_CAM_LIDAR).objects[0]
    assert np.any(hit[shrink_car.point_index] == 1)  # the person's points leak into the car
    assert shrink_car.distance_m < nearest_distance_cam(*CAR) - 2.0
    assert abs(ours_car.distance_m - nearest_distance_cam(*CAR)) < 0.05


def test_box_with_no_points_and_bad_box(rng):
    points, _ = ray_cast([CAR], rng)
    sky = fuse_boxes(points, [(600, 0, 640, 20, "Car")], CAMERA, T_CAM_LIDAR).objects[0]
    assert sky.distance_m is None and not sky.reliable and sky.n_points == 0
    with pytest.raises(DataError, match=r"expected finite x1 < x2"):
        fuse_boxes(points, [(10, 10, 5, 20)], CAMERA, T_CAM_LIDAR)
    with pytest.raises(DataError, match="NaN/inf"):
        fuse_boxes(np.full((5, 3), np.nan), [], CAMERA, T_CAM_LIDAR)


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


def test_bench_lists_a_bad_frame_and_runs_the_rest(tmp_path):
    root = tmp_path / "kitti" / "training"
    shutil.copytree(SAMPLES / "kitti" / "training", root)
    with open(root / "velodyne" / "000114.bin", "ab") as f:
        f.write(b"\0" * 6)  # not a multiple of 16 bytes
    bench = run_kitti_bench(root, progress=False)
    bad = bench["summary"]["bad_frames"]
    assert [b["frame"] for b in bad] == ["000114"]
    assert "not a multiple of 16" in bad[0]["reason"]
    assert bench["summary"]["frames"] == ["000134"]
    assert bench["summary"]["n_evaluated"] > 5


def test_bench_command_writes_summary_csv_and_figure(tmp_path):
    assert main(["bench", "kitti", "--kitti", str(SAMPLES / "kitti"), "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary["lidar"]["by_distance"]) == {"0-10", "10-20", "20-40", "40+"}
    assert (tmp_path / "objects.csv").read_text().startswith("frame,class,")
    assert (tmp_path / "distance_error.png").exists()


def test_kitti_targets_on_the_five_labelled_frames():
    """The issue's targets: Car/Van/Pedestrian/Cyclist, occlusion <= 1, >= 20 points."""
    kitti = shared_path("data", "kitti_object")
    summary = run_kitti_bench(kitti, progress=False)["summary"]
    stats = summary["lidar"]["all"]
    assert stats["n"] >= 15
    assert stats["share_without_estimate"] <= 0.10
    assert stats["median_abs_distance_error_m"] <= 0.15
    for cls in ("Car", "Van"):
        if cls in summary["lidar"]["by_class"]:
            assert summary["lidar"]["by_class"][cls]["median_center_error_m"] <= 0.5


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


def test_fuse_and_bench_with_the_bundled_detector(tmp_path):
    """Detection + fusion end to end on the bundled frames (bundled model, no ../shared)."""
    assert (
        main(
            [
                "fuse",
                "--kitti",
                str(SAMPLES / "kitti"),
                "--frame",
                "000114",
                "--model",
                "default",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    out = json.loads((tmp_path / "000114.json").read_text())
    cars = [o for o in out["objects"] if o["label"] == "car" and o["reliable"]]
    assert len(cars) >= 3
    # The nearest car of the frame (label: 15.45 m to its nearest surface) is found.
    assert min(abs(o["distance_m"] - 15.45) for o in cars) < 0.3
    from lidarcam.detectors import load_detector

    bench = run_kitti_bench(SAMPLES / "kitti", boxes=load_detector("default"), progress=False)
    det = bench["summary"]["detection"]
    assert det["tp"] > 0 and 0 < det["recall"] <= 1 and 0 < det["precision"] <= 1
    assert bench["summary"]["boxes"] == "detector"


def test_plate_frame_applies_the_calibrations_ring_corrections(tmp_path):
    from lidarcam.clouds import PointCloud, write_pcd
    from lidarcam.fusion.plate import load_plate_frame
    from lidarcam.io import write_image, write_yaml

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
