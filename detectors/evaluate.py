"""Detection recall/precision at IoU 0.5 against KITTI 2-D labels.

Class mapping (:data:`KITTI_TO_COCO`): Car/Van/Truck <-> car/truck/bus, Pedestrian <-> person,
Cyclist <-> person/bicycle/cyclist (a person over a bicycle merged by
:func:`lidarcam.detectors.cyclists.merge_cyclists`), Person_sitting <-> person (not
evaluated). A detection may also carry a KITTI type as its label (the label-file detector).

Protocol (after the KITTI devkit's 2-D evaluation):

- Evaluated labels: Car, Van, Truck, Pedestrian, Cyclist with box height >= ``min_height_px``,
  occlusion level <= ``max_occlusion`` and truncation <= ``max_truncation`` (KITTI's "hard"
  limit). Other labels of a mapped type (small, occluded,
  Person_sitting) are *ignored*: not misses, and a detection matching one is not a false
  positive. Tram/Misc are not mapped (a car detection on one is a false positive).
- Detections of classes outside the mapping (traffic light, ...) are not evaluated.
- Greedy matching by descending score: a detection is a true positive for the unmatched
  evaluated label of a compatible class with the highest IoU >= ``iou``.
- An unmatched detection is not counted (status ``ignored``/``dontcare``) when it
  matches (IoU >= ``iou``) an ignored label or a Misc/Tram label; when it is a person or
  bicycle box lying >= 70 % inside a Cyclist box that is unmatched or matched by the other
  class (the rider or the bike: a part of the cyclist, IoU < 0.5, but no false alarm; the
  cyclist itself still needs an IoU >= ``iou`` match to count as found); when >= 0.5 of its
  area lies in a DontCare box; or when it is lower than ``min_height_px`` (as in KITTI's
  devkit). Otherwise it is a false positive.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lidarcam.detectors.detection import Detection, detections_to_arrays
from lidarcam.detectors.nms import box_area, box_intersection, box_iou
from lidarcam.errors import ConfigError

VEHICLE_COCO = ("car", "truck", "bus")
KITTI_TO_COCO: dict[str, tuple[str, ...]] = {
    "Car": VEHICLE_COCO,
    "Van": VEHICLE_COCO,
    "Truck": VEHICLE_COCO,
    "Pedestrian": ("person",),
    "Person_sitting": ("person",),
    "Cyclist": ("person", "bicycle", "cyclist"),
}
EVAL_TYPES = ("Car", "Van", "Truck", "Pedestrian", "Cyclist")
# Labelled objects outside the evaluated types that a detection may sit on without being a
# false alarm (KITTI "Misc" is trailers, carts, ...; "Tram" looks like a bus to COCO).
UNEVALUATED_MATCHES: dict[str, tuple[str, ...]] = {
    "Misc": VEHICLE_COCO + ("person", "bicycle", "cyclist"),
    "Tram": VEHICLE_COCO,
}
CYCLIST_PART_FRACTION = 0.7
GROUPS = {"vehicles": ("Car", "Van", "Truck"), "people": ("Pedestrian", "Cyclist")}
DONTCARE_FRACTION = 0.5

# Statuses
TP, FP, FN = "tp", "fp", "fn"
IGNORED, DONTCARE, OTHER = "ignored", "dontcare", "other"


def compatible(kitti_type: str, detection_label: str) -> bool:
    """Whether a detection labelled ``detection_label`` may match a ``kitti_type`` label."""
    return detection_label == kitti_type or detection_label in KITTI_TO_COCO.get(kitti_type, ())


def _tolerated(kitti_type: str, detection_label: str) -> bool:
    """Whether a detection on a label of this type is never a false positive."""
    return compatible(kitti_type, detection_label) or detection_label in UNEVALUATED_MATCHES.get(
        kitti_type, ()
    )


def detection_group(detection_label: str) -> str | None:
    """``"vehicles"``, ``"people"`` or None (not evaluated) for a detection's label."""
    for group, types in GROUPS.items():
        if any(compatible(t, detection_label) for t in types):
            return group
    return None


def label_group(kitti_type: str) -> str | None:
    for group, types in GROUPS.items():
        if kitti_type in types:
            return group
    return None


@dataclass(frozen=True)
class MatchResult:
    """Outcome of matching one frame's detections to its labels.

    Attributes:
        label_status: per label: ``tp`` (matched), ``fn`` (missed), ``ignored`` (outside the
            eval filter), ``dontcare``, ``other`` (type not mapped, e.g. Misc, Tram).
        label_match: per label, the index of its matched detection or None.
        label_iou: per label, the IoU with its matched detection or None.
        detection_status: per detection: ``tp``, ``fp``, ``ignored`` (matches an ignored
            label, second part of a cyclist, or too small), ``dontcare``, ``other`` (class
            not evaluated).
        detection_match: per detection, the index of its label or None.
        counts: ``{"all"|"vehicles"|"people": {"tp", "fp", "fn"}}``.
    """

    label_status: tuple[str, ...]
    label_match: tuple[int | None, ...]
    label_iou: tuple[float | None, ...]
    detection_status: tuple[str, ...]
    detection_match: tuple[int | None, ...]
    counts: dict

    @property
    def tp(self) -> int:
        return self.counts["all"]["tp"]

    @property
    def fp(self) -> int:
        return self.counts["all"]["fp"]

    @property
    def fn(self) -> int:
        return self.counts["all"]["fn"]


def _is_evaluated(label, min_height_px: float, max_occlusion: int, max_truncation: float) -> bool:
    x1, y1, x2, y2 = label.box_xyxy
    return (
        label.type in EVAL_TYPES
        and (y2 - y1) >= min_height_px
        and label.occluded <= max_occlusion
        and label.truncated <= max_truncation
    )


