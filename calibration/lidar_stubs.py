"""Stub rings: what a post, a tripod leg or a hand leaves where it crosses the plane of the
board it holds: a short run on a scan line beyond the board's own rings, which a rectangle
fit that must hold every point would stretch to include. :func:`stub_rings` finds the
suspects (the outermost rings whose runs end well inside a neighbour's at both ends);
:func:`board_explains_stub` tells a board's own corner ring (some placement of the board
makes it end on the board's edges) from a stub that no placement explains.

Pure functions on in-plane coordinates (metres) and LiDAR points.
"""

from __future__ import annotations

import numpy as np

# A stub: an outermost ring whose run ends this far (and 3 azimuth steps) inside a
# neighbour's run at both ends; at most this many per end of the board.
STUB_GAP_M = 0.05
MAX_STUB_RINGS = 3
PLACEMENT_STEP_M = 0.005  # the grid of board placements tried for a stub ring
PLACEMENT_SLACK_M = 0.01  # how far the kept points may lie outside such a placement
PLACEMENT_TURN_DEG = 3  # placements turned by up to this from the refitted angle (1 deg steps)


def stub_rings(
    pts: np.ndarray, q: np.ndarray, rings: np.ndarray, normal: np.ndarray, basis: np.ndarray
):
    """The outermost rings of a board candidate that are stubs: a run whose two ends both lie
    inside the run of one of the next ``MAX_STUB_RINGS`` rings inwards by more than
    ``STUB_GAP_M`` (and 3 azimuth steps). A board's corner ring can be one too: see
    :func:`board_explains_stub`.

    Args:
        pts: (K, 3) the candidate's points (LiDAR frame, sensor at the origin, spinning
            about its z axis); ``q`` (K, 2) their plane coordinates; ``rings`` (K,) labels.
        normal, basis: (3,) the plane's unit normal and (2, 3) its in-plane axes (those of
            ``q``).

    Returns:
        ``(low, high, directions, gap_m)``: the stub ring labels at each end of the board
        across its rings (outermost first), each ring's (2,) unit direction in the plane
        coordinates and the gap used.
    """
    ids, inv = np.unique(rings, return_inverse=True)
    if len(ids) < 3:
        return [], [], {}, STUB_GAP_M
    n = np.bincount(inv, minlength=len(ids)).astype(np.float64)
    mean_p = np.stack([np.bincount(inv, pts[:, k], len(ids)) for k in range(3)], axis=1)
    mean_q = np.stack([np.bincount(inv, q[:, k], len(ids)) for k in range(2)], axis=1)
    mean_p, mean_q = mean_p / n[:, None], mean_q / n[:, None]
    # the scan line's direction in the plane: d/d(azimuth) of the ray-plane intersection
    # (from the geometry, so a run of one or two points has one too)
    v = mean_p / np.linalg.norm(mean_p, axis=1, keepdims=True)
    dv = np.stack([-v[:, 1], v[:, 0], np.zeros(len(v))], axis=1)
    tangent = (dv * (v @ normal)[:, None] - v * (dv @ normal)[:, None]) @ basis.T
    norm = np.linalg.norm(tangent, axis=1)
    if np.any(norm < 1e-12):
        return [], [], {}, STUB_GAP_M
    u = tangent / norm[:, None]
    u *= np.where(u @ u[np.argmax(n)] < 0, -1.0, 1.0)[:, None]
    across = np.array([-u.mean(axis=0)[1], u.mean(axis=0)[0]])
    order = np.argsort(mean_q @ across)

    def span(i: int, j: int) -> tuple[float, float]:  # ring j's run along ring i's line
        s = (q[inv == j] - mean_q[i]) @ u[i]
        return float(s.min()), float(s.max())

    spans = [span(i, i) for i in range(len(ids))]
    steps = [(hi - lo) / (c - 1) for (lo, hi), c in zip(spans, n) if c >= 3]
    gap = max(STUB_GAP_M, 3.0 * float(np.median(steps))) if steps else STUB_GAP_M

    def stubs(seq) -> list:
        out = []
        for k, i in enumerate(seq[:MAX_STUB_RINGS]):
            lo, hi = spans[i]
            inner = [span(i, j) for j in seq[k + 1 : k + 1 + MAX_STUB_RINGS]]
            if not any(lo - a > gap and b - hi > gap for a, b in inner):
                break
            out.append(ids[i])
        return out

    return stubs(list(order)), stubs(list(order[::-1])), dict(zip(ids, u)), gap


