"""Stamped folders: recordings as files, read with the same interface as a bag.

Two layouts:

- **KITTI raw** drive folders: ``image_02/data/*.png`` + ``image_02/timestamps.txt``,
  ``velodyne_points/data/*.bin`` + ``timestamps.txt`` (the laser facing forward) and
  ``timestamps_start.txt`` / ``timestamps_end.txt`` (the sweep's first and last firing),
  ``oxts/``; also the flat form ``<stream>_timestamps[_start|_end].txt`` beside the files.
- **stamps in the names**: folders of images / clouds named by their stamp
  (``1317046545.123456789.png``, ``cloud_1699999999123456789.pcd``: a number of >= 9
  integer digits, seconds with a fraction or integer nanoseconds).

Each sub-folder is a "topic" named after it (``image_02``, ``velodyne_points``).
"""

from __future__ import annotations

import calendar
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lidarcam.clouds import CLOUD_SUFFIXES
from lidarcam.errors import DataError

from .bags import TopicSummary

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
_KITTI_STAMP = re.compile(r"^(\d{4})-(\d\d)-(\d\d) (\d\d):(\d\d):(\d\d)(?:\.(\d{1,9}))?$")
_NAME_STAMP = re.compile(r"(\d{9,})(?:[._](\d{1,9}))?")


def parse_kitti_stamp(text: str, source: str = "timestamps") -> int:
    """ns since the epoch (UTC) of a KITTI stamp ``2011-09-26 13:02:25.961661696``."""
    m = _KITTI_STAMP.match(text.strip())
    if not m:
        raise DataError(f"{source}: not a KITTI stamp (YYYY-MM-DD hh:mm:ss.fffffffff): {text!r}")
    y, mo, d, h, mi, s, frac = m.groups()
    secs = calendar.timegm((int(y), int(mo), int(d), int(h), int(mi), int(s), 0, 0, 0))
    return secs * 1_000_000_000 + int((frac or "0").ljust(9, "0"))


def read_kitti_timestamps(path: str | os.PathLike) -> np.ndarray:
    """(N,) int64 ns of a KITTI ``timestamps.txt`` (one stamp a line; blank lines skipped).

    Raises:
        DataError: missing file or a malformed line (named with its number).
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: timestamps file not found")
    out = []
    for k, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines(), 1):
        if line.strip():
            out.append(parse_kitti_stamp(line, f"{path}:{k}"))
    return np.array(out, dtype=np.int64)


def stamp_from_name(name: str) -> int | None:
    """ns stamp in a file name (``1317046545.123456789.png``, ``x_1699999999123456789.pcd``),
    or None: the last number of >= 9 integer digits; 19 digits = ns, else seconds."""
    stem = Path(name).name
    for suffix in (*IMAGE_SUFFIXES, *CLOUD_SUFFIXES):
        if stem.lower().endswith(suffix):
            stem = stem[: -len(suffix)]
    hits = list(_NAME_STAMP.finditer(stem))
    if not hits:
        return None
    whole, frac = hits[-1].groups()
    if len(whole) >= 18 and not frac:
        return int(whole)
    return int(whole) * 1_000_000_000 + int((frac or "0").ljust(9, "0")[:9])


@dataclass
class StampedStream:
    """One sensor of a folder: ``files`` with their ``stamps_ns``; for a spinning LiDAR
    optionally ``start_ns`` / ``end_ns`` per sweep."""

    name: str
    kind: str  # "image" | "cloud" | "other"
    files: list[Path]
    stamps_ns: np.ndarray
    start_ns: np.ndarray | None = None
    end_ns: np.ndarray | None = None
    extra: dict = field(default_factory=dict)


def _kind(files: list[Path]) -> str:
    if files and all(f.suffix.lower() in IMAGE_SUFFIXES for f in files):
        return "image"
    if files and all(f.suffix.lower() in CLOUD_SUFFIXES for f in files):
        return "cloud"
    return "other"


def _stamps_file(folder: Path, name: str, which: str) -> Path | None:
    suffix = "" if not which else f"_{which}"
    for cand in (
        folder / name / f"timestamps{suffix}.txt",
        folder / f"{name}_timestamps{suffix}.txt",
    ):
        if cand.is_file():
            return cand
    return None


def _stream(folder: Path, name: str) -> StampedStream | None:
    data = folder / name / "data"
    base = data if data.is_dir() else folder / name
    files = sorted(p for p in base.iterdir() if p.is_file() and not p.name.startswith("."))
    files = [p for p in files if p.suffix.lower() in (*IMAGE_SUFFIXES, *CLOUD_SUFFIXES, ".txt")]
    files = [p for p in files if not p.name.startswith("timestamps")]
    if not files:
        return None
    stamps_file = _stamps_file(folder, name, "")
    if stamps_file is not None:
        stamps = read_kitti_timestamps(stamps_file)
        if stamps.size < len(files):
            raise DataError(f"{stamps_file}: {stamps.size} stamps for {len(files)} files in {base}")
        stamps = stamps[: len(files)]
        ends = []
        for which in ("start", "end"):
            f = _stamps_file(folder, name, which)
            ends.append(read_kitti_timestamps(f)[: len(files)] if f is not None else None)
        return StampedStream(name, _kind(files), files, stamps, ends[0], ends[1])
    named = [stamp_from_name(p.name) for p in files]
    if any(s is None for s in named):
        return None
    return StampedStream(name, _kind(files), files, np.array(named, dtype=np.int64))


def find_streams(folder: str | os.PathLike) -> dict[str, StampedStream]:
    """The stamped streams of a folder (its sub-folders, or the folder itself).

    Raises:
        DataError: no stamped stream found (says what was expected).
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder}: not a folder")
    streams = {}
    for sub in sorted(p for p in folder.iterdir() if p.is_dir()):
        s = _stream(folder, sub.name)
        if s is not None:
            streams[s.name] = s
    if not streams:
        s = _stream(folder.parent, folder.name)
        if s is not None:
            streams[s.name] = s
    if not streams:
        raise DataError(
            f"{folder}: no stamped streams (expected KITTI raw sub-folders with data/ and "
            "timestamps.txt, or files named by their stamp)"
        )
    return streams


