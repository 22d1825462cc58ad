"""The settings of LiDAR-to-box fusion, with their defaults (one place)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lidarcam.fusion.ground import GroundSettings


@dataclass(frozen=True)
class FusionSettings:
    """Settings of point-to-box association and distance estimation.

    Attributes:
        method: ``"cluster"`` (ground rejection, clustering, the cluster that best explains
            each box; :mod:`lidarcam.fusion.associate`) or ``"shrink"`` (the Udacity baseline: all
            non-ground points in the box shrunk by ``shrink``, no clustering).
        shrink: shrink factor of the box (0.1 = 10 % off each side) for ``"shrink"``; with
            ``"cluster"`` it is applied to the box before selection when > 0.
        margin: the frustum searched for each box is the box enlarged by this fraction per side.
        voxel_m: clustering voxel at 10 m range; it grows linearly with range (beam spacing),
            clipped to [voxel_min_m, voxel_max_m].
        min_points: fewer points than this: the estimate is flagged unreliable.
        near_quantile: quantile of point ranges used as the nearest-surface distance.
        depth_sigma: log-depth tolerance of the box-height depth cue.
        max_overlap: a box covered more than this by nearer boxes is flagged unreliable.
        max_sigma_m: an estimate whose distance 1-sigma exceeds this is flagged unreliable
            (:mod:`lidarcam.fusion.uncertainty`).
        remove_ground: run the ground rejection.
        ground: ground-plane fit settings (LiDAR frame).
    """

    method: str = "cluster"
    shrink: float = 0.0
    margin: float = 0.15
    voxel_m: float = 0.22
    voxel_min_m: float = 0.2
    voxel_max_m: float = 0.8
    min_points: int = 5
    near_quantile: float = 0.02
    depth_sigma: float = 0.5
    max_overlap: float = 0.5
    max_sigma_m: float = 0.25
    remove_ground: bool = True
    ground: GroundSettings = field(default_factory=GroundSettings)
