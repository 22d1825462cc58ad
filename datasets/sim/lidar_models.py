"""Spinning LiDAR models from their data sheets, for the capture simulator.

Each :class:`LidarModel` holds the beam elevations, the azimuth step at the nominal 10 Hz
spin rate, the range accuracy and the range limits as the manufacturers publish them:

=========  =====  ===========================  ==============  ========  =========
name       beams  elevations (deg)             azimuth step    accuracy  max range
=========  =====  ===========================  ==============  ========  =========
vlp16      16     -15 .. +15 every 2           0.2 (1800 col)  3 cm      100 m
rs16       16     -15 .. +15 every 2           0.2 (1800 col)  2 cm      150 m
hdl32      32     -30.67 .. +10.67 every 1.33  0.16 (2250)     2 cm      100 m
hdl64      64     +2.0 .. -8.33 every 1/3,     0.1728 (2083)   2 cm      120 m
                  -8.83 .. -24.9 every ~0.52
os1-64     64     -16.6 .. +16.6 uniform       0.3516 (1024)   3 cm      120 m
=========  =====  ===========================  ==============  ========  =========

The HDL-64E's real per-laser angles come from each unit's calibration file; the two uniform
blocks above are the data sheet's nominal layout (upper block 1/3 deg, lower block ~1/2 deg).

Frame: the sensor's own, x forward, y left, z up (metres). Ring index = beam number sorted
by elevation, ring 0 the lowest beam (as the ROS Velodyne driver numbers them; Ouster's own
numbering runs top-down, this one does not). The head spins clockwise seen from above and a
sweep starts at the rear (azimuth 180 deg), so ``time`` grows as the azimuth falls.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidarcam.errors import ConfigError


@dataclass(frozen=True)
class LidarModel:
    """One spinning LiDAR's scan pattern and range behaviour.

    Attributes:
        name: short name used on the command line (``vlp16``, ...).
        label: the product name.
        elevations_deg: beam elevations (degrees), sorted ascending: ring i = elevation i.
        azimuth_step_deg: horizontal angle between two firings of one beam at ``rate_hz``.
        range_accuracy_m: the data sheet's range accuracy, used as the default 1-sigma noise.
        min_range_m, max_range_m: returns closer or farther are not reported.
        rate_hz: spin rate the azimuth step refers to.
    """

    name: str
    label: str
    elevations_deg: tuple[float, ...]
    azimuth_step_deg: float
    range_accuracy_m: float
    min_range_m: float = 0.5
    max_range_m: float = 100.0
    rate_hz: float = 10.0

    @property
    def n_beams(self) -> int:
        return len(self.elevations_deg)

    @property
    def n_columns(self) -> int:
        """Firings per beam and sweep (360 deg / azimuth step)."""
        return int(round(360.0 / self.azimuth_step_deg))

    @property
    def elevation_range_deg(self) -> tuple[float, float]:
        return float(self.elevations_deg[0]), float(self.elevations_deg[-1])

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "label": self.label,
            "n_beams": self.n_beams,
            "elevations_deg": [round(float(e), 4) for e in self.elevations_deg],
            "azimuth_step_deg": self.azimuth_step_deg,
            "n_columns": self.n_columns,
            "range_accuracy_m": self.range_accuracy_m,
            "min_range_m": self.min_range_m,
            "max_range_m": self.max_range_m,
            "rate_hz": self.rate_hz,
        }


def _uniform(lo: float, hi: float, n: int) -> tuple[float, ...]:
    return tuple(float(v) for v in np.linspace(lo, hi, n))


def _hdl64_elevations() -> tuple[float, ...]:
    upper = np.linspace(2.0, -8.33, 32)  # upper block, 1/3 deg apart
    lower = np.linspace(-8.83, -24.9, 32)  # lower block, ~0.52 deg apart
    return tuple(float(v) for v in np.sort(np.concatenate([upper, lower])))


LIDAR_MODELS: dict[str, LidarModel] = {
    m.name: m
    for m in (
        LidarModel("vlp16", "Velodyne VLP-16 (Puck)", _uniform(-15.0, 15.0, 16), 0.2, 0.03),
        LidarModel(
            "rs16", "RoboSense RS-LiDAR-16", _uniform(-15.0, 15.0, 16), 0.2, 0.02, 0.4, 150.0
        ),
        LidarModel(
            "hdl32",
            "Velodyne HDL-32E",
            tuple(float(v) for v in -30.67 + 4.0 / 3.0 * np.arange(32)),
            0.16,
            0.02,
            1.0,
            100.0,
        ),
        LidarModel(
            "hdl64", "Velodyne HDL-64E", _hdl64_elevations(), 360.0 / 2083, 0.02, 0.9, 120.0
        ),
        LidarModel(
            "os1-64", "Ouster OS1-64", _uniform(-16.6, 16.6, 64), 360.0 / 1024, 0.03, 0.3, 120.0
        ),
    )
}


def get_lidar_model(name: str) -> LidarModel:
    """The model called ``name`` (case-insensitive; ``os1_64``/``os164`` accepted)."""
    key = name.lower().replace("_", "-")
    if key == "os164":
        key = "os1-64"
    if key not in LIDAR_MODELS:
        raise ConfigError(f"unknown LiDAR model {name!r}, expected one of {sorted(LIDAR_MODELS)}")
    return LIDAR_MODELS[key]


def scan_directions(
    model: LidarModel,
    elevations_deg: np.ndarray | None = None,
    azimuth_phase_deg: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The unit ray of every firing of one sweep, in firing order (column by column).

    Args:
        model: the LiDAR.
        elevations_deg: (B,) per-beam elevations to use instead of the nominal ones (e.g. with
            per-beam calibration offsets), ring order.
        azimuth_phase_deg: where the first column sits within one azimuth step.
    Returns:
        directions: (B * C, 3) float64 unit vectors, LiDAR frame;
        ring: (B * C,) uint16 ring index (0 = lowest beam);
        time_s: (B * C,) float32 firing time from the start of the sweep (seconds).
    """
    elev = np.radians(
        np.asarray(model.elevations_deg if elevations_deg is None else elevations_deg, float)
    )
    if elev.shape != (model.n_beams,):
        raise ConfigError(f"{model.name}: expected {model.n_beams} elevations, got {elev.shape}")
    n_cols = model.n_columns
    step = np.radians(360.0 / n_cols)
    col = np.arange(n_cols)
    # Clockwise from the rear: azimuth = pi - (k + phase) * step.
    azimuth = np.pi - (col + azimuth_phase_deg / np.degrees(step)) * step
    az, el = np.meshgrid(azimuth, elev, indexing="ij")  # (C, B): column-major firing order
    cos_el = np.cos(el)
    directions = np.stack([cos_el * np.cos(az), cos_el * np.sin(az), np.sin(el)], axis=-1)
    ring = np.broadcast_to(np.arange(model.n_beams, dtype=np.uint16), az.shape)
    time_s = np.broadcast_to((col / (n_cols * model.rate_hz))[:, None], az.shape)
    return directions.reshape(-1, 3), ring.reshape(-1).copy(), time_s.reshape(-1).astype("f4")
