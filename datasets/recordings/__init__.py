"""lidarcam.datasets.recordings: ROS 1 / ROS 2 bags and stamped folders without ROS, pairing
in time, motion compensation.

Public API::

    from lidarcam.datasets.recordings import Topics, extract_frames, open_recording

    with open_recording("run.bag") as rec:          # .bag, .db3, .mcap, bag folder, KITTI raw
        for name, t in rec.scan().items():          # topics, types, counts, rates
            print(name, t.msgtype, t.count, t.rate_hz)
        for item in rec.messages(["/velodyne_points"], progress=True):   # streamed
            sweep = decode_sweep(rec, item)         # PointCloud + fields["time_s"]
    report = extract_frames("run.bag", Topics("/cam/image_raw", "/velodyne_points",
                            "/cam/camera_info"), "frames/")   # synchronised frames

    pairing = pair_by_stamp(image_stamps_ns, sweep_stamps_ns, PairingSettings())

The names are imported on first use (PEP 562), so building the ``lidarcam`` parser stays
fast; rosbags is imported inside the functions that read or write bags.
"""

from __future__ import annotations

from lidarcam.lazy import lazy_exports

# public name -> the module (of this package) that defines it
_WHERE = {
    "ego_motion_deskew": "ego_motion",
    "TrajectoryDeskew": "ego_motion",
    "ImuDeskew": "ego_motion",
    "read_odometry": "ego_motion",
    "read_gyro": "ego_motion",
    "read_static_transforms": "ego_motion",
    "integrate_gyro": "ego_motion",
    "write_odometry": "ego_motion",
    "ODOMETRY_TYPES": "ego_motion",
    "IMU_TYPES": "ego_motion",
    "ConstantVelocity": "motion",
    "PoseTrajectory": "motion",
    "relative_motion": "motion",
    "se3_exp": "motion",
    "se3_log": "motion",
    "deskew_sweep": "deskew",
    "point_times_s": "deskew",
    "point_times_from_azimuth": "deskew",
    "time_field_name": "deskew",
    "OdometrySettings": "odometry",
    "OdometryResult": "odometry",
    "Registration": "odometry",
    "lidar_odometry": "odometry",
    "register_pair": "odometry",
    "register_sweeps": "odometry",
    "BAG_SUFFIXES": "bags",
    "Bag": "bags",
    "BagMessage": "bags",
    "Broken": "bags",
    "TopicSummary": "bags",
    "header_stamp_ns": "bags",
    "is_bag_path": "bags",
    "StampTable": "extract",
    "Topics": "extract",
    "check_topics": "extract",
    "extract_frames": "extract",
    "read_stamps": "extract",
    "tf_static_extrinsic": "extract",
    "ENCODINGS": "images",
    "image_from_compressed": "images",
    "image_from_msg": "images",
    "image_payload": "images",
    "CameraInfoMismatch": "messages",
    "ImuSample": "messages",
    "OdometrySample": "messages",
    "camera_from_info": "messages",
    "check_image_size": "messages",
    "imu_sample": "messages",
    "odometry_sample": "messages",
    "static_transforms": "messages",
    "transform_between": "messages",
    "Pairing": "pairing",
    "PairingSettings": "pairing",
    "check_monotonic": "pairing",
    "median_period_s": "pairing",
    "pair_by_stamp": "pairing",
    "residual_histogram": "pairing",
    "Sweep": "pointcloud2",
    "pointcloud2_payload": "pointcloud2",
    "relative_point_times_s": "pointcloud2",
    "stamp_ns_of": "pointcloud2",
    "structured_points": "pointcloud2",
    "sweep_from_pointcloud2": "pointcloud2",
    "FolderRecording": "source",
    "decode_camera": "source",
    "decode_image": "source",
    "decode_sweep": "source",
    "open_recording": "source",
    "StampedStream": "stamped",
    "find_streams": "stamped",
    "kitti_stamp_offsets": "stamped",
    "parse_kitti_stamp": "stamped",
    "read_kitti_timestamps": "stamped",
    "stamp_from_name": "stamped",
    "stamp_offsets": "stamped",
    "StillRun": "still",
    "StillSettings": "still",
    "corner_motion_px": "still",
    "grid_change_fraction": "still",
    "range_grid": "still",
    "still_runs": "still",
    "RecordingWriter": "writers",
    "OffsetFrame": "time_offset",
    "SweepEdges": "time_offset",
    "TimeOffsetEstimate": "time_offset",
    "TimeOffsetSettings": "time_offset",
    "depth_edges": "time_offset",
    "edge_distance_map": "time_offset",
    "estimate_offset": "time_offset",
    "estimate_time_offset": "time_offset",
}

__all__ = sorted(_WHERE)

__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
