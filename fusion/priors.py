"""Typical object sizes per class (metres), used to complete the visible surface to a centre
and to judge whether a cluster can be the object. KITTI classes use the training-set means;
COCO names map onto them; Formula Student cones use the FSG rule-book sizes.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ClassPrior:
    """Typical height, width, length (metres) of an object class."""

    height_m: float
    width_m: float
    length_m: float


_KITTI = {
    "car": ClassPrior(1.53, 1.63, 3.88),
    "van": ClassPrior(2.21, 1.90, 5.08),
    "truck": ClassPrior(3.25, 2.59, 10.1),
    "bus": ClassPrior(3.2, 2.55, 11.0),
    "tram": ClassPrior(3.53, 2.54, 16.1),
    "pedestrian": ClassPrior(1.76, 0.66, 0.84),
    "person_sitting": ClassPrior(1.27, 0.59, 0.80),
    "cyclist": ClassPrior(1.74, 0.60, 1.76),
    "misc": ClassPrior(1.91, 1.51, 3.58),
    "cone": ClassPrior(0.325, 0.228, 0.228),
    "large_cone": ClassPrior(0.505, 0.285, 0.285),
}
_ALIASES = {
    "person": "pedestrian",
    "bicycle": "cyclist",
    "motorcycle": "cyclist",
    "motorbike": "cyclist",
    "yellow_cone": "cone",
    "blue_cone": "cone",
    "orange_cone": "cone",
    "big_orange_cone": "large_cone",
    "large_orange_cone": "large_cone",
    "unknown_cone": "cone",
    "traffic cone": "cone",
}
DEFAULT_PRIOR = ClassPrior(1.6, 1.0, 1.5)


def class_prior(label: str | None) -> ClassPrior:
    """The size prior of a class name (KITTI, COCO or cone names; case-insensitive)."""
    if not label:
        return DEFAULT_PRIOR
    key = label.strip().lower().replace("-", "_")
    key = _ALIASES.get(key, key)
    if key not in _KITTI and key.endswith("cone"):
        key = "cone"
    return _KITTI.get(key, DEFAULT_PRIOR)
