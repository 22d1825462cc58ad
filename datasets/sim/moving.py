"""A moving sensor plate: rotating-LiDAR sweeps with per-point times, for motion compensation.

The plate drives at ``speed_mps`` with a constant yaw rate ``yaw_rate_dps`` (a circular arc;
straight at 0) down a street of cars (cuboids) between building blocks, on flat ground.
World frame = the LiDAR at the start of sweep 0 (x forward, y left, z up; ground at
``-lidar_height_m``). The LiDAR head spins at the model's rate: every firing of a sweep is cast
from the plate's pose *at its own firing time* (each point in the LiDAR frame of that
instant, its ``time`` field in seconds from the sweep start), so a raw sweep is skewed by
the motion exactly as a real one. The camera is triggered mid-sweep (``camera_phase`` of the
period; 0.5 = when the head faces forward).

For every sweep the simulator also casts the *static* sweep: the same rays, the same noise,
all from the plate's pose at the camera exposure, what a plate standing still there would
measure (the reference of motion compensation), and the true 2-D boxes of the cars in the
image at the exposure (projected cuboid corners). The ground truth holds the trajectory
(poses at the sweep start, exposure and end), the camera stamps and the cars.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lidarcam.camera import CameraModel
from lidarcam.clouds import PointCloud, write_pcd
from lidarcam.datasets.recordings.motion import ConstantVelocity
from lidarcam.datasets.sim.lidar_models import get_lidar_model, scan_directions
from lidarcam.datasets.sim.raycast import BOX, GROUND_HIT, NO_HIT, WALL, Ground, Planes, rectangle
from lidarcam.datasets.sim.render import default_camera
from lidarcam.datasets.sim.settings import SimSettings, stream_rng
from lidarcam.errors import ConfigError
from lidarcam.geometry import invert_transform, transform_points

__all__ = [
    "MovingScene",
    "MovingSettings",
    "MovingSweep",
    "cast_rays_from",
    "simulate_moving",
    "simulate_moving_scene",
]

log = logging.getLogger(__name__)

MOVING_SCENE_STREAM, MOVING_SWEEP_STREAM, MOVING_IMAGE_STREAM = 100, 101, 102
CAR_SIZE_LWH_M = (4.5, 1.8, 1.5)
INTENSITY = {WALL: 30.0, BOX: 45.0, "ground": 8.0}


@dataclass(frozen=True)
class MovingSettings:
    """A moving-plate run (defaults in one place; dumped as ``simulation.yaml``).

    Attributes:
        lidar: LiDAR model name (:data:`LIDAR_MODELS`); its ``rate_hz`` is the sweep rate.
        camera: ``pinhole`` or ``fisheye`` (:func:`default_camera`).
        speed_mps: forward speed (m/s).
        yaw_rate_dps: yaw rate (deg/s, positive = turning left).
        n_sweeps: consecutive sweeps.
        camera_phase: camera exposure as a fraction of each sweep period after its start.
        range_noise_m: 1-sigma range noise (m); None = the model's data-sheet accuracy.
        seed: seeds the scene (cars, blocks) and the noise.
        lidar_height_m: LiDAR above the ground (m).
        n_cars: cars placed ahead of the plate, in the camera's view, none hiding another
            (fewer when they do not fit).
        car_distance_m: (min, max) distance of the cars ahead (m).
        render_images: render the camera image at each exposure (a smooth grey street:
            enough to pair and to look at, not for detectors).
    """

    lidar: str = "vlp16"
    camera: str = "pinhole"
    speed_mps: float = 15.0
    yaw_rate_dps: float = 30.0
    n_sweeps: int = 3
    camera_phase: float = 0.5
    range_noise_m: float | None = None
    seed: int = 0
    lidar_height_m: float = 1.8
    n_cars: int = 6
    car_distance_m: tuple[float, float] = (8.0, 30.0)
    render_images: bool = True

    def __post_init__(self):
        get_lidar_model(self.lidar)
        if self.camera not in ("pinhole", "fisheye"):
            raise ConfigError(f"camera must be 'pinhole' or 'fisheye', got {self.camera!r}")
        if not 0 <= abs(self.speed_mps) <= 60:
            raise ConfigError(f"speed_mps must be within +-60 m/s, got {self.speed_mps}")
        if not abs(self.yaw_rate_dps) <= 180:
            raise ConfigError(f"yaw_rate_dps must be within +-180 deg/s, got {self.yaw_rate_dps}")
        if self.n_sweeps < 1:
            raise ConfigError(f"n_sweeps must be >= 1, got {self.n_sweeps}")
        if not 0 <= self.camera_phase <= 1:
            raise ConfigError(f"camera_phase must be in [0, 1], got {self.camera_phase}")
        if self.range_noise_m is not None and not 0 <= self.range_noise_m < 1.0:
            raise ConfigError(f"range_noise_m must be in [0, 1) m, got {self.range_noise_m}")
        lo, hi = self.car_distance_m
        if not 3.0 <= lo <= hi:
            raise ConfigError(f"car_distance_m must be (min, max), 3 <= min <= max, got {lo, hi}")
        if self.n_cars < 0 or self.lidar_height_m <= 0:
            raise ConfigError("n_cars must be >= 0 and lidar_height_m > 0")

    @property
    def noise_m(self) -> float:
        if self.range_noise_m is None:
            return get_lidar_model(self.lidar).range_accuracy_m
        return float(self.range_noise_m)

    @property
    def motion(self) -> ConstantVelocity:
        """The true motion: ``T_world_lidar(t)``, t in seconds from the start of sweep 0."""
        return ConstantVelocity(
            (self.speed_mps, 0.0, 0.0), (0.0, 0.0, np.radians(self.yaw_rate_dps))
        )

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> MovingSettings:
        data = dict(data)
        unknown = sorted(set(data) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise ConfigError(f"unknown moving-plate settings {unknown}")
        if "car_distance_m" in data:
            data["car_distance_m"] = tuple(float(v) for v in data["car_distance_m"])
        return cls(**data)


def cast_rays_from(
    origins: np.ndarray,
    directions: np.ndarray,
    planes: Planes,
    ground: Ground | None,
    t_min: float = 1e-6,
    t_max: float = np.inf,
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest hit of rays with one origin each: (M, 3) origins and directions (unit).

    Returns (t (M,) metres, inf where none; plane index (M,), ``NO_HIT`` / ``GROUND_HIT``).
    """
    o = np.asarray(origins, float)
    d = np.asarray(directions, float)
    best_t = np.full(d.shape[0], np.inf)
    best_i = np.full(d.shape[0], NO_HIT, np.int64)
    normals = planes.normal
    for i in range(len(planes)):
        n, u, v = normals[i], planes.axis_u[i], planes.axis_v[i]
        w = o - planes.centre[i]
        dn = d @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -(w @ n) / dn
        idx = np.flatnonzero((t > t_min) & (t < best_t) & (t <= t_max))
        if idx.size == 0:
            continue
        th = t[idx]
        a = w[idx] @ u + th * (d[idx] @ u)
        b = w[idx] @ v + th * (d[idx] @ v)
        inside = (np.abs(a) <= planes.half_size[i, 0]) & (np.abs(b) <= planes.half_size[i, 1])
        best_t[idx[inside]] = th[inside]
        best_i[idx[inside]] = i
    if ground is not None:
        dn = d @ ground.normal
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (ground.offset - o @ ground.normal) / dn
        hit = (dn < 0) & (t > t_min) & (t < best_t) & (t <= t_max)
        best_t[hit] = t[hit]
        best_i[hit] = GROUND_HIT
    return best_t, best_i


