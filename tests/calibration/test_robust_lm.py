"""The robust Levenberg-Marquardt of the joint refinement on small problems."""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix

from lidarcam.calibration.robust_lm import robust_lm


def test_linear_least_squares_solved_exactly():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(40, 3))
    x_true = np.array([1.0, -2.0, 0.5])
    y = A @ x_true + rng.normal(0, 0.01, 40)
    x, r, Jw, cost = robust_lm(
        lambda v: A @ v - y, lambda v: csr_matrix(A), np.zeros(3), "linear", 1.0
    )
    assert np.allclose(x, np.linalg.lstsq(A, y, rcond=None)[0], atol=1e-8)
    assert np.isclose(cost, 0.5 * (r**2).sum()) and Jw.shape == (40, 3)


def test_huber_resists_outliers():
    rng = np.random.default_rng(1)
    A = np.c_[np.ones(60), np.linspace(-1, 1, 60)]
    y = A @ [0.3, 2.0] + rng.normal(0, 0.01, 60)
    y[::10] += 5.0  # six gross outliers
    plain, *_ = robust_lm(lambda v: A @ v - y, lambda v: csr_matrix(A), np.zeros(2), "linear", 1)
    robust, *_ = robust_lm(lambda v: A @ v - y, lambda v: csr_matrix(A), np.zeros(2), "huber", 0.03)
    assert np.abs(robust - [0.3, 2.0]).max() < 0.02 < np.abs(plain - [0.3, 2.0]).max()
