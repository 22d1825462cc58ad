"""Calibration outputs: ``extrinsics.yaml`` (+ KITTI / ROS exports), ``report.json`` and the
figures (per-capture error bars, LiDAR-on-image overlays, board coverage).

``report.json`` schema (stable; floats are null when not computable)::

    {
      "tool": "lidarcam 0.1.0",
      "captures": [{"id": str, "used": bool, "reason": str|null,
                    "image": str|null, "cloud": str|null,
                    "translation_error_m": float|null, "rotation_error_deg": float|null,
                    "reprojection_error_px": float|null, "plane_rms_m": float|null,
                    "loo_translation_error_m": float|null, "loo_rotation_error_deg": float|null,
                    "loo_reprojection_error_px": float|null,
                    "lidar_points": int|null, "lidar_board_size_m": [w, h]|null,
                    "image_rms_px": float|null}],
      "mean": {"translation_error_m", "rotation_error_deg", "reprojection_error_px",
               "loo_translation_error_m", "loo_rotation_error_deg",
               "loo_reprojection_error_px": float|null},
      "n_captures": int, "n_used": int,
      "T_cam_lidar": 4x4, "covariance": 6x6 (rx ry rz tx ty tz; rad, m),
      "covariance_method": str (jackknife over the leave-one-out fits when there are >= 4,
          else the fit's Jacobian), "covariance_statistical": 6x6 (the Jacobian's),
      "std": {"rotation_deg": [3], "translation_m": [3]} (of "covariance"),
      "sigmas": {"plane": m, "edge": m, "corner": m, "pixel": px},
      "warnings": [str], "timing_s": {...}
    }
"""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lidarcam import __version__
from lidarcam.geometry import (
    invert_transform,
    quat_xyzw_from_rotation,
    rpy_from_rotation,
    transform_points,
)
from lidarcam.io import save_figure, write_image, write_json, write_text_atomic, write_yaml

log = logging.getLogger(__name__)

ERROR_KEYS = ("translation_error_m", "rotation_error_deg", "reprojection_error_px")


RING_CONVENTION = (
    "corrected range = range + correction of the point's ring (metres, along its ray); "
    "T_cam_lidar was fitted to the corrected clouds"
)


def ring_corrections_document(corrections: dict | None, std: dict | None) -> dict | None:
    """The per-ring range corrections as written to ``report.json`` / ``extrinsics.yaml``."""
    if not corrections:
        return None
    std = std or {}
    rings = sorted(int(k) for k in corrections)
    return {
        "convention": RING_CONVENTION,
        "ring": rings,
        "correction_m": [float(corrections[k]) for k in rings],
        "std_m": [float(std.get(k, float("nan"))) for k in rings],
    }


def extrinsics_document(
    T_cam_lidar: np.ndarray,
    covariance: np.ndarray,
    inputs: dict,
    settings: dict | None = None,
    ring_corrections: dict | None = None,
    covariance_method: str | None = None,
) -> dict:
    """The ``extrinsics.yaml`` mapping (DESIGN.md): T, xyz + quaternion + rpy, covariance,
    and the LiDAR's per-ring range corrections when they were estimated
    (:func:`ring_corrections_document`)."""
    R, t = T_cam_lidar[:3, :3], T_cam_lidar[:3, 3]
    std = np.sqrt(np.clip(np.diag(covariance), 0, None))
    doc = {
        "T_cam_lidar": T_cam_lidar.tolist(),
        "xyz_m": t.tolist(),
        "quat_xyzw": quat_xyzw_from_rotation(R).tolist(),
        "rpy_rad": rpy_from_rotation(R).tolist(),
        "convention": "p_cam = T_cam_lidar @ p_lidar; rpy: R = Rz(yaw) Ry(pitch) Rx(roll)",
        "covariance": np.asarray(covariance).tolist(),
        "covariance_order": ["rx_rad", "ry_rad", "rz_rad", "tx_m", "ty_m", "tz_m"],
        "covariance_note": "rotation as a left perturbation about the camera axes",
        "covariance_method": covariance_method or "statistical (Jacobian of the fit)",
        "std": {"rotation_deg": np.degrees(std[:3]).tolist(), "translation_m": std[3:].tolist()},
        "inputs": inputs,
        "settings": settings or {},
        "tool": f"lidarcam {__version__}",
    }
    if ring_corrections:
        doc["lidar_ring_corrections"] = ring_corrections
    return doc


def kitti_velo_to_cam_text(T_cam_lidar: np.ndarray, calib_time: str = "lidarcam") -> str:
    """KITTI ``calib_velo_to_cam.txt`` content (R row-major, T in metres)."""
    R, t = T_cam_lidar[:3, :3], T_cam_lidar[:3, 3]

    def fmt(values):
        return " ".join(f"{v:.6e}" for v in values)

    return (
        f"calib_time: {calib_time}\nR: {fmt(R.ravel())}\nT: {fmt(t)}\n"
        f"delta_f: {fmt([0, 0])}\ndelta_c: {fmt([0, 0])}\n"
    )


