"""LZF (liblzf) decompression, as used by PCD ``binary_compressed``: bounded, run-at-a-time.

The stream is a chain of tokens: a control byte below 32 starts a literal run of
``ctrl + 1`` bytes; any other starts a back reference of ``(ctrl >> 5) + 2`` bytes (7 means
one more length byte follows) at a distance of ``((ctrl & 31) << 8) + next byte + 1``.

The decoder writes into a buffer of exactly the size the caller expects (the size the file
declares, itself checked against ``limits().max_decompressed_bytes`` by the caller): a
stream that would expand beyond it (an "LZF bomb") stops at the first token that
overflows. Each token is one memory copy of its whole run (a repeated pattern when a back
reference overlaps itself), never a loop over bytes. No LZF library is installed in the
project's environment; a vectorised (numpy) decoder measured slower than this, because the
token chain is inherently sequential.
"""

from __future__ import annotations

from lidarcam.errors import DataError


def lzf_decompress(data: bytes, expected_size: int) -> bytes:
    """Decompress LZF data that must expand to exactly ``expected_size`` bytes.

    Raises:
        DataError: corrupt or truncated stream (a token cut short, a back reference before
            the start), or one that expands to more or fewer bytes than ``expected_size``
            (stops at the first token beyond it).
    """
    if expected_size < 0:
        raise DataError(f"LZF: expected size {expected_size} is negative")
    out = bytearray(expected_size)
    mv = memoryview(out)
    data = bytes(data)
    i = o = 0
    n = len(data)
    try:
        while i < n:
            ctrl = data[i]
            i += 1
            if ctrl < 32:  # literal run
                ctrl += 1
                mv[o : o + ctrl] = data[i : i + ctrl]
                i += ctrl
                o += ctrl
                continue
            length = ctrl >> 5
            if length == 7:
                length += data[i]
                i += 1
            ref = o - ((ctrl & 0x1F) << 8) - data[i] - 1
            i += 1
            length += 2
            if ref < 0:
                raise DataError(
                    f"corrupt LZF stream (back reference before the start, at input byte {i})"
                )
            if o - ref >= length:
                mv[o : o + length] = mv[ref : ref + length]
            else:  # overlapping: the last (o - ref) bytes repeat
                pattern = bytes(mv[ref:o])
                mv[o : o + length] = (pattern * (length // len(pattern) + 1))[:length]
            o += length
    except (IndexError, ValueError):  # a slice of the wrong length: overflow or cut short
        raise DataError(
            f"LZF stream expands beyond the {expected_size} bytes expected, or is cut short "
            f"(at input byte {i} of {n}; corrupt data or a wrong size in the header)"
        ) from None
    if o != expected_size:
        raise DataError(
            f"LZF stream expands to {o} bytes, {expected_size} expected "
            "(corrupt data or a wrong size in the header)"
        )
    mv.release()
    return bytes(out)


def lzf_compress_literal(data: bytes) -> bytes:
    """A valid (uncompressed, literal-only) LZF stream of ``data``; for writing PCDs."""
    out = bytearray()
    for start in range(0, len(data), 32):
        chunk = data[start : start + 32]
        out.append(len(chunk) - 1)
        out += chunk
    return bytes(out)
