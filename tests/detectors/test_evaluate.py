"""NMS, tile planning/merging, KITTI matching and the label-file detector (pure numpy)."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.datasets.kitti import KittiLabel, parse_label_line
from lidarcam.detectors import (
    KITTI_TO_COCO,
    Detection,
    TileSettings,
    label_detections,
    match_to_labels,
    plan_tiles,
    summarise,
)
from lidarcam.detectors.labels import names_from_metadata, read_names_file
from lidarcam.detectors.nms import batched_nms, box_iou, nms
from lidarcam.detectors.preprocess import ImageMap, letterbox_geometry
from lidarcam.detectors.tiling import Tile, merge_tiles
from lidarcam.errors import ConfigError, DataError


def lab(kind, box, occluded=0):
    return KittiLabel(kind, 0.0, occluded, 0.0, tuple(box), (1.5, 1.6, 4.0), (0, 1, 10), 0.0)


def det(label, box, score=0.9):
    return Detection(tuple(float(v) for v in box), score, 0, label)


# ------------------------------------------------------------------ NMS


def test_iou_and_nms(rng):
    a = np.array([[0, 0, 10, 10], [5, 0, 15, 10], [20, 20, 30, 30]], float)
    np.testing.assert_allclose(box_iou(a, a)[0], [1.0, 50 / 150, 0.0])
    keep = nms(a, np.array([0.5, 0.9, 0.8]), iou=0.3)
    assert keep.tolist() == [1, 2]  # box 0 overlaps the better box 1 by 0.33 > 0.3
    assert nms(a, np.array([0.5, 0.9, 0.8]), iou=0.4).tolist() == [1, 2, 0]
    boxes = np.tile(rng.uniform(0, 100, (1, 4)).cumsum(axis=1), (6, 1))  # 6 identical boxes
    classes = np.array([0, 0, 1, 1, 2, 2])
    assert sorted(batched_nms(boxes, rng.uniform(size=6), classes, 0.5) // 2) == [0, 1, 2]
    assert batched_nms(np.zeros((0, 4)), np.zeros(0), np.zeros(0), 0.5).size == 0


def test_letterbox_geometry_matches_ultralytics():
    assert letterbox_geometry((375, 1242), (640, 640)) == (193, 640, 223, 0)
    assert letterbox_geometry((320, 640), (320, 320)) == (160, 320, 80, 0)
    m = ImageMap(0.5, 0.5, 0, 80, origin_x=100)
    np.testing.assert_allclose(m.boxes_to_image([[10, 90, 20, 100]]), [[120, 20, 140, 40]])


# ------------------------------------------------------------------ tiles


@pytest.mark.parametrize("wh", [(1242, 375), (1224, 370), (3000, 500), (400, 1600), (2048, 1536)])
def test_tiles_cover_the_image_with_overlap(wh):
    tiles = plan_tiles(wh, (320, 320), TileSettings(mode="on"))
    w, h = wh
    assert min(t.x0 for t in tiles) == 0 and max(t.x1 for t in tiles) == w
    assert min(t.y0 for t in tiles) == 0 and max(t.y1 for t in tiles) == h
    assert len(tiles) <= 3
    for a, b in zip(tiles, tiles[1:]):
        assert (a.x1 - b.x0 > 0) if w > h else (a.y1 - b.y0 > 0)
    if max(wh) / min(wh) > 1.5:
        assert len(tiles) > 1


def test_tile_count_at_model_aspect_when_allowed():
    tiles = plan_tiles((1242, 375), (320, 320), TileSettings(mode="on", max_tiles=6))
    assert len(tiles) == 4 and all(t.x1 - t.x0 == 375 for t in tiles)
    with pytest.raises(ConfigError, match="overlap"):
        TileSettings(overlap=0.95)


def test_merge_drops_cut_box_covered_by_whole_box():
    tiles = [Tile(0, 0, 400, 300), Tile(300, 0, 700, 300)]
    boxes = np.array([[250, 50, 400, 150], [250, 50, 450, 150]], float)  # partial, whole
    out_boxes, scores, classes = merge_tiles(
        boxes, [0.9, 0.6], [0, 0], [0, 1], tiles, (700, 300), iou=0.5
    )
    np.testing.assert_allclose(out_boxes, [[250, 50, 450, 150]])
    assert scores.tolist() == [0.6]
    # a different class is never merged
    out_boxes, _, _ = merge_tiles(boxes, [0.9, 0.6], [0, 1], [0, 1], tiles, (700, 300), 0.5)
    assert len(out_boxes) == 2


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


def test_label_file_detector(sample_kitti):
    from lidarcam.datasets.kitti import KittiObject

    labels = KittiObject(sample_kitti).labels("000134")
    dets = label_detections(labels)
    real = [x for x in labels if not x.is_dontcare]
    assert len(dets) == len(real) and all(d.score == 1.0 for d in dets)
    assert [d.label for d in dets] == [x.type for x in real]
    assert dets[0].box_xyxy == tuple(real[0].box_xyxy)
    only = label_detections(labels, classes=["Pedestrian"])
    assert {d.label for d in only} == {"Pedestrian"} and {d.class_id for d in only} == {0}
    r = match_to_labels(dets, labels)  # labels match themselves
    assert r.fn == 0 and r.fp == 0 and r.tp > 0


def test_names_sources(tmp_path):
    assert names_from_metadata("{0: 'person', 1: 'car'}") == ("person", "car")
    with pytest.raises(DataError, match="not 0..1"):
        names_from_metadata({0: "a", 2: "b"})
    yaml_file = tmp_path / "data.yaml"
    yaml_file.write_text("names:\n  0: cone_blue\n  1: cone_yellow\n")
    assert read_names_file(yaml_file) == ("cone_blue", "cone_yellow")
    empty = tmp_path / "empty.names"
    empty.write_text("\n")
    with pytest.raises(DataError, match="empty.names: no class names"):
        read_names_file(empty)
