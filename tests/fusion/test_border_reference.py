"""The compiled extend_past_border against the numpy implementation it replaced (kept
here): the same positions on random scenes, every side and band case."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.camera import CameraModel
from lidarcam.fusion.border import border_sides, extend_past_border
from lidarcam.fusion.clusters import range_adaptive_clusters

CAMERA = CameraModel.pinhole([[500, 0, 320], [0, 500, 240], [0, 0, 1]], 640, 480)


def _norms(p):
    return np.sqrt(p[:, 0] * p[:, 0] + p[:, 1] * p[:, 1] + p[:, 2] * p[:, 2])


def reference_extend_past_border(
    object_ref, beyond_ref, beyond_uv, box, camera, max_extent_m, cluster, object_uv=None
):
    left, right = border_sides(box, camera)
    if object_ref.shape[0] == 0 or beyond_ref.shape[0] == 0 or not (left or right):
        return np.zeros(0, np.int64)
    u, v = beyond_uv[:, 0], beyond_uv[:, 1]
    r_obj = _norms(object_ref)
    r = _norms(beyond_ref)
    side = (u < 0) if left and not right else (u >= camera.width) if right and not left else True
    within = side & (v >= box[1]) & (v <= box[3])
    within &= (r >= r_obj.min() - max_extent_m) & (r <= r_obj.max() + max_extent_m)
    for i in range(3):
        c = object_ref[:, i]
        b = beyond_ref[:, i]
        within &= (b >= c.min() - max_extent_m) & (b <= c.max() + max_extent_m)
    near = np.flatnonzero(within)
    if near.size == 0:
        return near.astype(np.int64)
    band = object_ref
    if object_uv is not None:
        w = box[2] - box[0]
        u_obj = object_uv[:, 0]
        edge = (u_obj <= box[0] + 0.25 * w) if left else np.zeros(len(u_obj), bool)
        if right:
            edge |= u_obj >= box[2] - 0.25 * w
        if np.count_nonzero(edge) >= 3:
            band = object_ref[edge]
    labels = cluster(np.vstack([band, beyond_ref[near]]))
    own = np.bincount(labels[: band.shape[0]]).argmax()
    return near[labels[band.shape[0] :] == own].astype(np.int64)


def cluster(q):
    return range_adaptive_clusters(q, 0.22)


def random_scene(rng):
    """An object (a few blobs, pixels across its box) and points past both borders (blobs
    near the object and far, pixels left and right of the image, rows in and out of the box)."""
    k = int(rng.integers(1, 300))
    centre = rng.uniform([-8, -1, 4], [8, 1, 25])
    obj = centre + rng.normal(0, rng.uniform(0.1, 1.5), (k, 3))
    m = int(rng.integers(1, 600))
    beyond = centre + rng.uniform(-1, 1, 3) * 3 + rng.normal(0, rng.uniform(0.2, 4.0), (m, 3))
    x1 = float(rng.choice([0.0, 1.5, 50.0, rng.uniform(0, 300)]))
    x2 = float(rng.choice([639.0, 640.0, x1 + rng.uniform(5, 300)]))
    y1 = float(rng.uniform(0, 300))
    box = (x1, y1, max(x2, x1 + 1), y1 + float(rng.uniform(5, 180)))
    obj_uv = np.column_stack([rng.uniform(box[0], box[2], k), rng.uniform(box[1], box[3], k)])
    beyond_uv = np.column_stack(
        [
            np.where(rng.random(m) < 0.5, -rng.uniform(0, 200, m), 640 + rng.uniform(0, 200, m)),
            rng.uniform(-20, 500, m),
        ]
    )
    return obj, beyond, beyond_uv, box, float(rng.uniform(0.5, 6.0)), obj_uv


def test_extend_past_border_matches_the_numpy_implementation(rng):
    taken = 0
    for trial in range(150):
        obj, beyond, beyond_uv, box, extent, obj_uv = random_scene(rng)
        for uv in (obj_uv, None):
            expected = reference_extend_past_border(
                obj, beyond, beyond_uv, box, CAMERA, extent, cluster, uv
            )
            got = extend_past_border(obj, beyond, beyond_uv, box, CAMERA, extent, cluster, uv)
            assert got.dtype == np.int64 and np.array_equal(got, expected), trial
            taken += expected.size
    assert taken > 0


def test_the_cluster_function_must_label_every_point():
    obj = np.array([[0.0, 0.0, 5.0], [0.1, 0.0, 5.0]])
    beyond = np.array([[-0.5, 0.0, 5.0]])
    uv = np.array([[-5.0, 240.0]])
    box = (0.0, 200.0, 100.0, 280.0)
    ok = extend_past_border(obj, beyond, uv, box, CAMERA, 2.0, lambda q: np.zeros(len(q), int))
    assert ok.tolist() == [0]
    with pytest.raises(ValueError, match="one non-negative label per point"):
        extend_past_border(obj, beyond, uv, box, CAMERA, 2.0, lambda q: np.zeros(1, np.int64))
    with pytest.raises(ValueError, match="one non-negative label per point"):
        extend_past_border(obj, beyond, uv, box, CAMERA, 2.0, lambda q: -np.ones(len(q), int))
