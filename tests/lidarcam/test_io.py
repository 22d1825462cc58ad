"""File helpers: atomic writes, JSON/YAML round trips, images, extrinsics files."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from lidarcam.errors import DataError
from lidarcam.geometry import make_transform, rotation_from_rpy
from lidarcam.io import (
    atomic_path,
    read_extrinsics,
    read_image,
    read_json,
    read_ring_corrections,
    read_yaml,
    to_serialisable,
    write_image,
    write_json,
    write_text_atomic,
    write_yaml,
)


@dataclass(frozen=True)
class Settings:
    name: str
    size: tuple[int, int]
    scale: float


def test_atomic_path_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "sub" / "out.txt"
    write_text_atomic(target, "old\n")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("writer failed")
    assert target.read_text() == "old\n"
    assert [p.name for p in target.parent.iterdir()] == ["out.txt"]  # no temp file left


def test_serialisable_and_json_round_trip(tmp_path):
    obj = {
        "settings": Settings("a", (3, 4), 0.5),
        "array": np.arange(3, dtype=np.int32),
        "flag": np.bool_(True),
        "nan": float("nan"),
        "path": Path("x/y.png"),
        1: np.float32(2.5),
    }
    plain = to_serialisable(obj)
    assert plain == {
        "settings": {"name": "a", "size": [3, 4], "scale": 0.5},
        "array": [0, 1, 2],
        "flag": True,
        "nan": None,
        "path": "x/y.png",
        "1": 2.5,
    }
    assert read_json(write_json(tmp_path / "a.json", obj)) == plain


def test_yaml_round_trip_and_bad_files(tmp_path):
    data = {"K": np.eye(3), "name": "cam"}
    assert read_yaml(write_yaml(tmp_path / "a.yaml", data)) == {
        "K": np.eye(3).tolist(),
        "name": "cam",
    }
    with pytest.raises(DataError, match=r"missing\.yaml: file not found"):
        read_yaml(tmp_path / "missing.yaml")
    (tmp_path / "cv.yaml").write_text("%YAML:1.0\nK: 1\n")
    assert read_yaml(tmp_path / "cv.yaml") == {"K": 1}  # OpenCV FileStorage header
    (tmp_path / "bad.yaml").write_text("a: [1, 2\n")
    with pytest.raises(DataError, match=r"bad\.yaml: not valid YAML"):
        read_yaml(tmp_path / "bad.yaml")
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(DataError, match=r"bad\.json: not valid JSON"):
        read_json(tmp_path / "bad.json")
    with pytest.raises(DataError, match=r"none\.json: file not found"):
        read_json(tmp_path / "none.json")


def test_image_round_trip_and_errors(tmp_path, rng):
    image = rng.integers(0, 256, (12, 16, 3), dtype=np.uint8)
    assert np.array_equal(read_image(write_image(tmp_path / "a.png", image)), image)
    with pytest.raises(DataError, match=r"none\.png: image file not found"):
        read_image(tmp_path / "none.png")
    (tmp_path / "text.png").write_text("not an image")
    with pytest.raises(DataError, match=r"text\.png: cannot decode image"):
        read_image(tmp_path / "text.png")


def test_extrinsics_yaml_and_kitti_text(tmp_path):
    T = make_transform(rotation_from_rpy(0.1, -0.2, 0.3), [0.5, -0.1, 0.2])
    write_yaml(tmp_path / "extrinsics.yaml", {"T_cam_lidar": T})
    np.testing.assert_allclose(read_extrinsics(tmp_path / "extrinsics.yaml"), T)
    R, t = " ".join(map(repr, T[:3, :3].ravel().tolist())), " ".join(map(repr, T[:3, 3].tolist()))
    (tmp_path / "calib_velo_to_cam.txt").write_text(f"calib_time: x\nR: {R}\nT: {t}\n")
    np.testing.assert_allclose(read_extrinsics(tmp_path / "calib_velo_to_cam.txt"), T)


def test_extrinsics_errors(tmp_path):
    with pytest.raises(DataError, match=r"none\.yaml: extrinsics file not found"):
        read_extrinsics(tmp_path / "none.yaml")
    (tmp_path / "k.txt").write_text("calib_time: x\n")
    with pytest.raises(DataError, match=r"k\.txt: expected KITTI 'R:' \(9 numbers\)"):
        read_extrinsics(tmp_path / "k.txt")
    (tmp_path / "r.txt").write_text("R: 1 0 0\n")
    with pytest.raises(DataError, match=r"r\.txt: KITTI raw extrinsics need both 'R:' and 'T:'"):
        read_extrinsics(tmp_path / "r.txt")
    (tmp_path / "n.txt").write_text("R: 1 0 0\nT: 0 0 0\n")
    with pytest.raises(DataError, match=r"n\.txt:1: R has 3 numbers, expected 9"):
        read_extrinsics(tmp_path / "n.txt")
    (tmp_path / "nokey.yaml").write_text("x: 1\n")
    with pytest.raises(DataError, match=r"nokey\.yaml: no T_cam_lidar key"):
        read_extrinsics(tmp_path / "nokey.yaml")
    (tmp_path / "short.yaml").write_text("T_cam_lidar: [[1, 0, 0]]\n")
    with pytest.raises(DataError, match=r"short\.yaml: T_cam_lidar must be 4 rows of 4"):
        read_extrinsics(tmp_path / "short.yaml")
    scaled = np.eye(4) * 2
    scaled[3, 3] = 1
    write_yaml(tmp_path / "scaled.yaml", {"T_cam_lidar": scaled})
    with pytest.raises(DataError, match=r"scaled\.yaml: T_cam_lidar.*not a rotation"):
        read_extrinsics(tmp_path / "scaled.yaml")


def test_ring_corrections(tmp_path):
    path = tmp_path / "extrinsics.yaml"
    write_yaml(path, {"T_cam_lidar": np.eye(4)})
    assert read_ring_corrections(path) is None
    assert read_ring_corrections(tmp_path / "calib.txt") is None
    write_yaml(path, {"lidar_ring_corrections": {"ring": [0, 5], "correction_m": [0.01, -0.02]}})
    assert read_ring_corrections(path) == {0: 0.01, 5: -0.02}
    write_yaml(path, {"lidar_ring_corrections": {"ring": [0, 5], "correction_m": [0.01]}})
    with pytest.raises(DataError, match="2 rings, 1 values"):
        read_ring_corrections(path)
    write_yaml(path, {"lidar_ring_corrections": {"ring": [0]}})
    with pytest.raises(DataError, match="needs 'ring' and 'correction_m' lists"):
        read_ring_corrections(path)


# ------------------------------------------------------------- issue 14: bad extrinsics


def test_extrinsics_malformed_matrix_values(tmp_path):
    (tmp_path / "dict.yaml").write_text("T_cam_lidar: {a: 1}\n")
    with pytest.raises(DataError, match=r"dict\.yaml: T_cam_lidar: expected numbers, found dict"):
        read_extrinsics(tmp_path / "dict.yaml")
    shear = np.eye(4)
    shear[0, 1] = 0.3
    write_yaml(tmp_path / "shear.yaml", {"T_cam_lidar": shear})
    with pytest.raises(DataError, match=r"shear\.yaml: T_cam_lidar: not a rotation"):
        read_extrinsics(tmp_path / "shear.yaml")
    far = np.eye(4)
    far[0, 3] = 1e30
    write_yaml(tmp_path / "far.yaml", {"T_cam_lidar": far})
    with pytest.raises(DataError, match=r"far\.yaml: T_cam_lidar: translation of 1e\+30 m"):
        read_extrinsics(tmp_path / "far.yaml")
    (tmp_path / "nan.yaml").write_text(
        "T_cam_lidar: [[1,0,0,.nan],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\n"
    )
    with pytest.raises(DataError, match=r"nan\.yaml: T_cam_lidar: nan is not a finite number"):
        read_extrinsics(tmp_path / "nan.yaml")


def test_extrinsics_kitti_object_tr_velo_to_cam_and_bad_bytes(tmp_path):
    T = make_transform(rotation_from_rpy(0.1, -0.2, 0.3), [0.5, -0.1, 0.2])
    line = " ".join(repr(float(v)) for v in T[:3].ravel())
    (tmp_path / "000134.txt").write_text(f"P0: 1 0 0 0 0 1 0 0 0 0 1 0\nTr_velo_to_cam: {line}\n")
    np.testing.assert_allclose(read_extrinsics(tmp_path / "000134.txt"), T)
    (tmp_path / "crlf.txt").write_text(f"Tr_velo_to_cam: {line}\r\n")
    np.testing.assert_allclose(read_extrinsics(tmp_path / "crlf.txt"), T)
    (tmp_path / "bin.txt").write_bytes(b"R: 1 0 0 0 1 0 0 0 1\nT: 0 0 \xff\n")
    with pytest.raises(
        DataError, match=r"bin\.txt: not UTF-8 text: byte 0xff at offset 28 \(line 2"
    ):
        read_extrinsics(tmp_path / "bin.txt")
    (tmp_path / "inf.txt").write_text("R: 1 0 0 0 1 0 0 0 1\nT: 0 inf 0\n")
    with pytest.raises(DataError, match=r"inf\.txt:2: T: 'inf' is not a finite number"):
        read_extrinsics(tmp_path / "inf.txt")


def test_ring_corrections_bounded_by_the_limits(tmp_path):
    path = tmp_path / "extrinsics.yaml"
    write_yaml(path, {"lidar_ring_corrections": {"ring": [2 * 10**9], "correction_m": [0.01]}})
    with pytest.raises(DataError, match=r"ring\[0\]: 2000000000 outside \[0, 1023\]"):
        read_ring_corrections(path)
    write_yaml(path, {"lidar_ring_corrections": {"ring": [3], "correction_m": [1e6]}})
    with pytest.raises(DataError, match=r"ring 3: correction 1e\+06 m beyond the limit"):
        read_ring_corrections(path)
    write_yaml(path, {"lidar_ring_corrections": {"ring": [3, 3], "correction_m": [0.0, 0.1]}})
    with pytest.raises(DataError, match="ring 3 given twice"):
        read_ring_corrections(path)
    write_yaml(path, {"lidar_ring_corrections": {"ring": [2.5], "correction_m": [0.0]}})
    with pytest.raises(DataError, match=r"ring\[0\]: 2\.5 is not an integer"):
        read_ring_corrections(path)


def test_json_errors_name_the_position(tmp_path):
    (tmp_path / "bad.json").write_text('{"a": 1,\n "b": }')
    with pytest.raises(DataError, match=r"bad\.json: not valid JSON at line 2, column 7"):
        read_json(tmp_path / "bad.json")
    (tmp_path / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(DataError, match=r"deep\.json: JSON nested too deeply"):
        read_json(tmp_path / "deep.json")
