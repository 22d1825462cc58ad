"""One entry point for camera-only range (mono or stereo), and the KITTI bench's source.

Every estimate is in the KITTI label frame ``cam0_rect``, so it compares one to one with the
LiDAR fusion output and with ``KittiLabel.nearest_surface_distance_m()`` / ``center_m``.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field

import numpy as np

from lidarcam.errors import ConfigError, DataError
from lidarcam.fusion.camera_range.common import (
    METHODS,
    CameraRangeEstimate,
    check_image,
    no_estimate,
)
from lidarcam.fusion.camera_range.mono import MonoSettings, mono_ranges
from lidarcam.fusion.camera_range.stereo import StereoSettings, stereo_disparity, stereo_ranges

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CameraRangeSettings:
    """Both settings, as dumped next to a run."""

    mono: MonoSettings = field(default_factory=MonoSettings)
    stereo: StereoSettings = field(default_factory=StereoSettings)


def camera_ranges(
    method: str,
    calib,
    image_left: np.ndarray,
    image_right: np.ndarray | None = None,
    *,
    boxes_xyxy,
    labels,
    mono_settings: MonoSettings | None = None,
    stereo_settings: StereoSettings | None = None,
    disparity: np.ndarray | None = None,
) -> list[CameraRangeEstimate]:
    """Camera-only range per box, one entry point.

    Args:
        method: ``"stereo"``, ``"mono"`` (``mono_settings.method``), or a monocular method
            by name: ``"ground"``, ``"height"``, ``"auto"``.
        calib: ``KittiCalib`` of the frame.
        image_left: (H, W, 3) uint8 image_2 (mono uses only its size).
        image_right: (H, W, 3) uint8 image_3, needed for stereo unless ``disparity`` is given.
        boxes_xyxy: (N, 4) pixels of image_2; labels: N class names.
        disparity: a precomputed :func:`stereo_disparity` result to reuse.
    Returns:
        N :class:`CameraRangeEstimate` in box order (cam0_rect).
    """
    if method not in METHODS:
        raise ConfigError(f"camera range method must be one of {METHODS}, got {method!r}")
    image_left = check_image(image_left, "left image")
    height, width = image_left.shape[:2]
    if method == "stereo":
        settings = stereo_settings or StereoSettings()
        if disparity is None:
            if image_right is None:
                raise ConfigError("stereo camera range needs the right image (image_3)")
            disparity = stereo_disparity(image_left, image_right, settings)
        elif np.asarray(disparity).shape != (height, width):
            raise DataError(
                f"disparity is {np.asarray(disparity).shape}, image is {(height, width)}"
            )
        return stereo_ranges(disparity, calib, boxes_xyxy, labels, settings)
    settings = mono_settings or MonoSettings()
    if method != "mono" and method != settings.method:
        settings = dataclasses.replace(settings, method=method)
    return mono_ranges(calib, (width, height), boxes_xyxy, labels, settings)


def kitti_camera_range_source(
    kind: str,
    mono_settings: MonoSettings | None = None,
    stereo_settings: StereoSettings | None = None,
):
    """A callable for ``run_kitti_bench(camera_range=...)``.

    ``kind`` is ``"mono"`` (``mono_settings.method``, default ``"auto"``), ``"ground"``,
    ``"height"``, ``"auto"`` or ``"stereo"``. The callable takes ``(dataset, frame, calib,
    image, objects, labels)`` (``objects[i]`` has ``box_xyxy`` and ``label``, or is None when
    the box was not found) and returns one estimate (or None) per object. For stereo it reads
    ``image_3`` of the frame; a frame without it gets estimates without a value and a note,
    so the LiDAR rows of that frame are still scored.
    """
    if kind not in METHODS:
        raise ConfigError(f"camera range must be one of {METHODS}, got {kind!r}")

    def source(dataset, frame, calib, image, objects, labels=None):
        present = [i for i, obj in enumerate(objects) if obj is not None]
        out: list[CameraRangeEstimate | None] = [None] * len(objects)
        if not present:
            return out
        boxes = [objects[i].box_xyxy for i in present]
        names = [str(getattr(objects[i], "label", "")) for i in present]
        right = None
        if kind == "stereo":
            if not dataset.has("image_3", frame):
                note = f"{dataset.path('image_3', frame)}: no right image for stereo"
                log.warning("frame %s: %s", frame, note)
                for i in present:
                    out[i] = no_estimate("stereo", note)
                return out
            right = dataset.image(frame, 3)
        estimates = camera_ranges(
            kind,
            calib,
            image,
            right,
            boxes_xyxy=boxes,
            labels=names,
            mono_settings=mono_settings,
            stereo_settings=stereo_settings,
        )
        for i, est in zip(present, estimates):
            out[i] = est
        return out

    return source
