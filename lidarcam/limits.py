"""Resource limits of the input readers, in one place.

A reader checks sizes against these before it reads, decompresses or allocates, and raises
:class:`~lidarcam.errors.DataError` naming the file, the size found and the limit, so a
hostile or broken file cannot make a run take minutes or gigabytes. A user with legitimately
larger inputs raises a limit for the process::

    from lidarcam.limits import set_limits
    set_limits(max_points=200_000_000)

or with the environment variable ``LIDARCAM_LIMITS="max_points=2e8,max_file_bytes=2e10"``
(read once, at the first use).
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass

from lidarcam.errors import ConfigError


@dataclass(frozen=True)
class Limits:
    """Upper bounds on what one input file may hold.

    Attributes:
        max_file_bytes: size of any input file on disk (bytes).
        max_points: points of one cloud (PCD, PLY, .bin, .npy).
        max_fields: fields (columns) per point of one cloud.
        max_image_pixels: width × height of one image (checked from its header).
        max_text_bytes: size of a text file read whole (YAML, calib, labels, tables).
        max_text_lines: lines of one text file (labels, tables).
        max_columns: columns of one table row.
        max_yaml_depth: nesting depth of a YAML document.
        max_yaml_nodes: nodes of a YAML document once aliases are expanded.
        max_decompressed_bytes: output of one decompression (PCD binary_compressed, ...).
        max_header_bytes: header of a binary file (PCD, PLY, .npy) read before its data.
        max_ring: largest ring (laser) index a cloud or a correction table may name.
        max_ring_correction_m: largest |per-ring range correction| accepted (metres).
        max_boxes: 2-D boxes fused in one frame (label lines, detections).
    """

    max_file_bytes: int = 4 * 1024**3
    max_points: int = 50_000_000
    max_fields: int = 64
    max_image_pixels: int = 200_000_000
    max_text_bytes: int = 64 * 1024**2
    max_text_lines: int = 500_000
    max_columns: int = 1_000
    max_yaml_depth: int = 100
    max_yaml_nodes: int = 1_000_000
    max_decompressed_bytes: int = 4 * 1024**3
    max_header_bytes: int = 1024**2
    max_ring: int = 1_023
    max_ring_correction_m: float = 1.0
    max_boxes: int = 10_000

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or value <= 0:
                raise ConfigError(f"limit {f.name} must be a positive number, got {value!r}")


_CURRENT: Limits | None = None


def _from_environment() -> Limits:
    text = os.environ.get("LIDARCAM_LIMITS", "").strip()
    if not text:
        return Limits()
    names = {f.name: f.type for f in dataclasses.fields(Limits)}
    changes = {}
    for item in text.split(","):
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or key not in names:
            raise ConfigError(
                f"LIDARCAM_LIMITS: expected name=value pairs of {sorted(names)}, got {item!r}"
            )
        try:
            number = float(value)
        except ValueError:
            raise ConfigError(f"LIDARCAM_LIMITS: {key}={value!r} is not a number") from None
        changes[key] = number if key == "max_ring_correction_m" else int(number)
    return Limits(**changes)


def limits() -> Limits:
    """The limits in force (defaults, ``LIDARCAM_LIMITS``, then :func:`set_limits`)."""
    global _CURRENT
    if _CURRENT is None:
        _CURRENT = _from_environment()
    return _CURRENT


def set_limits(**changes) -> Limits:
    """Raise (or lower) limits for this process; returns the limits now in force."""
    global _CURRENT
    _CURRENT = dataclasses.replace(limits(), **changes)
    return _CURRENT