def ros_static_transform_lines(
    T_cam_lidar: np.ndarray, lidar_frame: str = "lidar", camera_frame: str = "camera"
) -> str:
    """ROS 1 and ROS 2 ``static_transform_publisher`` commands publishing the camera frame
    in the LiDAR frame (parent = LiDAR, child = camera: the pose ``T_lidar_cam``)."""
    T_lidar_cam = invert_transform(T_cam_lidar)
    x, y, z = T_lidar_cam[:3, 3]
    qx, qy, qz, qw = quat_xyzw_from_rotation(T_lidar_cam[:3, :3])
    nums = f"{x:.6f} {y:.6f} {z:.6f} {qx:.9f} {qy:.9f} {qz:.9f} {qw:.9f}"
    ros1 = f"rosrun tf2_ros static_transform_publisher {nums} {lidar_frame} {camera_frame}"
    ros2 = (
        f"ros2 run tf2_ros static_transform_publisher --x {x:.6f} --y {y:.6f} --z {z:.6f} "
        f"--qx {qx:.9f} --qy {qy:.9f} --qz {qz:.9f} --qw {qw:.9f} "
        f"--frame-id {lidar_frame} --child-frame-id {camera_frame}"
    )
    return f"# ROS 1\n{ros1}\n# ROS 2\n{ros2}\n"


def write_extrinsics(
    out: str | os.PathLike,
    T_cam_lidar: np.ndarray,
    covariance: np.ndarray,
    inputs: dict,
    settings: dict | None = None,
    export_kitti: bool = False,
    export_ros: bool = False,
    ring_corrections: dict | None = None,
    covariance_method: str | None = None,
) -> list[Path]:
    """Write ``extrinsics.yaml`` and, on request, ``calib_velo_to_cam.txt`` and
    ``static_transform_publisher.txt``. Returns the paths written."""
    out = Path(out)
    doc = extrinsics_document(
        T_cam_lidar, covariance, inputs, settings, ring_corrections, covariance_method
    )
    paths = [write_yaml(out / "extrinsics.yaml", doc)]
    if export_kitti:
        paths.append(
            write_text_atomic(out / "calib_velo_to_cam.txt", kitti_velo_to_cam_text(T_cam_lidar))
        )
    if export_ros:
        paths.append(
            write_text_atomic(
                out / "static_transform_publisher.txt", ros_static_transform_lines(T_cam_lidar)
            )
        )
    return paths


def mean_of(captures: Sequence[dict], used_only: bool = True) -> dict:
    """Means of the error keys (and their loo_ versions) over the used captures."""
    rows = [c for c in captures if c["used"] or not used_only]
    out = {}
    for key in ERROR_KEYS + tuple("loo_" + k for k in ERROR_KEYS):
        vals = np.array([c.get(key) for c in rows if c.get(key) is not None], dtype=np.float64)
        vals = vals[np.isfinite(vals)]
        out[key] = float(vals.mean()) if vals.size else None
    return out


# --------------------------------------------------------------------------- figures
def plot_errors(captures: Sequence[dict], path: str | os.PathLike) -> Path:
    """The three per-capture error bar charts (as MATLAB's), used captures in blue, rejected
    in grey, the mean over used captures as a dashed line."""
    from lidarcam.figures import pyplot

    plt = pyplot()
    ids = [c["id"] for c in captures]
    fig, axes = plt.subplots(3, 1, figsize=(max(8, 0.28 * len(ids) + 2), 9), sharex=True)
    titles = {
        "translation_error_m": ("Translation error", "cm", 100.0),
        "rotation_error_deg": ("Rotation error", "deg", 1.0),
        "reprojection_error_px": ("Reprojection error", "px", 1.0),
    }
    x = np.arange(len(ids))
    for ax, key in zip(axes, ERROR_KEYS):
        title, unit, mult = titles[key]
        vals = np.array([np.nan if c.get(key) is None else c[key] * mult for c in captures])
        used = np.array([c["used"] for c in captures])
        colours = np.where(used, "tab:blue", "0.7")
        ax.bar(x, np.nan_to_num(vals), color=colours)
        good = vals[used & np.isfinite(vals)]
        if good.size:
            ax.axhline(
                good.mean(), ls="--", color="tab:red", label=f"mean (used) {good.mean():.2f} {unit}"
            )
            ax.legend(loc="upper right", fontsize=8)
        ax.set_ylabel(unit)
        ax.set_title(title, fontsize=10)
        ax.grid(axis="y", alpha=0.3)
    axes[-1].set_xticks(x)
    axes[-1].set_xticklabels(ids, rotation=90, fontsize=7)
    fig.suptitle("Per-capture errors (grey: not used)", fontsize=11)
    fig.tight_layout()
    return save_figure(fig, path)


