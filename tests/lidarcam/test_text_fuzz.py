"""Fuzz suite of the core text readers (issue 14, section 5): YAML, JSON, camera.yaml,
board.yaml, extrinsics.yaml (with ring corrections) and the KITTI extrinsics .txt forms.

Each reader gets (1) the deterministic mutations of a valid file (:mod:`text_mutations`:
lines deleted/duplicated, numbers -> nan/inf/1e30/-1/text, bad bytes, truncation, CRLF) and
(2) seeded, bounded hypothesis runs of random operation lists and of random text. The
contract: a one-line LidarcamError naming the file, or a result passing the reader's own
invariants; never another exception.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from text_mutations import apply_ops, check_reader, mutations, operations

from lidarcam.board import Board
from lidarcam.camera import CameraModel
from lidarcam.extrinsics_io import MAX_TRANSLATION_M
from lidarcam.geometry import check_transform, make_transform, rotation_from_rpy
from lidarcam.io import (
    read_extrinsics,
    read_json,
    read_ring_corrections,
    read_yaml,
    write_json,
    write_yaml,
)
from lidarcam.limits import limits

FUZZ = settings(
    derandomize=True,
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

CAMERA = """distortion_model: fisheye
width: 1920
height: 1208
D: [-0.0540096, -0.0784275, 0.0959641, -0.0515253]
K: [1176.93, 0.0, 962.275, 0.0, 1177.72, 612.725, 0.0, 0.0, 1]
"""
BOARD = """inner_corners: [5, 7]
square_size_m: 0.095
board_size_m: [0.61, 0.85]
pattern_offset_m: [0.002, 0.0]
"""
T = make_transform(rotation_from_rpy(0.1, -0.2, 0.3), [0.05, -0.12, -0.08])


def _extrinsics_text() -> str:
    import yaml

    doc = {
        "T_cam_lidar": T.tolist(),
        "lidar_ring_corrections": {"ring": [0, 1, 7], "correction_m": [0.01, -0.02, 0.005]},
    }
    return yaml.safe_dump(doc, default_flow_style=None)


EXTRINSICS = _extrinsics_text()
RAW_TXT = (
    "calib_time: 15-Mar-2012 11:37:16\n"
    f"R: {' '.join(f'{v:.9e}' for v in T[:3, :3].ravel())}\n"
    f"T: {' '.join(f'{v:.9e}' for v in T[:3, 3])}\n"
    "delta_f: 0 0\ndelta_c: 0 0\n"
)
OBJECT_TXT = f"Tr_velo_to_cam: {' '.join(f'{v:.9e}' for v in T[:3].ravel())}\n"


# ---------------------------------------------------------------- invariants


def camera_ok(cam: CameraModel) -> None:
    assert np.isfinite(cam.K).all() and cam.K[0, 0] > 0 and cam.K[1, 1] > 0
    assert np.allclose(cam.K[2], [0, 0, 1]) and np.isfinite(cam.D).all()
    assert isinstance(cam.width, int) and cam.width > 0 and cam.height > 0
    assert cam.D.size == 4 if cam.is_fisheye else cam.D.size in (0, 4, 5, 8, 12, 14)
    uv, ok = cam.project(np.array([[0.0, 0.0, 1.0]]))
    assert ok[0] and np.isfinite(uv).all()


def board_ok(board: Board) -> None:
    nx, ny = board.inner_corners
    assert isinstance(nx, int) and isinstance(ny, int) and nx >= 2 and ny >= 2
    values = [board.square_size_m, *board.board_size_m, *board.pattern_offset_m]
    assert np.isfinite(values).all() and board.square_size_m > 0
    half = np.asarray(board.board_size_m) / 2
    pattern = (np.array([nx, ny]) + 1) * board.square_size_m / 2
    assert (np.abs(board.pattern_offset_m) + pattern <= half + 1e-6).all()


def transform_ok(T_read: np.ndarray) -> None:
    check_transform(T_read, "T", tol=1e-4)
    assert np.linalg.norm(T_read[:3, 3]) <= MAX_TRANSLATION_M


def rings_ok(rings) -> None:
    if rings is None:
        return
    lim = limits()
    for ring, value in rings.items():
        assert isinstance(ring, int) and 0 <= ring <= lim.max_ring
        assert np.isfinite(value) and abs(value) <= lim.max_ring_correction_m


def anything(_result) -> None:
    pass


READERS = {
    "camera.yaml": (CAMERA, CameraModel.from_file, camera_ok),
    "board.yaml": (BOARD, Board.from_file, board_ok),
    "extrinsics.yaml": (EXTRINSICS, read_extrinsics, transform_ok),
    "rings.yaml": (EXTRINSICS, read_ring_corrections, rings_ok),
    "calib_velo_to_cam.txt": (RAW_TXT, read_extrinsics, transform_ok),
    "calib_object.txt": (OBJECT_TXT, read_extrinsics, transform_ok),
    "any.yaml": (CAMERA + BOARD.replace("inner", "inner2"), read_yaml, anything),
}


@pytest.mark.parametrize("name", list(READERS))
def test_valid_file_reads(tmp_path, name):
    text, read, invariant = READERS[name]
    assert check_reader(read, tmp_path / name, text.encode(), invariant, "valid") == "ok"
    crlf = check_reader(read, tmp_path / name, text.replace("\n", "\r\n").encode(), anything, "")
    assert crlf == "ok"


@pytest.mark.parametrize("name", list(READERS))
def test_mutations(tmp_path, name):
    text, read, invariant = READERS[name]
    counts = Counter()
    for what, data in mutations(text):
        check_reader(read, tmp_path / name, data, invariant, what, counts)
    assert counts["error"] > 0  # the mutations do reach the validation
    print(f"{name}: {sum(counts.values())} mutation cases, {dict(counts)}")  # pytest -s


@pytest.mark.parametrize("name", list(READERS))
@FUZZ
@given(ops=operations())
def test_random_operations(tmp_path, name, ops):
    text, read, invariant = READERS[name]
    check_reader(read, tmp_path / name, apply_ops(text, ops), invariant, f"ops {ops}")


@FUZZ
@given(data=st.binary(max_size=300) | st.text(max_size=300).map(str.encode))
def test_random_bytes_as_yaml_camera_and_json(tmp_path, data):
    for name, read, invariant in (
        ("r.yaml", read_yaml, anything),
        ("r_camera.yaml", CameraModel.from_file, camera_ok),
        ("r_board.yaml", Board.from_file, board_ok),
        ("r.json", read_json, anything),
    ):
        check_reader(read, tmp_path / name, data, invariant, f"bytes {data[:60]!r}")


@FUZZ
@given(
    key=st.sampled_from(("K", "D", "width", "inner_corners", "square_size_m", "T_cam_lidar")),
    as_json=st.booleans(),
    doc=st.recursive(
        st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=8),
        lambda children: (
            st.lists(children, max_size=4)
            | st.dictionaries(st.text(max_size=6), children, max_size=4)
        ),
        max_leaves=20,
    ),
)
def test_yaml_and_json_documents_of_any_shape(tmp_path, key, as_json, doc):
    """Any YAML value where camera / board / extrinsics settings are expected (JSON is
    YAML too)."""
    writer, suffix = (write_json, ".json") if as_json else (write_yaml, ".yaml")
    path = writer(tmp_path / f"doc{suffix}", {**_base(key), key: doc})
    data = path.read_bytes()
    for read, invariant in (
        (CameraModel.from_file, camera_ok),
        (Board.from_file, board_ok),
        (read_extrinsics, transform_ok),
        (read_ring_corrections, rings_ok),
    ):
        check_reader(read, path, data, invariant, f"{key}: {doc!r}")


def _base(key: str) -> dict:
    import yaml

    if key in ("inner_corners", "square_size_m"):
        return yaml.safe_load(BOARD)
    if key == "T_cam_lidar":
        return {"T_cam_lidar": T.tolist()}
    return yaml.safe_load(CAMERA)
