"""Fusion on KITTI object frames: label boxes (or a detector's) in, one JSON + figure out.

Distances and centres are in ``cam0_rect``, the frame of the KITTI labels (origin at the
rectified reference camera's optical centre).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lidarcam.datasets.kitti import KittiCalib, KittiLabel, KittiObject
from lidarcam.errors import ConfigError, DataError
from lidarcam.fusion.associate import FusionResult, fuse_boxes
from lidarcam.fusion.outputs import write_fusion_outputs
from lidarcam.fusion.settings import FusionSettings

log = logging.getLogger(__name__)
FRAME_OF_REFERENCE = "cam0_rect"


@dataclass(frozen=True)
class Box:
    """A 2-D box to fuse: pixels of image_2, a class name, a score."""

    box_xyxy: tuple[float, float, float, float]
    label: str
    score: float = 1.0


def label_boxes(labels: list[KittiLabel]) -> list[Box]:
    """The label file as a detector: every non-DontCare label's 2-D box, score 1."""
    return [Box(tuple(lab.box_xyxy), lab.type, 1.0) for lab in labels if not lab.is_dontcare]


@dataclass
class KittiFrameFusion:
    """One fused KITTI frame: its image_2 (H, W, 3) uint8 BGR, its sweep (N, 4) float32
    (x, y, z in metres, reflectance; velodyne frame), the fusion result (distances and
    centres in ``cam0_rect``), the calibration and, when they were the boxes, the labels."""

    frame: str
    image: np.ndarray
    points_velo: np.ndarray
    result: FusionResult
    calib: KittiCalib
    labels: list[KittiLabel] | None = None  # read when the labels were the boxes

    def to_json(self) -> dict:
        """The frame's report (:meth:`FusionResult.to_json`), in ``cam0_rect``."""
        return self.result.to_json(self.frame, FRAME_OF_REFERENCE)


def check_frame(dataset: KittiObject, frame: str, need_labels: bool = False) -> None:
    """Raise DataError naming the missing file when a frame is incomplete."""
    kinds = ["calib", "image_2", "velodyne"] + (["label_2"] if need_labels else [])
    for kind in kinds:
        if not dataset.has(kind, frame):
            raise DataError(f"{dataset.path(kind, frame)}: missing for frame {frame}")


def fuse_kitti_frame(
    dataset: KittiObject, frame: str, boxes="labels", settings: FusionSettings = FusionSettings()
) -> KittiFrameFusion:
    """Fuse one KITTI frame.

    Args:
        dataset: the KITTI object folder.
        frame: the frame id, e.g. ``"000134"``.
        boxes: ``"labels"`` (the frame's label_2 boxes), a callable detector
            ``detector(image_bgr) -> detections``, or a list of boxes.
        settings: association settings.
    Raises:
        ConfigError: ``boxes`` is a string other than ``"labels"``.
        DataError: a file of the frame is missing.
    """
    if isinstance(boxes, str) and boxes != "labels":
        raise ConfigError(f"boxes must be 'labels', a detector or a list, got {boxes!r}")
    check_frame(dataset, frame, need_labels=isinstance(boxes, str))
    calib = dataset.calib(frame)
    image = dataset.image(frame, 2)
    points = dataset.velodyne(frame)
    labels = None
    if isinstance(boxes, str):
        labels = dataset.labels(frame)
        box_list = label_boxes(labels)
    elif callable(boxes):
        box_list = list(boxes(image))
    else:
        box_list = list(boxes)
    camera, _ = calib.camera(2, image.shape[1], image.shape[0])
    result = fuse_boxes(
        points, box_list, camera, calib.T_cam_velo(2), calib.T_cam0rect_velo, settings
    )
    return KittiFrameFusion(frame, image, points, result, calib, labels)


def write_frame_outputs(fused: KittiFrameFusion, out_dir: str | Path) -> tuple[Path, Path]:
    """``OUT/<frame>.json`` and ``OUT/<frame>_fusion.png`` (:func:`write_fusion_outputs`)."""
    return write_fusion_outputs(out_dir, fused.frame, FRAME_OF_REFERENCE, fused.image, fused.result)
