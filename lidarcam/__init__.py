"""lidarcam: camera-LiDAR calibration, fusion and range benchmarks from plain files.

The core shared by every part, importable from here::

    from lidarcam import CameraModel, project_points, read_cloud, read_extrinsics

    camera = CameraModel.from_file("camera.yaml")
    cloud = read_cloud("sweep.pcd")                    # PointCloud: (N, 3) xyz, metres
    T_cam_lidar = read_extrinsics("extrinsics.yaml")   # (4, 4) float64
    proj = project_points(cloud.xyz, T_cam_lidar, camera)
    proj.uv, proj.depth, proj.index                    # pixels, metres, indices into cloud

Errors: :class:`LidarcamError` and its kinds :class:`DataError`, :class:`ConfigError`,
:class:`CalibrationError`. The parts are subpackages: ``lidarcam.calibration``,
``lidarcam.fusion``, ``lidarcam.detectors``, ``lidarcam.datasets``, ``lidarcam.bench``.
Nothing here imports matplotlib, OpenCV or scipy at import time.
"""

__version__ = "0.1.0"

from lidarcam.batch import ItemResult, run_batch
from lidarcam.board import Board, box_sdf, box_sdf_gradient
from lidarcam.camera import FISHEYE_MODELS, PINHOLE_MODELS, CameraModel
from lidarcam.clouds import (
    CLOUD_SUFFIXES,
    PointCloud,
    correct_ring_ranges,
    read_cloud,
    write_bin,
    write_pcd,
)
from lidarcam.errors import CalibrationError, ConfigError, DataError, LidarcamError
from lidarcam.figures import depth_colours, draw_label, draw_points, pyplot
from lidarcam.geometry import (
    as_points,
    check_rotation,
    check_transform,
    dot3,
    invert_transform,
    make_transform,
    quat_xyzw_from_rotation,
    rotation_angle_deg,
    rotation_from_quat_xyzw,
    rotation_from_rotvec,
    rotation_from_rpy,
    rotvec_from_rotation,
    rpy_from_rotation,
    transform_difference,
    transform_points,
)
from lidarcam.io import (
    atomic_path,
    read_extrinsics,
    read_image,
    read_json,
    read_ring_corrections,
    read_yaml,
    save_figure,
    to_serialisable,
    write_image,
    write_json,
    write_text_atomic,
    write_yaml,
)
from lidarcam.limits import Limits, set_limits
from lidarcam.outputs import check_out_path, output_folder
from lidarcam.projection import (
    Projection,
    camera_from_projection_matrix,
    project_points,
    project_valid,
    project_with_beyond,
)

__all__ = [
    "check_out_path",
    "output_folder",
    "Limits",
    "set_limits",
    "ItemResult",
    "run_batch",
    "CLOUD_SUFFIXES",
    "FISHEYE_MODELS",
    "PINHOLE_MODELS",
    "Board",
    "CalibrationError",
    "CameraModel",
    "ConfigError",
    "DataError",
    "LidarcamError",
    "PointCloud",
    "Projection",
    "__version__",
    "as_points",
    "atomic_path",
    "box_sdf",
    "box_sdf_gradient",
    "camera_from_projection_matrix",
    "project_with_beyond",
    "check_rotation",
    "check_transform",
    "correct_ring_ranges",
    "depth_colours",
    "dot3",
    "draw_label",
    "draw_points",
    "invert_transform",
    "make_transform",
    "project_points",
    "project_valid",
    "pyplot",
    "quat_xyzw_from_rotation",
    "read_cloud",
    "read_extrinsics",
    "read_image",
    "read_json",
    "read_ring_corrections",
    "read_yaml",
    "rotation_angle_deg",
    "rotation_from_quat_xyzw",
    "rotation_from_rotvec",
    "rotation_from_rpy",
    "rotvec_from_rotation",
    "rpy_from_rotation",
    "save_figure",
    "to_serialisable",
    "transform_difference",
    "transform_points",
    "write_bin",
    "write_image",
    "write_json",
    "write_pcd",
    "write_text_atomic",
    "write_yaml",
]