def cuboid_corners(centre_xyz, size_lwh, yaw: float) -> np.ndarray:
    """(8, 3) corners of a cuboid (centre, length/width/height, yaw about z)."""
    l, w, h = size_lwh
    c, s = np.cos(yaw), np.sin(yaw)
    sx, sy, sz = np.meshgrid([-0.5, 0.5], [-0.5, 0.5], [-0.5, 0.5], indexing="ij")
    local = np.stack([sx.ravel() * l, sy.ravel() * w, sz.ravel() * h], axis=1)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return local @ R.T + np.asarray(centre_xyz, float)


def cuboid_planes(centre_xyz, size_lwh, yaw: float, material: int) -> Planes:
    """The four sides and the top of a cuboid as rectangles."""
    l, w, h = size_lwh
    c = np.asarray(centre_xyz, float)
    ex, ey, ez = (
        np.array([np.cos(yaw), np.sin(yaw), 0.0]),
        np.array([-np.sin(yaw), np.cos(yaw), 0.0]),
        np.array([0.0, 0.0, 1.0]),
    )
    faces = [
        rectangle(c + ex * l / 2, ey, ez, w / 2, h / 2, material),
        rectangle(c - ex * l / 2, ey, ez, w / 2, h / 2, material),
        rectangle(c + ey * w / 2, ex, ez, l / 2, h / 2, material),
        rectangle(c - ey * w / 2, ex, ez, l / 2, h / 2, material),
        rectangle(c + ez * h / 2, ex, ey, l / 2, w / 2, material),
    ]
    return Planes.concat(*faces)


