"""Ray casting of a planar scene, for both simulated sensors.

A scene is a set of rectangles (:class:`Planes`: the board, its stand, walls, box faces) plus
an infinite ground plane (:class:`Ground`). :func:`cast_rays` intersects many rays with it at
once (numpy, one pass per rectangle): the LiDAR sweep casts one ray per firing, the camera
renderer (:mod:`lidarcam.datasets.sim.render`) one per pixel or sample. Units: metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Materials: what a hit is (plane index -> material); -1 = no hit, -2 = ground.
BOARD, STAND, WALL, BOX = 0, 1, 2, 3
NO_HIT, GROUND_HIT = -1, -2


@dataclass(frozen=True)
class Planes:
    """R rectangles in one frame (metres).

    Attributes:
        centre: (R, 3) rectangle centres.
        axis_u, axis_v: (R, 3) unit in-plane axes (u x v = the normal).
        half_size: (R, 2) half extents along u and v.
        material: (R,) int material code (BOARD, STAND, WALL, BOX).
    """

    centre: np.ndarray
    axis_u: np.ndarray
    axis_v: np.ndarray
    half_size: np.ndarray
    material: np.ndarray

    def __len__(self) -> int:
        return int(self.centre.shape[0])

    @property
    def normal(self) -> np.ndarray:
        return np.cross(self.axis_u, self.axis_v)

    @staticmethod
    def empty() -> Planes:
        z = np.zeros((0, 3))
        return Planes(z, z, z, np.zeros((0, 2)), np.zeros(0, np.int64))

    @staticmethod
    def concat(*parts: Planes) -> Planes:
        return Planes(
            np.concatenate([p.centre for p in parts]),
            np.concatenate([p.axis_u for p in parts]),
            np.concatenate([p.axis_v for p in parts]),
            np.concatenate([p.half_size for p in parts]),
            np.concatenate([p.material for p in parts]),
        )

    def transformed(self, T_to_from: np.ndarray) -> Planes:
        """The same rectangles in another frame."""
        R, t = T_to_from[:3, :3], T_to_from[:3, 3]
        return Planes(
            self.centre @ R.T + t,
            self.axis_u @ R.T,
            self.axis_v @ R.T,
            self.half_size,
            self.material,
        )


def rectangle(centre, axis_u, axis_v, half_u: float, half_v: float, material: int) -> Planes:
    """One rectangle as :class:`Planes` (axes are normalised)."""
    u = np.asarray(axis_u, float) / np.linalg.norm(axis_u)
    v = np.asarray(axis_v, float) / np.linalg.norm(axis_v)
    return Planes(
        np.asarray(centre, float).reshape(1, 3),
        u.reshape(1, 3),
        v.reshape(1, 3),
        np.array([[half_u, half_v]], float),
        np.array([material], np.int64),
    )


@dataclass(frozen=True)
class Ground:
    """The ground plane ``normal . p = offset`` (normal pointing up, into the free space)."""

    normal: np.ndarray
    offset: float

    def transformed(self, T_to_from: np.ndarray) -> Ground:
        n = T_to_from[:3, :3] @ self.normal
        return Ground(n, float(self.offset + n @ T_to_from[:3, 3]))


@dataclass(frozen=True)
class RayHits:
    """Result of :func:`cast_rays` for M rays.

    Attributes:
        t: (M,) ray parameter of the nearest hit (``inf`` where none): the distance in metres
            for unit directions, the camera depth z for rays (x, y, 1).
        plane: (M,) int64 index of the hit rectangle, ``NO_HIT`` (-1) or ``GROUND_HIT`` (-2).
        a, b: (M,) hit position along the rectangle's u and v axes from its centre (metres).
    """

    t: np.ndarray
    plane: np.ndarray
    a: np.ndarray
    b: np.ndarray


def cast_rays(
    origin: np.ndarray,
    directions: np.ndarray,
    planes: Planes,
    ground: Ground | None = None,
    t_min: float = 1e-6,
    t_max: float = np.inf,
) -> RayHits:
    """Nearest intersection of each ray ``origin + t * direction`` with the scene.

    Args:
        origin: (3,) ray origin, the planes' frame.
        directions: (M, 3) float32/float64 ray directions (need not be unit).
        planes: the rectangles.
        ground: optional infinite ground plane (hit only from above).
        t_min, t_max: accepted ray-parameter interval.
    """
    d = np.asarray(directions)
    dtype = d.dtype if d.dtype in (np.float32, np.float64) else np.float64
    d = d.astype(dtype, copy=False)
    dx, dy, dz = (np.ascontiguousarray(d[:, k]) for k in range(3))
    m = d.shape[0]
    best_t = np.full(m, np.inf, dtype)
    best_i = np.full(m, NO_HIT, np.int64)
    best_a = np.zeros(m, dtype)
    best_b = np.zeros(m, dtype)
    normals = planes.normal
    o = np.asarray(origin, float)
    for i in range(len(planes)):
        n, u, v = normals[i], planes.axis_u[i], planes.axis_v[i]
        w = o - planes.centre[i]
        wn = float(w @ n)
        dn = dx * n[0] + dy * n[1] + dz * n[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -wn / dn
        hit = (t > t_min) & (t < best_t) & (t <= t_max)
        idx = np.flatnonzero(hit)
        if idx.size == 0:
            continue
        th = t[idx]
        a = float(w @ u) + th * (dx[idx] * u[0] + dy[idx] * u[1] + dz[idx] * u[2])
        b = float(w @ v) + th * (dx[idx] * v[0] + dy[idx] * v[1] + dz[idx] * v[2])
        inside = (np.abs(a) <= planes.half_size[i, 0]) & (np.abs(b) <= planes.half_size[i, 1])
        idx = idx[inside]
        best_t[idx] = th[inside]
        best_i[idx] = i
        best_a[idx] = a[inside]
        best_b[idx] = b[inside]
    if ground is not None:
        n = ground.normal
        dn = dx * n[0] + dy * n[1] + dz * n[2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (ground.offset - float(o @ n)) / dn
        hit = (dn < 0) & (t > t_min) & (t < best_t) & (t <= t_max)
        best_t[hit] = t[hit]
        best_i[hit] = GROUND_HIT
    return RayHits(best_t, best_i, best_a, best_b)


def edge_points(corners: np.ndarray, per_edge: int = 24) -> np.ndarray:
    """(4 * per_edge, 3) points along the closed polygon ``corners`` ((4, 3), metres), each
    edge sampled from its start corner (included) towards the next corner (excluded)."""
    f = np.linspace(0.0, 1.0, per_edge, endpoint=False)[:, None]
    return np.concatenate([a + f * (b - a) for a, b in zip(corners, np.roll(corners, -1, 0))])
