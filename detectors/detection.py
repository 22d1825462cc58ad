"""The :class:`Detection` record every detector returns, and array conversions."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lidarcam.errors import DataError


@dataclass(frozen=True)
class Detection:
    """One 2-D detection in the pixels of the image it was found in.

    Attributes:
        box_xyxy: (x1, y1, x2, y2) box corners in image pixels (edge coordinates: a box
            covering pixel columns 0..9 is x1 = 0, x2 = 10), x1 <= x2, y1 <= y2.
        score: confidence in [0, 1] (1.0 for label-file detections).
        class_id: index into the detector's class names (-1 when unknown).
        label: class name (COCO name for the COCO models, KITTI type for label files).
    """

    box_xyxy: tuple[float, float, float, float]
    score: float
    class_id: int
    label: str

    @property
    def width_px(self) -> float:
        return self.box_xyxy[2] - self.box_xyxy[0]

    @property
    def height_px(self) -> float:
        return self.box_xyxy[3] - self.box_xyxy[1]

    @property
    def area_px(self) -> float:
        return max(self.width_px, 0.0) * max(self.height_px, 0.0)

    @property
    def center_px(self) -> tuple[float, float]:
        x1, y1, x2, y2 = self.box_xyxy
        return ((x1 + x2) / 2.0, (y1 + y2) / 2.0)

    def to_dict(self) -> dict:
        """Plain JSON-serialisable form (``box_xyxy`` as a list of 4 floats)."""
        return {
            "box_xyxy": [float(v) for v in self.box_xyxy],
            "score": float(self.score),
            "class_id": int(self.class_id),
            "label": self.label,
        }


def detections_from_arrays(
    boxes_xyxy: np.ndarray, scores: np.ndarray, class_ids: np.ndarray, names: Sequence[str]
) -> list[Detection]:
    """Build Detections from (N, 4) boxes (pixels), (N,) scores and (N,) integer class ids."""
    boxes_xyxy = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    class_ids = np.asarray(class_ids, dtype=np.int64).reshape(-1)
    if not (len(boxes_xyxy) == len(scores) == len(class_ids)):
        raise DataError(
            f"detections: {len(boxes_xyxy)} boxes, {len(scores)} scores and "
            f"{len(class_ids)} class ids; expected equal counts"
        )
    out = []
    for box, score, cid in zip(boxes_xyxy, scores, class_ids):
        cid = int(cid)
        label = names[cid] if 0 <= cid < len(names) else f"class{cid}"
        out.append(Detection(tuple(float(v) for v in box), float(score), cid, label))
    return out


def detections_to_arrays(detections: Sequence[Detection]) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4) float64 boxes (pixels) and (N,) float64 scores of ``detections``."""
    if not detections:
        return np.zeros((0, 4)), np.zeros(0)
    boxes = np.array([d.box_xyxy for d in detections], dtype=np.float64)
    scores = np.array([d.score for d in detections], dtype=np.float64)
    return boxes, scores
