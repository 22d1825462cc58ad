"""Image files checked before they are decoded: size from the header, complete data.

OpenCV decodes what it can: a PNG header declaring 100000 × 100000 pixels makes it try to
allocate 30 GB (or fail with ``cv2.error``), and a JPEG cut short decodes silently as a grey
image. :func:`check_image_bytes` reads the header of a PNG, JPEG, BMP or PNM (PGM/PPM) file,
refuses a size beyond ``limits().max_image_pixels`` before anything is decoded, and refuses a
file cut short (no PNG ``IEND`` chunk, no JPEG end-of-image marker after the last scan, BMP
or PNM pixel data shorter than the header declares).
"""

from __future__ import annotations

import re
import struct
from pathlib import Path

from lidarcam.errors import DataError
from lidarcam.filecheck import check_count

_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
# a marker inside JPEG entropy-coded data: 0xFF then neither a stuffed 0x00, a restart
# marker RST0-7 nor a fill byte
_JPEG_MARKER = re.compile(rb"\xff[^\x00\xd0-\xd7\xff]")
_JPEG_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}


def check_image_bytes(path: Path, data: bytes) -> tuple[str, int, int]:
    """``(format, width, height)`` of an image file's bytes, checked to be whole.

    Formats other than PNG, JPEG, BMP and PNM give ``("other", 0, 0)``: the decoder alone
    checks them.

    Raises:
        DataError: empty file, a header without a size (or a zero size), a size beyond
            ``max_image_pixels``, data cut short.
    """
    if not data:
        raise DataError(f"{path}: empty image file")
    if data.startswith(_PNG_MAGIC):
        width, height = _png(path, data)
        kind = "PNG"
    elif data.startswith(b"\xff\xd8"):
        width, height = _jpeg(path, data)
        kind = "JPEG"
    elif data.startswith(b"BM"):
        width, height = _bmp(path, data)
        kind = "BMP"
    elif len(data) >= 2 and data[0:1] == b"P" and data[1:2] in b"123456":
        width, height = _pnm(path, data)
        kind = "PNM"
    else:
        return "other", 0, 0
    if width <= 0 or height <= 0:
        raise DataError(f"{path}: {kind} header declares an empty image ({width} × {height})")
    check_count(
        path, width * height, f"{kind} image of {width} × {height} pixels:", "max_image_pixels"
    )
    return kind, width, height


def _png(path: Path, data: bytes) -> tuple[int, int]:
    if len(data) < 33 or data[12:16] != b"IHDR":
        raise DataError(f"{path}: PNG file without its IHDR header (file cut short?)")
    width, height = struct.unpack(">II", data[16:24])
    pos = 8
    while True:  # walk the chunks to IEND
        if pos + 8 > len(data):
            raise DataError(f"{path}: PNG file cut short (no IEND chunk at the end)")
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind = data[pos + 4 : pos + 8]
        pos += 12 + length
        if pos > len(data):
            raise DataError(
                f"{path}: PNG file cut short (chunk {kind.decode('latin-1')!r} ends beyond the "
                "file)"
            )
        if kind == b"IEND":
            return width, height


def _jpeg(path: Path, data: bytes) -> tuple[int, int]:
    size = None
    pos = 2
    n = len(data)
    while True:
        while pos < n and data[pos] == 0xFF and pos + 1 < n and data[pos + 1] == 0xFF:
            pos += 1  # fill bytes before a marker
        if pos + 2 > n:
            break
        if data[pos] != 0xFF:
            raise DataError(f"{path}: corrupt JPEG (no marker at byte {pos})")
        marker = data[pos + 1]
        if marker == 0xD9:  # end of image
            if size is None:
                raise DataError(f"{path}: JPEG without a frame header (SOF)")
            return size
        if 0xD0 <= marker <= 0xD7 or marker == 0x01:
            pos += 2
            continue
        if pos + 4 > n:
            break
        (length,) = struct.unpack(">H", data[pos + 2 : pos + 4])
        if length < 2:
            raise DataError(f"{path}: corrupt JPEG (segment length {length} at byte {pos})")
        if marker in _JPEG_SOF:
            if pos + 9 > n:
                break
            height, width = struct.unpack(">HH", data[pos + 5 : pos + 9])
            if height == 0:
                raise DataError(f"{path}: JPEG with height 0 in its frame header (DNL)")
            size = (width, height)
        pos += 2 + length
        if marker == 0xDA:  # start of scan: entropy-coded data runs to the next marker
            found = _JPEG_MARKER.search(data, pos)
            if found is None:
                break
            pos = found.start()
    raise DataError(f"{path}: JPEG file cut short (no end-of-image marker after the image data)")


