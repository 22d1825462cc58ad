"""Class size priors: name normalisation, aliases, cones, the generic fallback."""

from __future__ import annotations

import pytest

from lidarcam.fusion.priors import (
    CLASS_PRIORS,
    DEFAULT_PRIOR,
    ClassPrior,
    class_key,
    class_prior,
    find_prior,
    max_extent_m,
)

BY_NAME = dict(CLASS_PRIORS)


@pytest.mark.parametrize(
    ("label", "key"),
    [
        ("Car", "car"),
        ("Person_sitting", "person_sitting"),
        ("traffic cone", "traffic_cone"),
        (" large-orange-cone ", "large_orange_cone"),
    ],
)
def test_class_key(label, key):
    assert class_key(label) == key


def test_kitti_coco_and_cone_names():
    assert find_prior("Car") == BY_NAME["car"]
    assert find_prior("motorbike") == BY_NAME["motorcycle"]
    assert find_prior("Blue Cone") == BY_NAME["cone"]
    assert find_prior("big_orange_cone") == BY_NAME["large_cone"]
    assert find_prior("purple_cone") == BY_NAME["cone"]  # any *cone is a cone
    assert find_prior("giraffe") is None


def test_a_table_of_ones_own():
    table = (("robot", ClassPrior(0.5, 0.4, 0.6, 0.05)),)
    assert find_prior("Robot", table).height_m == 0.5
    assert find_prior("car", table) is None


def test_unknown_or_empty_labels_get_the_generic_prior():
    assert class_prior("giraffe") is DEFAULT_PRIOR
    assert class_prior("") is DEFAULT_PRIOR and class_prior(None) is DEFAULT_PRIOR
    assert class_prior("Pedestrian").height_m == pytest.approx(1.76)


def test_class_prior_is_cached_and_takes_any_label():
    assert class_prior("Car") is class_prior("Car") is BY_NAME["car"]
    assert class_prior(["not", "hashable"]) is DEFAULT_PRIOR  # no cache, no error
    assert class_prior(None) is DEFAULT_PRIOR
    car = BY_NAME["car"]
    assert max_extent_m(car) == pytest.approx(1.5 * (3.88**2 + 1.63**2) ** 0.5 + 0.5)
