"""Read a damaged ROS 1 bag front to back, without its index.

rosbags' reader needs the index at the end of a ``.bag``; a bag whose recording was cut
(the recorder killed, a copy interrupted) has none. This scanner walks the records in file
order (bag header, chunks: none / lz4 / bz2, connections, messages) and stops at the first
record that does not fit, so every message before the break is still read.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

log = logging.getLogger(__name__)

MAGIC = b"#ROSBAG V2.0\n"
OP_MSGDATA, OP_BAGHEADER, OP_CHUNK, OP_CONNECTION = 2, 3, 5, 7


@dataclass(frozen=True)
class ScannedConnection:
    conn_id: int
    topic: str
    msgtype: str
    msgdef: str


class Truncated(Exception):
    """The file ends (or stops making sense) at ``offset``."""

    def __init__(self, offset: int, reason: str):
        super().__init__(f"{reason} at byte {offset}")
        self.offset = offset


def _fields(blob: bytes, where: int) -> dict[str, bytes]:
    out, i = {}, 0
    while i < len(blob):
        if i + 4 > len(blob):
            raise Truncated(where, "record header cut")
        (n,) = struct.unpack_from("<I", blob, i)
        item = blob[i + 4 : i + 4 + n]
        if len(item) != n or b"=" not in item:
            raise Truncated(where, "malformed record header")
        key, value = item.split(b"=", 1)
        out[key.decode("ascii", "replace")] = value
        i += 4 + n
    return out


def _records(buf, start: int, end: int, base: int) -> Iterator[tuple[dict, bytes, int]]:
    """(header fields, data, offset) of the records in ``buf[start:end]``."""
    i = start
    while i < end:
        if i + 4 > end:
            raise Truncated(base + i, "file ends inside a record")
        (hlen,) = struct.unpack_from("<I", buf, i)
        if i + 8 + hlen > end:
            raise Truncated(base + i, "file ends inside a record header")
        header = _fields(bytes(buf[i + 4 : i + 4 + hlen]), base + i)
        (dlen,) = struct.unpack_from("<I", buf, i + 4 + hlen)
        d0 = i + 8 + hlen
        if d0 + dlen > end:
            raise Truncated(base + i, "file ends inside a record's data")
        yield header, bytes(buf[d0 : d0 + dlen]), base + i
        i = d0 + dlen


def _decompress(kind: str, data: bytes) -> bytes:
    if kind == "none":
        return data
    if kind == "lz4":
        from lz4.frame import decompress

        return decompress(data)
    if kind == "bz2":
        import bz2

        return bz2.decompress(data)
    raise ValueError(f"unknown chunk compression {kind!r}")


def scan_ros1(
    path: Path, connections: dict[int, ScannedConnection]
) -> Iterator[tuple[ScannedConnection, int, bytes]]:
    """Yield (connection, log time ns, raw message) in file order; ``connections`` is
    filled as connection records are met. Raises :class:`Truncated` where the file breaks."""
    from rosbags.typesys.msg import normalize_msgtype

    size = path.stat().st_size
    with path.open("rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            raise Truncated(0, "not a ROS 1 bag (no '#ROSBAG V2.0' line)")
        pos = len(MAGIC)
        while pos < size:
            f.seek(pos)
            head = f.read(4)
            if len(head) < 4:
                raise Truncated(pos, "file ends inside a record")
            (hlen,) = struct.unpack("<I", head)
            blob = f.read(hlen + 4)
            if len(blob) < hlen + 4:
                raise Truncated(pos, "file ends inside a record header")
            header = _fields(blob[:hlen], pos)
            (dlen,) = struct.unpack_from("<I", blob, hlen)
            cut = pos + 8 + hlen + dlen > size
            op = header.get("op", b"\0")[0]
            kind = header.get("compression", b"none").decode()
            if cut and not (op == OP_CHUNK and kind == "none"):
                raise Truncated(pos, "file ends inside a chunk")
            if op == OP_CHUNK:
                data = f.read(dlen)
                try:
                    inner = _decompress(kind, data)
                except Exception as exc:  # a corrupt chunk: stop here, keep what was read
                    raise Truncated(pos, f"chunk does not decompress ({kind}: {exc})") from None
                # an uncompressed chunk cut short still holds the records before the cut
                for h, d, _ in _records(inner, 0, len(inner), pos):
                    iop = h.get("op", b"\0")[0]
                    if iop == OP_CONNECTION:
                        c = _connection(h, d, pos, normalize_msgtype)
                        connections[c.conn_id] = c
                    elif iop == OP_MSGDATA:
                        (cid,) = struct.unpack("<I", h["conn"])
                        sec, nsec = struct.unpack("<II", h["time"])
                        if cid not in connections:
                            raise Truncated(pos, f"message of unknown connection {cid}")
                        yield connections[cid], sec * 1_000_000_000 + nsec, d
                if cut:
                    raise Truncated(pos + 8 + hlen + len(data), "file ends inside a chunk")
            elif op == OP_CONNECTION:
                c = _connection(header, f.read(dlen), pos, normalize_msgtype)
                connections.setdefault(c.conn_id, c)
            pos += 8 + hlen + dlen


def _connection(header: dict, data: bytes, pos: int, normalize) -> ScannedConnection:
    (cid,) = struct.unpack("<I", header["conn"])
    inner = _fields(data, pos)
    msgtype = inner.get("type", b"").decode()
    return ScannedConnection(
        cid,
        header.get("topic", b"").decode(),
        normalize(msgtype),
        inner.get("message_definition", b"").decode(),
    )


def typestore_for(connections: dict[int, ScannedConnection]):
    """A rosbags type store holding the connections' embedded message definitions."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    types: dict = {}
    for c in connections.values():
        if c.msgdef:
            types.update(get_types_from_msg(c.msgdef, c.msgtype))
    store.register({k: v for k, v in types.items() if k not in store.fielddefs})
    return store