def _bmp(path: Path, data: bytes) -> tuple[int, int]:
    if len(data) < 26:
        raise DataError(f"{path}: BMP file cut short (header incomplete)")
    (offset,) = struct.unpack("<I", data[10:14])
    (header_size,) = struct.unpack("<I", data[14:18])
    if header_size == 12:
        width, height = struct.unpack("<HH", data[18:22])
        bits = struct.unpack("<H", data[24:26])[0] if len(data) >= 26 else 0
        compression = 0
    else:
        if len(data) < 34:
            raise DataError(f"{path}: BMP file cut short (header incomplete)")
        width, height = struct.unpack("<ii", data[18:26])
        bits, compression = struct.unpack("<HI", data[28:34])
    height = abs(height)
    if compression in (0, 3) and 0 < bits <= 32 and width > 0:
        row = ((width * bits + 31) // 32) * 4
        if offset + row * height > len(data):
            raise DataError(
                f"{path}: BMP file cut short ({len(data)} bytes, its header declares "
                f"{offset + row * height})"
            )
    return width, height


def _pnm(path: Path, data: bytes) -> tuple[int, int]:
    fields, pos = [], 2
    header_end = data[:4096]
    tokens = re.finditer(rb"#[^\n]*\n|(\S+)", header_end[2:])
    for tok in tokens:
        if tok.group(1) is None:
            continue
        fields.append(tok.group(1))
        pos = 2 + tok.end()
        if len(fields) == (2 if data[1:2] in b"14" else 3):
            break
    try:
        numbers = [int(v) for v in fields]
    except ValueError:
        raise DataError(f"{path}: PNM header has a non-number: {fields}") from None
    if len(numbers) < 2:
        raise DataError(f"{path}: PNM header without width and height (file cut short?)")
    width, height = numbers[0], numbers[1]
    if data[1:2] in b"56" and len(numbers) == 3 and 0 < numbers[2] < 65536:
        channels = 3 if data[1:2] == b"6" else 1
        need = pos + 1 + width * height * channels * (1 if numbers[2] < 256 else 2)
        if need > len(data):
            raise DataError(
                f"{path}: PNM file cut short ({len(data)} bytes, its header declares {need})"
            )
    return width, height


def decode_image_bytes(data: bytes, source: str | Path, flags: int | None = None):
    """Decode an image file's bytes (PNG, JPEG, ...) to a uint8 array, checked first
    (:func:`check_image_bytes`: size from the header, data complete).

    Args:
        data: the encoded file's bytes.
        source: what to name in errors (a path, or a recording's topic and index).
        flags: ``cv2.imdecode`` flags (default ``cv2.IMREAD_COLOR``: BGR (H, W, 3)).
    Raises:
        DataError: naming ``source``: refused by the checks, undecodable, too many pixels.
    """
    import cv2
    import numpy as np

    check_image_bytes(source, data)
    try:
        image = cv2.imdecode(
            np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_COLOR if flags is None else flags
        )
    except cv2.error as exc:
        message = str(exc).strip().splitlines()[-1] if str(exc).strip() else "cv2.error"
        raise DataError(f"{source}: cannot decode image ({message[:200]})") from None
    if image is None or image.size == 0:
        raise DataError(f"{source}: cannot decode image (not an image file, or corrupt)")
    check_count(source, image.shape[0] * image.shape[1], "decoded image pixels", "max_image_pixels")
    return image
