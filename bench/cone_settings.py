"""Settings of the cone-distance benchmark: distance bins and the thresholds of the
table-quality findings."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidarcam.errors import ConfigError


@dataclass(frozen=True)
class ConeBenchSettings:
    """Settings of the cone benchmark (dumped next to every output).

    Attributes:
        bins_m: true-distance bin edges for ``by_distance``, increasing, metres; the last
            bin is open-ended ([10, inf) by default).
        sensor_name: sensor name for pairs tables (default: the file stem).
        per_table: keep each table's sensors apart (``<sensor> (<file stem>)``) instead of
            merging them by name.
        error_tolerance_m: a table error agrees with the recomputed one within this.
        distance_tolerance_m: a distance column agrees with hypot(x, y) within this.
        mirror_max_ratio: flipping a coordinate's sign must cut the 2-D error below this
            fraction of the unflipped error ...
        mirror_min_gain_m: ... and by at least this many metres.
        fraction_max: a coordinate column equal to ``k`` times another column of the same
            sensor (to the rounding of its decimals) with ``|k|`` at most this is implausible.
        min_rows: rows needed before a whole column is judged (proportional columns,
            error-sign trend).
        flip_sigma: a signed error whose residual from the sensor's robust trend exceeds this
            many robust standard deviations ...
        flip_max_ratio: ... and whose residual with the sign flipped is below this fraction
            of it ...
        flip_min_gain_m: ... by at least this many metres, is reported as flipped, if at
            least ``flip_min_share`` of the sensor's errors have the sign of the trend there.
        figures: write the PNG figures.
    """

    bins_m: tuple[float, ...] = (0.0, 5.0, 10.0)
    sensor_name: str | None = None
    per_table: bool = False
    error_tolerance_m: float = 0.015
    distance_tolerance_m: float = 0.02
    mirror_max_ratio: float = 0.5
    mirror_min_gain_m: float = 0.25
    fraction_max: float = 0.5
    min_rows: int = 4
    flip_sigma: float = 3.0
    flip_max_ratio: float = 0.25
    flip_min_gain_m: float = 0.25
    flip_min_share: float = 0.8
    figures: bool = True

    def __post_init__(self) -> None:
        bins = tuple(float(b) for b in self.bins_m)
        object.__setattr__(self, "bins_m", bins)
        if not bins or any(not np.isfinite(b) or b < 0 for b in bins):
            raise ConfigError(f"bins_m must be finite distances >= 0, got {self.bins_m}")
        if any(b >= c for b, c in zip(bins, bins[1:])):
            raise ConfigError(f"bins_m must be strictly increasing, got {self.bins_m}")
        for name in (
            "error_tolerance_m",
            "distance_tolerance_m",
            "mirror_max_ratio",
            "mirror_min_gain_m",
            "fraction_max",
            "flip_sigma",
            "flip_max_ratio",
            "flip_min_gain_m",
            "flip_min_share",
        ):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ConfigError(f"{name} must be > 0, got {value}")
        if self.flip_min_share > 1:
            raise ConfigError(f"flip_min_share must be <= 1, got {self.flip_min_share}")
        if self.min_rows < 2:
            raise ConfigError(f"min_rows must be >= 2, got {self.min_rows}")