@dataclass
class MovingSweep:
    """One simulated sweep of the moving plate.

    Attributes:
        cloud: raw sweep (LiDAR frame at each firing), fields ``intensity``, ``ring``,
            ``time`` (float32 s from ``stamp_start_s``).
        times_s: (N,) float64 absolute firing times (s from the start of sweep 0).
        static_xyz: (N, 3) the same rays from the exposure pose (LiDAR frame at
            ``camera_time_s``); NaN rows where that ray hit nothing.
        stamp_start_s, stamp_end_s, camera_time_s: sweep start, end, camera exposure.
        T_world_lidar_camera: (4, 4) the plate's pose at the exposure.
        boxes: true 2-D boxes of the cars fully in the image: dicts with ``box_xyxy``,
            ``label``, ``car`` (index), ``center_lidar`` (LiDAR frame at the exposure).
        image: (H, W, 3) uint8 BGR at the exposure, or None (``render_images`` False).
    """

    cloud: PointCloud
    times_s: np.ndarray
    static_xyz: np.ndarray
    stamp_start_s: float
    stamp_end_s: float
    camera_time_s: float
    T_world_lidar_camera: np.ndarray
    boxes: list[dict]
    image: np.ndarray | None = None


@dataclass
class MovingScene:
    """A moving-plate run in memory: the camera, ``T_cam_lidar`` (4, 4), the cars (world
    frame: ``center_world``, ``size_lwh_m``, ``yaw_rad``) and the sweeps."""

    settings: MovingSettings
    camera: CameraModel
    T_cam_lidar: np.ndarray
    cars: list[dict]
    sweeps: list[MovingSweep]


