"""Ego-motion models for motion compensation: stamped poses and constant velocity.

Two models answer the one question de-skewing asks, "where was the sensor at time t?":

- :class:`PoseTrajectory`: stamped poses ``T_world_body`` (an IMU / odometry stream, a
  ground-truth trajectory, LiDAR odometry), interpolated between stamps with SLERP for the
  rotation and linearly for the translation;
- :class:`ConstantVelocity`: one body-frame twist (linear m/s, angular rad/s) held over a
  time span, ``T_world_body(t) = T_world_body0 @ exp((t - t0) * twist)``: a straight line at
  zero yaw rate, a circular arc otherwise (the constant-velocity prior of LiDAR odometry).

Both are callables ``model(times_s) -> (M, 4, 4) T_world_body``; :func:`se3_exp` /
:func:`se3_log` convert between transforms and twists ``[vx, vy, vz, wx, wy, wz]`` (metres
and radians per unit time, body frame). Times are float64 seconds on one clock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidarcam.errors import DataError
from lidarcam.geometry import check_transform, invert_transform

__all__ = ["ConstantVelocity", "PoseTrajectory", "relative_motion", "se3_exp", "se3_log"]


def _skew(w: np.ndarray) -> np.ndarray:
    """(M, 3, 3) cross-product matrices of (M, 3) vectors."""
    S = np.zeros((w.shape[0], 3, 3))
    S[:, 0, 1], S[:, 0, 2] = -w[:, 2], w[:, 1]
    S[:, 1, 0], S[:, 1, 2] = w[:, 2], -w[:, 0]
    S[:, 2, 0], S[:, 2, 1] = -w[:, 1], w[:, 0]
    return S


def se3_exp(twist: np.ndarray) -> np.ndarray:
    """Transforms ``exp(twist)``: (6,) -> (4, 4), (M, 6) -> (M, 4, 4).

    ``twist = [v (3), w (3)]``: the body-frame velocity times the elapsed time (metres,
    radians). Exact for any angle (Rodrigues with the left Jacobian for the translation).
    """
    xi = np.asarray(twist, dtype=np.float64)
    single = xi.ndim == 1
    xi = xi.reshape(-1, 6)
    v, w = xi[:, :3], xi[:, 3:]
    theta = np.linalg.norm(w, axis=1)
    S = _skew(w)
    S2 = S @ S
    small = theta < 1e-8
    th = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(th) / th)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(th)) / th**2)
    c = np.where(small, 1.0 / 6.0 - theta**2 / 120.0, (th - np.sin(th)) / th**3)
    eye = np.eye(3)[None]
    R = eye + a[:, None, None] * S + b[:, None, None] * S2
    V = eye + b[:, None, None] * S + c[:, None, None] * S2
    T = np.zeros((xi.shape[0], 4, 4))
    T[:, :3, :3] = R
    T[:, :3, 3] = np.einsum("mij,mj->mi", V, v)
    T[:, 3, 3] = 1.0
    return T[0] if single else T


def se3_log(T: np.ndarray) -> np.ndarray:
    """The twist ``[v, w]`` (6,) with ``se3_exp(twist) == T`` (rotation angle < pi)."""
    from lidarcam.geometry import rotvec_from_rotation

    T = np.asarray(T, dtype=np.float64)
    w = rotvec_from_rotation(T[:3, :3])
    theta = float(np.linalg.norm(w))
    S = _skew(w[None])[0]
    if theta < 1e-8:
        V_inv = np.eye(3) - 0.5 * S + S @ S / 12.0
    else:
        half = theta / 2.0
        coef = (1.0 - half * np.cos(half) / np.sin(half)) / theta**2
        V_inv = np.eye(3) - 0.5 * S + coef * (S @ S)
    return np.concatenate([V_inv @ T[:3, 3], w])


def relative_motion(T_world_a: np.ndarray, T_world_b: np.ndarray) -> np.ndarray:
    """``T_a_b``: pose b seen from pose a (both (4, 4) in one world frame)."""
    return invert_transform(np.asarray(T_world_a, float)) @ np.asarray(T_world_b, float)


def _times(times_s, name: str = "times_s") -> np.ndarray:
    t = np.asarray(times_s, dtype=np.float64)
    if not np.isfinite(t).all():
        raise DataError(f"{name}: {int((~np.isfinite(t)).sum())} times are NaN/inf")
    return t


@dataclass(frozen=True)
class ConstantVelocity:
    """Constant body-frame velocity from ``T_world_body0`` at ``t0_s``.

    Attributes:
        linear_mps: (3,) velocity in the body frame (metres per second).
        angular_radps: (3,) angular velocity in the body frame (radians per second).
        t0_s: the time of ``T_world_body0``.
        T_world_body0: (4, 4) pose at ``t0_s`` (default identity: poses relative to t0).
    """

    linear_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    angular_radps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    t0_s: float = 0.0
    T_world_body0: np.ndarray | None = None

    def __post_init__(self):
        for name in ("linear_mps", "angular_radps"):
            value = np.asarray(getattr(self, name), float)
            if value.shape != (3,) or not np.isfinite(value).all():
                raise DataError(f"{name}: expected 3 finite numbers, got {value.tolist()}")
        if self.T_world_body0 is not None:
            check_transform(self.T_world_body0, "T_world_body0", tol=1e-5)

    @property
    def twist(self) -> np.ndarray:
        """(6,) ``[linear_mps, angular_radps]``."""
        return np.concatenate([np.asarray(self.linear_mps, float), self.angular_radps])

    @classmethod
    def from_relative_pose(
        cls, T_a_b: np.ndarray, dt_s: float, t0_s: float = 0.0, T_world_body0=None
    ) -> ConstantVelocity:
        """The constant velocity that moves the body from pose a to pose b (``T_a_b``, b seen
        from a) in ``dt_s`` seconds."""
        if not np.isfinite(dt_s) or dt_s <= 0:
            raise DataError(f"dt_s: the time between two poses must be > 0 s, got {dt_s}")
        xi = se3_log(check_transform(T_a_b, "T_a_b", tol=1e-5)) / dt_s
        return cls(tuple(xi[:3]), tuple(xi[3:]), float(t0_s), T_world_body0)

    def relative(self, dt_s) -> np.ndarray:
        """(M, 4, 4) ``T_body(t)_body(t + dt)`` for (M,) time steps (the same for any t)."""
        dt = _times(dt_s, "dt_s").reshape(-1)
        return se3_exp(dt[:, None] * self.twist[None])

    def __call__(self, times_s) -> np.ndarray:
        """(M, 4, 4) ``T_world_body`` at (M,) times (seconds)."""
        T = self.relative(_times(times_s).reshape(-1) - self.t0_s)
        if self.T_world_body0 is not None:
            T = np.asarray(self.T_world_body0, float)[None] @ T
        return T


@dataclass(frozen=True)
class PoseTrajectory:
    """Stamped poses ``T_world_body`` interpolated in time (SLERP + linear).

    Attributes:
        times_s: (K,) strictly increasing stamps (seconds), K >= 1.
        T_world_body: (K, 4, 4) poses at those stamps.
        max_extrapolation_s: queries up to this far outside [times_s[0], times_s[-1]] are
            extrapolated with the velocity of the nearest interval; farther ones raise.
    """

    times_s: np.ndarray
    T_world_body: np.ndarray
    max_extrapolation_s: float = 0.0

    def __post_init__(self):
        t = _times(self.times_s)
        T = np.asarray(self.T_world_body, dtype=np.float64)
        if t.ndim != 1 or t.size < 1:
            raise DataError(f"times_s: expected (K,) stamps with K >= 1, got shape {t.shape}")
        if T.shape != (t.size, 4, 4):
            raise DataError(
                f"T_world_body: expected ({t.size}, 4, 4) poses for {t.size} stamps, got "
                f"shape {T.shape}"
            )
        if t.size > 1 and not (np.diff(t) > 0).all():
            k = int(np.flatnonzero(np.diff(t) <= 0)[0])
            raise DataError(
                f"times_s: stamps must increase strictly, stamp {k + 1} ({t[k + 1]:.9f} s) "
                f"follows {t[k]:.9f} s"
            )
        for k in range(t.size):
            check_transform(T[k], f"T_world_body[{k}]", tol=1e-5)
        object.__setattr__(self, "times_s", t)
        object.__setattr__(self, "T_world_body", T)

    @classmethod
    def from_xyz_quat(
        cls, times_s, xyz_m, quat_xyzw, max_extrapolation_s: float = 0.0
    ) -> PoseTrajectory:
        """From (K,) stamps, (K, 3) positions and (K, 4) quaternions (x, y, z, w), e.g. the
        messages of an odometry topic (rows are sorted by stamp first; of rows with the same
        stamp the first is kept)."""
        from scipy.spatial.transform import Rotation

        t = _times(times_s).reshape(-1)
        xyz = np.asarray(xyz_m, float).reshape(-1, 3)
        q = np.asarray(quat_xyzw, float).reshape(-1, 4)
        if xyz.shape[0] != t.size or q.shape[0] != t.size:
            raise DataError(
                f"expected one position and quaternion per stamp: {t.size} stamps, "
                f"{xyz.shape[0]} positions, {q.shape[0]} quaternions"
            )
        if (np.linalg.norm(q, axis=1) < 1e-9).any():
            raise DataError("quat_xyzw: zero-length quaternion")
        order = np.argsort(t, kind="stable")
        # A repeated stamp (drivers do repeat them) keeps its first pose.
        order = order[np.concatenate([[True], np.diff(t[order]) > 0])]
        T = np.tile(np.eye(4), (order.size, 1, 1))
        T[:, :3, :3] = Rotation.from_quat(q[order]).as_matrix()
        T[:, :3, 3] = xyz[order]
        return cls(t[order], T, max_extrapolation_s)

    def __call__(self, times_s) -> np.ndarray:
        """(M, 4, 4) ``T_world_body`` at (M,) times (seconds)."""
        from scipy.spatial.transform import Rotation

        q = _times(times_s).reshape(-1)
        t = self.times_s
        lo, hi = t[0] - self.max_extrapolation_s, t[-1] + self.max_extrapolation_s
        outside = (q < lo - 1e-12) | (q > hi + 1e-12)
        if outside.any():
            raise DataError(
                f"pose requested at {q[outside][0]:.6f} s, outside the trajectory "
                f"[{t[0]:.6f}, {t[-1]:.6f}] s (max_extrapolation_s = {self.max_extrapolation_s})"
            )
        if t.size == 1:
            return np.repeat(self.T_world_body, q.size, axis=0)
        k = np.clip(np.searchsorted(t, q, side="right") - 1, 0, t.size - 2)
        f = (q - t[k]) / (t[k + 1] - t[k])
        T0, T1 = self.T_world_body[k], self.T_world_body[k + 1]
        # SLERP = the relative rotation scaled by f (extrapolates for f outside [0, 1]).
        R0 = Rotation.from_matrix(T0[:, :3, :3])
        R_rel = (R0.inv() * Rotation.from_matrix(T1[:, :3, :3])).as_rotvec()
        out = np.zeros((q.size, 4, 4))
        out[:, :3, :3] = (R0 * Rotation.from_rotvec(R_rel * f[:, None])).as_matrix()
        out[:, :3, 3] = T0[:, :3, 3] + f[:, None] * (T1[:, :3, 3] - T0[:, :3, 3])
        out[:, 3, 3] = 1.0
        return out

    def velocity_at(self, time_s: float, window_s: float = 0.05) -> ConstantVelocity:
        """The constant velocity over ``[time_s - window_s/2, time_s + window_s/2]`` (clipped
        to the trajectory), anchored at ``time_s``."""
        a = max(time_s - window_s / 2, self.times_s[0])
        b = min(time_s + window_s / 2, self.times_s[-1])
        if b <= a:
            raise DataError(f"velocity_at: the trajectory spans no time around {time_s:.6f} s")
        Ta, Tb = self([a, b])
        model = ConstantVelocity.from_relative_pose(relative_motion(Ta, Tb), b - a)
        return ConstantVelocity(
            model.linear_mps, model.angular_radps, float(time_s), self(time_s)[0]
        )
