"""Point-to-box association on a ray-cast scene with known truth, bad input; the KITTI
benchmark on the bundled and the shared frames (its own tests are in tests/bench/)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import SAMPLES

from lidarcam.bench.kitti import run_kitti_bench
from lidarcam.camera import CameraModel
from lidarcam.cli import main
from lidarcam.errors import ConfigError, DataError
from lidarcam.fusion.associate import FusionSettings, fuse_boxes
from lidarcam.fusion.priors import class_prior
from lidarcam.fusion.shape import TORSO_DEPTH_M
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
    # A person's label box reaches ahead of the body the LiDAR sees (arms, legs): the
    # distance is the body's minus half the box's depth beyond the torso.
    ahead = (class_prior("Pedestrian").width_m - TORSO_DEPTH_M) / 2
    assert abs(person.distance_m - (nearest_distance_cam(*PERSON) - ahead)) < 0.05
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


def test_box_with_no_points_and_bad_boxes_get_a_reason_each(rng):
    """Bad boxes (not finite, zero area, outside the image) and an empty one: one estimate
    each, in order, never reliable, each with its reason; the good box is unaffected."""
    points, _ = ray_cast([CAR], rng)
    good = (*box_2d(*CAR), "Car")
    boxes = [
        (600, 0, 640, 20, "Car"),  # sky: no points
        (10, 10, 5, 20, "Car"),  # x2 < x1
        (10, 10, 10, 20, "Car"),  # zero width
        (np.nan, 10, 50, 20, "Car"),  # a detector's NaN
        (2000, 10, 2100, 50, "Car"),  # right of the 1280 px image
        ("a", 10, 50, 20, "Car"),  # not a number
        good,
    ]
    objects = fuse_boxes(points, boxes, CAMERA, T_CAM_LIDAR).objects
    assert len(objects) == 7
    sky, backwards, flat, nan, outside, text, car = objects
    assert "not finite" in text.reason
    assert sky.distance_m is None and sky.n_points == 0 and sky.reason
    assert "zero area" in backwards.reason and "zero area" in flat.reason
    assert "not finite" in nan.reason and "outside the 1280x480 image" in outside.reason
    assert nan.to_json()["box_xyxy"] == [None, 10.0, 50.0, 20.0]  # JSON has no NaN
    for obj in objects[:6]:
        assert not obj.reliable and obj.distance_m is None and obj.distance_sigma_m is None
        assert obj.to_json()["reason"] == obj.reason
    alone = fuse_boxes(points, [good], CAMERA, T_CAM_LIDAR).objects[0]
    assert car.distance_m == alone.distance_m and car.reliable
    with pytest.raises(DataError, match="NaN/inf"):
        fuse_boxes(np.full((5, 3), np.nan), [], CAMERA, T_CAM_LIDAR)
    # one bad coordinate among good points (float32, an extra column that may be NaN), for the
    # pinhole pass that checks them and for a distorted camera's path
    cloud = np.hstack([points, np.full((len(points), 1), np.nan)]).astype(np.float32)
    fuse_boxes(cloud, [good], CAMERA, T_CAM_LIDAR)  # NaN intensity: fine
    cloud[7, 1] = np.inf
    distorted = CameraModel.pinhole(CAMERA.K, 1280, 480, [0.1, 0.0, 0.0, 0.0, 0.0])
    for camera in (CAMERA, distorted):
        with pytest.raises(DataError, match=r"points_lidar: 1 points have NaN/inf coordinates"):
            fuse_boxes(cloud, [good], camera, T_CAM_LIDAR)


def test_cloud_behind_the_camera_and_all_boxes_empty(rng):
    """No point in front of the camera, or none in any box: every object has no estimate, a
    reason and reliable false; no exception."""
    points, _ = ray_cast([CAR], rng)
    behind = points * np.array([-1.0, 1.0, 1.0])  # the same sweep mirrored behind the car
    boxes = [(*box_2d(*CAR), "Car"), (100, 100, 200, 200, "Pedestrian")]
    for cloud in (behind, np.zeros((0, 3))):
        result = fuse_boxes(cloud, boxes, CAMERA, T_CAM_LIDAR)
        assert len(result.projection) == 0
        for obj in result.objects:
            assert obj.distance_m is None and not obj.reliable
            assert obj.reason == "no LiDAR points on the object"
    sky = [(600, 0, 640, 10, "Car"), (700, 0, 760, 8, "Car")]
    for obj in fuse_boxes(points, sky, CAMERA, T_CAM_LIDAR).objects:
        assert obj.distance_m is None and not obj.reliable and obj.reason


def test_sigmas_in_the_report_and_a_border_box_is_partial(rng):
    """Every estimate has its 1-sigma distance and centre in the JSON; the error is within
    2 sigma; a box cut by the image border is flagged as partial, with a larger sigma."""
    points, _ = ray_cast([CAR], rng)
    box = box_2d(*CAR)
    whole = fuse_boxes(points, [(*box, "Car")], CAMERA, T_CAM_LIDAR).objects[0]
    report = whole.to_json()
    assert 0 < report["distance_sigma_m"] <= report["center_sigma_m"]
    assert abs(whole.distance_m - nearest_distance_cam(*CAR)) <= 2 * whole.distance_sigma_m
    # The same car with the image ending in its middle: the box is cut at the border.
    narrow = CameraModel.pinhole(CAMERA.K, int((box[0] + box[2]) / 2), 480)
    cut = (box[0], box[1], narrow.width, box[3], "Car")
    partial = fuse_boxes(points, [cut], narrow, T_CAM_LIDAR).objects[0]
    assert not partial.reliable and "partial box at the image border" in partial.reason
    assert partial.distance_sigma_m > 3 * whole.distance_sigma_m
    # The LiDAR sees on past the border: the distance is still the whole car's.
    assert abs(partial.distance_m - nearest_distance_cam(*CAR)) < 0.1


def test_bad_method_is_a_config_error(rng):
    points, _ = ray_cast([CAR], rng)
    with pytest.raises(ConfigError, match="fusion method must be 'cluster' or 'shrink'"):
        fuse_boxes(points, [], CAMERA, T_CAM_LIDAR, settings=FusionSettings(method="nearest"))
    with pytest.raises(ConfigError, match="fusion margin must be >= 0"):
        fuse_boxes(points, [], CAMERA, T_CAM_LIDAR, settings=FusionSettings(margin=-0.1))


def test_result_json_and_box_forms(rng):
    """Boxes as tuples or as objects with box_xyxy/label/score give the same estimate; the
    report has the frame, its frame of reference and one entry per box."""
    points, _ = ray_cast([CAR], rng)
    box = box_2d(*CAR)

    class Detection:
        box_xyxy, label, score = box, "Car", 0.7

    as_tuple = fuse_boxes(points, [(*box, "Car", 0.7)], CAMERA, T_CAM_LIDAR)
    as_object = fuse_boxes(points, [Detection()], CAMERA, T_CAM_LIDAR)
    report = as_tuple.to_json("f1", "camera")
    assert report == as_object.to_json("f1", "camera")
    assert report["frame"] == "f1" and report["frame_of_reference"] == "camera"
    (obj,) = report["objects"]
    assert obj["label"] == "Car" and obj["score"] == 0.7 and obj["reliable"]
    assert obj["distance_m"] == round(as_tuple.objects[0].distance_m, 4)
    assert len(as_tuple.ground) == len(as_tuple.projection) and as_tuple.ground.any()
    assert as_tuple.ground_plane_lidar[2] > 0.99  # up = LiDAR z


def test_box_behind_a_nearer_one_is_flagged(rng):
    """A far box mostly covered by a nearer object's box is flagged, the nearer one is not."""
    near = ((8.0, -1.0, -1.7), (12.0, 1.0, 0.0))
    far = ((25.0, -0.8, -1.7), (29.0, 0.8, -0.2))
    points, _ = ray_cast([near, far], rng)
    boxes = [(*box_2d(*near), "Car"), (*box_2d(*far), "Car")]
    near_obj, far_obj = fuse_boxes(points, boxes, CAMERA, T_CAM_LIDAR).objects
    assert near_obj.reliable
    assert not far_obj.reliable and "covered by nearer objects" in far_obj.reason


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


