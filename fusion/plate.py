"""Fusion for any sensor plate: an image, its sweep, ``camera.yaml`` and ``extrinsics.yaml``."""

from __future__ import annotations

import logging
import os
from pathlib import Path

from lidarcam.camera import CameraModel
from lidarcam.clouds import correct_ring_ranges, read_cloud
from lidarcam.errors import ConfigError
from lidarcam.fusion.associate import fuse_boxes
from lidarcam.fusion.box_files import read_box_file
from lidarcam.fusion.outputs import write_fusion_outputs
from lidarcam.fusion.settings import FusionSettings
from lidarcam.io import read_extrinsics, read_image, read_ring_corrections

log = logging.getLogger(__name__)
FRAME_OF_REFERENCE = "camera"  # distances and centres are in the image camera's frame


def load_plate_frame(image_path, cloud_path, camera_path, extrinsics_path):
    """(image, cloud, camera, T_cam_lidar) of one capture of a sensor plate, checked: every
    file given, the image size matching the intrinsics. The cloud gets the per-ring range
    corrections the calibration wrote into ``extrinsics.yaml``, if any.

    Returns:
        image (H, W, 3) uint8 BGR, the :class:`PointCloud` (metres, LiDAR frame), the
        :class:`CameraModel`, the (4, 4) float64 ``T_cam_lidar``.
    Raises:
        ConfigError: one of the four paths is None.
        DataError: a file is unreadable, or the image size differs from the intrinsics.
    """
    for name, value in (
        ("image", image_path),
        ("cloud", cloud_path),
        ("camera", camera_path),
        ("extrinsics", extrinsics_path),
    ):
        if value is None:
            raise ConfigError(
                f"a sensor-plate frame needs its {name} file (image, cloud, camera.yaml and "
                "extrinsics.yaml)"
            )
    image = read_image(image_path)
    camera = CameraModel.from_file(camera_path)
    camera.check_image(image, str(image_path))
    cloud = read_cloud(cloud_path, nonfinite="drop")
    T_cam_lidar = read_extrinsics(extrinsics_path)
    rings = read_ring_corrections(extrinsics_path)
    if rings:  # the calibration's per-ring range corrections belong to its extrinsic
        if "ring" in cloud.fields:
            cloud = correct_ring_ranges(cloud, rings)
        else:
            log.warning(
                "%s: %s has LiDAR ring corrections but the cloud has no ring field: not applied",
                cloud_path,
                extrinsics_path,
            )
    return image, cloud, camera, T_cam_lidar


def fuse_files(
    image_path, cloud_path, camera_path, extrinsics_path, boxes, settings=None, out_dir=None
):
    """Fuse one image + sweep pair. ``boxes``: a detector, a box file path
    (:func:`read_box_file`: detections JSON, CSV or KITTI label lines; in a JSON of many
    images, the entry of this image), or a box list.

    Returns ``(result_json, png_path, json_path)`` (paths None without ``out_dir``); frame
    id = the image's file stem. Distances and centres are in the camera frame
    (``frame_of_reference: "camera"``).
    """
    if boxes is None:
        raise ConfigError("boxes: expected a detector, a box file or a list of boxes, got None")
    settings = settings or FusionSettings()
    image, cloud, camera, T_cam_lidar = load_plate_frame(
        image_path, cloud_path, camera_path, extrinsics_path
    )
    if callable(boxes):
        box_list = list(boxes(image))
    elif isinstance(boxes, str | os.PathLike):
        box_list = read_box_file(boxes, image=image_path)
    else:
        box_list = list(boxes)
    result = fuse_boxes(cloud.xyz, box_list, camera, T_cam_lidar, None, settings)
    frame = Path(image_path).stem
    png_path = json_path = None
    if out_dir is not None:
        json_path, png_path = write_fusion_outputs(
            out_dir, frame, FRAME_OF_REFERENCE, image, result
        )
    return result.to_json(frame, FRAME_OF_REFERENCE), png_path, json_path
