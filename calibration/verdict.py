"""Is the calibration good enough? The verdict on a predicted accuracy
(:mod:`.predicted`) against per-axis targets, with advice derived from the covariance.

The weakest direction is the covariance's largest eigen-direction once every axis is
divided by its target (rotation rad / target, translation m / target): what the data
determine least, relative to what is asked. It is said in words (which axis of the camera,
rotation or translation) with the board poses that constrain it: a translation along a
camera axis is measured by boards whose normal has a component along it (turn or tilt the
board towards that axis); a rotation about an axis by boards spread across the image
perpendicular to it (nearer the image edge, tilted); and, since most of the error is per
capture, by more captures (about ``n * (ratio^2 - 1)`` more for the same kind of poses).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidarcam.errors import ConfigError

from .predicted import PredictedStd

_T_WORDS = (
    "translation along the camera's x (left-right)",
    "translation along the camera's y (the LiDAR's height against the camera)",
    "range along the camera axis (z)",
)
_T_FIX = (
    "turn the board about its vertical axis by 30-45 deg (a side edge towards the camera), "
    "to the left in some captures and to the right in others",
    "tilt the board about its horizontal axis by 30-45 deg (top or bottom edge towards the "
    "camera), so that the LiDAR's rings cross its top and bottom edges",
    "hold the board squarely facing the camera at several distances (near and far)",
)
_R_WORDS = (
    "rotation about the camera's x axis (pitch)",
    "rotation about the camera's y axis (yaw)",
    "rotation about the camera axis (roll)",
)
_R_FIX = (
    "hold the board nearer the top and bottom of the image, tilted about its horizontal axis",
    "hold the board nearer the left and right edges of the image, turned about its vertical axis",
    "hold the board nearer the image corners (left and right, high and low), tilted",
)


@dataclass(frozen=True)
class Verdict:
    """Whether every axis' predicted 1-sigma meets its target, and what to do if not.

    Attributes:
        enough: every translation std <= ``target_translation_m`` and every rotation std <=
            ``target_rotation_deg``.
        predicted: the predicted accuracy.
        advice: sentences, the weakest direction first (empty when enough).
        worst_ratio: the largest eigen-direction's std over its target.
    """

    enough: bool
    predicted: PredictedStd
    target_translation_m: float
    target_rotation_deg: float
    advice: tuple[str, ...]
    worst_ratio: float
    n_captures: int

    def to_dict(self) -> dict:
        """The ``report.json`` "verdict" mapping."""
        return {
            "enough": bool(self.enough),
            "predicted_std": self.predicted.to_dict(),
            "target": {
                "translation_m": float(self.target_translation_m),
                "rotation_deg": float(self.target_rotation_deg),
            },
            "advice": list(self.advice),
        }

    def line(self) -> str:
        """One line for the command's end: the verdict in plain words."""
        t, r = self.predicted.translation_m, self.predicted.rotation_deg
        worst = (
            f"predicted 1-sigma up to {t.max() * 100:.2f} cm ({'xyz'[int(np.argmax(t))]}) / "
            f"{r.max():.3f} deg ({'xyz'[int(np.argmax(r))]}) from {self.n_captures} captures"
        )
        target = f"{self.target_translation_m * 100:g} cm / {self.target_rotation_deg:g} deg"
        if self.enough:
            return f"verdict: the calibration meets the target {target}: {worst}"
        return f"verdict: NOT enough for the target {target}: {worst}; " + "; ".join(
            self.advice[:2]
        )


def _axis_words(v: np.ndarray) -> tuple[bool, int, str]:
    """(is translation, dominant axis, the direction in words) of a normalised 6-vector."""
    rot, tr = v[:3], v[3:]
    is_t = float(np.linalg.norm(tr)) >= float(np.linalg.norm(rot))
    part = tr if is_t else rot
    k = int(np.argmax(np.abs(part)))
    words = (_T_WORDS if is_t else _R_WORDS)[k]
    u = part / max(float(np.linalg.norm(part)), 1e-12)
    if abs(u[k]) < 0.9:  # say the mix when no axis dominates
        words += f" (mostly; camera-frame direction [{', '.join(f'{c:+.2f}' for c in u)}])"
    return is_t, k, words


def make_verdict(
    predicted: PredictedStd,
    target_translation_m: float,
    target_rotation_deg: float,
    n_captures: int,
) -> Verdict:
    """The verdict on ``predicted`` (fitted from ``n_captures``) against the targets."""
    if not (target_translation_m > 0 and target_rotation_deg > 0):
        raise ConfigError(
            "verdict: target_translation_m and target_rotation_deg must be > 0, got "
            f"{target_translation_m}, {target_rotation_deg}"
        )
    t, r = np.asarray(predicted.translation_m), np.asarray(predicted.rotation_deg)
    enough = bool(np.all(t <= target_translation_m) and np.all(r <= target_rotation_deg))
    scale = np.r_[[np.radians(target_rotation_deg)] * 3, [target_translation_m] * 3]
    C = predicted.covariance / np.outer(scale, scale)
    w, V = np.linalg.eigh((C + C.T) / 2)
    order = np.argsort(w)[::-1]
    ratios = np.sqrt(np.clip(w[order], 0, None))
    advice: list[str] = []
    if not enough:
        seen = set()
        for j, ratio in zip(order, ratios):
            if ratio <= 1 and advice:
                break
            is_t, k, words = _axis_words(V[:, j])
            if (is_t, k) in seen:
                continue
            seen.add((is_t, k))
            fix = (_T_FIX if is_t else _R_FIX)[k]
            more = max(int(np.ceil(n_captures * (ratio**2 - 1))), 1)
            advice.append(
                f"weakest: {words}, {ratio:.1f}x the target: {fix}; or about {more} more "
                "captures like these"
            )
            if len(advice) == 2:
                break
    return Verdict(
        enough,
        predicted,
        float(target_translation_m),
        float(target_rotation_deg),
        tuple(advice),
        float(ratios[0]),
        int(n_captures),
    )
