"""Typical object sizes per class (metres): one table for the LiDAR fusion (to complete the
visible surface to a centre and to judge whether a cluster can be the object) and for the
camera-only range (class height, and its spread, for the height method).

KITTI classes use the training-set means (the table Frustum PointNets and most KITTI 3-D
work use, rounded to cm); COCO names without a KITTI twin are typical sizes (not measured
here); Formula Student cones use the FSG rule-book sizes.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np


@dataclass(frozen=True)
class ClassPrior:
    """Typical height, width, length (metres) of an object class, and the spread (standard
    deviation) of its height."""

    height_m: float
    width_m: float
    length_m: float
    height_sd_m: float = 0.15


CLASS_PRIORS: tuple[tuple[str, ClassPrior], ...] = (
    ("car", ClassPrior(1.53, 1.63, 3.88, 0.10)),
    ("van", ClassPrior(2.21, 1.90, 5.07, 0.20)),
    ("truck", ClassPrior(3.25, 2.59, 10.14, 0.45)),  # COCO truck too (pickups, lorries)
    ("pedestrian", ClassPrior(1.76, 0.66, 0.84, 0.10)),
    ("person_sitting", ClassPrior(1.27, 0.60, 0.80, 0.12)),
    ("cyclist", ClassPrior(1.74, 0.60, 1.76, 0.10)),
    ("tram", ClassPrior(3.53, 2.53, 16.17, 0.20)),
    ("misc", ClassPrior(1.92, 1.54, 3.64, 0.60)),
    ("person", ClassPrior(1.76, 0.66, 0.84, 0.12)),
    ("bicycle", ClassPrior(1.10, 0.60, 1.76, 0.12)),  # the bicycle alone, no rider
    ("motorcycle", ClassPrior(1.25, 0.80, 2.10, 0.15)),
    ("bus", ClassPrior(3.20, 2.55, 12.00, 0.25)),
    ("cone", ClassPrior(0.325, 0.228, 0.228, 0.02)),
    ("large_cone", ClassPrior(0.505, 0.285, 0.285, 0.02)),
)
_ALIASES = {
    "motorbike": "motorcycle",
    "traffic_cone": "cone",
    "yellow_cone": "cone",
    "blue_cone": "cone",
    "orange_cone": "cone",
    "unknown_cone": "cone",
    "big_orange_cone": "large_cone",
    "large_orange_cone": "large_cone",
}
_BY_NAME = dict(CLASS_PRIORS)
DEFAULT_PRIOR = ClassPrior(1.6, 1.0, 1.5, 0.5)


def class_key(label: str) -> str:
    """Normalised class name: lower case, spaces and dashes as underscores."""
    return str(label).strip().lower().replace(" ", "_").replace("-", "_")


def find_prior(
    label: str, table: tuple[tuple[str, ClassPrior], ...] = CLASS_PRIORS
) -> ClassPrior | None:
    """The prior of a class name in ``table`` (KITTI, COCO or cone names), or None."""
    by_name = _BY_NAME if table is CLASS_PRIORS else dict(table)
    key = class_key(label)
    key = _ALIASES.get(key, key)
    if key not in by_name and key.endswith("cone"):
        key = "cone"
    return by_name.get(key)


def class_prior(label: str | None) -> ClassPrior:
    """The size prior of a class name; a generic one for unknown classes."""
    try:
        return _cached_prior(label)  # called per box and per candidate: parse a name once
    except TypeError:  # an unhashable label
        return _prior(label)


def _prior(label) -> ClassPrior:
    return (find_prior(label) if label else None) or DEFAULT_PRIOR


_cached_prior = lru_cache(maxsize=512)(_prior)


@lru_cache(maxsize=512)
def max_extent_m(prior: ClassPrior) -> float:
    """How far (metres) the points of one object of this class may spread: 1.5 times its
    footprint's diagonal plus 0.5 m (a cluster larger than this is several objects)."""
    return 1.5 * float(np.hypot(prior.length_m, prior.width_m)) + 0.5
