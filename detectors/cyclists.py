"""Road-scene post-processing of COCO detections: the road classes, and cyclists.

A COCO detector sees a cyclist as a ``person`` box over a ``bicycle`` box. For fusion (one
object, one distance) and for KITTI (one ``Cyclist`` label around rider and bike) the two
are merged into one ``cyclist`` detection whose box covers both.
"""

from __future__ import annotations

from collections.abc import Sequence

from lidarcam.detectors.detection import Detection

CYCLIST_LABEL = "cyclist"
RIDERS = ("person",)
BIKES = ("bicycle",)  # a person on a motorcycle stays a person + motorcycle (KITTI: neither)
# Road-scene classes of COCO ("motorbike" in darknet's coco.names, the bundled one); any
# class whose name contains "cone" is kept too.
ROAD_CLASSES = ("person", "bicycle", "car", "motorcycle", "motorbike", "bus", "truck")
# Geometry of a rider over a bike (fractions of the narrower width / of the bike's height)
MIN_X_OVERLAP = 0.5
MAX_FEET_BELOW_BIKE = 0.25


def road_class_names(names: Sequence[str]) -> list[str]:
    """The road-scene classes among a model's class names (:data:`ROAD_CLASSES` and names
    containing "cone"), in the model's order."""
    return [n for n in names if n in ROAD_CLASSES or "cone" in n.lower()]


def _rides(person: Detection, bike: Detection) -> float:
    """Horizontal overlap (fraction of the narrower box) when ``person`` sits on ``bike``:
    centre over the bike, top above the bike's top, feet between the bike's top and
    bottom (a little below allowed); else 0."""
    px1, py1, px2, py2 = person.box_xyxy
    bx1, by1, bx2, by2 = bike.box_xyxy
    narrower = min(px2 - px1, bx2 - bx1)
    if narrower <= 0:
        return 0.0
    overlap = (min(px2, bx2) - max(px1, bx1)) / narrower
    centre_x = (px1 + px2) / 2.0
    feet_ok = by1 < py2 <= by2 + MAX_FEET_BELOW_BIKE * (by2 - by1)
    if overlap < MIN_X_OVERLAP or not bx1 <= centre_x <= bx2 or not feet_ok or py1 >= by1:
        return 0.0
    return overlap


def merge_cyclists(detections: Sequence[Detection]) -> list[Detection]:
    """Merge each ``person`` riding a ``bicycle`` (see :func:`_rides`) into one detection.

    Pairs are taken greedily by descending combined score, each box in at most one pair.
    The merged detection: label :data:`CYCLIST_LABEL`, class id -1 (not a class of the
    model), box = the person's box extended over the bicycle's (their union), score = the
    higher of the two. Other detections are returned unchanged. Result sorted by score
    (stable).

    Args:
        detections: one image's detections (any order).
    """
    people = [i for i, d in enumerate(detections) if d.label in RIDERS]
    bikes = [i for i, d in enumerate(detections) if d.label in BIKES]
    pairs = []
    for p in people:
        for b in bikes:
            overlap = _rides(detections[p], detections[b])
            if overlap > 0:
                pairs.append((detections[p].score + detections[b].score, overlap, p, b))
    pairs.sort(key=lambda t: (-t[0], -t[1]))
    used: set[int] = set()
    merged = []
    for _, _, p, b in pairs:
        if p in used or b in used:
            continue
        used.update((p, b))
        person, bike = detections[p], detections[b]
        box = (
            min(person.box_xyxy[0], bike.box_xyxy[0]),
            min(person.box_xyxy[1], bike.box_xyxy[1]),
            max(person.box_xyxy[2], bike.box_xyxy[2]),
            max(person.box_xyxy[3], bike.box_xyxy[3]),
        )
        merged.append(Detection(box, max(person.score, bike.score), -1, CYCLIST_LABEL))
    out = [d for i, d in enumerate(detections) if i not in used] + merged
    return sorted(out, key=lambda d: -d.score)
