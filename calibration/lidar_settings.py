"""Settings of the LiDAR-side board detection
(:func:`~lidarcam.calibration.lidar_board.detect_lidar_board`): defaults tuned on VLP-16
sweeps, validation, and the mapping form written next to every output."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from lidarcam.errors import ConfigError


@dataclass(frozen=True)
class LidarBoardSettings:
    """Settings of :func:`detect_lidar_board` (defaults tuned on VLP-16 sweeps).

    Attributes:
        region_lidar: optional ((xmin, ymin, zmin), (xmax, ymax, zmax)) box in the LiDAR
            frame (metres); only points inside are considered.
        min_range_m, max_range_m: range window (metres from the sensor origin).
        remove_ground: remove the ground plane before clustering.
        up_lidar: the "up" direction in the LiDAR frame (ground normal, plane vertical).
        ground_cell_m: x-y cell size for the ground candidates (lowest points per cell).
        ground_max_tilt_deg: largest angle between the ground normal and ``up_lidar``.
        ground_threshold_m: points this close to the ground plane (or below it) are ground.
        ground_min_depth_m: the ground must lie at least this far below the sensor.
        ground_min_spread_m: the ground inliers' smaller horizontal standard deviation must
            reach this (an area, not one level scan line).
        cluster_azimuth_tolerance_deg, cluster_elevation_tolerance_deg,
        cluster_range_tolerance_m: link distances of the clustering; the elevation one must
            exceed the ring spacing (2 deg on a VLP-16).
        min_cluster_points: smaller clusters and plane pieces are ignored.
        max_cluster_extent_m: clusters with a larger bounding-box diagonal are ignored
            (walls, floors); the board plus a person holding it stays below.
        plane_threshold_m: RANSAC inlier distance for the board plane.
        ransac_iterations: hypotheses per RANSAC fit.
        max_planes_per_cluster: planes extracted per cluster by sequential RANSAC.
        size_tolerance_m: allowed excess of the measured extent over the board size, and
            allowed deficit on top of the ring-sampling allowance (two ring spacings).
        max_edge_rms_m: largest RMS distance of the edge points to the fitted rectangle.
        min_rings: fewest rings crossing the board.
        min_points: fewest points on the board.
        ring_gap_deg: elevation gap that separates rings when the cloud has no ``ring``
            field.
        edge_compensation: end points are moved outward by this fraction of the local
            azimuth step (0.5 = the mean offset of the true edge, see ring_edge_points).
        beam_divergence_rad: full horizontal beam divergence (radians). A real beam has a
            footprint: it still returns from the board when only part of its spot hits it,
            so the last return lies up to half a footprint *outside* the edge; end points are
            moved inward by half the footprint (divergence x in-plane length per radian of
            azimuth / 2). 0 = ideal thin rays (as the simulator draws them); a VLP-16's
            datasheet gives 3.0 mrad, about its 10 Hz azimuth step (3.5 mrad), so the two
            corrections nearly cancel there.
        rectangle_loss_scale_m: soft-L1 scale of the rectangle fit residuals.
        inside_margin_m: how far outside the fitted rectangle a point may lie when points
            are re-selected for the final fit.
        max_refined_candidates: how many candidates that pass the screening fit (grid
            angles only) get the full rectangle fit.
        max_trim_diameter_m: a planar piece too large for the board but at most this
            across (a board on its stand, or held) is cut to its densest w x h window.
        hint_max_angle_deg: with ``T_lidar_cam_hint``, candidates further than this from
            the camera's optical axis are ignored.
        seed: RANSAC seed (results are deterministic).
    """

    region_lidar: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    min_range_m: float = 0.5
    max_range_m: float = 15.0
    remove_ground: bool = True
    up_lidar: tuple[float, float, float] = (0.0, 0.0, 1.0)
    ground_cell_m: float = 0.5
    ground_max_tilt_deg: float = 10.0
    ground_threshold_m: float = 0.08
    ground_min_depth_m: float = 0.3
    ground_min_spread_m: float = 0.3
    cluster_azimuth_tolerance_deg: float = 1.0
    cluster_elevation_tolerance_deg: float = 2.5
    cluster_range_tolerance_m: float = 0.15
    min_cluster_points: int = 15
    max_cluster_extent_m: float = 6.0
    plane_threshold_m: float = 0.05
    ransac_iterations: int = 100
    max_planes_per_cluster: int = 3
    size_tolerance_m: float = 0.08
    max_edge_rms_m: float = 0.05
    min_rings: int = 3
    min_points: int = 30
    ring_gap_deg: float = 0.3
    edge_compensation: float = 0.5
    beam_divergence_rad: float = 0.0
    rectangle_loss_scale_m: float = 0.01
    inside_margin_m: float = 0.04
    max_refined_candidates: int = 6
    max_trim_diameter_m: float = 3.0
    hint_max_angle_deg: float = 80.0
    seed: int = 0

    def __post_init__(self):
        if not 0 <= self.min_range_m < self.max_range_m:
            raise ConfigError(
                f"lidar board: need 0 <= min_range_m < max_range_m, got "
                f"{self.min_range_m}, {self.max_range_m}"
            )
        positive = (
            "ground_cell_m",
            "ground_threshold_m",
            "cluster_azimuth_tolerance_deg",
            "cluster_elevation_tolerance_deg",
            "cluster_range_tolerance_m",
            "max_cluster_extent_m",
            "plane_threshold_m",
            "size_tolerance_m",
            "max_edge_rms_m",
            "ring_gap_deg",
            "rectangle_loss_scale_m",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(f"lidar board: {name} must be > 0, got {getattr(self, name)}")
        for name in (
            "min_rings",
            "min_points",
            "min_cluster_points",
            "ransac_iterations",
            "max_refined_candidates",
        ):
            if getattr(self, name) < 1:
                raise ConfigError(f"lidar board: {name} must be >= 1, got {getattr(self, name)}")
        if self.max_planes_per_cluster < 1:
            raise ConfigError("lidar board: max_planes_per_cluster must be >= 1")
        if not 0 <= self.edge_compensation <= 1:
            raise ConfigError(
                f"lidar board: edge_compensation must be in [0, 1], got {self.edge_compensation}"
            )
        if not 0 <= self.beam_divergence_rad < 0.05:
            raise ConfigError(
                "lidar board: beam_divergence_rad must be in [0, 0.05) rad, got "
                f"{self.beam_divergence_rad}"
            )
        if np.linalg.norm(self.up_lidar) < 1e-9:
            raise ConfigError("lidar board: up_lidar must be a non-zero vector")
        if self.region_lidar is not None:
            lo, hi = np.asarray(self.region_lidar, dtype=np.float64)
            if lo.shape != (3,) or not np.all(lo < hi):
                raise ConfigError(
                    f"lidar board: region_lidar must be ((xmin, ymin, zmin), (xmax, ymax, "
                    f"zmax)) with min < max, got {self.region_lidar}"
                )

    @classmethod
    def from_dict(cls, data: dict) -> LidarBoardSettings:
        """Settings from a mapping (e.g. a YAML section); unknown keys raise ConfigError."""
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"lidar board: unknown settings {unknown}")
        values = dict(data)
        if values.get("region_lidar") is not None:
            lo, hi = values["region_lidar"]
            values["region_lidar"] = (tuple(map(float, lo)), tuple(map(float, hi)))
        if "up_lidar" in values:
            values["up_lidar"] = tuple(map(float, values["up_lidar"]))
        return cls(**values)

    def to_dict(self) -> dict:
        """The settings as a plain mapping (the inverse of :meth:`from_dict`)."""
        return asdict(self)