def overlay_image(
    image_bgr: np.ndarray,
    points_lidar: np.ndarray,
    T_cam_lidar: np.ndarray,
    camera,
    corners_cam: np.ndarray | None,
    corners_lidar: np.ndarray | None,
    board_points_lidar: np.ndarray | None = None,
    label: str = "",
    scale: float = 0.5,
) -> np.ndarray:
    """The image with the LiDAR points projected (coloured by depth), the camera's board
    corners (green) and the LiDAR's board corners (magenta) drawn; resized by ``scale``."""
    import cv2

    from lidarcam.figures import depth_colours, draw_label
    from lidarcam.projection import project_points

    out = image_bgr
    if scale != 1.0:
        out = cv2.resize(image_bgr, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    else:
        out = image_bgr.copy()
    h, w = out.shape[:2]
    proj = project_points(points_lidar, T_cam_lidar, camera)
    order = np.argsort(-proj.depth)  # far first, near on top
    uv = np.round(proj.uv[order] * scale).astype(np.int64)
    colours = depth_colours(proj.depth[order], max_depth_m=8.0)
    for du in (0, 1):  # 2x2 dots, vectorised (tens of thousands of points)
        for dv in (0, 1):
            u, v = uv[:, 0] + du, uv[:, 1] + dv
            ok = (u >= 0) & (u < w) & (v >= 0) & (v < h)
            out[v[ok], u[ok]] = colours[ok]
    if board_points_lidar is not None and len(board_points_lidar):
        pb = project_points(board_points_lidar, T_cam_lidar, camera)
        for u, v in pb.uv * scale:
            cv2.circle(out, (int(round(u)), int(round(v))), 3, (255, 255, 255), 1, cv2.LINE_AA)

    def polygon(corners_in_cam, colour, thickness):
        uv_c, ok = camera.project(corners_in_cam)
        if not ok.all():
            return
        pts = np.round(uv_c * scale).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(out, [pts], True, colour, thickness, cv2.LINE_AA)
        for p in pts.reshape(-1, 2):
            cv2.circle(out, tuple(int(c) for c in p), 4 + thickness, colour, 2, cv2.LINE_AA)

    if corners_lidar is not None:
        polygon(transform_points(T_cam_lidar, corners_lidar), (255, 0, 255), 3)
    if corners_cam is not None:
        polygon(corners_cam, (0, 255, 0), 1)
    text = f"{label}  green: camera board, magenta: LiDAR board, white: LiDAR board points"
    draw_label(out, text, (5, 18), scale=0.5)
    return out


def write_overlay(path: str | os.PathLike, image: np.ndarray) -> Path:
    return write_image(path, image)


def plot_coverage(boards: Sequence[tuple[str, np.ndarray, bool]], path: str | os.PathLike) -> Path:
    """Where the boards were: 3-D view and top view (camera frame: x right, z forward).

    Args:
        boards: (id, corners_cam (4, 3), used) per capture with an image board.
    """
    from lidarcam.figures import pyplot

    plt = pyplot()
    fig = plt.figure(figsize=(13, 6))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    for cid, corners, used in boards:
        c = np.vstack([corners, corners[:1]])
        colour = "tab:blue" if used else "0.6"
        # 3-D plot with z forward shown as depth, -y up
        ax3.plot(c[:, 0], c[:, 2], -c[:, 1], color=colour, lw=1)
        ax2.plot(c[:, 0], c[:, 2], color=colour, lw=1.5)
        m = corners.mean(0)
        ax2.text(m[0], m[2], cid.replace("pose", ""), fontsize=6, color=colour)
    ax3.scatter([0], [0], [0], color="k", marker="^")
    ax3.set_xlabel("x right (m)")
    ax3.set_ylabel("z forward (m)")
    ax3.set_zlabel("up (m)")
    ax3.set_title("boards (camera frame)")
    ax2.scatter([0], [0], color="k", marker="^", label="camera")
    ax2.set_xlabel("x right (m)")
    ax2.set_ylabel("z forward (m)")
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.grid(alpha=0.3)
    ax2.set_title("top view (grey: not used)")
    ax2.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def write_report(path: str | os.PathLike, report: dict) -> Path:
    return write_json(path, report)


def plot_ring_corrections(doc: dict, path: str | os.PathLike) -> Path:
    """The LiDAR's per-ring range corrections with their 1-sigma bars
    (:func:`ring_corrections_document` mapping)."""
    from lidarcam.figures import pyplot

    plt = pyplot()
    rings = np.asarray(doc["ring"])
    corr = 1000 * np.asarray(doc["correction_m"])
    std = 1000 * np.asarray(doc["std_m"])
    fig, ax = plt.subplots(figsize=(max(6, 0.4 * rings.size + 2), 3.5))
    ax.bar(rings, corr, yerr=std, color="tab:blue", capsize=3)
    ax.axhline(
        float(corr.mean()), color="tab:red", ls="--", lw=1, label=f"mean {corr.mean():+.1f} mm"
    )
    ax.axhline(0, color="0.3", lw=0.8)
    ax.set_xticks(rings)
    ax.set_xlabel("ring")
    ax.set_ylabel("range correction (mm)")
    ax.set_title("LiDAR per-ring range corrections (added to each ring's ranges)")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    return save_figure(fig, path)
