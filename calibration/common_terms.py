"""The common terms of the predicted accuracy's noise model (:mod:`.predicted`): errors every
capture shares, which no number of captures averages away (``COMMON_NAMES``): a LiDAR range
offset along every ray, a depth scale of the camera's boards against the LiDAR's, an offset
along the board normal growing with the view angle.

Their estimate ``g`` (fitted with the extrinsic to the captures' offsets, covariance
``cov_g``) is noisy, most of all along what the captures cannot tell apart (a range offset
from a depth scale when the boards stand at similar distances, either from tz when they face
the camera). What is counted of them (:func:`common_moment`) is ``m m^T``, ``m`` the
empirical-Bayes posterior mean of the terms: a prior N(0, tau^2 diag(cov_g)) (independent
terms, each on the scale of its own noise: unit-free), tau^2 the maximum of the marginal
likelihood of ``g`` ~ N(0, tau^2 diag(cov_g) + cov_g). It shrinks ``g`` most along the
combinations its noise dominates, and is 0 when ``g`` is what noise alone gives.

Measured (``scripts/bench_predicted_sigma.py``, 40 seeds, 4 captures of a 64-ring LiDAR):
the earlier rule, ``(1 - p / z^2)+ g g^T`` with z^2 = g^T cov_g^-1 g, shrank along ``g`` by
one factor for all directions: a signal in the well-determined ones kept ``z^2`` large and
with it the noise along the weak one, 85 % of tz's predicted variance and tz's sigma 1.6x
too cautious. Counting the posterior spread too (``m m^T + P``) lowered tz's RMS of
error / sigma 1.04-1.27x at 4-6 captures (down to 0.69); the clipped ``g g^T - cov_g``
added noise back along every open direction (2-5x too much tz variance).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

COMMON_NAMES = ("range_offset_m", "depth_scale", "view_offset_m")


def common_moment(g: np.ndarray, cov_g: np.ndarray, keep: Sequence[int] | None = None):
    """(3, 3) what is counted of the common terms ``g`` (3,) with covariance ``cov_g``
    (3, 3): ``m m^T``, ``m`` their empirical-Bayes posterior mean (module docstring), over
    the terms ``keep`` only (indices into ``COMMON_NAMES``, default all; the others' rows and
    columns 0, and so are a term's without noise: not determined). None for ``g`` None."""
    if g is None:
        return None
    g = np.asarray(g, dtype=np.float64).reshape(-1)
    cov_g = np.asarray(cov_g, dtype=np.float64)
    keep = np.arange(g.size) if keep is None else np.asarray(keep, dtype=int)
    keep = keep[np.isfinite(np.diag(cov_g)[keep]) & (np.diag(cov_g)[keep] > 0)]
    out = np.zeros((g.size, g.size))
    if keep.size == 0:
        return out
    sd = np.sqrt(np.diag(cov_g)[keep])
    corr = cov_g[np.ix_(keep, keep)] / np.outer(sd, sd)  # the noise of g / sd
    lam, U = np.linalg.eigh((corr + corr.T) / 2)
    lam = np.maximum(lam, 1e-12 * max(float(lam.max()), 1e-300))
    a2 = (U.T @ (g[keep] / sd)) ** 2
    # the prior's tau^2 (in units of each term's noise variance): the marginal likelihood's
    # maximum over a grid reaching well past the largest signal
    top = np.log10(max(10.0 * float(a2.sum()), 10.0))
    tau2 = np.r_[0.0, np.logspace(-3, top, 241)]
    tot = tau2[:, None] + lam[None, :]
    ll = -0.5 * (np.log(tot) + a2[None, :] / tot).sum(axis=1)
    t2 = float(tau2[int(np.argmax(ll))])
    m = sd * (U @ (t2 / (t2 + lam) * (U.T @ (g[keep] / sd))))
    out[np.ix_(keep, keep)] = np.outer(m, m)
    return out
