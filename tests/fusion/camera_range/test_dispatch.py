"""The camera-range entry point (mono or stereo by name) and the KITTI bench's source, on the
synthetic rigs, the bundled KITTI samples and the real KITTI frames in ../shared."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_path

from lidarcam.datasets.kitti import KittiObject
from lidarcam.errors import ConfigError, DataError
from lidarcam.fusion.camera_range.common import CameraRangeEstimate
from lidarcam.fusion.camera_range.dispatch import (
    CameraRangeSettings,
    camera_ranges,
    kitti_camera_range_source,
)
from lidarcam.fusion.camera_range.mono import MonoSettings, mono_ranges
from lidarcam.fusion.camera_range.stereo import StereoSettings


def test_stereo_from_images_or_a_given_disparity(stereo_scene):
    s = stereo_scene
    boxes = [list(s.box)]
    a = camera_ranges(
        "stereo", s.calib, s.left, s.right, boxes_xyxy=boxes, labels=["car"],
        stereo_settings=s.settings,
    )  # fmt: skip
    b = camera_ranges(
        "stereo", s.calib, s.left, boxes_xyxy=boxes, labels=["car"],
        stereo_settings=s.settings, disparity=s.disparity,
    )  # fmt: skip
    assert a[0].distance_m == pytest.approx(b[0].distance_m)
    assert isinstance(a[0], CameraRangeEstimate) and a[0].method == "stereo"
    assert a[0].depth_m == pytest.approx(8.0, rel=0.02)
    with pytest.raises(ConfigError, match="right image"):
        camera_ranges("stereo", s.calib, s.left, boxes_xyxy=boxes, labels=["car"])
    with pytest.raises(DataError, match="disparity is"):
        camera_ranges(
            "stereo", s.calib, s.left, boxes_xyxy=boxes, labels=["car"],
            disparity=s.disparity[:10],
        )  # fmt: skip


def test_mono_methods_by_name_or_by_settings(level_rig, project_label, car_on_ground):
    calib = level_rig.calib
    image = np.zeros((level_rig.height, level_rig.width, 3), np.uint8)
    box = [project_label(calib, car_on_ground(1.0, 15.0))]
    g = camera_ranges("ground", calib, image, boxes_xyxy=box, labels=["Car"])[0]
    m = camera_ranges(
        "mono", calib, image, boxes_xyxy=box, labels=["Car"],
        mono_settings=MonoSettings(method="ground"),
    )[0]  # fmt: skip
    assert g.method == m.method == "ground" and g.distance_m == pytest.approx(m.distance_m)
    # a method by name overrides the settings' method, keeps the rest
    settings = MonoSettings(method="ground", camera_height_m=1.5)
    h = camera_ranges(
        "height", calib, image, boxes_xyxy=box, labels=["Car"], mono_settings=settings
    )[0]
    (direct,) = mono_ranges(
        calib, (level_rig.width, level_rig.height), box, ["Car"],
        MonoSettings(method="height", camera_height_m=1.5),
    )  # fmt: skip
    assert h.method == "height" and h.distance_m == direct.distance_m


def test_unknown_method_and_bad_image(level_rig):
    image = np.zeros((level_rig.height, level_rig.width, 3), np.uint8)
    with pytest.raises(ConfigError, match="camera range method must be one of"):
        camera_ranges("lidar", level_rig.calib, image, boxes_xyxy=[], labels=[])
    with pytest.raises(DataError, match="left image: expected uint8"):
        camera_ranges("mono", level_rig.calib, image.astype(float), boxes_xyxy=[], labels=[])
    assert camera_ranges("mono", level_rig.calib, image, boxes_xyxy=[], labels=[]) == []


def test_settings_pair_defaults():
    both = CameraRangeSettings()
    assert both.mono == MonoSettings() and both.stereo == StereoSettings()


def test_kitti_bench_source_with_sample_frames(sample_kitti):
    class Obj:
        def __init__(self, lab):
            self.box_xyxy, self.label = lab.box_xyxy, lab.type

    dataset = KittiObject(sample_kitti)
    frame = dataset.frames()[0]
    labels = [lab for lab in dataset.labels(frame) if not lab.is_dontcare]
    objects = [Obj(lab) for lab in labels]
    objects[0] = None
    args = (dataset, frame, dataset.calib(frame), dataset.image(frame), objects, labels)
    mono = kitti_camera_range_source("mono")(*args)
    assert mono[0] is None and all(e is not None for e in mono[1:])
    stereo = kitti_camera_range_source("stereo")(*args)  # the samples have no image_3
    assert all(e.distance_m is None and "image_3" in e.note for e in stereo[1:])
    nothing = kitti_camera_range_source("mono")(*args[:4], [None, None], labels[:2])
    assert nothing == [None, None]
    with pytest.raises(ConfigError, match="camera range must be one of"):
        kitti_camera_range_source("sonar")


def test_kitti_stereo_frame_matches_lidar_on_a_near_car():
    kitti = KittiObject(shared_path("data", "kitti_stereo", "training"))
    calib = kitti.calib("000000")
    left, right = kitti.image("000000", 2), kitti.image("000000", 3)
    # the dark hatchback parked on the right (hand-picked box); LiDAR median depth 8.08 m
    (est,) = camera_ranges(
        "stereo", calib, left, right, boxes_xyxy=[[735, 185, 907, 308]], labels=["Car"]
    )
    assert est.reliable and est.depth_m == pytest.approx(8.08, abs=0.4)


def test_kitti_labelled_pedestrian_mono():
    kitti = KittiObject(shared_path("data", "kitti_object", "training"))
    (label,) = [lab for lab in kitti.labels("000000") if lab.type == "Pedestrian"]
    image = kitti.image("000000")
    (est,) = camera_ranges(
        "auto", kitti.calib("000000"), image, boxes_xyxy=[label.box_xyxy], labels=[label.type]
    )
    assert est.distance_m == pytest.approx(label.nearest_surface_distance_m(), abs=0.6)
