"""Image reading under bad input (issue 14): sizes refused from the header before decoding,
files cut short refused (OpenCV decodes a truncated JPEG silently as grey), and a fuzz suite
of mutations of valid PNG / JPEG / BMP / PGM / PPM files: a clean DataError naming the file,
or an image of the size its header declares; never another exception."""

from __future__ import annotations

import re
import struct
import zlib

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lidarcam import limits as lim
from lidarcam.errors import DataError, LidarcamError
from lidarcam.images import check_image_bytes
from lidarcam.io import read_image

SUFFIXES = (".png", ".jpg", ".bmp", ".pgm", ".ppm")
FUZZ = settings(derandomize=True, max_examples=40, deadline=None)


@pytest.fixture(autouse=True)
def fresh_limits(monkeypatch):
    monkeypatch.setattr(lim, "_CURRENT", None)
    yield
    lim._CURRENT = None


@pytest.fixture(scope="module")
def images():
    rng = np.random.default_rng(3)
    image = cv2.GaussianBlur(rng.integers(0, 256, (48, 64, 3), dtype=np.uint8), (5, 5), 0)
    out = {}
    for suffix in SUFFIXES:
        src = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if suffix == ".pgm" else image
        ok, buf = cv2.imencode(suffix, src)
        assert ok
        out[suffix] = buf.tobytes()
    return out


def _check(path, flags=None):
    """The fuzz contract of read_image."""
    try:
        image = read_image(path, flags)
    except LidarcamError as exc:
        assert path.name in str(exc) and "\n" not in str(exc), str(exc)
        return None
    kind, width, height = check_image_bytes(path, path.read_bytes())
    assert image.dtype == np.uint8 and image.size > 0
    if kind != "other":
        assert image.shape[:2] == (height, width), (image.shape, width, height)
    if flags is None:
        assert image.ndim == 3 and image.shape[2] == 3
    return image


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


@pytest.mark.parametrize("suffix", SUFFIXES)
def test_valid_images_read_as_opencv_reads_them(tmp_path, images, suffix):
    path = tmp_path / f"v{suffix}"
    path.write_bytes(images[suffix])
    flags = cv2.IMREAD_UNCHANGED
    np.testing.assert_array_equal(read_image(path, flags), cv2.imread(str(path), flags))
    assert _check(path).shape == (48, 64, 3)


def test_png_header_declaring_100000_squared_is_refused_before_decoding(tmp_path, images):
    ihdr = struct.pack(">IIBBBBB", 100_000, 100_000, 8, 2, 0, 0, 0)
    raw = images[".png"]
    idat_at = raw.index(b"IDAT") - 4
    path = tmp_path / "huge.png"
    path.write_bytes(raw[:8] + _png_chunk(b"IHDR", ihdr) + raw[idat_at:])
    with pytest.raises(
        DataError,
        match=r"huge\.png: PNG image of 100000 × 100000 pixels: 10000000000 exceeds the limit "
        r"max_image_pixels",
    ):
        read_image(path)
    lim.set_limits(max_image_pixels=100)
    path.write_bytes(raw)
    with pytest.raises(DataError, match=r"huge\.png: PNG image of 64 × 48 pixels: 3072 exceeds"):
        read_image(path)


@pytest.mark.parametrize("suffix", SUFFIXES)
@pytest.mark.parametrize("fraction", [0.01, 0.1, 0.5, 0.9, 0.999])
def test_images_cut_short_are_errors_not_grey(tmp_path, images, suffix, fraction):
    raw = images[suffix]
    path = tmp_path / f"cut{suffix}"
    path.write_bytes(raw[: max(1, int(len(raw) * fraction))])
    with pytest.raises(DataError, match=re.escape(path.name)):
        read_image(path)


