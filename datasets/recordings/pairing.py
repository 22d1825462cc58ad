"""Image <-> LiDAR sweep pairing by timestamp.

Each image is paired with the sweep whose (latency-corrected) stamp is nearest, when the
residual is within the tolerance (default: half the slower sensor's period); every sweep is
used at most once (the image nearest to it wins). Latency offsets are subtracted from each
sensor's stamps first (``t_true = t_stamp - latency``): a camera driver that stamps on
arrival 30 ms after exposure has ``camera_latency_s = 0.03``; a detector's latency belongs
to the camera's side the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidarcam.errors import ConfigError, DataError


@dataclass(frozen=True)
class PairingSettings:
    """Attributes:
    tolerance_s: largest |image - sweep| stamp difference of a pair (seconds); 0 = half
        the slower sensor's median period.
    camera_latency_s, lidar_latency_s: subtracted from each sensor's stamps (seconds).
    """

    tolerance_s: float = 0.0
    camera_latency_s: float = 0.0
    lidar_latency_s: float = 0.0

    def __post_init__(self):
        for name in ("tolerance_s", "camera_latency_s", "lidar_latency_s"):
            v = getattr(self, name)
            if not np.isfinite(v):
                raise ConfigError(f"{name} must be finite, got {v}")
        if self.tolerance_s < 0:
            raise ConfigError(f"tolerance_s must be >= 0, got {self.tolerance_s}")


@dataclass(frozen=True)
class Pairing:
    """Result: ``pairs`` (image index, sweep index, residual s = image - sweep, after the
    latencies), the tolerance used, and the unpaired images with reasons."""

    pairs: list[tuple[int, int, float]]
    tolerance_s: float
    unpaired: dict[int, str]

    @property
    def residuals_s(self) -> np.ndarray:
        return np.array([r for _, _, r in self.pairs], dtype=np.float64)

    def summary(self) -> dict:
        r = self.residuals_s
        return {
            "pairs": len(self.pairs),
            "unpaired_images": len(self.unpaired),
            "tolerance_s": self.tolerance_s,
            "residual_median_s": float(np.median(r)) if r.size else None,
            "residual_abs_max_s": float(np.abs(r).max()) if r.size else None,
        }


def median_period_s(stamps_ns: np.ndarray) -> float | None:
    """Median spacing (seconds) of sorted stamps; None with fewer than two."""
    s = np.sort(np.asarray(stamps_ns, dtype=np.int64))
    if s.size < 2:
        return None
    d = np.diff(s)
    d = d[d > 0]
    return float(np.median(d)) * 1e-9 if d.size else None


def check_monotonic(stamps_ns, source: str) -> list[str]:
    """Per-item reasons for stamps that go back in time or repeat (empty when monotonic)."""
    s = np.asarray(stamps_ns, dtype=np.int64)
    bad = np.flatnonzero(np.diff(s) <= 0) + 1
    return [
        f"{source} message {i}: stamp {s[i] * 1e-9:.6f} s is not after the previous "
        f"({s[i - 1] * 1e-9:.6f} s)"
        for i in bad
    ]


def pair_by_stamp(
    image_stamps_ns, sweep_stamps_ns, settings: PairingSettings = PairingSettings()
) -> Pairing:
    """Pair images with sweeps by stamp (any order in; indices refer to the inputs).

    Raises:
        DataError: no stamps on a side.
    """
    img = np.asarray(image_stamps_ns, dtype=np.int64).reshape(-1)
    swp = np.asarray(sweep_stamps_ns, dtype=np.int64).reshape(-1)
    if img.size == 0 or swp.size == 0:
        raise DataError(f"pairing: {img.size} image and {swp.size} sweep stamps: need both")
    tol = settings.tolerance_s
    if tol == 0:
        periods = [p for p in (median_period_s(img), median_period_s(swp)) if p]
        tol = 0.5 * max(periods) if periods else 0.05
    # latency-corrected times relative to a common origin (float64 s keeps ~ns precision)
    origin = int(min(img.min(), swp.min()))
    t_img = (img - origin) * 1e-9 - settings.camera_latency_s
    t_swp = (swp - origin) * 1e-9 - settings.lidar_latency_s
    order = np.argsort(t_swp, kind="stable")
    sorted_swp = t_swp[order]
    pos = np.searchsorted(sorted_swp, t_img)
    best: dict[int, tuple[int, float]] = {}  # sweep -> (image, residual)
    unpaired: dict[int, str] = {}
    for i, (t, p) in enumerate(zip(t_img, pos)):
        cands = [k for k in (p - 1, p) if 0 <= k < sorted_swp.size]
        k = min(cands, key=lambda k: abs(t - sorted_swp[k]))
        resid = float(t - sorted_swp[k])
        if abs(resid) > tol:
            unpaired[i] = (
                f"no LiDAR sweep within {tol * 1e3:.1f} ms (nearest {resid * 1e3:+.1f} ms)"
            )
            continue
        j = int(order[k])
        if j in best and abs(best[j][1]) <= abs(resid):
            unpaired[i] = f"its nearest sweep ({resid * 1e3:+.1f} ms) is nearer another image"
            continue
        if j in best:
            unpaired[best[j][0]] = "its nearest sweep is nearer another image"
        best[j] = (i, resid)
    pairs = sorted((i, j, r) for j, (i, r) in best.items())
    return Pairing(pairs, float(tol), dict(sorted(unpaired.items())))


def residual_histogram(pairing: Pairing, path, title: str = "image - sweep stamp residuals"):
    """PNG histogram of the pairs' residual offsets (ms), with the tolerance marked."""
    from lidarcam.figures import pyplot
    from lidarcam.io import save_figure

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.2))
    r = pairing.residuals_s * 1e3
    tol = pairing.tolerance_s * 1e3
    ax.hist(r, bins=max(10, min(60, r.size // 3 or 10)), range=(-tol, tol), color="tab:blue")
    for x in (-tol, tol):
        ax.axvline(x, color="tab:red", ls="--", lw=1)
    med = f"{np.median(r):+.1f}" if r.size else "n/a"
    ax.set_xlabel("image stamp - sweep stamp (ms, after latencies)")
    ax.set_ylabel("pairs")
    ax.set_title(f"{title}: {r.size} pairs, median {med} ms")
    fig.tight_layout()
    out = save_figure(fig, path)
    plt.close(fig)
    return out
