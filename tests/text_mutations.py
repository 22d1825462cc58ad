"""Mutations of valid text files for the reader fuzz tests (tests/*/test_*_fuzz.py).

:func:`mutations` lists deterministic mutations of one valid file (every line deleted and
duplicated, every number replaced by each of :data:`BAD_NUMBERS`, bad bytes inserted and
the file truncated at a few offsets); :func:`apply_ops` applies a short list of random
operations drawn by ``hypothesis`` (:data:`OPERATIONS`). :func:`check_reader` runs a reader
on the bytes and asserts the fuzz contract: a clean one-line ``LidarcamError`` naming the
file, or a result that passes the reader's own invariants; never another exception.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path

from hypothesis import strategies as st

from lidarcam.errors import LidarcamError

BAD_NUMBERS = ("nan", "inf", "-inf", "1e30", "-1e30", "-1", "0", "2.5", "1e400", "abc", "")
BAD_BYTES = (b"\xff", b"\xc3", b"\x80", b"\x00", b"\xef\xbb\xbf", b"\r", b"\x0b")
NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?(?![\w.])")
OPERATIONS = ("delete", "duplicate", "swap", "number", "byte", "truncate", "token", "crlf")


def mutations(text: str, max_numbers: int | None = None) -> Iterator[tuple[str, bytes]]:
    """(description, file bytes) for the deterministic mutations of ``text``.

    ``max_numbers`` bounds how many of the numbers (evenly spread) get replaced.
    """
    lines = text.splitlines(keepends=True)
    for i in range(len(lines)):
        yield f"delete line {i + 1}", "".join(lines[:i] + lines[i + 1 :]).encode()
        yield f"duplicate line {i + 1}", "".join(lines[: i + 1] + lines[i:]).encode()
    numbers = list(NUMBER.finditer(text))
    if max_numbers is not None and len(numbers) > max_numbers:
        step = len(numbers) / max_numbers
        numbers = [numbers[int(k * step)] for k in range(max_numbers)]
    for m in numbers:
        for bad in BAD_NUMBERS:
            yield (
                f"number {m.group()!r} at {m.start()} -> {bad!r}",
                (text[: m.start()] + bad + text[m.end() :]).encode(),
            )
    data = text.encode()
    for k in sorted({0, 1, len(data) // 3, len(data) // 2, max(len(data) - 1, 0)}):
        for b in BAD_BYTES:
            yield f"byte {b!r} at {k}", data[:k] + b + data[k:]
        yield f"truncated at {k}", data[:k]
    yield "CRLF line endings", text.replace("\n", "\r\n").encode()
    yield "empty", b""


def operations():
    """A hypothesis strategy: 1-4 (operation, position, bad value) triples."""
    return st.lists(
        st.tuples(
            st.sampled_from(OPERATIONS),
            st.integers(0, 10**6),
            st.sampled_from(BAD_NUMBERS + ("[", "{a: 1}", "*x", "&x", "- -", ":", "\t", "#")),
        ),
        min_size=1,
        max_size=4,
    )


def apply_ops(text: str, ops) -> bytes:
    """Apply :func:`operations` to ``text``; returns the file bytes."""
    data = text.encode()
    for op, pos, value in ops:
        lines = data.split(b"\n")
        i = pos % max(len(lines), 1)
        if op == "delete":
            lines = lines[:i] + lines[i + 1 :]
        elif op == "duplicate":
            lines = lines[: i + 1] + lines[i:]
        elif op == "swap" and len(lines) > 1:
            j = (i + 1) % len(lines)
            lines[i], lines[j] = lines[j], lines[i]
        elif op == "number":
            numbers = list(NUMBER.finditer(data.decode("utf-8", "replace")))
            if numbers:
                m = numbers[pos % len(numbers)]
                text_now = data.decode("utf-8", "replace")
                data = (text_now[: m.start()] + value + text_now[m.end() :]).encode()
            continue
        elif op == "byte":
            k = pos % (len(data) + 1)
            data = data[:k] + BAD_BYTES[pos % len(BAD_BYTES)] + data[k:]
            continue
        elif op == "truncate":
            data = data[: pos % (len(data) + 1)]
            continue
        elif op == "token":
            k = pos % (len(data) + 1)
            data = data[:k] + value.encode() + data[k:]
            continue
        elif op == "crlf":
            data = data.replace(b"\n", b"\r\n")
            continue
        data = b"\n".join(lines)
    return data


def check_reader(
    read: Callable[[Path], object],
    path: Path,
    data: bytes,
    invariant: Callable[[object], None],
    what: str,
    counts: Counter | None = None,
) -> str:
    """Write ``data`` to ``path`` and read it: ``"error"`` (a one-line LidarcamError naming
    the file) or ``"ok"`` (the result passed ``invariant``). Anything else fails, naming
    ``what`` (the mutation)."""
    path.unlink(missing_ok=True)  # a new file: truncating one in place is 100x slower here
    path.write_bytes(data)
    try:
        result = read(path)
    except LidarcamError as exc:
        message = str(exc)
        assert path.name in message, f"{what}: the error does not name the file: {message}"
        assert "\n" not in message, f"{what}: a multi-line error: {message!r}"
        outcome = "error"
    except Exception as exc:  # the contract: nothing but LidarcamError
        raise AssertionError(f"{what}: {type(exc).__name__}: {exc}") from exc
    else:
        try:
            invariant(result)
        except Exception as exc:
            raise AssertionError(f"{what}: read, but the result is wrong: {exc}") from exc
        outcome = "ok"
    if counts is not None:
        counts[outcome] += 1
    return outcome
