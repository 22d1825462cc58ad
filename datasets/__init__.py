"""lidarcam.datasets: readers for KITTI, capture folders and cone-distance tables.

Public API::

    from lidarcam.datasets import KittiObject, pair_captures, read_cone_tables

    kitti = KittiObject("data/kitti_object")            # training/ or its parent
    for frame in kitti.frames():
        calib, labels = kitti.calib(frame), kitti.labels(frame)
        velo = kitti.velodyne(frame)                     # (N, 4) float32 x y z reflectance

    pairs = pair_captures("captures/images", "captures/clouds")   # by the number in the names
    tables, records = read_cone_tables(["cones.tsv"])    # wide, pairs or long layout

The capture simulator is its own package, :mod:`lidarcam.datasets.sim` (not imported here).
"""

from lidarcam.datasets.captures import (
    IMAGE_SUFFIXES,
    CaptureFolder,
    CapturePair,
    file_number,
    find_capture_folder,
    list_files,
    pair_captures,
)
from lidarcam.datasets.cones import (
    ConeRecords,
    ConeTable,
    long_csv_text,
    measured_distance_m,
    read_cone_table,
    read_cone_tables,
    true_distance_m,
    write_long_csv,
)
from lidarcam.datasets.kitti import (
    PEOPLE_CLASSES,
    VEHICLE_CLASSES,
    KittiCalib,
    KittiLabel,
    KittiObject,
    KittiRawCalib,
    KittiRawFrames,
    load_raw_drive,
    parse_label_line,
    read_labels,
    read_velodyne,
)

__all__ = [
    "IMAGE_SUFFIXES",
    "PEOPLE_CLASSES",
    "VEHICLE_CLASSES",
    "CaptureFolder",
    "CapturePair",
    "ConeRecords",
    "ConeTable",
    "KittiCalib",
    "KittiLabel",
    "KittiObject",
    "KittiRawCalib",
    "KittiRawFrames",
    "file_number",
    "find_capture_folder",
    "list_files",
    "load_raw_drive",
    "long_csv_text",
    "measured_distance_m",
    "pair_captures",
    "parse_label_line",
    "read_cone_table",
    "read_cone_tables",
    "read_labels",
    "read_velodyne",
    "true_distance_m",
    "write_long_csv",
]
