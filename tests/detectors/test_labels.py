"""Class names (files, model metadata, COCO), class filters, the label-file detector."""

from __future__ import annotations

from pathlib import Path

import pytest

from lidarcam.detectors import coco_names, label_detections, match_to_labels
from lidarcam.detectors.labels import (
    class_ids_for,
    names_from_metadata,
    read_names_file,
    resolve_names,
)
from lidarcam.errors import ConfigError, DataError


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


def test_names_file_errors(tmp_path):
    with pytest.raises(DataError, match=r"none\.names: names file not found"):
        read_names_file(tmp_path / "none.names")
    (tmp_path / "bad.yaml").write_text("names: [a, b\n")
    with pytest.raises(DataError, match=r"bad\.yaml: not valid YAML"):
        read_names_file(tmp_path / "bad.yaml")
    (tmp_path / "nokey.yaml").write_text("classes: [a]\n")
    with pytest.raises(DataError, match=r"nokey\.yaml: no 'names' key"):
        read_names_file(tmp_path / "nokey.yaml")
    (tmp_path / "ok.names").write_text("car\nperson\n")
    assert read_names_file(tmp_path / "ok.names") == ("car", "person")
    with pytest.raises(DataError, match="names must be a dict or list, got int"):
        names_from_metadata(3)


def test_resolve_names_order(tmp_path):
    model = tmp_path / "m.onnx"
    assert resolve_names(2, ["a", "b"], {"names": "['x', 'y']"}, model) == ("a", "b")
    with pytest.raises(ConfigError, match="3 class names but the model has 2 classes"):
        resolve_names(2, ["a", "b", "c"])
    assert resolve_names(2, None, {"names": "['x', 'y']"}, model) == ("x", "y")
    (tmp_path / "m.names").write_text("p\nq\n")
    assert resolve_names(2, None, None, model) == ("p", "q")
    assert resolve_names(80) == coco_names() and len(coco_names()) == 80
    assert resolve_names(3, None, None, Path("elsewhere.onnx")) == ("class0", "class1", "class2")


def test_class_filter_by_name_or_id():
    names = ("person", "bicycle", "car")
    assert class_ids_for(None, names) is None
    assert class_ids_for(["car", "0", 1], names) == frozenset({0, 1, 2})
    assert class_ids_for("car", names) == frozenset({2})
    with pytest.raises(ConfigError, match="unknown class 'dog'; known: person, bicycle, car"):
        class_ids_for(["dog"], names)
    with pytest.raises(ConfigError, match="class id 3 outside 0..2"):
        class_ids_for([3], names)
