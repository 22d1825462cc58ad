"""Choosing each box's cluster: range splits, the depth cue, the best cluster of a frustum,
greedy ownership between boxes."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.fusion.selection import (
    assign_clusters,
    box_frustum,
    choose_cluster,
    range_split,
    strict_depth_weight,
)
from lidarcam.fusion.settings import FusionSettings

FY = 700.0
SETTINGS = FusionSettings()


def scene(rng):
    """A car (cluster 0, 10 m) filling a box whose height says 10 m, and a pole (cluster 1,
    5 m) in front of it: camera-like frame, z forward, metres; pixels by a pinhole fy=700."""
    car = np.column_stack(
        [rng.uniform(-0.8, 0.8, 200), rng.uniform(-0.7, 0.8, 200), rng.uniform(10, 10.4, 200)]
    )
    pole = np.column_stack([rng.normal(0.2, 0.02, 8), rng.uniform(-0.7, 0.8, 8), np.full(8, 5.0)])
    P = np.vstack([car, pole])
    uv = FY * P[:, :2] / P[:, 2:3] + [300.0, 200.0]
    labels = np.array([0] * 200 + [1] * 8, dtype=np.int64)
    height_px = FY * 1.53 / 10.0  # the car prior's height at 10 m
    box = (300 - 0.8 * FY / 10, 200 - 0.7 * FY / 10, 300 + 0.8 * FY / 10, 200 - 0.7 * FY / 10)
    box = (box[0] - 2, box[1] - 2, box[2] + 2, box[1] + height_px + 2)
    return P, uv, labels, box


def test_range_split_at_gaps():
    ranges = np.array([10.0, 12.0, 10.1, 12.1, 10.2])
    assert range_split(ranges, 0.5).tolist() == [0, 1, 0, 1, 0]
    assert range_split(np.array([100.0, 100.6, 104.0]), 0.5).tolist() == [0, 0, 1]  # 3 %


def test_strict_depth_weight():
    assert strict_depth_weight((np.zeros(0, np.int64), 1.0, 0.0, 0.0), SETTINGS) == 0.0
    assert strict_depth_weight((np.array([3]), 1.0, 1.0, 0.0), SETTINGS) == 1.0
    weight = strict_depth_weight((np.array([3]), 1.0, 1.0, SETTINGS.depth_sigma), SETTINGS)
    assert weight == pytest.approx(np.exp(-0.5))


def test_the_car_not_the_pole_explains_the_box(rng):
    P, uv, labels, box = scene(rng)
    idx = np.arange(len(P))
    frustum = box_frustum(idx, box, P, uv, labels, SETTINGS)
    chosen, weight, score, log_ratio, runner_up, runner_up_range, note = choose_cluster(
        frustum, box, "Car", FY, SETTINGS, np.zeros(len(P), bool)
    )
    assert set(chosen.tolist()) <= set(range(200)) and chosen.size > 150
    assert weight > 0.9 and score > 0 and abs(log_ratio) < 0.1
    # The pole in front is the runner-up, far behind in score, at its own range.
    assert 0 < runner_up < 0.3 * score and runner_up_range < 9.0 and note is None
    owned = np.zeros(len(P), bool)
    owned[:200] = True  # the car taken by another box: the pole is what is left
    rest = choose_cluster(frustum, box, "Car", FY, SETTINGS, owned)[0]
    assert set(rest.tolist()) <= set(range(200, 208))
    far_box = (0.0, 0.0, 10.0, 10.0)
    assert box_frustum(idx, far_box, P, uv, labels, SETTINGS) is None
    assert choose_cluster(None, far_box, "Car", FY, SETTINGS, owned)[0].size == 0


def test_a_second_box_on_the_same_object_shares_its_points_flagged(rng):
    """Greedy ownership leaves the second of two boxes on one car only the pole, whose depth
    its size rules out; it then shares the car's points, with a note for the report."""
    P, uv, labels, box = scene(rng)
    idx = np.arange(len(P))
    frusta = [box_frustum(idx, box, P, uv, labels, SETTINGS)] * 2
    parsed = [(box, "Car", 1.0), (box, "Car", 1.0)]
    first, second = assign_clusters(frusta, parsed, FY, SETTINGS, len(P))
    assert first.note is None and set(first.index.tolist()) <= set(range(200))
    assert second.note == "shares points with an overlapping box"
    np.testing.assert_array_equal(second[0], first[0])


def test_range_split_is_the_sorted_gaps_rule_on_random_ranges(rng):
    """The bucketed split equals the rule on the sorted ranges (a cut where the next range is
    more than max(gap, 3 %) beyond the previous), with duplicates, near-threshold gaps and
    spans wide enough to take the sorting path."""

    def by_sorting(ranges, gap_m):
        order = np.argsort(ranges, kind="stable")
        r = ranges[order]
        cuts = (r[1:] - r[:-1]) > np.maximum(gap_m, 0.03 * r[1:])
        labels = np.empty(r.size, np.int64)
        labels[order] = np.concatenate([[0], np.cumsum(cuts)])
        return labels

    for trial in range(300):
        n = int(rng.integers(1, 400))
        centres = rng.uniform(1.0, 80.0, int(rng.integers(1, 6)))
        ranges = rng.choice(centres, n) + rng.normal(0.0, rng.uniform(0.01, 1.0), n)
        ranges = np.abs(ranges)
        if trial % 5 == 0:
            ranges = np.round(ranges, 1)  # ties and gaps of exactly the threshold
        if trial % 7 == 0:
            ranges[0] = 1e4  # a span wider than the buckets allow: sorted
        np.testing.assert_array_equal(range_split(ranges, 0.5), by_sorting(ranges, 0.5))
