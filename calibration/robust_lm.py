"""Levenberg-Marquardt on iteratively re-weighted residuals with a robust loss, for problems
with a sparse Jacobian of a few hundred columns (the joint refinement, :mod:`.joint`)."""

from __future__ import annotations

import numpy as np

from .residuals import loss_rho, loss_weights


def robust_lm(fun, jac, x0, loss: str, f_scale: float, max_iter: int = 60, tol: float = 1e-10):
    """Levenberg-Marquardt on iteratively re-weighted residuals (robust ``loss`` at
    ``f_scale``, scipy's definitions): minimises 0.5 f_scale^2 sum rho((r / f_scale)^2).

    Made for the joint problem: a sparse Jacobian with a few hundred columns, whose normal
    matrix is small and solved directly (scipy's sparse 'trf' takes inexact steps and
    converges slowly along weakly determined directions such as a common range offset).

    Returns:
        (x, residuals at x, the loss-weighted Jacobian (sparse) at x, cost at x).
    """
    from scipy.sparse import diags

    def cost_of(r):
        return 0.5 * f_scale**2 * float(loss_rho((r / f_scale) ** 2, loss).sum())

    x = np.asarray(x0, dtype=np.float64).copy()
    r = fun(x)
    cost = cost_of(r)
    lam = 1e-4
    for _ in range(max_iter):
        w = np.sqrt(loss_weights((r / f_scale) ** 2, loss))
        Jw = diags(w) @ jac(x)
        H = (Jw.T @ Jw).toarray()
        g = Jw.T @ (r * w)
        d = np.maximum(np.diag(H), 1e-12)
        improved = False
        for _ in range(10):
            try:
                dx = -np.linalg.solve(H + lam * np.diag(d), g)
            except np.linalg.LinAlgError:
                lam *= 10
                continue
            r_new = fun(x + dx)
            cost_new = cost_of(r_new)
            if cost_new <= cost:
                improved = True
                break
            lam *= 10
        if not improved:
            break
        x, r, drop, cost = x + dx, r_new, cost - cost_new, cost_new
        lam = max(lam / 10, 1e-9)
        if drop <= tol * max(cost, 1e-300) or np.abs(dx).max() < 1e-12:
            break
    w = np.sqrt(loss_weights((r / f_scale) ** 2, loss))
    return x, r, (diags(w) @ jac(x)).tocsr(), cost