def board_explains_stub(
    k: np.ndarray, m: np.ndarray, u: np.ndarray, half: np.ndarray, gap: float
) -> bool:
    """Whether some placement of the board makes the stub points ``m`` (M, 2) a ring of it.

    Placements: a rectangle of half sizes ``half`` near the axes of the 2-D coordinates
    (within ``PLACEMENT_TURN_DEG``: the refitted angle is uncertain), holding all the kept
    points ``k`` (K, 2) to within ``PLACEMENT_SLACK_M`` (every such position on a
    ``PLACEMENT_STEP_M`` grid, also along directions the rings leave free); a board smaller
    than the kept points' extent (a real beam's footprint) is grown to it. A ring of it: the
    stub's points inside (within ``PLACEMENT_STEP_M``), the points ``gap`` beyond either end
    of its run along ``u`` (2,) outside, and at one end at least clearly so (by
    ``PLACEMENT_SLACK_M`` more than the end itself): a ring ends where it leaves the board,
    not alongside an edge it runs parallel to.
    """
    u = u / max(float(np.linalg.norm(u)), 1e-12)
    half = np.maximum(half, (k.max(axis=0) - k.min(axis=0)) / 2.0)
    run = m @ u
    ends = np.stack([m[np.argmin(run)], m[np.argmax(run)]])
    probes = ends + np.array([[-gap], [gap]]) * u
    for turn in np.radians(np.arange(-PLACEMENT_TURN_DEG, PLACEMENT_TURN_DEG + 0.5, 1.0)):
        c, s = np.cos(turn), np.sin(turn)
        rot = np.array([[c, s], [-s, c]])
        kr, mr, er, pr = k @ rot.T, m @ rot.T, ends @ rot.T, probes @ rot.T
        lo = kr.max(axis=0) - half - PLACEMENT_SLACK_M  # the centres that hold every kept point
        hi = kr.min(axis=0) + half + PLACEMENT_SLACK_M
        mid = (lo + hi) / 2.0
        lo, hi = np.minimum(lo, mid), np.maximum(hi, mid)
        n = np.clip(np.ceil((hi - lo) / PLACEMENT_STEP_M).astype(int) + 1, 1, 100)
        grid = np.stack(
            np.meshgrid(np.linspace(lo[0], hi[0], n[0]), np.linspace(lo[1], hi[1], n[1])), -1
        ).reshape(-1, 2)
        d_probe, d_end = placement_sdf(pr, grid, half), placement_sdf(er, grid, half)
        ok = (placement_sdf(mr, grid, half) <= PLACEMENT_STEP_M).all(axis=1)
        ok &= (d_probe > 0.0).all(axis=1)
        ok &= (d_probe - d_end > PLACEMENT_SLACK_M).any(axis=1)
        if ok.any():
            return True
    return False


def placement_sdf(p: np.ndarray, centres: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(G, P) signed distance (metres, > 0 outside) of points ``p`` (P, 2) to axis-aligned
    rectangles of half sizes ``half`` (2,) centred at ``centres`` (G, 2)."""
    a = np.abs(p[None] - centres[:, None]) - half
    outside = np.hypot(np.maximum(a[..., 0], 0.0), np.maximum(a[..., 1], 0.0))
    return outside + np.minimum(np.maximum(a[..., 0], a[..., 1]), 0.0)
