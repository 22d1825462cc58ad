"""Run a detector over image files: a serialisable report and drawings of the boxes."""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from lidarcam.detectors.detection import Detection
from lidarcam.errors import LidarcamError
from lidarcam.figures import draw_label
from lidarcam.io import read_image, write_image

log = logging.getLogger(__name__)


def _colour(class_id: int) -> tuple[int, int, int]:
    hue = (class_id * 37) % 180
    bgr = cv2.cvtColor(np.uint8([[[hue, 220, 255]]]), cv2.COLOR_HSV2BGR)[0, 0]
    return tuple(int(v) for v in bgr)


def draw_detections(image_bgr: np.ndarray, detections: Sequence[Detection]) -> np.ndarray:
    """A copy of ``image_bgr`` with each box and ``label score`` drawn on it."""
    out = image_bgr.copy()
    for d in detections:
        x1, y1, x2, y2 = (int(round(v)) for v in d.box_xyxy)
        colour = _colour(max(d.class_id, 0))
        cv2.rectangle(out, (x1, y1), (x2, y2), colour, 2, cv2.LINE_AA)
        draw_label(out, f"{d.label} {d.score:.2f}", (x1, max(y1 - 3, 12)), colour, 0.45)
    return out


def detect_files(
    detector, image_paths: Sequence[str | os.PathLike], draw_dir: str | os.PathLike | None = None
) -> dict:
    """Detections for each image file; a bad file is reported in its entry and skipped.

    Returns ``{"detector": detector.describe(), "images": [{"image", "width", "height",
    "detections": [Detection.to_dict()...], "error"}], "failed": n}``.
    """
    entries = []
    for path in map(Path, image_paths):
        entry = {"image": str(path), "width": None, "height": None, "detections": [], "error": None}
        try:
            image = read_image(path)
            dets = detector(image, source=str(path))
            entry.update(width=image.shape[1], height=image.shape[0])
            entry["detections"] = [d.to_dict() for d in dets]
            if draw_dir is not None:
                write_image(
                    Path(draw_dir) / f"{path.stem}_detections.png", draw_detections(image, dets)
                )
        except LidarcamError as exc:
            log.warning("%s: skipped (%s)", path, exc)
            entry["error"] = str(exc)
        except Exception as exc:  # one image's failure is its entry's error, never the run's
            log.debug("%s: unexpected %s", path, type(exc).__name__, exc_info=exc)
            first = (str(exc).strip().splitlines() or [""])[0]
            entry["error"] = f"{path}: {type(exc).__name__}: {first}".rstrip(": ")
            log.warning("%s: skipped (%s)", path, entry["error"])
        entries.append(entry)
    failed = sum(e["error"] is not None for e in entries)
    return {"detector": detector.describe(), "images": entries, "failed": failed}
