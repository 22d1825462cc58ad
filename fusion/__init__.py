"""lidarcam.fusion: LiDAR points into 2-D boxes, distance and position per object.

Public API::

    from lidarcam.fusion import FusionSettings, fuse_boxes

    result = fuse_boxes(points_lidar, boxes, camera, T_cam_lidar)  # (N, 3) metres
    for obj in result.objects:                  # one ObjectEstimate per box, in order
        print(obj.label, obj.distance_m, obj.distance_sigma_m, obj.center_m, obj.reliable,
              obj.reason)

    from lidarcam.fusion import fuse_kitti_frame, write_frame_outputs   # KITTI frames
    from lidarcam.fusion import fuse_files, load_plate_frame            # any sensor plate

The stages: ground rejection (:class:`GroundSettings`), range-adaptive clustering
(:func:`range_adaptive_clusters`), the choice of each box's cluster, the completion of the
visible surface by the class's size (:func:`object_box`, :func:`class_prior`).
"""

from lidarcam.fusion.associate import FusionResult, ObjectEstimate, fuse_boxes
from lidarcam.fusion.box_files import box_file_format
from lidarcam.fusion.clusters import range_adaptive_clusters, voxel_clusters
from lidarcam.fusion.figures import fusion_overlay
from lidarcam.fusion.ground import GroundSettings
from lidarcam.fusion.kitti import (
    Box,
    DetectorSpec,
    KittiFrameFusion,
    check_frame,
    fuse_kitti_frame,
    fuse_kitti_frames,
    label_boxes,
    write_frame_outputs,
)
from lidarcam.fusion.outputs import write_fusion_outputs
from lidarcam.fusion.plate import fuse_files, load_plate_frame, read_box_file
from lidarcam.fusion.priors import CLASS_PRIORS, DEFAULT_PRIOR, ClassPrior, class_prior, find_prior
from lidarcam.fusion.settings import FusionSettings
from lidarcam.fusion.shape import ground_basis, heading_spread, nearest_range_m, object_box
from lidarcam.fusion.uncertainty import ObjectDiagnostics, error_terms, object_sigmas

__all__ = [
    "CLASS_PRIORS",
    "DEFAULT_PRIOR",
    "Box",
    "ClassPrior",
    "DetectorSpec",
    "FusionResult",
    "FusionSettings",
    "GroundSettings",
    "KittiFrameFusion",
    "ObjectDiagnostics",
    "ObjectEstimate",
    "box_file_format",
    "check_frame",
    "class_prior",
    "error_terms",
    "find_prior",
    "fuse_boxes",
    "fuse_files",
    "fuse_kitti_frame",
    "fuse_kitti_frames",
    "fusion_overlay",
    "ground_basis",
    "label_boxes",
    "load_plate_frame",
    "heading_spread",
    "nearest_range_m",
    "object_box",
    "object_sigmas",
    "range_adaptive_clusters",
    "read_box_file",
    "voxel_clusters",
    "write_frame_outputs",
    "write_fusion_outputs",
]
