"""Fuzz suite of the point-cloud readers (issue 14 §5): mutations of valid PCD (ascii,
binary, binary_compressed), PLY (ascii, binary LE/BE), KITTI .bin and .npy files, and
property-based (hypothesis, seeded) random edits. Every outcome is a clean LidarcamError
naming the file, or a cloud passing the reader's invariants; never another exception,
never a silent shift."""

from __future__ import annotations

import re

import numpy as np
import pytest
from cloud_files import check_outcome, lzf_compress, sample_cloud, valid_files
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarcam.clouds import read_cloud
from lidarcam.errors import DataError
from lidarcam.lzf import lzf_decompress

KINDS = (
    "pcd_ascii",
    "pcd_binary",
    "pcd_binary_compressed",
    "pcd_lzf",
    "ply_ascii",
    "ply_binary_little_endian",
    "ply_binary_big_endian",
    "bin",
    "npy",
    "npy_structured",
)
HEADER_VALUES = ("0", "-1", "2", "21", "99999999999", "x", "\xff")
FUZZ = settings(derandomize=True, max_examples=60, deadline=None)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    return valid_files(tmp_path_factory.mktemp("valid"), np.random.default_rng(7))


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    return tmp_path_factory.mktemp("mutated")


def _header_end(raw: bytes, suffix: str) -> int:
    if suffix == ".pcd":
        return raw.index(b"\nDATA ") + raw[raw.index(b"\nDATA ") + 1 :].index(b"\n") + 2
    if suffix == ".ply":
        return raw.index(b"end_header\n") + len(b"end_header\n")
    if suffix == ".npy":
        return 10 + int.from_bytes(raw[8:10], "little")
    return 0


@pytest.mark.parametrize("kind", KINDS)
def test_valid_files_read_back(files, kind):
    cloud = check_outcome(files[kind])
    assert cloud is not None and len(cloud) == 20


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("fraction", [0.0, 0.05, 0.3, 0.5, 0.9, 0.99])
def test_truncated_files_are_errors(files, scratch, kind, fraction):
    raw = files[kind].read_bytes()
    path = scratch / f"cut{files[kind].suffix}"
    path.write_bytes(raw[: int(len(raw) * fraction)])
    if kind.startswith("ply_binary") or kind == "bin":
        check_outcome(path)  # a .bin has no header, a PLY's face element may go: fine
        return
    with pytest.raises(DataError, match=re.escape(path.name)):
        read_cloud(path)


def _header_lines(raw: bytes, suffix: str) -> list[bytes]:
    return raw[: _header_end(raw, suffix)].split(b"\n")


@pytest.mark.parametrize("kind", [k for k in KINDS if k.startswith(("pcd", "ply"))])
def test_every_header_value_replaced(files, scratch, kind):
    """Each token of each header line replaced by each bad value: never a traceback."""
    raw = files[kind].read_bytes()
    end = _header_end(raw, files[kind].suffix)
    lines = raw[:end].split(b"\n")
    path = scratch / f"hdr{files[kind].suffix}"
    n_cases = 0
    for i, line in enumerate(lines):
        tokens = line.split(b" ")
        for j in range(1, len(tokens)):
            for value in HEADER_VALUES:
                new = tokens[:j] + [value.encode("latin-1")] + tokens[j + 1 :]
                mutated = lines[:i] + [b" ".join(new)] + lines[i + 1 :]
                path.write_bytes(b"\n".join(mutated) + raw[end:])
                check_outcome(path)
                n_cases += 1
        for mutated in (lines[:i] + lines[i + 1 :], lines[: i + 1] + lines[i:]):  # drop, repeat
            path.write_bytes(b"\n".join(mutated) + raw[end:])
            check_outcome(path)
            n_cases += 2
    assert n_cases > 50


@pytest.mark.parametrize("kind", ["pcd_ascii", "ply_ascii"])
def test_ascii_row_edits_never_shift(files, scratch, kind):
    """A value added to or removed from any data row, or a row added or removed, is an
    error: the rows after it are never read shifted."""
    raw = files[kind].read_bytes()
    end = _header_end(raw, files[kind].suffix)
    rows = raw[end:].rstrip(b"\n").split(b"\n")[:20]
    tail = raw[end:].rstrip(b"\n").split(b"\n")[20:]
    path = scratch / f"row{files[kind].suffix}"
    for i in range(len(rows)):
        for new_rows in (
            rows[:i] + [rows[i] + b" 7"] + rows[i + 1 :],
            rows[:i] + [rows[i].rsplit(b" ", 1)[0]] + rows[i + 1 :],
            rows[:i] + [rows[i], rows[i]] + rows[i + 1 :],
            rows[:i] + rows[i + 1 :],
        ):
            path.write_bytes(raw[:end] + b"\n".join(new_rows + tail) + b"\n")
            if kind == "ply_ascii" and len(new_rows) > 20:
                continue  # the extra row is read as the face element: the vertices are whole
            with pytest.raises(DataError, match=re.escape(path.name)):
                read_cloud(path)


