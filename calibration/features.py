"""What each sensor measures of the board in one capture: the interface between the image
side (``image_board``), the LiDAR side (``lidar_board``) and the solver (``extrinsic``):
:class:`ImageBoard`, :class:`LidarBoard`, both of one capture in :class:`CaptureFeatures`,
and :class:`CaptureRejected` for a capture that shows no usable board.

Normals point from the board towards the sensor that saw it (the camera, resp. the LiDAR).
Outer corners follow :meth:`Board.outer_corner_points` order for the camera; for the LiDAR
their order is only geometric (the solver matches them), see ``LidarBoard.corners_lidar``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lidarcam.errors import DataError


@dataclass
class ImageBoard:
    """The board as the camera sees it (camera frame, metres).

    Attributes:
        corners_px: (nx*ny, 2) float64 sub-pixel inner corners, in board order (``corners_px[k]``
            is the image of ``Board.inner_corner_points()[k]`` in the canonical board frame).
        T_cam_board: (4, 4) board frame -> camera frame (from PnP).
        normal_cam: (3,) unit normal of the board plane, pointing towards the camera.
        center_cam: (3,) centre of the backing board.
        corners_cam: (4, 3) the 4 outer corners of the backing board.
        reprojection_rms_px: RMS PnP residual of the inner corners.
        sharpness: a blur measure (variance of the Laplacian inside the board), for reports.
    """

    corners_px: np.ndarray
    T_cam_board: np.ndarray
    normal_cam: np.ndarray
    center_cam: np.ndarray
    corners_cam: np.ndarray
    reprojection_rms_px: float
    sharpness: float = float("nan")

    @property
    def plane_offset_m(self) -> float:
        """d in n . p = d for the board plane (n = normal_cam), camera frame."""
        return float(self.normal_cam @ self.center_cam)


@dataclass
class LidarBoard:
    """The board as the LiDAR sees it (LiDAR frame, metres).

    Attributes:
        points: (K, 3) float64 the points found on the board.
        normal_lidar: (3,) unit plane normal, pointing towards the LiDAR origin.
        center_lidar: (3,) centre of the fitted board rectangle.
        corners_lidar: (4, 3) corners of the fitted rectangle, counter-clockwise seen from
            the sensor; which physical corner comes first is not known.
        edge_points: (E, 3) scan-line end points on the board's left/right edges.
        n_rings: number of scan lines (rings) that cross the board.
        fit_rms_m: RMS point-to-plane distance of ``points``.
        size_m: (width, height) of the fitted rectangle (metres), for the board-size check.
        indices: (K,) indices of ``points`` into the cloud.
        corners_determined: (4,) bool per corner of ``corners_lidar``: both edges meeting
            there are crossed by rings (their end points lie on them). A corner of an edge no
            ring reached (the top and bottom corners of an upright board whose rings run
            parallel to its top and bottom edges) is placed by the board's known size only;
            the solvers leave it out.
        free_directions_lidar: (k, 3) unit in-plane directions (k = 0, 1 or 2) along which
            the data do not place the board at all (neither of the two edges across it is
            crossed by rings: the vertical of an upright board); the consistency check
            ignores a capture's error along them.
        free_sigma_m: std (m) of the board centre along ``free_directions_lidar``: there it
            is the middle of the outermost rings, off by up to a ring spacing s (std
            s / sqrt(24) when the edges fall anywhere between rings); the solvers weight the
            corners' components along those directions by it.
    """

    points: np.ndarray
    normal_lidar: np.ndarray
    center_lidar: np.ndarray
    corners_lidar: np.ndarray
    edge_points: np.ndarray
    n_rings: int
    fit_rms_m: float
    size_m: tuple[float, float] = (float("nan"), float("nan"))
    indices: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    corners_determined: np.ndarray = field(default_factory=lambda: np.ones(4, bool))
    free_directions_lidar: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    free_sigma_m: float = float("nan")

    @property
    def plane_offset_m(self) -> float:
        return float(self.normal_lidar @ self.center_lidar)

    @property
    def extent_determined(self) -> bool:
        """True when the rings place the board along both of its in-plane axes (False for
        an upright board crossed only by level rings: its vertical position is not known)."""
        return np.asarray(self.free_directions_lidar).reshape(-1, 3).shape[0] == 0


@dataclass
class CaptureFeatures:
    """One capture's features from both sensors, with its id for reports."""

    id: str
    image: ImageBoard
    lidar: LidarBoard


class CaptureRejected(DataError):
    """One capture cannot be used; ``reason`` is the short text the report shows.

    Raised by the image and LiDAR board detectors; the pipeline catches it per capture, so a
    bad capture is listed with its reason and never stops the batch. A :class:`DataError`
    (the capture's data do not show a usable board): code that handles both must catch this
    one first.
    """

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason
