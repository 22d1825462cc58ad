"""Camera-only range to objects on KITTI: stereo disparity and monocular geometry.

Every estimate is in the KITTI label frame ``cam0_rect`` (rectified reference camera: origin at
its optical centre, x right, y down, z forward, metres), so it compares one to one with the
LiDAR fusion output and with ``KittiLabel.nearest_surface_distance_m()`` / ``center_m``.
Boxes are pixels of ``image_2`` (the rectified left colour camera, ``cam2_rect``); its rays are
mapped into ``cam0_rect`` with ``T_cam0rect_cam2`` (a ~6 cm translation along x).

Methods (``CameraRangeEstimate.method``):

- ``"stereo"``: OpenCV SGBM disparity of ``image_2``/``image_3``, depth ``z = f B / d`` with
  the baseline from P2/P3. Per box, the disparities of the box core are clustered in
  log-depth; the cluster chosen by ``StereoSettings.cluster_rule`` (default: the one whose
  depth is closest to the class-height depth) is the object, the rest (background through
  windows, road, sky) is rejected. ``distance_m`` is a near percentile of
  the cluster's ranges, ``depth_m`` its median depth.
- ``"ground"``: the box's bottom edge touches the ground plane, ``camera_height_m`` below the
  camera along "up". "Up" comes from the calibration (the Velodyne's z axis mapped into
  ``cam0_rect``: KITTI's LiDAR is mounted level, so this gives the camera's pitch and roll and
  hence the horizon) or is the camera's own -y axis (``ground_up="level"``: horizon at row cy).
- ``"height"``: pinhole similar triangles, ``z = f H / (v2 - v1)`` with the class's typical
  height ``H``.
- ``"auto"``: the inverse-variance mean of ``ground`` and ``height`` (see
  :func:`mono_ranges` for the error model), falling back to whichever is usable when the box
  is cut by the image border.

Both monocular methods yield the depth of the object's front face; the box back-projected to
that depth is the visible face, its point nearest to the ``cam0_rect`` origin gives
``distance_m``, and the centre is that face pushed back by the class's typical half-extent
along the viewing direction.

Public API::

    from lidarcam.fusion.camera_range import camera_ranges, MonoSettings

    estimates = camera_ranges("mono", calib, image_2, boxes_xyxy=boxes, labels=names)
    estimates = camera_ranges("stereo", calib, image_2, image_3, boxes_xyxy=boxes, labels=names)
    for est in estimates:                       # one per box, cam0_rect, metres
        print(est.distance_m, est.center_m, est.reliable, est.note)

Modules: ``common`` (result type, class sizes, cam2_rect, input checks), ``mono``,
``stereo``, ``dispatch`` (:func:`camera_ranges`, :func:`kitti_camera_range_source`).
"""

from lidarcam.fusion.camera_range.common import (
    DEFAULT_CLASS_SIZES,
    METHODS,
    MONO_METHODS,
    Cam2Rect,
    CameraRangeEstimate,
    ClassSize,
    cam2_rect,
    class_size,
)
from lidarcam.fusion.camera_range.dispatch import (
    CameraRangeSettings,
    camera_ranges,
    kitti_camera_range_source,
)
from lidarcam.fusion.camera_range.mono import (
    MonoSettings,
    ground_up_cam0,
    horizon_row_px,
    mono_ranges,
)
from lidarcam.fusion.camera_range.stereo import (
    SGBM_MODES,
    StereoSettings,
    foreground_cluster,
    stereo_depth_m,
    stereo_disparity,
    stereo_ranges,
)

__all__ = [
    "DEFAULT_CLASS_SIZES",
    "METHODS",
    "MONO_METHODS",
    "SGBM_MODES",
    "Cam2Rect",
    "CameraRangeEstimate",
    "CameraRangeSettings",
    "ClassSize",
    "MonoSettings",
    "StereoSettings",
    "cam2_rect",
    "camera_ranges",
    "class_size",
    "foreground_cluster",
    "ground_up_cam0",
    "horizon_row_px",
    "kitti_camera_range_source",
    "mono_ranges",
    "stereo_depth_m",
    "stereo_disparity",
    "stereo_ranges",
]
