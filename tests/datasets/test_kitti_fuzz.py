"""Fuzz suite of the KITTI readers (issue 14, section 5): object calibration files, label
files (labels and detections), the raw day calibration.

Deterministic mutations of the bundled sample files (:mod:`text_mutations`) and seeded,
bounded hypothesis runs; the contract: a one-line LidarcamError naming the file, or a
result passing the reader's invariants (finite calibration that gives cameras without
LinAlgError; labels finite and in KITTI's ranges); never another exception.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from conftest import SAMPLES
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from text_mutations import apply_ops, check_reader, mutations, operations

from lidarcam.datasets.kitti import (
    MAX_BOX_PX,
    KittiCalib,
    KittiRawCalib,
    parse_label_line,
    read_labels,
)
from lidarcam.errors import DataError
from lidarcam.geometry import check_transform

FUZZ = settings(
    derandomize=True,
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
KITTI = SAMPLES / "kitti" / "training"
CALIB = (KITTI / "calib" / "000134.txt").read_text()
LABELS = (KITTI / "label_2" / "000134.txt").read_text()
DETECTIONS = "".join(
    line + " 0.87\n" for line in LABELS.splitlines() if not line.startswith("DontCare")
)
RAW_CAM = """calib_time: 09-Jan-2012 13:57:47
R_rect_00: 1 0 0 0 1 0 0 0 1
P_rect_00: 7.215377e+02 0 6.095593e+02 0 0 7.215377e+02 1.728540e+02 0 0 0 1 0
P_rect_01: 7.215377e+02 0 6.095593e+02 -3.875744e+02 0 7.215377e+02 1.728540e+02 0 0 0 1 0
P_rect_02: 7.215377e+02 0 6.095593e+02 4.485728e+01 0 7.215377e+02 1.728540e+02 2.163791e-01 0 0 1 2.745884e-03
P_rect_03: 7.215377e+02 0 6.095593e+02 -3.395242e+02 0 7.215377e+02 1.728540e+02 2.199936e+00 0 0 1 2.729905e-03
S_rect_00: 1.242000e+03 3.750000e+02
S_rect_01: 1.242000e+03 3.750000e+02
S_rect_02: 1.242000e+03 3.750000e+02
S_rect_03: 1.242000e+03 3.750000e+02
"""  # noqa: E501
RAW_VELO = """calib_time: 15-Mar-2012 11:37:16
R: 7.533745e-03 -9.999714e-01 -6.166020e-04 1.480249e-02 7.280733e-04 -9.998902e-01 9.998621e-01 7.523790e-03 1.480755e-02
T: -4.069766e-03 -7.631618e-02 -2.717806e-01
"""  # noqa: E501


def calib_ok(calib: KittiCalib) -> None:
    for i in range(4):
        camera, T = calib.camera(i, 1242, 375)
        assert np.isfinite(camera.K).all() and np.isfinite(T).all()
        check_transform(calib.T_cam_velo(i), "T", tol=1e-3)
    assert np.isfinite(calib.stereo_baseline_m)


def labels_ok(labels) -> None:
    for lab in labels:
        values = [lab.truncated, lab.occluded, lab.alpha, *lab.box_xyxy, *lab.dimensions_hwl]
        values += [*lab.location, lab.rotation_y] + ([lab.score] if lab.score is not None else [])
        assert np.isfinite(values).all()
        assert lab.occluded in (-1, 0, 1, 2, 3) and (lab.truncated == -1 or 0 <= lab.truncated <= 1)
        x1, y1, x2, y2 = lab.box_xyxy
        assert x1 <= x2 and y1 <= y2 and max(map(abs, lab.box_xyxy)) <= MAX_BOX_PX
        assert min(lab.dimensions_hwl) >= 0 or lab.dimensions_hwl == (-1, -1, -1)
        if min(lab.dimensions_hwl) >= 0:
            assert np.isfinite(lab.corners_m()).all()
            assert np.isfinite(lab.nearest_surface_distance_m())


def raw_ok(calib: KittiRawCalib) -> None:
    for i in range(4):
        camera, T = calib.camera(i)
        assert camera.width >= 1 and np.isfinite(T).all()
        check_transform(calib.T_cam_velo(i), "T", tol=1e-3)


READERS = {
    "calib.txt": (CALIB, KittiCalib.from_file, calib_ok),
    "label.txt": (LABELS, read_labels, labels_ok),
    "detections.txt": (DETECTIONS, read_labels, labels_ok),
}


@pytest.mark.parametrize("name", list(READERS))
def test_valid_and_crlf_files_read_the_same(tmp_path, name):
    text, read, invariant = READERS[name]
    path = tmp_path / name
    assert check_reader(read, path, text.encode(), invariant, "valid") == "ok"
    first = read(path)
    check_reader(read, path, text.replace("\n", "\r\n").encode(), invariant, "CRLF")
    assert repr(read(path)) == repr(first)


@pytest.mark.parametrize("name", list(READERS))
def test_mutations(tmp_path, name):
    text, read, invariant = READERS[name]
    counts = Counter()
    for what, data in mutations(text, max_numbers=30):
        check_reader(read, tmp_path / name, data, invariant, what, counts)
    assert counts["error"] > 0  # the mutations do reach the validation
    print(f"{name}: {sum(counts.values())} mutation cases, {dict(counts)}")  # pytest -s


def test_raw_day_mutations(tmp_path):
    counts = Counter()
    for name, text in (("calib_cam_to_cam.txt", RAW_CAM), ("calib_velo_to_cam.txt", RAW_VELO)):
        other = (
            "calib_velo_to_cam.txt" if name == "calib_cam_to_cam.txt" else "calib_cam_to_cam.txt"
        )
        (tmp_path / other).write_text(RAW_VELO if other == "calib_velo_to_cam.txt" else RAW_CAM)
        for what, data in mutations(text, max_numbers=20):
            check_reader(
                lambda p: KittiRawCalib.from_dir(p.parent), tmp_path / name, data, raw_ok,
                f"{name}: {what}", counts,
            )  # fmt: skip
        (tmp_path / name).write_text(text)
    assert counts["error"] > 0  # the mutations do reach the validation
    print(f"raw day: {sum(counts.values())} mutation cases, {dict(counts)}")  # pytest -s


@pytest.mark.parametrize("name", list(READERS))
@FUZZ
@given(ops=operations())
def test_random_operations(tmp_path, name, ops):
    text, read, invariant = READERS[name]
    check_reader(read, tmp_path / name, apply_ops(text, ops), invariant, f"ops {ops}")


@FUZZ
@given(
    fields=st.lists(
        st.floats(allow_nan=True, allow_infinity=True) | st.integers(-5, 5).map(float),
        min_size=14,
        max_size=15,
    )
)
def test_any_numbers_on_a_label_line(fields):
    line = "Car " + " ".join(repr(x) for x in fields)
    try:
        label = parse_label_line(line, "fuzz.txt", 1)
    except DataError as exc:
        assert str(exc).startswith("fuzz.txt:1: ") and "\n" not in str(exc)
    else:
        labels_ok([label])