def stream_summaries(streams: dict[str, StampedStream]) -> dict[str, TopicSummary]:
    return {
        n: TopicSummary(
            n,
            f"file/{s.kind}",
            len(s.files),
            int(s.stamps_ns.min()) if s.stamps_ns.size else None,
            int(s.stamps_ns.max()) if s.stamps_ns.size else None,
        )
        for n, s in streams.items()
    }


def stamp_offsets(camera_ns, lidar_ns) -> dict:
    """Statistics (ms) of camera - LiDAR stamp differences, frame by frame (same count)."""
    a = np.asarray(camera_ns, dtype=np.int64)
    b = np.asarray(lidar_ns, dtype=np.int64)
    n = min(a.size, b.size)
    d = (a[:n] - b[:n]) * 1e-6
    q = np.percentile(d, [5, 95]) if n else [np.nan, np.nan]
    return {
        "frames": int(n),
        "median_ms": float(np.median(d)) if n else None,
        "std_ms": float(np.std(d)) if n else None,
        "min_ms": float(d.min()) if n else None,
        "max_ms": float(d.max()) if n else None,
        "p5_ms": float(q[0]),
        "p95_ms": float(q[1]),
    }


def kitti_stamp_offsets(
    folder: str | os.PathLike, camera: str = "image_02", lidar: str = "velodyne_points"
) -> dict:
    """Camera - LiDAR stamp offsets of a KITTI raw drive: against the LiDAR's forward
    (``timestamps.txt``), start and end stamps, and the sweep duration (ms)."""
    folder = Path(folder)
    cam = read_kitti_timestamps(_need(folder, camera, ""))
    out = {"folder": str(folder)}
    for which, key in (("", "forward"), ("start", "start"), ("end", "end")):
        out[f"camera_minus_lidar_{key}"] = stamp_offsets(
            cam, read_kitti_timestamps(_need(folder, lidar, which))
        )
    start = read_kitti_timestamps(_need(folder, lidar, "start"))
    end = read_kitti_timestamps(_need(folder, lidar, "end"))
    out["sweep_duration"] = stamp_offsets(end, start)
    out["camera_period_ms"] = float(np.median(np.diff(cam)) * 1e-6) if cam.size > 1 else None
    return out


def _need(folder: Path, name: str, which: str) -> Path:
    f = _stamps_file(folder, name, which)
    if f is None:
        raise DataError(f"{folder}: no {name} timestamps{'_' + which if which else ''}.txt")
    return f
