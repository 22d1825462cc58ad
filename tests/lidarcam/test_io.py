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
    with pytest.raises(DataError, match=r"cv\.yaml: OpenCV FileStorage YAML"):
        read_yaml(tmp_path / "cv.yaml")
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
    (tmp_path / "k.txt").write_text("R: 1 0 0\n")
    with pytest.raises(DataError, match=r"k\.txt: expected KITTI 'R:' \(9 numbers\)"):
        read_extrinsics(tmp_path / "k.txt")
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
