"""The common terms of the predicted accuracy's noise model (:mod:`.predicted`): errors every
capture shares, which no number of captures averages away (``COMMON_NAMES``): a LiDAR range
offset along every ray, a depth scale of the camera's boards against the LiDAR's, an offset
along the board normal growing with the view angle.

Their estimate ``g`` (fitted with the extrinsic to the captures' offsets, covariance
``cov_g``) is noisy, most of all along what the captures cannot tell from the extrinsic (a
range offset from tz when the boards face the camera). What is counted of them is their
second moment, shrunk by what noise alone would give (:func:`common_moment`): with
z^2 = g^T cov_g^-1 g, chi2 with p degrees of freedom when the terms are 0 and of mean
p + (the true terms' share) otherwise, ``(1 - p / z^2)+ g g^T``, along ``g`` only (the
clipped ``g g^T - cov_g`` added back noise along every direction the captures leave open:
on simulated captures 2-5x too much tz variance).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

COMMON_NAMES = ("range_offset_m", "depth_scale", "view_offset_m")


def common_moment(g: np.ndarray, cov_g: np.ndarray, keep: Sequence[int] | None = None):
    """(3, 3) the shrunk second moment of the common terms ``g`` (3,) with covariance
    ``cov_g`` (3, 3), over the terms ``keep`` only (indices into ``COMMON_NAMES``, default
    all; the others' rows and columns 0, the shrinkage over the kept ones). None for ``g``
    None."""
    if g is None:
        return None
    g = np.asarray(g, dtype=np.float64).reshape(-1)
    keep = np.arange(g.size) if keep is None else np.asarray(keep, dtype=int)
    out = np.zeros((g.size, g.size))
    if keep.size == 0:
        return out
    gk = g[keep]
    ck = np.asarray(cov_g, dtype=np.float64)[np.ix_(keep, keep)]
    z2 = float(gk @ np.linalg.pinv(ck, rcond=1e-10) @ gk)
    shrink = max(0.0, 1.0 - keep.size / max(z2, 1e-300))
    out[np.ix_(keep, keep)] = shrink * np.outer(gk, gk)
    return out
