"""The LiDAR half of ``extract --mode calibration``'s still test: the board plane is stable.

For each still period (found from the image corners and the range grid), the board is
detected in the LiDAR (:func:`~lidarcam.calibration.lidar_board.detect_lidar_board`, as
``calibrate``'s first pass does) in the first and the last sweep stamped inside the period;
when one of them fails, in the middle sweep too, so one sweep the detector misses does not
lose a period the calibration could use. With a starting extrinsic (``/tf_static``) and the
camera, the first detection is guided by where the image puts the board; the later ones by
the first LiDAR board (the nearest candidate to it is taken, so a wall piece of the board's
size cannot pass for a moved board). The planes are compared pairwise: the angle between
the normals and the distance of each board's centre from the other's plane; a period whose
board turned more than ``StillSettings.max_board_angle_deg`` or moved more than
``max_board_offset_m`` is skipped ("LiDAR board moved: 2.3 deg / 4.0 cm"), one whose board is
found in none of the sweeps is skipped ("board not found in the LiDAR: ...").
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

import numpy as np

from lidarcam.board import Board
from lidarcam.camera import CameraModel
from lidarcam.errors import DataError
from lidarcam.geometry import invert_transform, transform_points

from .features import LidarBoard

log = logging.getLogger(__name__)

GUIDE_MARGIN_M = 0.4  # around the guided board: as CalibrationSettings.guide_margin_m

__all__ = ["BoardCheck", "board_plane_change", "lidar_board_guide"]


def board_plane_change(a: LidarBoard, b: LidarBoard) -> tuple[float, float]:
    """(angle between the normals in degrees, largest distance in metres of one board's
    centre from the other's plane) of two detections of a board."""
    cos = abs(float(np.dot(a.normal_lidar, b.normal_lidar)))
    angle = float(np.degrees(np.arccos(min(1.0, cos))))
    off_a = abs(float(np.dot(a.center_lidar - b.center_lidar, b.normal_lidar)))
    off_b = abs(float(np.dot(b.center_lidar - a.center_lidar, a.normal_lidar)))
    return angle, max(off_a, off_b)


def lidar_board_guide(
    corners_px: np.ndarray | None,
    camera: CameraModel | None,
    board: Board,
    T_cam_lidar: np.ndarray | None,
) -> np.ndarray | None:
    """The board centre in the LiDAR frame where the image corners (PnP) and a starting
    extrinsic put it, or None (no extrinsic, no camera, no corners, PnP failed)."""
    if corners_px is None or camera is None or T_cam_lidar is None:
        return None
    from .image_board import board_pose_from_corners

    try:
        T_cam_board, _ = board_pose_from_corners(corners_px, camera, board)
    except DataError as exc:
        log.debug("board guide: PnP failed (%s)", exc)
        return None
    centre_cam = transform_points(T_cam_board, board.board_center[None])
    return transform_points(invert_transform(T_cam_lidar), centre_cam)[0]


@dataclass
class BoardCheck:
    """The LiDAR board check of one still period.

    ``sweeps``: ``{message index: role}`` of the sweeps to look at (``first``, ``middle``,
    ``last``); :meth:`add` each one's cloud as it is decoded, then :meth:`decide`:
    ``result`` is (the reason to skip the period or None, the numbers for the report).
    """

    sweeps: dict[int, str]
    board: Board
    settings: object  # LidarBoardSettings
    T_cam_lidar: np.ndarray | None = None
    guide_centre_lidar: np.ndarray | None = None
    found: dict[str, LidarBoard] = field(default_factory=dict)
    failed: dict[str, str] = field(default_factory=dict)
    middle_cloud: object | None = None
    seen: int = 0
    result: tuple[str | None, dict] | None = None

    @classmethod
    def for_sweeps(cls, message_indices, **kw) -> BoardCheck:
        """Roles for the sweeps inside the period (sorted by stamp)."""
        idx = list(message_indices)
        roles = {idx[0]: "first"}
        if len(idx) > 2:
            roles[idx[len(idx) // 2]] = "middle"
        if len(idx) > 1:
            roles[idx[-1]] = "last"
        return cls(roles, **kw)

    def _detect(self, cloud, role: str) -> None:
        from .extraction import detect_lidar_near
        from .lidar_board import detect_lidar_board

        ref = self.found.get("first") or next(iter(self.found.values()), None)
        try:
            if ref is None and self.guide_centre_lidar is not None:
                found = detect_lidar_near(
                    cloud,
                    self.board,
                    self.settings,
                    self.guide_centre_lidar,
                    invert_transform(self.T_cam_lidar),
                    GUIDE_MARGIN_M,
                    "",  # the cloud names itself, as in the unguided detection
                )
            else:
                found = detect_lidar_board(cloud, self.board, self.settings, board_hint_lidar=ref)
            self.found[role] = found
        except DataError as exc:  # CaptureRejected is one
            self.failed[role] = getattr(exc, "reason", str(exc))

    def add(self, message_index: int, cloud) -> bool:
        """Look at one sweep of the period; True once the verdict can be given."""
        role = self.sweeps.get(message_index)
        if role is None:
            return False
        self.seen += 1
        if role == "middle":
            self.middle_cloud = cloud  # looked at only when the first or the last fails
        else:
            self._detect(cloud, role)
        return self.seen == len(self.sweeps)

    def decide(self, max_angle_deg: float, max_offset_m: float) -> tuple[str | None, dict]:
        """Set and return ``result``."""
        self.result = self._verdict(max_angle_deg, max_offset_m)
        return self.result

    def _verdict(self, max_angle_deg: float, max_offset_m: float) -> tuple[str | None, dict]:
        if self.middle_cloud is not None and self.failed:
            self._detect(self.middle_cloud, "middle")
        self.middle_cloud = None
        info: dict = {"lidar_board_sweeps": len(self.found)}
        if not self.found:
            why = "; ".join(f"{r} sweep: {w}" for r, w in self.failed.items())
            return f"board not found in the LiDAR ({why})", info
        boards = list(self.found.values())
        worst = (0.0, 0.0)
        for i in range(len(boards)):
            for j in range(i + 1, len(boards)):
                a, o = board_plane_change(boards[i], boards[j])
                worst = (max(worst[0], a), max(worst[1], o))
        info.update(lidar_board_angle_deg=worst[0], lidar_board_offset_m=worst[1])
        if worst[0] > max_angle_deg or worst[1] > max_offset_m:
            return (
                f"LiDAR board moved: {worst[0]:.1f}° / {worst[1] * 100:.1f} cm between the "
                f"sweeps of the period (max_board_angle_deg {max_angle_deg:g}, "
                f"max_board_offset_m {max_offset_m:g})",
                info,
            )
        return None, info
