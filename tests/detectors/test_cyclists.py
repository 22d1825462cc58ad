"""Road-scene post-processing: a person riding a bicycle merged into one cyclist."""

from __future__ import annotations

from lidarcam.detectors import Detection, merge_cyclists, road_class_names
from lidarcam.detectors.labels import coco_names


def det(label, box, score=0.9, class_id=0):
    return Detection(tuple(float(v) for v in box), score, class_id, label)


def test_rider_over_bicycle_becomes_one_cyclist():
    rider = det("person", [110, 100, 150, 170], 0.8)
    bike = det("bicycle", [100, 140, 170, 200], 0.6, 1)
    car = det("car", [300, 100, 400, 160], 0.95, 2)
    out = merge_cyclists([rider, car, bike])
    assert [d.label for d in out] == ["car", "cyclist"]
    cyclist = out[1]
    assert cyclist.box_xyxy == (100.0, 100.0, 170.0, 200.0) and cyclist.score == 0.8
    assert cyclist.class_id == -1


def test_people_beside_or_under_bicycles_stay_apart():
    bike = det("bicycle", [100, 140, 170, 200], 0.6, 1)
    beside = det("person", [200, 100, 240, 200])  # next to the bike
    standing_behind = det("person", [95, 150, 120, 260])  # feet far below the bike
    assert merge_cyclists([bike, beside, standing_behind]) == sorted(
        [bike, beside, standing_behind], key=lambda d: -d.score
    )
    assert merge_cyclists([]) == []


def test_each_bicycle_takes_one_rider():
    bike = det("bicycle", [100, 140, 170, 200], 0.6, 1)
    rider = det("person", [110, 100, 150, 170], 0.9)
    second = det("person", [115, 105, 155, 175], 0.5)
    out = merge_cyclists([second, bike, rider])
    assert [d.label for d in out] == ["cyclist", "person"] and out[1] is second


def test_road_classes_of_coco():
    assert road_class_names(coco_names()) == [
        "person",
        "bicycle",
        "car",
        "motorbike",
        "bus",
        "truck",
    ]
    assert road_class_names(["blue_cone", "yellow_cone", "tree"]) == ["blue_cone", "yellow_cone"]
