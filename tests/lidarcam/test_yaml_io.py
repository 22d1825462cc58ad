"""YAML under limits (issue 14): depth, alias expansion, repeated keys, one-line errors,
OpenCV FileStorage files, ROS camera_info echoes."""

from __future__ import annotations

import time

import pytest

from lidarcam import limits as lim
from lidarcam.errors import DataError
from lidarcam.io import read_yaml
from lidarcam.yaml_io import parse_yaml


@pytest.fixture(autouse=True)
def fresh_limits(monkeypatch):
    monkeypatch.setattr(lim, "_CURRENT", None)
    yield
    lim._CURRENT = None


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


def test_nested_10000_deep_is_refused_not_a_recursion_error(tmp_path):
    path = write(tmp_path, "deep.yaml", "[" * 10_000 + "]" * 10_000)
    with pytest.raises(DataError, match=r"deep\.yaml: line 1, column 101: YAML nested deeper "):
        read_yaml(path)
    block = "".join(" " * i + "a:\n" for i in range(500))
    with pytest.raises(DataError, match=r"block\.yaml: .*limit max_yaml_depth"):
        read_yaml(write(tmp_path, "block.yaml", block))


def test_billion_laughs_is_refused_quickly(tmp_path):
    text = "a: &a [lol, lol, lol, lol, lol, lol, lol, lol, lol]\n" + "".join(
        f"{chr(98 + i)}: &{chr(98 + i)} [" + ", ".join([f"*{chr(97 + i)}"] * 9) + "]\n"
        for i in range(8)
    )
    t0 = time.perf_counter()
    with pytest.raises(DataError, match=r"laughs\.yaml: .*YAML nodes once aliases are expanded"):
        read_yaml(write(tmp_path, "laughs.yaml", text))
    assert time.perf_counter() - t0 < 1.0
    lim.set_limits(max_yaml_nodes=10)
    with pytest.raises(DataError, match="max_yaml_nodes"):
        read_yaml(write(tmp_path, "small.yaml", "a: [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]\n"))


def test_recursive_alias_and_repeated_key(tmp_path):
    with pytest.raises(DataError, match=r"rec\.yaml: line 1, column 4: a YAML alias refers to"):
        read_yaml(write(tmp_path, "rec.yaml", "a: &a [*a]\n"))
    with pytest.raises(DataError, match=r"dup\.yaml: line 3, column 1: key 'K' repeats the one"):
        read_yaml(write(tmp_path, "dup.yaml", "K: [1]\nD: 2\nK: 3\n"))
    merged = read_yaml(write(tmp_path, "merge.yaml", "a: &x {p: 1}\nb:\n  <<: *x\n  p: 2\n"))
    assert merged == {"a": {"p": 1}, "b": {"p": 2}}


def test_parser_errors_are_one_line_with_the_position(tmp_path):
    path = write(tmp_path, "bad.yaml", "a: 1\nb: c: d\n  e\n")
    with pytest.raises(
        DataError, match=r"^\S*bad\.yaml: not valid YAML at line 2, column 5: "
    ) as e:
        read_yaml(path)
    assert "\n" not in str(e.value)
    with pytest.raises(DataError, match=r"ctl\.yaml: not valid YAML at line 2: character U\+000B"):
        read_yaml(write(tmp_path, "ctl.yaml", "a: 1\nb: \x0b\n"))
    with pytest.raises(DataError, match=r"tag\.yaml: not valid YAML at line 1, column 4: "):
        read_yaml(write(tmp_path, "tag.yaml", "a: !!python/object:os.system x\n"))


def test_non_utf8_byte_names_the_offset_and_line(tmp_path):
    with pytest.raises(
        DataError, match=r"latin\.yaml: not UTF-8 text: byte 0xe9 at offset 17 \(line 2, column 7\)"
    ):
        read_yaml(write(tmp_path, "latin.yaml", b"width: 640\nname: \xe9t\xe9\n"))


def test_crlf_and_bom_read_the_same(tmp_path):
    text = "width: 640\nK: [1, 0, 0]\n"
    plain = read_yaml(write(tmp_path, "a.yaml", text))
    assert read_yaml(write(tmp_path, "b.yaml", text.replace("\n", "\r\n"))) == plain
    assert read_yaml(write(tmp_path, "c.yaml", b"\xef\xbb\xbf" + text.encode())) == plain


def test_opencv_filestorage_and_malformed_opencv(tmp_path):
    text = (
        "%YAML:1.0\n---\nimage_width: 640\ncamera_matrix: !!opencv-matrix\n   rows: 3\n"
        "   cols: 3\n   dt: d\n"
        "   data: [ 5.0e+02, 0., 3.2e+02, 0., 5.0e+02, 2.4e+02, 0., 0., 1. ]\n"
    )
    data = read_yaml(write(tmp_path, "cv.yaml", text))
    assert data["camera_matrix"]["data"][2] == 320.0 and data["image_width"] == 640
    with pytest.raises(DataError, match=r"cvbad\.yaml: not valid YAML at line 4"):
        read_yaml(write(tmp_path, "cvbad.yaml", "%YAML:1.0\nK: !!opencv-matrix\n  rows: [1,\n"))


def test_ros_echo_with_trailing_separator_and_several_documents(tmp_path):
    echo = "header:\n  frame_id: cam\nheight: 480\nwidth: 640\nd: []\n---\n"
    assert read_yaml(write(tmp_path, "echo.yaml", echo))["width"] == 640
    with pytest.raises(DataError, match=r"two\.yaml: 2 YAML documents"):
        read_yaml(write(tmp_path, "two.yaml", echo + echo))
    assert parse_yaml("", "empty") is None


def test_size_and_line_limits_before_reading(tmp_path):
    lim.set_limits(max_text_bytes=100)
    with pytest.raises(DataError, match=r"big\.yaml: 101 bytes, more than .*max_text_bytes = 100"):
        read_yaml(write(tmp_path, "big.yaml", "#" * 101))
    lim.set_limits(max_text_bytes=10_000, max_text_lines=5)
    with pytest.raises(DataError, match=r"lines\.yaml: 6 lines, more than .*max_text_lines = 5"):
        read_yaml(write(tmp_path, "lines.yaml", "a: 1\n" * 6))
