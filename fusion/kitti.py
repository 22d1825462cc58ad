"""Fusion on KITTI object frames: label boxes (or a detector's, or a box file's) in, one
JSON + figure out per frame; many frames in worker processes (:func:`fuse_kitti_frames`).

Distances and centres are in ``cam0_rect``, the frame of the KITTI labels (origin at the
rectified reference camera's optical centre).
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from lidarcam.batch import ItemResult, run_batch
from lidarcam.datasets.kitti import KittiCalib, KittiLabel, KittiObject
from lidarcam.errors import ConfigError, DataError
from lidarcam.fusion.associate import FusionResult, fuse_boxes
from lidarcam.fusion.box_files import Box, read_box_file
from lidarcam.fusion.outputs import write_fusion_outputs
from lidarcam.fusion.settings import FusionSettings

log = logging.getLogger(__name__)
FRAME_OF_REFERENCE = "cam0_rect"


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


_LOADED: dict = {}  # (process id, DetectorSpec) -> detector: one load per process


@dataclass(frozen=True)
class DetectorSpec:
    """A detector named by how to load it (``load_detector(model, **options)``): it pickles
    to worker processes, and each process loads its own once, on first use.

    Attributes:
        model: ``"default"`` or a path to an ``.onnx`` file.
        options: ``load_detector`` keyword arguments as ``(name, value)`` pairs (list values
            as tuples, so the spec hashes).
    """

    model: str
    options: tuple[tuple[str, object], ...] = ()

    @classmethod
    def of(cls, model: str, **options) -> DetectorSpec:
        items = sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in options.items())
        return cls(str(model), tuple(items))

    def load(self):
        """The detector, loaded in this process on the first call."""
        key = (os.getpid(), self)
        if key not in _LOADED:
            from lidarcam.detectors import load_detector

            opts = {k: list(v) if isinstance(v, tuple) else v for k, v in self.options}
            _LOADED[key] = load_detector(self.model, **opts)
        return _LOADED[key]

    def __call__(self, image_bgr: np.ndarray, **kwargs):
        return self.load()(image_bgr, **kwargs)

    def describe(self) -> dict:
        detector = self.load()
        return detector.describe() if hasattr(detector, "describe") else {"model": self.model}


def fuse_kitti_frames(
    kitti_dir: str | os.PathLike,
    frames: list[str],
    boxes="labels",
    settings: FusionSettings = FusionSettings(),
    out_dir: str | os.PathLike | None = None,
    jobs: int | None = 1,
    progress: bool = False,
) -> list[ItemResult]:
    """Fuse many KITTI frames, in ``jobs`` worker processes (:func:`lidarcam.batch.run_batch`;
    None = the CPU count; the results do not depend on it); a bad frame is reported with its
    reason and the others still run.

    Args:
        kitti_dir: the KITTI object folder.
        frames: frame ids.
        boxes: ``"labels"``, a detector (picklable to use processes: a
            :class:`DetectorSpec`), a box file path (:func:`read_box_file`; each frame's
            entry picked by its image's file name), or a list of boxes for every frame.
        out_dir: where each frame's ``<frame>.json`` and ``<frame>_fusion.png`` are written
            (:func:`write_frame_outputs`), or None.
    Returns:
        One :class:`ItemResult` per frame, in order; ``value`` = ``{"report": the frame's
        JSON report, "json": path or None, "png": path or None}``.
    """
    dataset = KittiObject(kitti_dir)  # a bad folder is an error before any frame runs
    if isinstance(boxes, str | os.PathLike) and boxes != "labels":
        boxes = Path(boxes)
        if not boxes.is_file():
            raise DataError(f"{boxes}: box file not found")
    task = partial(
        _fuse_frame_task,
        kitti_dir=str(dataset.root),
        boxes=boxes,
        settings=settings,
        out_dir=None if out_dir is None else str(out_dir),
    )
    results = run_batch(task, list(frames), jobs, "fuse", progress, "frame")
    for r in results:
        if not r.ok:
            log.debug("frame %s skipped: %s", r.item, r.error)
    return results


def _fuse_frame_task(frame: str, kitti_dir: str, boxes, settings, out_dir: str | None) -> dict:
    """Fuse one frame and write its files; a worker-process task."""
    dataset = KittiObject(kitti_dir)
    if isinstance(boxes, Path):
        check_frame(dataset, frame)
        boxes = read_box_file(boxes, image=dataset.path("image_2", frame))
    fused = fuse_kitti_frame(dataset, frame, boxes, settings)
    json_path = png_path = None
    if out_dir is not None:
        json_path, png_path = (str(p) for p in write_frame_outputs(fused, out_dir))
    return {"report": fused.to_json(), "json": json_path, "png": png_path}
