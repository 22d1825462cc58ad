"""The de-skew hook of ``extract --mode frames``: each written sweep moved to its image's
stamp, with the ego motion from LiDAR odometry against the previous written sweep.

Streaming: one previous sweep and the last velocity are kept. The motion between the
previous sweep and this one (:func:`~lidarcam.datasets.recordings.odometry.register_pair`:
open3d ICP from the constant-velocity prior, both sweeps de-skewed by the current estimate
between rounds) is taken as a constant velocity
(:class:`~lidarcam.datasets.recordings.motion.ConstantVelocity`) and
:func:`~lidarcam.datasets.recordings.deskew.deskew_sweep` moves every point to the image's
time. A sweep without per-point times, the first sweep, or one too far from its
predecessor (more than ``max_gap_s``), or whose registration fails is written as it is;
:attr:`notes` says why.
"""

from __future__ import annotations

import logging

import numpy as np

from lidarcam.clouds import PointCloud
from lidarcam.errors import DataError

log = logging.getLogger(__name__)


class OdometryDeskew:
    """Callable ``(sweep, t_ref_ns) -> PointCloud`` for :func:`extract_frames`."""

    def __init__(self, max_gap_s: float = 0.25):
        self.max_gap_s = float(max_gap_s)
        self.previous = None  # (stamp_ns, xyz, time_s relative to the stamp)
        self.velocity = None  # the last estimate: the prior of the next step
        self.notes: list[str] = []

    def describe(self) -> str:
        return "LiDAR odometry (open3d ICP against the previous sweep, constant velocity)"

    def __call__(self, sweep, t_ref_ns: int) -> PointCloud:
        from .deskew import deskew_sweep

        times, motion = self.estimate(sweep)
        if motion is None:
            return sweep.cloud
        t_ref = (int(t_ref_ns) - sweep.stamp_ns) * 1e-9
        xyz = deskew_sweep(sweep.cloud.xyz, times, motion, t_ref)
        return PointCloud(xyz, sweep.cloud.fields, sweep.cloud.source)

    def estimate(self, sweep):
        """(per-point times relative to the stamp, the constant velocity against the previous
        sweep) of a sweep; the velocity is None (and :attr:`notes` says why) when there is
        no previous sweep near enough or the registration fails; both None without times."""
        from .odometry import register_pair

        cloud = sweep.cloud
        times = cloud.fields.get("time_s")
        times = None if times is None else np.asarray(times, np.float64)
        prev, self.previous = self.previous, (sweep.stamp_ns, cloud.xyz, times)
        if times is None:
            self.notes.append(f"{cloud.source}: no per-point times: not de-skewed")
            return None, None
        if prev is None or not 0 < (sweep.stamp_ns - prev[0]) * 1e-9 <= self.max_gap_s:
            self.velocity = None
            self.notes.append(f"{cloud.source}: no previous sweep within {self.max_gap_s} s")
            return times, None
        dt = (sweep.stamp_ns - prev[0]) * 1e-9
        try:
            _reg, motion = register_pair(prev[1], prev[2], cloud.xyz, times, dt, self.velocity)
        except DataError as exc:  # the frame is still written, raw, with the reason
            self.velocity = None
            self.notes.append(f"{cloud.source}: not de-skewed: {exc}")
            return times, None
        self.velocity = motion
        return times, motion
