"""LiDAR odometry between consecutive sweeps (open3d registration), for de-skewing when a
recording has no IMU or odometry stream.

:func:`register_sweeps` aligns one sweep to another with open3d's point-to-plane ICP (or
generalized ICP), coarse to fine over shrinking correspondence distances, from an initial
guess. :func:`lidar_odometry` chains it over a sequence: the initial guess of each pair is
the constant-velocity prediction of the previous pair, and each pair is de-skewed with the
current velocity estimate and registered again (``deskew_iterations``), so the skew of a
fast-moving sweep does not bias the motion it is used to remove. :func:`register_pair` is
one such step, for streaming (keep the previous sweep and the last velocity).

Conventions: ``T_prev_cur`` maps points of sweep k (its LiDAR frame at its reference time)
into sweep k-1's; velocities are LiDAR-frame twists (m/s, rad/s).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from lidarcam.datasets.recordings.deskew import deskew_sweep
from lidarcam.datasets.recordings.motion import ConstantVelocity, PoseTrajectory, se3_exp, se3_log
from lidarcam.errors import ConfigError, DataError
from lidarcam.geometry import as_points, check_transform

__all__ = [
    "OdometryResult",
    "OdometrySettings",
    "Registration",
    "lidar_odometry",
    "register_pair",
    "register_sweeps",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class OdometrySettings:
    """LiDAR odometry settings (defaults in one place).

    Attributes:
        method: ``point_to_plane`` (open3d ``registration_icp`` with
            ``TransformationEstimationPointToPlane``) or ``gicp``
            (``registration_generalized_icp``).
        voxel_m: voxel size of the down-sampling before registration (metres).
        max_correspondence_m: correspondence distances of the coarse-to-fine stages (m).
        normal_radius_m, normal_max_nn: neighbourhood of the normal / covariance estimate.
        max_iterations: ICP iterations per stage.
        min_range_m, max_range_m: points closer (the plate itself) or farther are ignored.
        deskew_iterations: register, de-skew both sweeps with the new velocity, register
            again: this many rounds (0 = register the raw sweeps once).
        min_fitness: a registration matching fewer of the source points than this raises.
    """

    method: str = "point_to_plane"
    voxel_m: float = 0.25
    max_correspondence_m: tuple[float, ...] = (2.0, 1.0, 0.5, 0.25)
    normal_radius_m: float = 1.0
    normal_max_nn: int = 30
    max_iterations: int = 60
    min_range_m: float = 1.0
    max_range_m: float = 100.0
    deskew_iterations: int = 2
    min_fitness: float = 0.2

    def __post_init__(self):
        if self.method not in ("point_to_plane", "gicp"):
            raise ConfigError(
                f"odometry method must be 'point_to_plane' or 'gicp', got {self.method!r}"
            )
        if self.voxel_m < 0 or not self.max_correspondence_m:
            raise ConfigError("odometry voxel_m must be >= 0 and max_correspondence_m non-empty")
        if min(self.max_correspondence_m) <= 0:
            raise ConfigError(
                f"odometry max_correspondence_m must be > 0, got {self.max_correspondence_m}"
            )
        if self.deskew_iterations < 0 or self.max_iterations < 1:
            raise ConfigError("odometry deskew_iterations must be >= 0, max_iterations >= 1")


@dataclass
class Registration:
    """One open3d registration: ``T_target_source`` maps source points into the target."""

    T_target_source: np.ndarray
    fitness: float
    inlier_rmse_m: float
    n_source: int
    n_target: int

    def to_dict(self) -> dict:
        return {
            "T_target_source": self.T_target_source,
            "fitness": round(self.fitness, 4),
            "inlier_rmse_m": round(self.inlier_rmse_m, 5),
            "n_source": self.n_source,
            "n_target": self.n_target,
        }


def _o3d_cloud(points: np.ndarray, settings: OdometrySettings):
    import open3d as o3d

    r = np.linalg.norm(points, axis=1)
    keep = (r >= settings.min_range_m) & (r <= settings.max_range_m)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points[keep].astype(np.float64)))
    if settings.voxel_m > 0:
        cloud = cloud.voxel_down_sample(settings.voxel_m)
    cloud.estimate_normals(
        o3d.geometry.KDTreeSearchParamHybrid(
            radius=settings.normal_radius_m, max_nn=settings.normal_max_nn
        )
    )
    return cloud


def register_sweeps(
    source_points: np.ndarray,
    target_points: np.ndarray,
    init_T_target_source: np.ndarray | None = None,
    settings: OdometrySettings = OdometrySettings(),
) -> Registration:
    """Align ``source_points`` (N, 3) to ``target_points`` (M, 3) (metres, each in its own
    sensor frame) with open3d, from ``init_T_target_source`` (default identity).

    Raises:
        DataError: too few points, or the registration matched fewer than
            ``settings.min_fitness`` of the source points.
    """
    import open3d as o3d

    reg = o3d.pipelines.registration
    src = as_points(source_points, "source_points")[:, :3].astype(np.float64)
    tgt = as_points(target_points, "target_points")[:, :3].astype(np.float64)
    T = np.eye(4) if init_T_target_source is None else np.array(init_T_target_source, float)
    check_transform(T, "init_T_target_source", tol=1e-5)
    source, target = _o3d_cloud(src, settings), _o3d_cloud(tgt, settings)
    if len(source.points) < 20 or len(target.points) < 20:
        raise DataError(
            f"registration needs >= 20 points per sweep after down-sampling, got "
            f"{len(source.points)} (source) and {len(target.points)} (target)"
        )
    criteria = reg.ICPConvergenceCriteria(1e-7, 1e-7, settings.max_iterations)
    result = None
    for distance in settings.max_correspondence_m:
        if settings.method == "gicp":
            result = reg.registration_generalized_icp(
                source,
                target,
                distance,
                T,
                reg.TransformationEstimationForGeneralizedICP(),
                criteria,
            )
        else:
            result = reg.registration_icp(
                source,
                target,
                distance,
                T,
                reg.TransformationEstimationPointToPlane(reg.TukeyLoss(k=distance)),
                criteria,
            )
        T = np.array(result.transformation, dtype=np.float64)
    out = Registration(
        T, float(result.fitness), float(result.inlier_rmse), len(source.points), len(target.points)
    )
    if out.fitness < settings.min_fitness:
        raise DataError(
            f"registration failed: only {out.fitness:.0%} of the source points matched within "
            f"{settings.max_correspondence_m[-1]} m (min_fitness {settings.min_fitness})"
        )
    return out


def register_pair(
    prev_points: np.ndarray,
    prev_times_s: np.ndarray | None,
    points: np.ndarray,
    times_s: np.ndarray | None,
    dt_s: float,
    initial_velocity: ConstantVelocity | None = None,
    settings: OdometrySettings = OdometrySettings(),
) -> tuple[Registration, ConstantVelocity]:
    """One odometry step (streaming use: keep the previous sweep and the last velocity).

    Args:
        prev_points, points: (N, 3) raw sweeps k-1 and k (metres, LiDAR frame at each firing).
        prev_times_s, times_s: their firing times relative to each sweep's reference time
            (seconds; e.g. the time field minus the reference), or None (no de-skewing).
        dt_s: time between the two reference times (> 0).
        initial_velocity: the constant-velocity prior (the previous step's result; default
            at rest): the initial guess and the first de-skew.
        settings: registration settings (``deskew_iterations`` rounds when times are given).
    Returns:
        the final registration (``T_target_source`` = ``T_prev_cur`` between the reference
        times) and the estimated :class:`ConstantVelocity` (twist only, LiDAR frame).
    """
    if not np.isfinite(dt_s) or dt_s <= 0:
        raise DataError(f"dt_s: the time between two sweeps must be > 0 s, got {dt_s}")
    twist = np.zeros(6) if initial_velocity is None else initial_velocity.twist
    with_times = prev_times_s is not None and times_s is not None
    rounds = settings.deskew_iterations + 1 if with_times else 1
    for _ in range(rounds):
        if with_times:
            model = ConstantVelocity(tuple(twist[:3]), tuple(twist[3:]))
            target = deskew_sweep(prev_points, prev_times_s, model, 0.0)
            source = deskew_sweep(points, times_s, model, 0.0)
        else:
            target, source = prev_points, points
        reg = register_sweeps(source, target, se3_exp(twist * dt_s), settings)
        twist = se3_log(reg.T_target_source) / dt_s
    return reg, ConstantVelocity(tuple(twist[:3]), tuple(twist[3:]))


@dataclass
class OdometryResult:
    """LiDAR odometry over K sweeps.

    Attributes:
        trajectory: ``T_world_lidar`` at the sweeps' reference times (world = sweep 0).
        T_prev_cur: K-1 relative poses (sweep k in sweep k-1's frame).
        velocities: K constant velocities, ``velocities[k]`` anchored at sweep k's pose and
            reference time (sweep 0 takes the first pair's velocity): the motion model to
            de-skew sweep k with.
        registrations: the final registration of each pair.
    """

    trajectory: PoseTrajectory
    T_prev_cur: list[np.ndarray]
    velocities: list[ConstantVelocity]
    registrations: list[Registration] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {
            "times_s": [float(t) for t in self.trajectory.times_s],
            "T_world_lidar": [T for T in self.trajectory.T_world_body],
            "linear_mps": [list(v.linear_mps) for v in self.velocities],
            "angular_radps": [list(v.angular_radps) for v in self.velocities],
            "registrations": [r.to_dict() for r in self.registrations],
        }


def lidar_odometry(
    sweeps: Sequence[np.ndarray],
    point_times: Sequence[np.ndarray] | None = None,
    ref_times_s: Sequence[float] | None = None,
    settings: OdometrySettings = OdometrySettings(),
    initial_velocity: ConstantVelocity | None = None,
) -> OdometryResult:
    """Ego motion of the LiDAR over consecutive sweeps.

    Args:
        sweeps: K >= 2 arrays (N_k, 3), metres, each point in the LiDAR frame at its firing
            time (raw sweeps).
        point_times: K arrays (N_k,) of firing times (seconds); None = no de-skewing
            (each sweep treated as taken at one instant).
        ref_times_s: K reference times (the time each sweep's pose is estimated at); default
            the midpoint of each sweep's first and last firing (needs ``point_times``).
        settings: registration settings.
        initial_velocity: the first pair's initial guess (default: at rest).
    Returns:
        :class:`OdometryResult`.
    """
    K = len(sweeps)
    if K < 2:
        raise DataError(f"lidar odometry needs >= 2 sweeps, got {K}")
    pts = [as_points(s, f"sweeps[{k}]")[:, :3].astype(np.float64) for k, s in enumerate(sweeps)]
    times = None
    if point_times is not None:
        if len(point_times) != K:
            raise DataError(
                f"point_times: expected {K} arrays (one per sweep), got {len(point_times)}"
            )
        times = [np.asarray(t, float).reshape(-1) for t in point_times]
        for k, (p, t) in enumerate(zip(pts, times)):
            if t.shape[0] != p.shape[0]:
                raise DataError(f"point_times[{k}]: {t.shape[0]} times for {p.shape[0]} points")
    if ref_times_s is None:
        if times is None:
            raise DataError("lidar odometry: give ref_times_s, or point_times to derive them")
        ref = np.array([(t.min() + t.max()) / 2.0 for t in times])
    else:
        ref = np.asarray(ref_times_s, float).reshape(-1)
        if ref.shape != (K,):
            raise DataError(f"ref_times_s: expected {K} times, got shape {ref.shape}")
    if not (np.diff(ref) > 0).all():
        raise DataError(f"ref_times_s: sweep times must increase, got {ref.tolist()}")
    twist = np.zeros(6) if initial_velocity is None else initial_velocity.twist
    T_world = [np.eye(4)]
    rel, regs, twists = [], [], []
    for k in range(1, K):
        r, velocity = register_pair(
            pts[k - 1],
            None if times is None else times[k - 1] - ref[k - 1],
            pts[k],
            None if times is None else times[k] - ref[k],
            ref[k] - ref[k - 1],
            ConstantVelocity(tuple(twist[:3]), tuple(twist[3:])),
            settings,
        )
        twist = velocity.twist
        log.debug("odometry %d: fitness %.3f rmse %.4f m", k, r.fitness, r.inlier_rmse_m)
        rel.append(r.T_target_source)
        regs.append(r)
        twists.append(twist.copy())
        T_world.append(T_world[-1] @ r.T_target_source)
    twists = [twists[0], *twists]
    velocities = [
        ConstantVelocity(tuple(v[:3]), tuple(v[3:]), float(t), Tw)
        for v, t, Tw in zip(twists, ref, T_world)
    ]
    return OdometryResult(PoseTrajectory(ref, np.stack(T_world)), rel, velocities, regs)