def match_to_labels(
    detections: Sequence[Detection],
    labels: Sequence,
    iou: float = 0.5,
    min_height_px: float = 25.0,
    max_occlusion: int = 1,
    max_truncation: float = 0.5,
) -> MatchResult:
    """Match one frame's detections to its KITTI labels (see the module docstring).

    Args:
        detections: the frame's detections (any order; matched by descending score).
        labels: :class:`lidarcam.datasets.kitti.KittiLabel` objects (DontCare included).
        iou: IoU needed for a match.
        min_height_px: labels lower than this (pixels) are not evaluated.
        max_occlusion: labels with a higher KITTI occlusion level (0..3) are not evaluated.
        max_truncation: labels truncated by more than this fraction (0..1) are not evaluated.
    """
    if not 0.0 < iou <= 1.0:
        raise ConfigError(f"iou {iou}: expected a threshold in (0, 1]")
    det_boxes, det_scores = detections_to_arrays(detections)
    lab_boxes = np.array([lab.box_xyxy for lab in labels], dtype=np.float64).reshape(-1, 4)
    ious = box_iou(det_boxes, lab_boxes)
    dontcare = np.array([lab.type == "DontCare" for lab in labels], dtype=bool)
    evaluated = np.array(
        [_is_evaluated(lab, min_height_px, max_occlusion, max_truncation) for lab in labels]
    )
    evaluated = evaluated.astype(bool).reshape(-1)
    label_status = []
    for lab, ev, dc in zip(labels, evaluated, dontcare):
        if dc:
            label_status.append(DONTCARE)
        elif ev:
            label_status.append(FN)
        elif lab.type in KITTI_TO_COCO:
            label_status.append(IGNORED)  # mapped type outside the filter
        else:
            label_status.append(OTHER)
    label_match: list[int | None] = [None] * len(labels)
    label_iou: list[float | None] = [None] * len(labels)
    det_status = [OTHER] * len(detections)
    det_match: list[int | None] = [None] * len(detections)
    inside_dontcare = np.zeros(len(detections))
    det_areas = np.maximum(box_area(det_boxes), 1e-9)
    inside_label = box_intersection(det_boxes, lab_boxes) / det_areas[:, None]
    if dontcare.any() and len(detections):
        inside_dontcare = inside_label[:, dontcare].max(axis=1)
    for d in np.argsort(-det_scores, kind="stable"):
        det = detections[d]
        if detection_group(det.label) is None:
            continue
        ok = np.array([compatible(lab.type, det.label) for lab in labels], dtype=bool)
        ok = ok.reshape(-1) & (ious[d] >= iou) if len(labels) else ok
        free = ok & evaluated & np.array([m is None for m in label_match], dtype=bool)
        if free.any():
            j = int(np.argmax(np.where(free, ious[d], -1.0)))
            label_match[j], label_iou[j] = int(d), float(ious[d, j])
            label_status[j], det_status[d], det_match[d] = TP, TP, j
            continue
        tolerated = np.array([_tolerated(lab.type, det.label) for lab in labels], dtype=bool)
        tolerated = tolerated.reshape(-1) & (ious[d] >= iou) if len(labels) else tolerated
        ignored = [j for j in np.flatnonzero(tolerated) if label_status[j] in (IGNORED, OTHER)]
        # A rider's person box (or the bicycle's) is a part of the cyclist's box: IoU < 0.5
        # with it, but no false alarm. It is not a match either (the cyclist stays missed).
        cyclist_part = [
            j
            for j, lab in enumerate(labels)
            if lab.type == "Cyclist"
            and compatible("Cyclist", det.label)
            and inside_label[d, j] >= CYCLIST_PART_FRACTION
            and (label_match[j] is None or detections[label_match[j]].label != det.label)
        ]
        if ignored or cyclist_part:
            det_status[d], det_match[d] = IGNORED, int((ignored or cyclist_part)[0])
        elif inside_dontcare[d] >= DONTCARE_FRACTION:
            det_status[d] = DONTCARE
        elif det.height_px < min_height_px:
            det_status[d] = IGNORED
        else:
            det_status[d] = FP
    counts = {g: {"tp": 0, "fp": 0, "fn": 0} for g in ("all", *GROUPS)}
    for lab, status in zip(labels, label_status):
        if status in (TP, FN):
            counts["all"][status] += 1
            counts[label_group(lab.type)][status] += 1
    for det, status in zip(detections, det_status):
        if status == FP:
            counts["all"]["fp"] += 1
            counts[detection_group(det.label)]["fp"] += 1
    return MatchResult(
        tuple(label_status),
        tuple(label_match),
        tuple(label_iou),
        tuple(det_status),
        tuple(det_match),
        counts,
    )


def _ratio(num: int, den: int) -> float | None:
    return num / den if den else None


def summarise(results: Sequence[MatchResult]) -> dict:
    """Pooled counts and rates over frames: ``{group: {tp, fp, fn, recall, precision}}``.

    Groups: ``all``, ``vehicles``, ``people``. Recall/precision are None when undefined.
    """
    out = {}
    for group in ("all", *GROUPS):
        tp = sum(r.counts[group]["tp"] for r in results)
        fp = sum(r.counts[group]["fp"] for r in results)
        fn = sum(r.counts[group]["fn"] for r in results)
        out[group] = {
            "tp": tp,
            "fp": fp,
            "fn": fn,
            "recall": _ratio(tp, tp + fn),
            "precision": _ratio(tp, tp + fp),
        }
    return out