def test_more_boxes_than_the_limit_is_one_clear_error(rng, monkeypatch):
    from lidarcam import limits as lim

    monkeypatch.setattr(lim, "_CURRENT", None)
    lim.set_limits(max_boxes=5)
    points, _ = ray_cast([CAR], rng)
    boxes = [(*box_2d(*CAR), "Car", 0.9)] * 6
    with pytest.raises(DataError, match=r"6 boxes in one frame, more than the limit max_boxes=5"):
        fuse_boxes(points, boxes, CAMERA, T_CAM_LIDAR)
    assert len(fuse_boxes(points, boxes[:5], CAMERA, T_CAM_LIDAR).objects) == 5


def test_overlap_by_nearer_only_rasterises_touching_boxes_same_share(rng):
    """The share covered by nearer boxes is the same as rasterising every nearer box
    (boxes that do not touch box k, even by an edge, cover none of its raster points)."""
    from lidarcam.fusion.arrays import covered_share

    grid = np.linspace(0.0, 1.0, 16)

    xy = rng.uniform(0, 300, (400, 2)).round()  # whole pixels: many shared edges
    wh = rng.uniform(1, 60, (400, 2)).round()
    boxes = np.hstack([xy, xy + wh])
    boxes[1] = [boxes[0, 2], boxes[0, 3], boxes[0, 2] + 5, boxes[0, 3] + 5]  # corner-touching
    rank = rng.permutation(len(boxes))
    for k in range(len(boxes)):
        nearer = boxes[rank < rank[k]]
        x1, y1, x2, y2 = boxes[k]
        gx, gy = x1 + (x2 - x1) * grid, y1 + (y2 - y1) * grid
        in_x = (gx[None, :] >= nearer[:, :1]) & (gx[None, :] <= nearer[:, 2:3])
        in_y = (gy[None, :] >= nearer[:, 1:2]) & (gy[None, :] <= nearer[:, 3:4])
        covered = (in_y[:, :, None] & in_x[:, None, :]).any(axis=0)
        brute = float(covered.mean()) if len(nearer) else 0.0
        assert covered_share(k, boxes, rank) == brute


def test_box_candidates_are_in_the_stable_order_of_u(rng):
    """The candidates of a box: the pixels inside it (u < x2, v <= y2), ordered by u with
    ties in index order, as a stable sort gives them (many ties: whole pixels)."""
    from lidarcam.fusion.arrays import in_box_indices, ties_in_index_order

    u = rng.integers(0, 50, 3000).astype(np.float64)
    v = rng.uniform(0, 100, 3000)
    idx = in_box_indices(u, v, 10.0, 20.0, 40.0, 80.0)
    inside = np.flatnonzero((u >= 10) & (u < 40) & (v >= 20) & (v <= 80))
    np.testing.assert_array_equal(idx, inside)
    values = u[idx]
    expected = idx[np.argsort(values, kind="stable")]
    np.testing.assert_array_equal(ties_in_index_order(idx, values, np.argsort(values)), expected)
    empty = np.zeros(0, np.int64)
    assert ties_in_index_order(empty, np.zeros(0), empty).size == 0
