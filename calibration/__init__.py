"""lidarcam.calibration: board detection in images and clouds, extrinsic solve, uncertainty,
error report, camera intrinsics.

Public API::

    from lidarcam.calibration import CalibrationSettings, calibrate

    result = calibrate("images/", "clouds/", "camera.yaml", "board.yaml", out="calib/")
    result.T_cam_lidar                  # (4, 4) LiDAR -> camera
    result.report.mean                  # mean errors of the used captures
    result.report.to_dict()             # what report.json holds

    from lidarcam.calibration import detect_image_board, detect_lidar_board, solve_extrinsic
    features = [CaptureFeatures(cid, detect_image_board(img, camera, board),
                                detect_lidar_board(cloud, board)) for cid, img, cloud in caps]
    res = solve_extrinsic(features, camera, board, SolverSettings())

The names are imported on first use (PEP 562), so importing the package (and building the
``lidarcam`` parser) stays fast; nothing here imports matplotlib.
"""

from __future__ import annotations

from lidarcam.lazy import lazy_exports

# public name -> the module (of this package) that defines it
_WHERE = {
    "calibrate": "pipeline",
    "CalibrationResult": "pipeline",
    "solve_outcomes": "pipeline",
    "CalibrationSettings": "settings",
    "SolverSettings": "settings",
    "CaptureOutcome": "extraction",
    "detect_lidar_side": "extraction",
    "extract_all": "extraction",
    "image_side": "extraction",
    "image_sides": "extraction",
    "lidar_side": "extraction",
    "lidar_outcomes": "extraction",
    "process_arrays": "extraction",
    "process_capture": "extraction",
    "second_pass": "extraction",
    "ExtrinsicResult": "extrinsic",
    "initial_estimate": "extrinsic",
    "refine_extrinsic": "extrinsic",
    "solve_extrinsic": "extrinsic",
    "solve_planes_reference": "extrinsic",
    "diversity_warning": "extrinsic",
    "refine_joint": "joint",
    "joint_linearisation": "joint",
    "Information": "predicted",
    "NoiseModel": "predicted",
    "PredictedStd": "predicted",
    "capture_information": "predicted",
    "estimate_noise": "predicted",
    "predict_std": "predicted",
    "embed_rings": "ring_information",
    "ring_marginal_covariance": "ring_information",
    "ring_row_shares": "ring_information",
    "PredictionSettings": "settings",
    "Verdict": "verdict",
    "make_verdict": "verdict",
    "CaptureError": "capture_errors",
    "capture_error": "capture_errors",
    "capture_errors": "capture_errors",
    "match_corners": "capture_errors",
    "mean_errors": "capture_errors",
    "Uncertainty": "uncertainty",
    "extrinsic_uncertainty": "uncertainty",
    "jackknife_covariance": "uncertainty",
    "leave_one_out": "uncertainty",
    "leave_one_out_errors": "uncertainty",
    "leave_one_out_fits": "uncertainty",
    "leave_one_out_transforms": "uncertainty",
    "marginal_leave_one_out_transforms": "uncertainty",
    "CalibrationReport": "report",
    "CaptureRow": "report",
    "capture_rows": "report",
    "ring_corrections_document": "report",
    "write_report": "report",
    "extrinsics_document": "exports",
    "kitti_velo_to_cam_text": "exports",
    "ros_static_transform_lines": "exports",
    "write_extrinsics": "exports",
    "board_rings": "ring_corrections",
    "estimate_ring_corrections": "ring_corrections",
    "has_rings": "ring_corrections",
    "CaptureFeatures": "features",
    "CaptureRejected": "features",
    "ImageBoard": "features",
    "LidarBoard": "features",
    "IntrinsicsResult": "intrinsics",
    "IntrinsicsSettings": "intrinsics",
    "calibrate_intrinsics": "intrinsics",
    "write_intrinsics": "intrinsics",
    "ImageBoardSettings": "image_board",
    "detect_image_board": "image_board",
    "find_board_corners": "image_board",
    "LidarBoardSettings": "lidar_settings",
    "detect_lidar_board": "lidar_board",
    "ring_edge_points": "ring_edges",
    "RectangleFit": "rectangle",
    "fit_rectangle_2d": "rectangle",
    "rings_from_elevation": "segmentation",
    "Plan": "plan",
    "PlannedPose": "plan",
    "PlanSettings": "settings",
    "candidate_poses": "plan",
    "plan_from_result": "plan",
    "plan_next_poses": "plan",
    "ScanPattern": "plan_features",
    "plan_from_canonical": "plan_features",
    "pose_hint": "plan_features",
    "detection_weight": "plan_features",
    "discounted": "plan_features",
    "scan_pattern": "plan_features",
    "synthesize_capture": "plan_features",
    "write_plan": "plan_figures",
    "scan_clusters": "segmentation",
    "RingGate": "ring_corrections",
    "ring_gate": "ring_corrections",
    "determined_edges": "rectangle",
    "capture_sigmas": "residuals",
    "file_warnings": "file_checks",
    "plot_coverage": "coverage",
    "ring_elevations_deg": "coverage",
    "ring_elevations_rad": "plan_features",
}

__all__ = sorted(_WHERE)

__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
