"""A constant camera-LiDAR time offset estimated from the data (issue 13, section 2).

The offset is the camera's stamp minus its true exposure time, on the LiDAR's clock: the
``--camera-latency-s`` that makes the pairing and the de-skewing right. On a moving
sequence a wrong offset puts the LiDAR points where the scene was at another time, so the
projected depth edges miss the image's edges. Method:

1. every sweep: its depth discontinuities (:func:`depth_edges`: along each scan line, the
   points at least ``min_jump_m`` nearer than a neighbour: the outlines of foreground
   objects) and its ego motion (LiDAR odometry against the previous sweep, a constant
   velocity: :class:`~lidarcam.datasets.recordings.frame_deskew.OdometryDeskew`);
2. every image: the distance (pixels, capped at ``edge_cap_px``) to the nearest Canny edge
   (:func:`edge_distance_map`);
3. for each candidate offset (a grid over +-``search_s``, then a finer one around the best):
   each image is re-paired with the sweep nearest to ``stamp - offset``, whose edge points
   are de-skewed to that time (per-point times and the ego motion), projected, and scored by
   the weighted mean edge distance; the cost is the mean over the images;
4. the estimate is the minimum of the fine grid (a parabola through the three lowest
   neighbours); its sigma is the spread of the minimum over a bootstrap of the images.

The estimate needs motion (a still plate gives a flat cost: ``flat`` in the result) and a
usable extrinsic (the edges must roughly line up at the right offset).
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field

import numpy as np

from lidarcam.errors import ConfigError, DataError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TimeOffsetSettings:
    """Attributes:
    search_s, coarse_step_s: the first grid (offsets -search_s .. +search_s, seconds).
    fine_half_width_s, fine_step_s: the second grid, around the first's minimum.
    min_jump_m: a point at least this much nearer than a scan-line neighbour is a depth
        edge; min_range_m, max_range_m: the edge points used.
    max_gap_deg: neighbours further apart in azimuth are not compared (a gap, no return).
    edge_cap_px: image edge distances are capped here (a point far from any edge counts
        this much, so clutter and misses do not dominate).
    edge_percentile, canny_low_ratio, blur_px: the image edges: Canny's high threshold is
        this percentile of the (blurred, kernel ``blur_px``, 0 = none) image's gradient
        magnitude, its low one ``canny_low_ratio`` of that: the strongest ~10 % of the
        gradients, whatever the image's contrast.
    min_points: an image with fewer projected edge points at an offset is left out there.
    per_point_times: de-skew within each sweep from the per-point times (False: each sweep
        is taken at its stamp, e.g. sweeps a driver already compensated).
    max_frames: at most this many images (evenly spread) are used.
    bootstrap, seed: bootstrap resamples of the images for sigma.
    """

    search_s: float = 0.1
    coarse_step_s: float = 0.005
    fine_half_width_s: float = 0.01
    fine_step_s: float = 0.0005
    min_jump_m: float = 0.5
    min_range_m: float = 2.0
    max_range_m: float = 40.0
    max_gap_deg: float = 1.0
    edge_cap_px: float = 20.0
    edge_percentile: float = 90.0
    canny_low_ratio: float = 0.5
    blur_px: int = 5
    min_points: int = 10
    per_point_times: bool = True
    max_frames: int = 60
    bootstrap: int = 200
    seed: int = 0

    def __post_init__(self):
        steps = (self.search_s, self.coarse_step_s, self.fine_half_width_s, self.fine_step_s)
        if min(steps) <= 0 or self.coarse_step_s > self.search_s:
            raise ConfigError(
                "TimeOffsetSettings: search_s, coarse_step_s, fine_half_width_s, fine_step_s "
                f"must be > 0 and coarse_step_s <= search_s (got {steps})"
            )
        if self.min_jump_m <= 0 or self.edge_cap_px <= 0 or self.max_range_m <= self.min_range_m:
            raise ConfigError(
                "TimeOffsetSettings: min_jump_m and edge_cap_px must be > 0, "
                "max_range_m > min_range_m"
            )
        if self.max_frames < 1 or self.bootstrap < 0 or self.min_points < 1:
            raise ConfigError(
                "TimeOffsetSettings: max_frames >= 1, bootstrap >= 0, min_points >= 1"
            )


@dataclass
class SweepEdges:
    """One sweep's depth edges: ``xyz`` (E, 3) LiDAR frame at firing, ``times_s`` (E,)
    relative to ``stamp_s``, ``weights`` (E,), the ego motion (a callable of times relative
    to the stamp, e.g. ConstantVelocity) or None."""

    stamp_s: float
    xyz: np.ndarray
    times_s: np.ndarray
    weights: np.ndarray
    motion: object | None

    @classmethod
    def of_sweep(cls, stamp_s, xyz, ring, times_s, motion, settings) -> SweepEdges:
        """The depth edges (:func:`depth_edges`) of a whole sweep: (N, 3) ``xyz``, its (N,)
        ``ring`` ids (or None) and per-point ``times_s`` (or None: all at the stamp)."""
        idx, weights = depth_edges(xyz, ring, settings)
        rel = np.zeros(len(idx)) if times_s is None else np.asarray(times_s, np.float64)[idx]
        return cls(stamp_s, xyz[idx], rel, weights, motion)


@dataclass
class OffsetFrame:
    """One image: its stamp (seconds, after the configured latency) and edge distances."""

    stamp_s: float
    distance_px: np.ndarray


@dataclass
class TimeOffsetEstimate:
    """``offset_s``: camera stamp - exposure (add it to ``--camera-latency-s``);
    ``sigma_s`` (bootstrap over the images); the fine grid's ``offsets_s`` and ``cost_px``;
    ``coarse`` ({offsets_s, cost_px}); ``flat``: the cost barely changes (no motion?)."""

    offset_s: float
    sigma_s: float
    frames: int
    offsets_s: np.ndarray
    cost_px: np.ndarray
    coarse: dict = field(default_factory=dict)
    bootstrap_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    flat: bool = False
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {
            "offset_s": self.offset_s,
            "sigma_s": self.sigma_s,
            "frames": self.frames,
            "flat": self.flat,
            "fine": {"offsets_s": self.offsets_s.tolist(), "cost_px": self.cost_px.tolist()},
            "coarse": {k: np.asarray(v).tolist() for k, v in self.coarse.items()},
            "bootstrap_s": {
                "n": int(self.bootstrap_s.size),
                "p05": float(np.percentile(self.bootstrap_s, 5)) if self.bootstrap_s.size else None,
                "p95": float(np.percentile(self.bootstrap_s, 95))
                if self.bootstrap_s.size
                else None,
            },
            "notes": list(self.notes),
        }


def depth_edges(
    xyz: np.ndarray, ring: np.ndarray | None, settings: TimeOffsetSettings = TimeOffsetSettings()
) -> tuple[np.ndarray, np.ndarray]:
    """(indices, weights) of a sweep's depth-edge points: along each scan line (the ``ring``
    field sorted by azimuth; without it the point order, a new line where the azimuth
    wraps, as in KITTI files), points nearer than a neighbour by more than ``min_jump_m``;
    weight sqrt(min(jump, 5 m))."""
    xyz = np.asarray(xyz, dtype=np.float64)
    n = len(xyz)
    if n < 3:
        return np.zeros(0, np.int64), np.zeros(0)
    r = np.linalg.norm(xyz[:, :3], axis=1)
    az = np.arctan2(xyz[:, 1], xyz[:, 0])
    if ring is not None:
        order = np.lexsort((az, np.asarray(ring)))
        line = np.asarray(ring)[order]
    else:
        order = np.arange(n)
        line = np.concatenate([[0], np.cumsum(np.abs(np.diff(az)) > np.pi)])
    r_o, az_o = r[order], az[order]
    gap = np.radians(settings.max_gap_deg)
    d_az = np.abs(np.diff(az_o))
    d_az = np.minimum(d_az, 2 * np.pi - d_az)
    same = (line[1:] == line[:-1]) & (d_az < gap)  # (n-1,) neighbours i, i+1 comparable
    jump = np.full(n, -np.inf)
    step = r_o[1:] - r_o[:-1]  # > 0: point i nearer than i+1
    jump[:-1] = np.where(same, step, -np.inf)
    jump[1:] = np.maximum(jump[1:], np.where(same, -step, -np.inf))
    keep = (
        (jump > settings.min_jump_m) & (r_o >= settings.min_range_m) & (r_o <= settings.max_range_m)
    )
    idx = order[keep]
    return idx, np.sqrt(np.minimum(jump[keep], 5.0))


def edge_distance_map(image: np.ndarray, settings: TimeOffsetSettings = TimeOffsetSettings()):
    """(H, W) float32 distance (px) from every pixel to the nearest Canny edge, capped at
    ``edge_cap_px``."""
    import cv2

    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    gray = np.asarray(gray)
    if gray.dtype != np.uint8:
        gray = cv2.normalize(gray, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    if settings.blur_px > 1:
        k = settings.blur_px | 1
        gray = cv2.GaussianBlur(gray, (k, k), 0)
    gx = cv2.Sobel(gray, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(gray, cv2.CV_32F, 0, 1, ksize=3)
    high = max(float(np.percentile(np.abs(gx) + np.abs(gy), settings.edge_percentile)), 1.0)
    edges = cv2.Canny(gray, settings.canny_low_ratio * high, high)
    if not edges.any():
        return np.full(gray.shape, settings.edge_cap_px, np.float32)
    dist = cv2.distanceTransform((edges == 0).astype(np.uint8), cv2.DIST_L2, 3)
    return np.minimum(dist, settings.edge_cap_px).astype(np.float32)


def frame_cost(points_lidar, weights, camera, T_cam_lidar, distance_px, min_points: int):
    """(sum of weight x edge distance (px), sum of weights) of the points projected into the
    image; (0, 0) below ``min_points``."""
    from lidarcam.geometry import transform_points

    pc = transform_points(T_cam_lidar, points_lidar)
    front = pc[:, 2] > 0.5
    if front.sum() < min_points:
        return 0.0, 0.0
    uv, ok = camera.project(pc[front])
    h, w = distance_px.shape
    ok = ok & np.isfinite(uv).all(axis=1)
    uv = np.where(ok[:, None], uv, -1.0)
    u = np.round(uv[:, 0]).astype(np.int64)
    v = np.round(uv[:, 1]).astype(np.int64)
    inside = ok & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    if inside.sum() < min_points:
        return 0.0, 0.0
    wt = weights[front][inside]
    return float(np.sum(wt * distance_px[v[inside], u[inside]])), float(np.sum(wt))


def _costs(frames, sweeps, offsets, camera, T_cam_lidar, settings) -> np.ndarray:
    """(F, len(offsets), 2) weighted distance sums and weight sums of each image at each
    offset."""
    from .deskew import deskew_sweep

    usable = [s for s in sweeps if s.motion is not None and len(s.xyz)]
    if not usable:
        raise DataError("time offset: no sweep with ego motion and depth edges")
    t_swp = np.array([s.stamp_s for s in usable])
    out = np.zeros((len(frames), len(offsets), 2))
    for i, f in enumerate(frames):
        for k, off in enumerate(offsets):
            t_exp = f.stamp_s - off
            s = usable[int(np.argmin(np.abs(t_swp - t_exp)))]
            times = s.times_s if settings.per_point_times else np.zeros(len(s.xyz))
            pts = deskew_sweep(s.xyz, times, s.motion, t_exp - s.stamp_s)
            out[i, k] = frame_cost(
                pts, s.weights, camera, T_cam_lidar, f.distance_px, settings.min_points
            )
    return out


def _minimum(offsets: np.ndarray, cost: np.ndarray) -> float:
    """The parabola vertex through the lowest grid cost and its neighbours."""
    if not np.isfinite(cost).any():
        return float("nan")
    k = int(np.nanargmin(cost))
    if 0 < k < len(cost) - 1 and np.isfinite(cost[k - 1 : k + 2]).all():
        a, b, c = cost[k - 1 : k + 2]
        den = a - 2 * b + c
        if den > 0:
            step = offsets[k + 1] - offsets[k]
            return float(offsets[k] + 0.5 * step * (a - c) / den)
    return float(offsets[k])


def _mean_cost(per_frame: np.ndarray) -> np.ndarray:
    """The weighted mean edge distance over the images (pooled: an image with more
    projected edge points counts more), NaN where no image has points."""
    num, den = per_frame[..., 0].sum(axis=0), per_frame[..., 1].sum(axis=0)
    with np.errstate(all="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)


def estimate_offset(
    frames: list[OffsetFrame],
    sweeps: list[SweepEdges],
    camera,
    T_cam_lidar: np.ndarray,
    settings: TimeOffsetSettings = TimeOffsetSettings(),
) -> TimeOffsetEstimate:
    """The offset from prepared images and sweeps (the in-memory core of
    :func:`estimate_time_offset`)."""
    from lidarcam.geometry import check_transform

    T_cam_lidar = check_transform(T_cam_lidar, "T_cam_lidar", tol=1e-4)
    if not frames:
        raise DataError("time offset: no images to score")
    s = settings
    coarse = np.round(np.arange(-s.search_s, s.search_s + 1e-12, s.coarse_step_s), 9)
    c_cost = _mean_cost(_costs(frames, sweeps, coarse, camera, T_cam_lidar, s))
    if not np.isfinite(c_cost).any():
        raise DataError(
            "time offset: no image has enough projected depth edges (check the extrinsic "
            "and the camera)"
        )
    centre = float(coarse[int(np.nanargmin(c_cost))])
    fine = np.round(
        np.arange(
            centre - s.fine_half_width_s, centre + s.fine_half_width_s + 1e-12, s.fine_step_s
        ),
        9,
    )
    per = _costs(frames, sweeps, fine, camera, T_cam_lidar, s)
    f_cost = _mean_cost(per)
    offset = _minimum(fine, f_cost)
    notes = []
    boot = np.zeros(0)
    rows = np.flatnonzero((per[..., 1] > 0).any(axis=1))
    if s.bootstrap and rows.size >= 2:
        rng = np.random.default_rng(s.seed)
        boot = np.array(
            [
                _minimum(fine, _mean_cost(per[rng.choice(rows, rows.size, replace=True)]))
                for _ in range(s.bootstrap)
            ]
        )
        boot = boot[np.isfinite(boot)]
    sigma = float(np.std(boot, ddof=1)) if boot.size >= 2 else float("nan")
    if abs(centre) >= s.search_s - 1e-9:
        notes.append(f"the minimum is at the edge of the search (+-{s.search_s:g} s)")
    spread = float(np.nanmax(c_cost) - np.nanmin(c_cost))
    flat = spread < 0.02 * float(np.nanmin(c_cost))
    if flat:
        notes.append("the cost is nearly flat over the offsets: is the plate moving?")
    return TimeOffsetEstimate(
        offset,
        sigma,
        int(rows.size),
        fine,
        f_cost,
        {"offsets_s": coarse, "cost_px": c_cost},
        boot,
        flat,
        notes,
    )


def estimate_time_offset(
    path: str | os.PathLike,
    topics,
    camera,
    T_cam_lidar: np.ndarray,
    pairing=None,
    settings: TimeOffsetSettings = TimeOffsetSettings(),
    progress: bool = False,
) -> TimeOffsetEstimate:
    """Estimate the camera-LiDAR time offset of a recording (a bag or a stamped folder).

    Args:
        topics: :class:`~lidarcam.datasets.recordings.extract.Topics` (image and cloud).
        camera: the CameraModel of the images; T_cam_lidar: (4, 4) the extrinsic.
        pairing: PairingSettings whose latencies are applied first (the estimate is then
            what to add to ``camera_latency_s``).
    Raises:
        DataError: missing topics, too few sweeps or images, no usable depth edges.
    """
    from .extract import check_topics, read_stamps
    from .frame_deskew import OdometryDeskew
    from .pairing import PairingSettings
    from .source import decode_image, decode_sweep, open_recording

    pairing = pairing or PairingSettings()
    with open_recording(path) as rec:
        check_topics(rec, topics)
        table = read_stamps(rec, topics, progress)
        img_idx = table.index.get(topics.image, [])
        n_swp = len(table.index.get(topics.cloud, []))
        if len(img_idx) < 1 or n_swp < 2:
            raise DataError(
                f"{rec.path}: {len(img_idx)} images and {n_swp} sweeps: the time offset needs "
                "images and at least 2 consecutive sweeps"
            )
        pick = np.unique(
            np.linspace(0, len(img_idx) - 1, min(settings.max_frames, len(img_idx)))
            .round()
            .astype(int)
        )
        wanted = {img_idx[k] for k in pick}
        hook = OdometryDeskew()
        frames, sweeps = [], []
        for item in rec.messages([topics.image, topics.cloud], progress, "time offset"):
            if item.topic == topics.image:
                if item.index in wanted:
                    image = decode_image(rec, item)
                    t = item.stamp_ns * 1e-9 - pairing.camera_latency_s
                    frames.append(OffsetFrame(t, edge_distance_map(image, settings)))
                continue
            sweep = decode_sweep(rec, item)
            times, motion = hook.estimate(sweep)
            t = sweep.stamp_ns * 1e-9 - pairing.lidar_latency_s
            cloud = sweep.cloud
            ring = cloud.fields.get("ring")
            sweeps.append(SweepEdges.of_sweep(t, cloud.xyz, ring, times, motion, settings))
        notes = _backfill_motion(sweeps, hook.max_gap_s)
        est = estimate_offset(frames, sweeps, camera, T_cam_lidar, settings)
        est.notes += list(hook.notes) + notes
    return est


def _backfill_motion(sweeps: list[SweepEdges], max_gap_s: float) -> list[str]:
    """A sweep without ego motion (the first one; a failed registration) takes the twist
    of the nearest sweep with one, within ``max_gap_s``."""
    have = [k for k, s in enumerate(sweeps) if s.motion is not None]
    notes = []
    for k, s in enumerate(sweeps):
        if s.motion is None and have:
            j = min(have, key=lambda j: abs(sweeps[j].stamp_s - s.stamp_s))
            if abs(sweeps[j].stamp_s - s.stamp_s) <= max_gap_s:
                s.motion = sweeps[j].motion
                notes.append(f"sweep {k}: the ego motion of sweep {j} used")
    return notes
