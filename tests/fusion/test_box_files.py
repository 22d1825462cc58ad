"""Box files for fusion: lidarcam detect's detections.json, plain CSV, KITTI label lines;
the format sniffed from the suffix or the first line; one-line errors naming file and line."""

from __future__ import annotations

import json
import math

import pytest

from lidarcam.errors import DataError
from lidarcam.fusion.box_files import Box, box_file_format, read_box_file


def detect_report(*entries) -> dict:
    """A report in the form ``lidarcam detect`` writes (detectors.files.detect_files)."""
    return {"detector": {"model": "m.onnx"}, "images": list(entries), "failed": 0}


def entry(image: str, *dets, error=None) -> dict:
    return {"image": image, "width": 1242, "height": 375, "detections": list(dets), "error": error}


CAR = {"box_xyxy": [100.0, 120.0, 200.0, 180.0], "score": 0.8, "class_id": 2, "label": "car"}
PERSON = {"box_xyxy": [400, 100, 430, 190], "score": 0.55, "class_id": 0, "label": "person"}


def test_detect_json_entry_found_by_the_image_name(tmp_path):
    path = tmp_path / "detections.json"
    path.write_text(
        json.dumps(detect_report(entry("a/000134.png", CAR), entry("b/000114.png", PERSON, CAR)))
    )
    assert read_box_file(path, image="/data/image_2/000134.png") == [
        Box((100.0, 120.0, 200.0, 180.0), "car", 0.8)
    ]
    person, car = read_box_file(path, image="000114.png")
    assert (person.label, person.score, person.box_xyxy) == ("person", 0.55, (400, 100, 430, 190))
    assert car.label == "car"
    assert read_box_file(path, image="x/000114.jpg")[0].label == "person"  # same stem
    with pytest.raises(DataError, match=r"detections\.json: holds 2 images; say which image"):
        read_box_file(path)
    with pytest.raises(DataError, match=r"no detections for image 000999\.png \(it has 000134"):
        read_box_file(path, image="000999.png")


def test_detect_json_single_image_lists_and_failed_entries(tmp_path):
    path = tmp_path / "one.json"
    path.write_text(json.dumps(detect_report(entry("000134.png", PERSON))))
    assert [b.label for b in read_box_file(path)] == ["person"]
    path.write_text(json.dumps(detect_report(entry("000134.png", error="cannot read"))))
    with pytest.raises(DataError, match=r"one\.json: the detector failed on 000134\.png: cannot"):
        read_box_file(path)
    path.write_text(json.dumps([CAR, {"box_xyxy": [1, 2, 3, 4]}]))
    assert read_box_file(path)[1] == Box((1.0, 2.0, 3.0, 4.0), "object", 1.0)
    path.write_text(json.dumps({"objects": [CAR]}))  # a fused frame's report
    assert read_box_file(path)[0].score == 0.8


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('{"images": [\n{"image": "a.png",\n}]}', r"bad\.json:3: not valid JSON"),
        ('{"boxes": []}', r"bad\.json: expected 'images' \(lidarcam detect\), 'detections'"),
        ('{"detections": [{"score": 1}]}', r"bad\.json: detections\[0\]: expected an object with"),
        ('{"detections": [{"box_xyxy": [1, 2, 3]}]}', r"detections\[0\]: box_xyxy must be 4"),
        ('{"detections": [{"box_xyxy": [1, 2, 3, "a"]}]}', r"box_xyxy and score must be numbers"),
        ('{"images": {"a": 1}}', r"bad\.json: 'images' must be a list of objects"),
        ("3", r"bad\.json: expected a JSON object or list of detections"),
    ],
)
def test_malformed_json_is_a_one_line_error(tmp_path, text, message):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(DataError, match=message):
        read_box_file(path)


def test_csv_with_and_without_header(tmp_path):
    path = tmp_path / "boxes.csv"
    path.write_text("10,20,30,40\n# a comment\n\n1.5, 2, 3, 4 ,car\r\n5,6,7,8,person,0.25\n")
    assert read_box_file(path) == [
        Box((10.0, 20.0, 30.0, 40.0), "object", 1.0),
        Box((1.5, 2.0, 3.0, 4.0), "car", 1.0),
        Box((5.0, 6.0, 7.0, 8.0), "person", 0.25),
    ]
    path.write_text("\ufefflabel,score,x1,y1,x2,y2\ncar,0.9,1,2,3,4\n")  # named columns, a BOM
    assert read_box_file(path) == [Box((1.0, 2.0, 3.0, 4.0), "car", 0.9)]
    path.write_text("x1,y1,x2,y2\nnan,2,3,4\n")  # read as is: the fusion gives it a reason
    assert math.isnan(read_box_file(path)[0].box_xyxy[0])
    path.write_text("")
    assert read_box_file(path) == []


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("1,2,3,4\n1,2,3\n", r"b\.csv:2: expected x1,y1,x2,y2\[,label\[,score\]\] \(4 to 6 fields"),
        ("1,2,3,4,car,0.5,9\n", r"b\.csv:1: expected x1,y1,x2,y2.*got 7"),
        ("1,2,3,4\n1,2,x,4\n", r"b\.csv:2: x2 'x' is not a number"),
        ("1,2,3,4,car,high\n", r"b\.csv:1: score 'high' is not a number"),
        ("left,top,right,bottom\n1,2,3,4\n", r"b\.csv:1: expected a header naming x1,y1,x2,y2"),
        ("x1,y1,x2,y2,label\n1,2,3,4\n", r"b\.csv:2: expected 5 fields as in the header, got 4"),
    ],
)
def test_malformed_csv_names_file_and_line(tmp_path, text, message):
    path = tmp_path / "b.csv"
    path.write_text(text)
    with pytest.raises(DataError, match=message):
        read_box_file(path)


def test_kitti_label_lines_and_format_sniffing(tmp_path):
    path = tmp_path / "det.txt"
    path.write_text(
        "Car 0 0 0 100 120 200 180 0 0 0 0 0 0 0 0.8\r\n"
        "DontCare -1 -1 -10 300 100 320 120 -1 -1 -1 -1000 -1000 -1000 -10\r\n"
        "Pedestrian 0 0 0 400 100 430 190 0 0 0 0 0 0 0\r\n"
    )
    assert box_file_format(path) == "kitti"
    assert read_box_file(path) == [
        Box((100.0, 120.0, 200.0, 180.0), "Car", 0.8),
        Box((400.0, 100.0, 430.0, 190.0), "Pedestrian", 1.0),
    ]
    path.write_text("Car 0 0 0 100 120 200\n")
    with pytest.raises(DataError, match=r"det\.txt:1: "):
        read_box_file(path)
    (tmp_path / "c.txt").write_text("# boxes\n1,2,3,4\n")
    (tmp_path / "j.txt").write_text('  {"detections": []}')
    assert box_file_format(tmp_path / "c.txt") == "csv"
    assert box_file_format(tmp_path / "j.txt") == "json"
    assert box_file_format(tmp_path / "x.csv") == "csv"  # by suffix, before reading
    with pytest.raises(DataError, match=r"nope\.txt: box file not found"):
        read_box_file(tmp_path / "nope.txt")