def _street(settings: MovingSettings, rng: np.random.Generator) -> tuple[Planes, list[dict]]:
    """Cars ahead (in the camera's view at the first exposures) and building blocks along
    the arc the plate drives (world frame)."""
    z0 = -settings.lidar_height_m
    parts, cars = [], []
    # Blocks on both sides of the path, every ~12 m for 80 m, 8-14 m off the path.
    along = np.arange(-20.0, 80.0, 12.0)
    speed = settings.speed_mps
    curvature = np.radians(settings.yaw_rate_dps) / speed if abs(speed) > 0.5 else 0.0
    centres = ConstantVelocity((1.0, 0.0, 0.0), (0.0, 0.0, curvature))(along)
    for T in centres:
        for side in (-1.0, 1.0):
            off = side * rng.uniform(9.0, 14.0)
            size = (rng.uniform(6.0, 10.0), rng.uniform(3.0, 6.0), rng.uniform(3.0, 9.0))
            yaw = np.arctan2(T[1, 0], T[0, 0]) + rng.normal(0.0, 0.15)
            p = T[:3, 3] + off * T[:3, 1]
            parts.append(cuboid_planes([p[0], p[1], z0 + size[2] / 2], size, yaw, WALL))
    lo, hi = settings.car_distance_m
    spans = []  # azimuth intervals (rad) the placed cars cover, seen from the start pose
    for _ in range(settings.n_cars * 30):
        if len(cars) == settings.n_cars:
            break
        dist = rng.uniform(lo, hi)
        # In the camera's view, on the street (block faces are >= 6 m off the path).
        lateral = rng.uniform(-1.0, 1.0) * min(0.35 * dist, 4.5)
        yaw = rng.normal(0.0, 0.3)
        centre = [dist, lateral, z0 + CAR_SIZE_LWH_M[2] / 2]
        corners = cuboid_corners(centre, CAR_SIZE_LWH_M, yaw)
        azimuth = np.arctan2(corners[:, 1], corners[:, 0])
        span = (azimuth.min() - 0.03, azimuth.max() + 0.03)
        if any(span[0] < b and a < span[1] for a, b in spans):
            continue  # no car hides another (in the image or from the LiDAR)
        spans.append(span)
        cars.append({"center_world": centre, "size_lwh_m": list(CAR_SIZE_LWH_M), "yaw_rad": yaw})
        parts.append(cuboid_planes(centre, CAR_SIZE_LWH_M, yaw, BOX))
    return Planes.concat(*parts), cars


def _true_boxes(camera, T_cam_world, cars) -> list[dict]:
    boxes = []
    for k, car in enumerate(cars):
        corners = transform_points(
            T_cam_world, cuboid_corners(car["center_world"], car["size_lwh_m"], car["yaw_rad"])
        )
        if (corners[:, 2] < 1.0).any():
            continue
        uv, _ = camera.project(corners)
        x1, y1 = uv.min(axis=0)
        x2, y2 = uv.max(axis=0)
        if x1 < 0 or y1 < 0 or x2 >= camera.width or y2 >= camera.height:
            continue
        boxes.append(
            {"car": k, "label": "Car", "box_xyxy": [float(x1), float(y1), float(x2), float(y2)]}
        )
    return boxes


