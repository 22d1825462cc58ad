"""Capture folders: numbers in file names, file families, pairing, folder layout, errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from lidarcam.datasets.captures import (
    IMAGE_SUFFIXES,
    family,
    file_number,
    find_capture_folder,
    list_files,
    pair_captures,
)
from lidarcam.errors import ConfigError, DataError


def touch(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"x")
    return path


def test_file_number_is_the_last_digit_run():
    assert file_number("pose12_full.pcd") == 12
    assert file_number("cam2_000034.png") == 34
    assert file_number("pose01.png") == 1
    assert file_number("dir7/board.png") is None


def test_family_replaces_the_number():
    assert family("pcd/pose12_full.pcd") == "pose#_full.pcd"
    assert family("000034.png") == "#.png"
    assert family("board.png") == "board.png"


def test_list_files_directory_glob_and_single_file(tmp_path):
    a, b = touch(tmp_path / "im" / "a1.png"), touch(tmp_path / "im" / "a2.JPG")
    touch(tmp_path / "im" / "notes.txt")
    touch(tmp_path / "im" / "sub" / "a3.png")  # sub-folders are not searched
    assert list_files(tmp_path / "im", IMAGE_SUFFIXES, "image") == [a, b]
    assert list_files(str(tmp_path / "im" / "*2*"), IMAGE_SUFFIXES, "image") == [b]
    assert list_files(a, IMAGE_SUFFIXES, "image") == [a]
    with pytest.raises(DataError, match="image directory not found"):
        list_files(tmp_path / "nope", IMAGE_SUFFIXES, "image")
    with pytest.raises(DataError, match="the cloud glob matches no file"):
        list_files(str(tmp_path / "*.pcd"), (".pcd",), "cloud")
    with pytest.raises(DataError, match=r"no cloud files \(.pcd\) in this directory"):
        list_files(tmp_path / "im", (".pcd",), "cloud")


def test_pairing_full_target_and_unpaired(tmp_path):
    for n in (1, 2, 3, 10):
        touch(tmp_path / "images" / f"pose{n}.png")
    for n in (1, 2, 3, 4):
        touch(tmp_path / "pcd" / f"pose{n}_full.pcd")
        touch(tmp_path / "pcd" / f"pose{n}_target.pcd")
    touch(tmp_path / "images" / "notes.txt")  # not an image: ignored
    touch(tmp_path / "images" / "board.png")  # no number: unpaired with a reason
    with pytest.raises(ConfigError, match=r"several families .*pose#_full.pcd: 4.*\*_full.pcd"):
        pair_captures(tmp_path / "images", tmp_path / "pcd")
    pairs = pair_captures(tmp_path / "images", str(tmp_path / "pcd" / "*_full.pcd"))
    paired = [p for p in pairs if p.paired]
    assert [(p.id, p.number, p.cloud_path.name) for p in paired] == [
        ("pose1", 1, "pose1_full.pcd"),
        ("pose2", 2, "pose2_full.pcd"),
        ("pose3", 3, "pose3_full.pcd"),
    ]
    reasons = {p.id: p.reason for p in pairs if not p.paired}
    assert reasons["pose10"] == "no cloud with number 10 for image pose10.png"
    assert reasons["pose4_full"] == "no image with number 4 for cloud pose4_full.pcd"
    assert "no number in the image file name board.png" in reasons["board"]
    # order: paired by number, then unpaired by number, then the unnumbered ones
    assert [p.id for p in pairs] == ["pose1", "pose2", "pose3", "pose4_full", "pose10", "board"]
    board = pairs[-1]
    assert board.number == -1 and board.cloud_path is None and board.image_path.name == "board.png"


def test_numbers_compare_as_integers(tmp_path):
    touch(tmp_path / "im" / "000012.jpg")
    touch(tmp_path / "pc" / "12.bin")
    (pair,) = pair_captures(tmp_path / "im", tmp_path / "pc")
    assert pair.paired and pair.id == "000012" and pair.number == 12


def test_pairing_errors(tmp_path):
    with pytest.raises(DataError, match="image directory not found"):
        pair_captures(tmp_path / "nope", tmp_path)
    touch(tmp_path / "im" / "a1.png")
    with pytest.raises(DataError, match="glob matches no file"):
        pair_captures(tmp_path / "im", str(tmp_path / "pcd" / "*.pcd"))
    touch(tmp_path / "im" / "a01.png")
    touch(tmp_path / "pc" / "a1.pcd")
    with pytest.raises(ConfigError, match="a01.png and a1.png carry the same number 1"):
        pair_captures(tmp_path / "im", tmp_path / "pc")


def test_find_capture_folder(tmp_path):
    touch(tmp_path / "images" / "pose1.png")
    touch(tmp_path / "pcd" / "pose1.pcd")
    touch(tmp_path / "camera_info.yaml")
    folder = find_capture_folder(tmp_path)
    assert folder.images.name == "images" and folder.clouds.name == "pcd"
    assert folder.camera.name == "camera_info.yaml" and folder.board is None
    touch(tmp_path / "board.yaml")
    touch(tmp_path / "camera.yaml")
    folder = find_capture_folder(tmp_path)
    assert folder.camera.name == "camera.yaml" and folder.board.name == "board.yaml"
    with pytest.raises(DataError, match="expected an images/ and a clouds/"):
        find_capture_folder(tmp_path / "pcd")
    with pytest.raises(DataError, match="capture folder not found"):
        find_capture_folder(tmp_path / "missing")
