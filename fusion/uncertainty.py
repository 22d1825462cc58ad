"""How far off an object's distance and centre may be, and when to trust them.

Every estimate carries a 1-sigma ``distance_sigma_m`` and ``center_sigma_m`` built from what
the frame says about it, as independent error terms added in quadrature:

- **sampling**: the spacing of the LiDAR points on the object (its range times the angle
  between neighbouring points, measured from the points in the box), plus the range noise;
  the nearest surface can fall between two beams;
- **completion**: the part of the object the class's size has to supply: for a rigid object
  (a car) a sliver of its length (its near face is seen); for a person (a class narrower
  than 1 m) a share of the box width, where the arms and legs swing;
- **thin parts**: a rider (a person class longer than twice its width: cyclist, bicycle,
  motorcycle) reaches past the body with wheels and bars that no beam may hit, likely when
  its points are few: half its length beyond its width, times the chance that none of its
  points fell on them;
- **detector box**: a box with a score below 1 (a detector's; label boxes and boxes given
  without a score count as exact) has sides that may be off, and the completion places
  the object between them: a share of the class's footprint;
- **partial box**: a box cut by the image border hides part of the object, whose nearest
  point may lie outside the image, anywhere up to half the class's length beyond what is
  seen: the standard deviation of a uniform spread over it (0.29 of half the length, as
  for the heading term); a partial box is never reliable, whatever its 1-sigma;
- **occluder in front**: points nearer than the object cover part of the box: the visible
  part may be the wrong one;
- **ambiguity**: another cluster at another depth explains the box almost as well: the gap
  between the two, weighted by how close their scores are; or the chosen points are more
  than one object (shared with another box, or spread deeper than the object is long): their
  range spread;
- **depth cue**: the box height implies a depth for the class; when the chosen cluster
  disagrees with it, part of that disagreement is an error;
- **few points**: fewer points than the box's point density leads one to expect for an
  object of its size (for a rigid object a share of it: its glass and tyres return few);
- **heading**: a rigid object's distance is to the nearest point of the rectangle fitted to
  its points, which depends on the rectangle's heading; when the points support other
  headings about as well (a car seen end-on, its side at grazing incidence, its rear
  rounded), the distance is as uncertain as it changes over them
  (:func:`lidarcam.fusion.shape.heading_spread`).

The centre adds its own terms to the distance's: the box's heading (a guess when the points
are few against the object's size) and the depth the points do not cover (one face seen:
the centre is that face plus half a typical length).

An estimate is ``reliable`` when nothing rules it out (no points, too few points, a box
mostly hidden by nearer ones, depth contradicting the box size, points shared with a
neighbour, a box cut by the image border) *and* its ``distance_sigma_m`` is at most
``max_sigma_m``; otherwise the reason names the largest error terms (and a partial box
always: the part it hides may hold the nearest point, whatever the 1-sigma says).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidarcam.fusion.priors import ClassPrior

# The constants of the model (shares of class sizes, not per-class values): the LiDAR's range
# noise, the share of the point spacing by which the nearest surface is missed, the weight of
# the depth cue's disagreement, how sharply a runner-up cluster's score turns into a chance
# of being right, and the shares below. THIN_HIT_SHARE, BOX_SHARE, CENTER_SPACING_FACTOR,
# CENTER_UNSEEN_SHARE, HEADING_SHARE and RIGID_SPARSE_SHARE were chosen on the 18 labelled
# KITTI frames with a held-out check (chosen on the even frames, scored on the odd ones and
# the other way round; docs/benchmarks.md), shape.HEADING_SUPPORT on all 18; BOX_SHARE and
# RIGID_SPARSE_SHARE were chosen again (0.025 and 1 before) once the heading term explained
# part of what they covered.
RANGE_NOISE_M = 0.02
SPACING_SHARE = 0.25
DEPTH_SHARE = 0.25
AMBIGUITY_POWER = 6.0
# A partial box: the nearest point anywhere up to half the class's length beyond what is seen;
# its 1-sigma is that of a uniform spread, 0.5 / sqrt(12) = 0.144 of the length (0.5 before:
# the whole half length as 1-sigma, which no partial box on the 18 labelled KITTI frames came
# near: errors 0.03-0.60 m against 1.94 m; docs/benchmarks.md).
PARTIAL_SHARE = 0.5 / 12**0.5
OCCLUDER_SHARE = 0.1
PERSON_SHARE = 0.2  # of a person's box width: where the limbs are
RIGID_SHARE = 0.005  # of a rigid object's length: its near face is seen
THIN_HIT_SHARE = 1 / 20  # of a rider's points that fall on its thin parts (wheels, bars)
BOX_SHARE = 0.015  # of the class's footprint: where a detector box's sides put it
# The centre's own terms: the heading (the point spacing over the object's size, times this
# factor, of its length) and this share of the depth the points do not cover.
CENTER_SPACING_FACTOR = 1.5
CENTER_UNSEEN_SHARE = 0.15
# The heading term: HEADING_SHARE of the largest change of the distance over the headings
# the points support about as well as the best (lidarcam.fusion.shape.heading_spread) is its
# 1-sigma (about the standard deviation of a uniform spread over it, 0.29).
HEADING_SHARE = 0.3
# A rigid object's box holds glass and tyres that return few points: this share of its point
# deficit counts as missing surface (all of a person's).
RIGID_SPARSE_SHARE = 0.75

REASONS = {
    "partial": "partial box at the image border",
    "occluder": "occluder in front",
    "ambiguous": "ambiguous clusters",
    "sparse": "too few points for the range",
    "depth": "LiDAR depth and box size disagree",
    "sampling": "sparse points at this range",
    "completion": "object mostly unseen",
    "thin": "thin parts unseen",
    "box": "detector box placement",
    "heading": "heading ambiguous",
}


@dataclass(frozen=True)
class ObjectDiagnostics:
    """What the fusion saw of one object (the inputs of :func:`object_sigmas`).

    Attributes:
        n_points: points used for the object.
        range_m: its estimated nearest-surface range (metres).
        spacing_rad: angle between neighbouring LiDAR points in the box (radians).
        log_depth_ratio: log of its depth / the depth its box height implies for the class.
        runner_up_ratio: score of the best candidate at another depth / the chosen one's.
        runner_up_gap_m: that candidate's range minus the chosen one's (NaN: none).
        front_share: share of the box's non-ground points nearer than the object by 0.5 m+.
        border: the box touches the image border.
        expected_points: points the box's density promises for an object filling it.
        range_spread_m: 10-90 % spread of the object's point ranges (metres).
        shared: most of its points also lie in an overlapping box (one cluster, two boxes).
        box_score: the box's score: 1 (labels, boxes given without a score) = an exact box;
            below 1 (or not a number) = a detector's box, whose sides may be off.
        heading_spread_m: the largest change of the distance over the headings the points
            support about as well as the best (:func:`lidarcam.fusion.shape.heading_spread`;
            0 = not measured).
    """

    n_points: int
    range_m: float
    spacing_rad: float
    log_depth_ratio: float
    runner_up_ratio: float
    runner_up_gap_m: float
    front_share: float
    border: bool
    expected_points: float
    range_spread_m: float = 0.0
    shared: bool = False
    box_score: float = 1.0
    heading_spread_m: float = 0.0

    def to_json(self) -> dict:
        return {
            k: (None if isinstance(v, float) and not np.isfinite(v) else v)
            for k, v in self.__dict__.items()
        }


def error_terms(diag: ObjectDiagnostics, prior: ClassPrior) -> dict[str, float]:
    """The 1-sigma distance error terms (metres) of one object, by name (see the module)."""
    r = max(diag.range_m, 0.1)
    spacing_m = r * diag.spacing_rad
    size = float(np.hypot(prior.length_m, prior.width_m))
    # A rigid box (a car) shows its near face; the box of a person (narrower than 1 m: people,
    # riders) holds swinging arms and legs around the body the LiDAR sees.
    person = prior.width_m < 1.0
    # A rider (a person class longer than twice its width: on a bicycle) reaches past the body
    # with thin parts (wheels, bars) that no beam may hit: likely when its points are few.
    rider = person and prior.length_m > 2 * prior.width_m
    reach = (prior.length_m - prior.width_m) / 2
    # A detector's box (score below 1, or none that is a number) has sides that may be off.
    detector_box = not diag.box_score >= 1.0
    terms = {
        "sampling": float(np.hypot(RANGE_NOISE_M, SPACING_SHARE * spacing_m)),
        "completion": (PERSON_SHARE * prior.width_m) if person else RIGID_SHARE * prior.length_m,
        "thin": reach * float(np.exp(-THIN_HIT_SHARE * diag.n_points)) if rider else 0.0,
        "box": BOX_SHARE * size if detector_box else 0.0,
        "partial": PARTIAL_SHARE * prior.length_m if diag.border else 0.0,
        "occluder": OCCLUDER_SHARE * diag.front_share * size,
        "ambiguous": 0.0,
        "depth": 0.0,
        "sparse": 0.0,
        "heading": 0.0 if person else HEADING_SHARE * diag.heading_spread_m,
    }
    if np.isfinite(diag.runner_up_gap_m) and diag.runner_up_ratio > 0:
        rho = min(diag.runner_up_ratio, 1.0) ** AMBIGUITY_POWER
        terms["ambiguous"] = rho / (1.0 + rho) * abs(diag.runner_up_gap_m)
    # Points shared with another box, or a visible surface deeper than the object is long:
    # more than one object, and the nearest surface may be the other's, anywhere in the spread.
    if diag.shared or diag.range_spread_m > max(prior.length_m, prior.width_m):
        terms["ambiguous"] = max(terms["ambiguous"], diag.range_spread_m)
    # The box height's depth is known to about the class's height spread; beyond it, part of
    # the disagreement is ours.
    excess = max(abs(diag.log_depth_ratio) - 2 * prior.height_sd_m / prior.height_m, 0.0)
    terms["depth"] = DEPTH_SHARE * r * (1.0 - np.exp(-excess))
    if diag.expected_points > 0:
        deficit = max(1.0 - diag.n_points / diag.expected_points, 0.0)
        terms["sparse"] = deficit * spacing_m * (1.0 if person else RIGID_SPARSE_SHARE)
    return terms


def object_sigmas(
    diag: ObjectDiagnostics, prior: ClassPrior
) -> tuple[float, float, dict[str, float]]:
    """(distance_sigma_m, center_sigma_m, error terms) of one object."""
    terms = error_terms(diag, prior)
    distance = float(np.sqrt(sum(v * v for v in terms.values())))
    # The centre is the visible surface completed by the class's size: its own terms are the
    # heading of the box (a guess when few points cross the object: the wider their spacing
    # against its size, the more) and the depth the points do not cover, supplied by the
    # class's length (one face seen: the centre is that face plus half a typical length).
    spacing_m = max(diag.range_m, 0.1) * diag.spacing_rad
    size = float(np.hypot(prior.length_m, prior.width_m))
    heading = prior.length_m * CENTER_SPACING_FACTOR * spacing_m / size
    unseen = CENTER_UNSEEN_SHARE * max(prior.length_m - diag.range_spread_m, 0.0)
    center = float(np.sqrt(distance**2 + heading**2 + unseen**2))
    return distance, center, terms


def sigma_reasons(terms: dict[str, float], sigma_m: float, max_sigma_m: float) -> list[str]:
    """Why the error terms rule an estimate out: when ``sigma_m`` exceeds ``max_sigma_m``, the
    reasons of its largest terms (those holding at least a quarter of the variance), largest
    first; a partial box (a ``"partial"`` term above 0) whatever ``sigma_m``; else none."""
    partial = terms.get("partial", 0.0) > 0
    if sigma_m <= max_sigma_m and not partial:
        return []
    big = []
    if sigma_m > max_sigma_m:
        total = sigma_m * sigma_m
        big = [k for k, v in sorted(terms.items(), key=lambda kv: -kv[1]) if v * v >= 0.25 * total]
    if partial and "partial" not in big:
        big.append("partial")
    names = [REASONS[k] for k in big] or [REASONS["sampling"]]
    return [f"{', '.join(names)} (1-sigma {sigma_m:.2f} m)"]