def simulate_moving_scene(settings: MovingSettings) -> MovingScene:
    """Simulate every sweep of a moving-plate run in memory."""
    from lidarcam.datasets.sim.scene import nominal_extrinsic

    model = get_lidar_model(settings.lidar)
    camera = default_camera(settings.camera)
    T_cam_lidar = nominal_extrinsic(SimSettings(lidar=settings.lidar, seed=settings.seed))
    planes, cars = _street(settings, stream_rng(settings.seed, MOVING_SCENE_STREAM))
    ground = Ground(np.array([0.0, 0.0, 1.0]), -settings.lidar_height_m)
    motion, period = settings.motion, 1.0 / model.rate_hz
    render = _renderer(camera, planes, ground, settings.seed) if settings.render_images else None
    sweeps = []
    for k in range(settings.n_sweeps):
        rng = stream_rng(settings.seed, MOVING_SWEEP_STREAM, k)
        dirs, ring, rel_t = scan_directions(model, None, rng.uniform(0.0, model.azimuth_step_deg))
        t0 = k * period
        t_cam = t0 + settings.camera_phase * period
        abs_t = t0 + rel_t.astype(np.float64)
        T_at = motion(abs_t)
        T_cam_pose = motion(t_cam)[0]
        noise = rng.normal(0.0, settings.noise_m, rel_t.shape)
        lim = {"t_min": model.min_range_m, "t_max": model.max_range_m}
        t_raw, hit_raw = cast_rays_from(
            T_at[:, :3, 3], np.einsum("nij,nj->ni", T_at[:, :3, :3], dirs), planes, ground, **lim
        )
        origin = np.broadcast_to(T_cam_pose[:3, 3], dirs.shape)
        t_st, _ = cast_rays_from(origin, dirs @ T_cam_pose[:3, :3].T, planes, ground, **lim)
        keep = hit_raw != NO_HIT
        xyz = dirs[keep] * (t_raw[keep] + noise[keep])[:, None]
        t_st = np.where(np.isfinite(t_st), t_st, np.nan)
        static = dirs[keep] * (t_st[keep] + noise[keep])[:, None]
        material = np.where(hit_raw[keep] >= 0, planes.material[np.maximum(hit_raw[keep], 0)], -1)
        reflect = np.full(xyz.shape[0], INTENSITY["ground"])
        reflect[material == WALL], reflect[material == BOX] = INTENSITY[WALL], INTENSITY[BOX]
        intensity = reflect + rng.normal(0.0, 3.0, reflect.shape)
        fields = {
            "intensity": np.clip(intensity, 0, 255).astype(np.float32),
            "ring": ring[keep].astype(np.uint16),
            "time": rel_t[keep].astype(np.float32),
        }
        T_cam_world = T_cam_lidar @ invert_transform(T_cam_pose)
        boxes = _true_boxes(camera, T_cam_world, cars)
        T_lidar_world = invert_transform(T_cam_pose)
        for box in boxes:
            box["center_lidar"] = transform_points(
                T_lidar_world, np.asarray([cars[box["car"]]["center_world"]])
            )[0].tolist()
        sweeps.append(
            MovingSweep(
                PointCloud(xyz, fields),
                abs_t[keep],
                static,
                t0,
                t0 + period,
                t_cam,
                T_cam_pose,
                boxes,
                render(T_cam_pose @ invert_transform(T_cam_lidar), k) if render else None,
            )
        )
    return MovingScene(settings, camera, T_cam_lidar, cars, sweeps)


def _renderer(camera, planes, ground, seed: int):
    """render(T_world_cam, k) -> (H, W, 3) uint8 image of the street (smooth shading)."""
    from lidarcam.datasets.sim.render import PixelRays, Texture, finish_image, render_static

    rays = PixelRays(camera)
    texture = Texture.random(stream_rng(seed, MOVING_IMAGE_STREAM))

    def render(T_world_cam: np.ndarray, k: int) -> np.ndarray:
        grey = render_static(rays, T_world_cam, planes, ground, texture)
        return finish_image(grey, stream_rng(seed, MOVING_IMAGE_STREAM, k), 0.8, 2.0)

    return render


def _label_line(box: dict, scene: MovingScene, sweep: MovingSweep) -> str:
    """A KITTI label line of a car in the camera frame at the exposure: box, h w l, bottom
    centre x y z, rotation about the camera y axis."""
    car = scene.cars[box["car"]]
    T_cam_world = scene.T_cam_lidar @ invert_transform(sweep.T_world_lidar_camera)
    length, width, height = car["size_lwh_m"]
    bottom = np.asarray(car["center_world"], float) - [0.0, 0.0, height / 2]
    x, y, z = transform_points(T_cam_world, bottom[None])[0]
    heading = T_cam_world[:3, :3] @ [np.cos(car["yaw_rad"]), np.sin(car["yaw_rad"]), 0.0]
    ry = float(np.arctan2(-heading[2], heading[0]))
    box_px = " ".join(f"{v:.2f}" for v in box["box_xyxy"])
    return (
        f"Car 0.00 0 0 {box_px} {height:.2f} {width:.2f} {length:.2f} "
        f"{x:.2f} {y:.2f} {z:.2f} {ry:.2f}\n"
    )