def test_jpeg_cut_to_one_percent_names_the_cause(tmp_path, images):
    raw = images[".jpg"]
    path = tmp_path / "cut.jpg"
    path.write_bytes(raw[: len(raw) // 2])
    assert cv2.imread(str(path)) is not None  # what OpenCV alone does: a silent grey image
    with pytest.raises(DataError, match=r"cut\.jpg: JPEG file cut short \(no end-of-image"):
        read_image(path)
    path.write_bytes(raw[: len(raw) // 100])
    with pytest.raises(DataError, match=r"cut\.jpg: JPEG file cut short"):
        read_image(path)


def test_other_bad_image_files(tmp_path, images):
    cases = {
        "empty.png": (b"", r"empty image file"),
        "text.png": (b"not an image", r"cannot decode image"),
        "ihdr.png": (images[".png"][:20], r"PNG file without its IHDR header"),
        "chunk.png": (images[".png"][:60], r"PNG file cut short \(chunk 'IDAT' ends beyond"),
        "zero.png": (
            images[".png"][:8]
            + _png_chunk(b"IHDR", struct.pack(">IIBBBBB", 0, 48, 8, 2, 0, 0, 0))
            + images[".png"][33:],
            r"PNG header declares an empty image \(0 × 48\)",
        ),
        "marker.jpg": (b"\xff\xd8\x00\x00\x00", r"corrupt JPEG \(no marker at byte 2\)"),
        "nosof.jpg": (b"\xff\xd8\xff\xd9", r"JPEG without a frame header"),
        "seg.jpg": (b"\xff\xd8\xff\xe0\x00\x01", r"corrupt JPEG \(segment length 1"),
        "pnm.pgm": (b"P5\n# comment\n64 x\n255\n", r"PNM header has a non-number"),
        "bmp.bmp": (images[".bmp"][:20], r"BMP file cut short \(header incomplete\)"),
    }
    for name, (data, match) in cases.items():
        path = tmp_path / name
        path.write_bytes(data)
        with pytest.raises(DataError, match=re.escape(name) + ": " + match):
            read_image(path)
    with pytest.raises(DataError, match=r"none\.png: image file not found"):
        read_image(tmp_path / "none.png")
    lim.set_limits(max_file_bytes=100)
    (tmp_path / "big.png").write_bytes(images[".png"])
    with pytest.raises(DataError, match=r"big\.png: image file of \d+ bytes exceeds the limit"):
        read_image(tmp_path / "big.png")


@pytest.mark.parametrize("suffix", SUFFIXES)
@FUZZ
@given(data=st.data())
def test_random_byte_edits(tmp_path_factory, images, suffix, data):
    raw = bytearray(images[suffix])
    for _ in range(data.draw(st.integers(1, 3))):
        op = data.draw(st.sampled_from(["flip", "insert", "delete", "truncate"]))
        pos = data.draw(st.integers(0, len(raw) - 1)) if raw else 0
        if op == "flip" and raw:
            raw[pos] ^= 1 << data.draw(st.integers(0, 7))
        elif op == "insert":
            raw[pos:pos] = data.draw(st.binary(min_size=1, max_size=6))
        elif op == "delete":
            del raw[pos : pos + data.draw(st.integers(1, 6))]
        else:
            del raw[pos:]
    path = tmp_path_factory.getbasetemp() / f"fuzz{suffix}"
    path.write_bytes(bytes(raw))
    _check(path, data.draw(st.sampled_from([None, cv2.IMREAD_GRAYSCALE, cv2.IMREAD_UNCHANGED])))


@pytest.mark.parametrize("suffix", [".png", ".jpg", ".bmp", ".ppm"])
@FUZZ
@given(width=st.integers(0, 2**31), height=st.integers(0, 2**16))
def test_random_declared_sizes(tmp_path_factory, images, suffix, width, height):
    """The header's size edited: refused when empty or too large, else decoded (or an
    error) at that size; never an allocation beyond the limit."""
    lim.set_limits(max_image_pixels=1_000_000)  # keeps the decodes that pass small
    raw = bytearray(images[suffix])
    if suffix == ".png":
        ihdr = struct.pack(">II", width, height) + bytes(raw[24:29])
        raw[8:33] = _png_chunk(b"IHDR", ihdr)
    elif suffix == ".jpg":
        sof = raw.index(b"\xff\xc0")
        raw[sof + 5 : sof + 9] = struct.pack(">HH", height, width % 65536)
    elif suffix == ".bmp":
        raw[18:26] = struct.pack("<ii", width % 2**31, height)
    else:
        raw = bytearray(f"P6\n{width} {height}\n255\n".encode()) + raw[raw.index(b"255\n") + 4 :]
    path = tmp_path_factory.getbasetemp() / f"size{suffix}"
    path.write_bytes(bytes(raw))
    _check(path)