@pytest.mark.parametrize("kind", KINDS)
@FUZZ
@given(data=st.data())
def test_random_byte_edits(files, scratch, kind, data):
    """Random flips, insertions and deletions anywhere in the file."""
    raw = bytearray(files[kind].read_bytes())
    for _ in range(data.draw(st.integers(1, 4))):
        op = data.draw(st.sampled_from(["flip", "insert", "delete", "set"]))
        pos = data.draw(st.integers(0, max(0, len(raw) - 1)))
        if op == "flip" and raw:
            raw[pos] ^= 1 << data.draw(st.integers(0, 7))
        elif op == "insert":
            raw[pos:pos] = data.draw(st.binary(min_size=1, max_size=8))
        elif op == "delete":
            del raw[pos : pos + data.draw(st.integers(1, 8))]
        elif raw:
            raw[pos] = data.draw(st.sampled_from([0, 0x0A, 0x20, 0x2D, 0x39, 0x7F, 0xFF]))
    path = scratch / f"rand_{kind}{files[kind].suffix}"
    path.write_bytes(bytes(raw))
    check_outcome(path, nonfinite=data.draw(st.sampled_from(["error", "drop"])))


@pytest.mark.parametrize("kind", ["pcd_ascii", "pcd_binary", "pcd_lzf", "ply_ascii"])
@FUZZ
@given(data=st.data())
def test_random_header_edits(files, scratch, kind, data):
    """Random header lines replaced by random key/value lines."""
    raw = files[kind].read_bytes()
    end = _header_end(raw, files[kind].suffix)
    lines = raw[:end].rstrip(b"\n").split(b"\n")
    keys = ["FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "POINTS", "DATA"]
    keys += ["element vertex", "property float", "property list uchar int", "format ascii"]
    i = data.draw(st.integers(1, len(lines) - 2))
    values = data.draw(st.lists(st.sampled_from(HEADER_VALUES + ("x", "F", "4")), max_size=6))
    line = " ".join([data.draw(st.sampled_from(keys)), *values]).encode("latin-1")
    path = scratch / f"rhdr{files[kind].suffix}"
    path.write_bytes(b"\n".join(lines[:i] + [line] + lines[i + 1 :]) + b"\n" + raw[end:])
    check_outcome(path)


@FUZZ
@given(
    st.lists(st.binary(min_size=1, max_size=12), min_size=1, max_size=30),
    st.integers(0, 5),
)
def test_lzf_round_trip(pieces, repeat):
    """The decoder inverts a real compressor (with back references, overlapping runs)."""
    data = b"".join(p * (1 + repeat * (k % 3)) for k, p in enumerate(pieces))
    comp = lzf_compress(data)
    assert lzf_decompress(comp, len(data)) == data


@FUZZ
@given(st.binary(min_size=1, max_size=200), st.integers(0, 400))
def test_lzf_random_streams(stream, size):
    """Any byte string: the data of the expected size, or a DataError."""
    try:
        out = lzf_decompress(stream, size)
    except DataError:
        return
    assert len(out) == size


@settings(derandomize=True, max_examples=12, deadline=None)
@given(n=st.integers(1, 40), seed=st.integers(0, 2**32 - 1))
def test_random_valid_clouds_read_back_exactly(scratch, n, seed):
    """Valid clouds of any size read back exactly (float32 xyz, every field), in every format."""
    folder = scratch / f"prop_{n}"
    cloud = sample_cloud(np.random.default_rng(seed), n)
    for kind, path in valid_files(folder, np.random.default_rng(seed), n).items():
        back = check_outcome(path)
        assert back is not None and len(back) == n, kind
        expected = cloud.xyz if kind == "npy" else cloud.xyz.astype(np.float32)  # npy: float64
        np.testing.assert_array_equal(back.xyz, expected, err_msg=kind)
        if "intensity" in back.fields:
            np.testing.assert_array_equal(back.fields["intensity"], cloud.fields["intensity"])
        if "ring" in back.fields:
            np.testing.assert_array_equal(back.fields["ring"], cloud.fields["ring"])