def simulate_moving(
    settings: MovingSettings, out_dir: str | os.PathLike, overwrite: bool = False
) -> dict:
    """Simulate a moving-plate run and write it.

    Layout: ``clouds/sweepK.pcd`` (raw sweeps; x y z intensity ring time, ``time`` in s from
    the sweep start), ``ground_truth/sweepK_static.pcd`` (the same rays from the exposure
    pose), ``ground_truth/sweepK_boxes.txt`` (true 2-D boxes, KITTI label lines),
    ``camera.yaml``, ``ground_truth.yaml`` (T_cam_lidar, motion, per sweep: stamps, camera
    time, poses, boxes), ``simulation.yaml``. Returns the ground truth written.

    Raises:
        ConfigError: ``out_dir`` already holds a run and ``overwrite`` is False.
    """
    from lidarcam.io import atomic_path, write_image, write_yaml

    t_wall = time.perf_counter()
    out = Path(out_dir)
    if (out / "ground_truth.yaml").exists() and not overwrite:
        raise ConfigError(f"{out}: already holds a simulation (set overwrite to replace it)")
    scene = simulate_moving_scene(settings)
    if overwrite:  # only files this simulator writes
        for sub, pattern in (
            ("clouds", "sweep*.pcd"),
            ("images", "sweep*.png"),
            ("ground_truth", "sweep*_*"),
        ):
            for stale in (out / sub).glob(pattern):
                stale.unlink()
    out.mkdir(parents=True, exist_ok=True)
    write_yaml(out / "camera.yaml", scene.camera.to_dict())
    write_yaml(out / "extrinsics.yaml", {"T_cam_lidar": scene.T_cam_lidar})
    write_yaml(
        out / "simulation.yaml",
        {"simulator": "lidarcam simulate (moving plate)", "settings": settings.to_dict()},
    )
    motion = settings.motion
    frames = []
    for k, sw in enumerate(scene.sweeps):
        name = f"sweep{k}"
        write_pcd(out / "clouds" / f"{name}.pcd", sw.cloud, data="binary")
        if sw.image is not None:
            write_image(out / "images" / f"{name}.png", sw.image[:, :, 0])  # monochrome
        ok = np.isfinite(sw.static_xyz).all(axis=1)
        write_pcd(
            out / "ground_truth" / f"{name}_static.pcd",
            PointCloud(sw.static_xyz[ok]),
            data="binary",
        )
        with atomic_path(out / "ground_truth" / f"{name}_boxes.txt") as tmp:
            Path(tmp).write_text("".join(_label_line(b, scene, sw) for b in sw.boxes))
        frames.append(
            {
                "name": name,
                "cloud": f"clouds/{name}.pcd",
                "image": f"images/{name}.png" if sw.image is not None else None,
                "static_cloud": f"ground_truth/{name}_static.pcd",
                "boxes": f"ground_truth/{name}_boxes.txt",
                "stamp_start_s": sw.stamp_start_s,
                "stamp_end_s": sw.stamp_end_s,
                "camera_time_s": sw.camera_time_s,
                "T_world_lidar_start": motion(sw.stamp_start_s)[0],
                "T_world_lidar_camera": sw.T_world_lidar_camera,
                "T_world_lidar_end": motion(sw.stamp_end_s)[0],
                "cars_in_image": [{k2: v for k2, v in b.items()} for b in sw.boxes],
            }
        )
    truth = {
        "T_cam_lidar": scene.T_cam_lidar,
        "world_frame": "the LiDAR at the start of sweep 0 (x forward, y left, z up)",
        "motion": {
            "model": "constant body-frame velocity (circular arc)",
            "linear_mps": [settings.speed_mps, 0.0, 0.0],
            "angular_radps": [0.0, 0.0, float(np.radians(settings.yaw_rate_dps))],
            "rate_hz": get_lidar_model(settings.lidar).rate_hz,
        },
        "lidar_height_m": settings.lidar_height_m,
        "cars_world": scene.cars,
        "sweeps": frames,
    }
    write_yaml(out / "ground_truth.yaml", truth)  # atomic, last
    log.info(
        "moving plate: %d sweeps into %s in %.1f s", len(frames), out, time.perf_counter() - t_wall
    )
    return truth
