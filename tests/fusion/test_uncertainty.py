"""The per-object error model: each term grows with what it measures; reasons name the
largest terms only when the sigma is too large (and a partial box always)."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.fusion.priors import class_prior
from lidarcam.fusion.uncertainty import (
    HEADING_SHARE,
    REASONS,
    RIGID_SPARSE_SHARE,
    ObjectDiagnostics,
    error_terms,
    object_sigmas,
    sigma_reasons,
)

CAR = class_prior("Car")
PERSON = class_prior("Pedestrian")
CLEAN = ObjectDiagnostics(
    n_points=300,
    range_m=15.0,
    spacing_rad=0.003,
    log_depth_ratio=0.0,
    runner_up_ratio=0.0,
    runner_up_gap_m=float("nan"),
    front_share=0.0,
    border=False,
    expected_points=300.0,
)


def _with(**kw) -> ObjectDiagnostics:
    return ObjectDiagnostics(**{**CLEAN.__dict__, **kw})


def test_a_clean_near_car_is_certain_and_reliable():
    sigma_d, sigma_c, terms = object_sigmas(CLEAN, CAR)
    assert 0.02 < sigma_d < 0.1 and sigma_c > sigma_d
    assert terms["partial"] == terms["ambiguous"] == terms["occluder"] == 0.0
    assert sigma_reasons(terms, sigma_d, 0.25) == []


@pytest.mark.parametrize(
    ("change", "term"),
    [
        ({"range_m": 60.0}, "sampling"),
        ({"border": True}, "partial"),
        ({"front_share": 0.6}, "occluder"),
        ({"runner_up_ratio": 0.95, "runner_up_gap_m": 4.0}, "ambiguous"),
        ({"log_depth_ratio": 0.8}, "depth"),
        ({"n_points": 30}, "sparse"),
        ({"heading_spread_m": 0.3}, "heading"),
    ],
)
def test_each_term_grows_with_its_cause(change, term):
    base = error_terms(CLEAN, CAR)[term]
    worse = error_terms(_with(**change), CAR)[term]
    assert worse > base
    assert object_sigmas(_with(**change), CAR)[0] > object_sigmas(CLEAN, CAR)[0]


def test_a_distant_runner_up_barely_counts():
    weak = error_terms(_with(runner_up_ratio=0.3, runner_up_gap_m=10.0), CAR)["ambiguous"]
    close = error_terms(_with(runner_up_ratio=0.95, runner_up_gap_m=10.0), CAR)["ambiguous"]
    assert weak < 0.01 < 1.0 < close


def test_people_carry_their_box_completion():
    assert error_terms(CLEAN, PERSON)["completion"] > 3 * error_terms(CLEAN, CAR)["completion"]


def test_shared_points_are_ambiguous_by_their_spread():
    terms = error_terms(_with(shared=True, range_spread_m=0.7), PERSON)
    assert terms["ambiguous"] == pytest.approx(0.7)


def test_reasons_name_the_largest_terms():
    occluded = _with(front_share=0.8)
    terms = error_terms(occluded, CAR)
    sigma = object_sigmas(occluded, CAR)[0]
    (reason,) = sigma_reasons(terms, sigma, 0.25)
    assert reason.startswith(REASONS["occluder"]) and f"{sigma:.2f} m" in reason
    assert sigma_reasons(terms, sigma, max_sigma_m=10.0) == []


def test_a_partial_box_spreads_its_nearest_point_over_half_the_length(rng):
    """The hidden nearest point lies anywhere up to half the class's length past what is
    seen: the term is the standard deviation of that uniform spread."""
    for prior in (CAR, PERSON):
        hidden_m = rng.uniform(0.0, prior.length_m / 2, 20000)
        term = error_terms(_with(border=True), prior)["partial"]
        assert term == pytest.approx(hidden_m.std(), rel=0.03)


@pytest.mark.parametrize("prior", [CAR, PERSON])
def test_a_partial_box_is_a_reason_whatever_its_sigma(prior):
    """A box cut by the image border is never reliable: the part it hides may hold the
    nearest point; it is named beside the largest terms when the sigma is too large."""
    terms = error_terms(_with(border=True), prior)
    sigma = object_sigmas(_with(border=True), prior)[0]
    (reason,) = sigma_reasons(terms, sigma, max_sigma_m=10.0)
    assert reason.startswith(REASONS["partial"]) and f"{sigma:.2f} m" in reason
    occluded = _with(border=True, front_share=1.0)
    terms = error_terms(occluded, CAR)
    sigma = object_sigmas(occluded, CAR)[0]
    (reason,) = sigma_reasons(terms, sigma, max_sigma_m=0.01)
    assert REASONS["occluder"] in reason and REASONS["partial"] in reason


def test_diagnostics_json_has_no_nan():
    assert CLEAN.to_json()["runner_up_gap_m"] is None
    assert np.isfinite(CLEAN.to_json()["range_m"])


CYCLIST = class_prior("Cyclist")


def test_a_rider_with_few_points_may_miss_its_wheels():
    few = error_terms(_with(n_points=20), CYCLIST)["thin"]
    many = error_terms(_with(n_points=200), CYCLIST)["thin"]
    assert 0.1 < few < (CYCLIST.length_m - CYCLIST.width_m) / 2
    assert many < 0.01
    assert error_terms(_with(n_points=20), PERSON)["thin"] == 0.0  # no wheels
    assert error_terms(_with(n_points=20), CAR)["thin"] == 0.0


@pytest.mark.parametrize("score", [0.8, float("nan")])
def test_a_detector_box_adds_its_placement(score):
    exact = object_sigmas(CLEAN, CAR)
    detected = object_sigmas(_with(box_score=score), CAR)
    assert error_terms(CLEAN, CAR)["box"] == 0.0
    assert detected[2]["box"] > 0.05 and detected[0] > exact[0] and detected[1] > exact[1]
    # people's footprint is small: their detector box matters less than a car's
    assert error_terms(_with(box_score=score), PERSON)["box"] < detected[2]["box"] / 2


def test_the_detector_box_term_is_named_when_it_dominates():
    sigma, _, terms = object_sigmas(_with(box_score=0.7), CAR)
    (reason,) = sigma_reasons(terms, sigma, max_sigma_m=0.5 * sigma)
    assert reason.startswith(REASONS["box"])


def test_one_face_seen_leaves_the_centre_less_certain():
    """The centre of a car seen by its rear face alone is that face plus half a typical
    length; seen along its length, the points place it: same distance sigma, smaller centre."""
    rear = object_sigmas(_with(range_spread_m=0.3), CAR)
    along = object_sigmas(_with(range_spread_m=CAR.length_m), CAR)
    assert rear[0] == pytest.approx(along[0])
    assert rear[1] > along[1] + 0.2


def test_the_heading_term_is_a_rigid_objects_own():
    spread = _with(heading_spread_m=0.4)
    assert error_terms(spread, CAR)["heading"] == pytest.approx(HEADING_SHARE * 0.4)
    assert error_terms(spread, PERSON)["heading"] == 0.0
    sigma, _, terms = object_sigmas(_with(heading_spread_m=4.0), CAR)
    (reason,) = sigma_reasons(terms, sigma, 0.25)
    assert reason.startswith(REASONS["heading"])


def test_a_rigid_objects_point_deficit_counts_in_part():
    """Glass and tyres return few points: part of a car's deficit is no missing surface."""
    few = _with(n_points=30)
    car, person = error_terms(few, CAR)["sparse"], error_terms(few, PERSON)["sparse"]
    assert person > 0 and car == pytest.approx(RIGID_SPARSE_SHARE * person)
