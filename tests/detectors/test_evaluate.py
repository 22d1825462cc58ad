"""Matching detections to KITTI labels (classes, DontCare, filtered labels) and the pooled
summary."""

from __future__ import annotations

import pytest

from lidarcam.datasets.kitti import KittiLabel, parse_label_line
from lidarcam.detectors import (
    KITTI_TO_COCO,
    Detection,
    match_to_labels,
    summarise,
)
from lidarcam.detectors.nms import box_iou
from lidarcam.errors import ConfigError


def lab(kind, box, occluded=0):
    return KittiLabel(kind, 0.0, occluded, 0.0, tuple(box), (1.5, 1.6, 4.0), (0, 1, 10), 0.0)


def det(label, box, score=0.9):
    return Detection(tuple(float(v) for v in box), score, 0, label)


# ------------------------------------------------------------------ NMS


# ------------------------------------------------------------------ tiles


# ------------------------------------------------------------------ KITTI matching


def test_mapping_constant():
    assert KITTI_TO_COCO["Car"] == ("car", "truck", "bus") == KITTI_TO_COCO["Truck"]
    assert KITTI_TO_COCO["Pedestrian"] == ("person",)
    assert set(KITTI_TO_COCO["Cyclist"]) == {"person", "bicycle", "cyclist"}


def test_truncated_labels_are_not_evaluated():
    half_out = KittiLabel("Car", 0.6, 0, 0.0, (0, 100, 80, 160), (1.5, 1.6, 4.0), (0, 1, 10), 0.0)
    r = match_to_labels([], [half_out])
    assert r.label_status == ("ignored",) and r.fn == 0
    assert match_to_labels([], [half_out], max_truncation=0.7).fn == 1


def test_merged_cyclist_matches_a_cyclist_label():
    cyclist = lab("Cyclist", [100, 100, 160, 200])
    r = match_to_labels([det("cyclist", [102, 100, 160, 200])], [cyclist])
    assert (r.tp, r.fp, r.fn) == (1, 0, 0)
    r = match_to_labels(
        [det("cyclist", [300, 100, 360, 200])], [lab("Pedestrian", [300, 100, 360, 200])]
    )
    assert (r.tp, r.fp, r.fn) == (0, 1, 1)  # a cyclist is not a pedestrian


def test_match_tp_fp_fn_and_class_mapping():
    labels = [
        lab("Car", [100, 100, 200, 160]),
        lab("Pedestrian", [300, 100, 330, 180]),
        lab("Van", [400, 100, 480, 170]),
    ]
    dets = [
        det("truck", [102, 100, 200, 162], 0.9),  # Car <-> truck
        det("car", [100, 100, 198, 160], 0.8),  # duplicate: fp
        det("person", [500, 100, 530, 180], 0.7),  # nothing there: fp
        det("traffic light", [300, 100, 330, 180], 0.95),  # class not evaluated
    ]
    r = match_to_labels(dets, labels)
    assert (r.tp, r.fp, r.fn) == (1, 2, 2)
    assert r.label_status == ("tp", "fn", "fn") and r.label_match == (0, None, None)
    assert r.detection_status == ("tp", "fp", "fp", "other")
    assert r.counts["vehicles"] == {"tp": 1, "fp": 1, "fn": 1}
    assert r.counts["people"] == {"tp": 0, "fp": 1, "fn": 1}
    assert r.label_iou[0] == pytest.approx(box_iou([dets[0].box_xyxy], [labels[0].box_xyxy])[0, 0])


def test_higher_score_matches_first_and_person_is_not_a_car():
    labels = [lab("Car", [100, 100, 200, 160])]
    r = match_to_labels(
        [
            det("car", [100, 100, 190, 160], 0.5),
            det("car", [100, 100, 200, 160], 0.9),
            det("person", [100, 100, 200, 160], 0.99),
        ],
        labels,
    )
    assert r.label_match == (1,) and r.detection_status == ("fp", "tp", "fp")


def test_filtered_labels_are_neither_misses_nor_make_false_positives():
    labels = [
        lab("Car", [100, 100, 200, 120]),  # 20 px high: below 25
        lab("Car", [300, 100, 400, 160], occluded=2),  # too occluded
        lab("Person_sitting", [500, 100, 530, 160]),
        lab("Misc", [600, 100, 700, 160]),
        lab("Tram", [800, 50, 1000, 200]),
    ]
    dets = [det("car", b.box_xyxy) for b in labels[:2]] + [
        det("person", labels[2].box_xyxy),
        det("truck", labels[3].box_xyxy),
        det("bus", labels[4].box_xyxy),
        det("car", [0, 0, 30, 15]),  # small unmatched
    ]
    r = match_to_labels(dets, labels)
    assert (r.tp, r.fp, r.fn) == (0, 0, 0)
    assert r.label_status == ("ignored", "ignored", "ignored", "other", "other")
    assert set(r.detection_status) == {"ignored"}
    strict = match_to_labels(dets[:2], labels[:2], min_height_px=10, max_occlusion=2)
    assert (strict.tp, strict.fn) == (2, 0)


def test_dontcare_regions_ignore_detections():
    labels = [parse_label_line("DontCare -1 -1 -10 500 150 600 200 -1 -1 -1 -1000 -1000 -1000 -10")]
    inside = det("car", [510, 160, 560, 195])  # fully inside
    half_out = det("car", [560, 160, 660, 195])  # 40 % inside: a false positive
    r = match_to_labels([inside, half_out], labels)
    assert r.detection_status == ("dontcare", "fp") and r.label_status == ("dontcare",)
    assert (r.tp, r.fp, r.fn) == (0, 1, 0)


def test_cyclist_parts():
    cyclist = lab("Cyclist", [100, 100, 160, 200])
    rider = det("person", [110, 100, 150, 170], 0.8)  # IoU 0.47 with the cyclist box
    bike = det("bicycle", [105, 150, 160, 200], 0.7)  # IoU 0.46
    whole = det("person", [100, 100, 158, 200], 0.9)
    r = match_to_labels([rider, bike], [cyclist])
    assert (r.tp, r.fp, r.fn) == (0, 0, 1)  # parts are no false alarm, but no match either
    r = match_to_labels([whole, bike, rider], [cyclist])
    assert r.detection_status == ("tp", "ignored", "fp")  # second person box: duplicate
    assert (r.tp, r.fp, r.fn) == (1, 1, 0)


def test_summarise_pools_frames():
    labels = [lab("Car", [100, 100, 200, 160]), lab("Pedestrian", [300, 100, 330, 180])]
    r1 = match_to_labels([det("car", [100, 100, 200, 160])], labels)
    r2 = match_to_labels(
        [det("person", [300, 100, 330, 180]), det("car", [600, 100, 700, 160])], labels
    )
    s = summarise([r1, r2])
    assert s["all"] == {"tp": 2, "fp": 1, "fn": 2, "recall": 0.5, "precision": 2 / 3}
    assert s["people"]["recall"] == 0.5 and s["vehicles"]["precision"] == 0.5
    assert summarise([])["all"]["recall"] is None
    with pytest.raises(ConfigError, match="iou 0"):
        match_to_labels([], labels, iou=0)
