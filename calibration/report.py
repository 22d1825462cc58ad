"""The calibration report: one :class:`CaptureRow` per capture and the run's
:class:`CalibrationReport`, as ``report.json`` holds them (the extrinsic's files:
:mod:`.exports`; the figures: :mod:`.figures`).

``report.json`` schema (stable; floats are null when not computable)::

    {
      "tool": "lidarcam 0.1.0",
      "captures": [{"id": str, "used": bool, "reason": str|null,
                    "image": str|null, "cloud": str|null,
                    "translation_error_m": float|null, "rotation_error_deg": float|null,
                    "reprojection_error_px": float|null, "plane_rms_m": float|null,
                    "loo_translation_error_m": float|null, "loo_rotation_error_deg": float|null,
                    "loo_reprojection_error_px": float|null,
                    "lidar_points": int|null, "lidar_board_size_m": [w, h]|null,
                    "image_rms_px": float|null,
                    "note": str|null (how its LiDAR board was found when not the usual
                        way: the whole sweep after the guided search missed, an earlier
                        board kept)}],
      "mean": {"translation_error_m", "rotation_error_deg", "reprojection_error_px",
               "loo_translation_error_m", "loo_rotation_error_deg",
               "loo_reprojection_error_px": float|null},
      "n_captures": int, "n_used": int,
      "T_cam_lidar": 4x4, "covariance": 6x6 (rx ry rz tx ty tz; rad, m),
      "covariance_method": str (the predicted accuracy, :mod:`.predicted`),
      "covariance_statistical": 6x6 (the Jacobian's),
      "covariance_jackknife": 6x6, "std_jackknife": {...} (over the leave-one-out fits,
          the cross-check; only with >= 4 used captures),
      "std": {"rotation_deg": [3], "translation_m": [3]} (of "covariance"),
      "noise_model": {...} (what the prediction assumed, :class:`.predicted.NoiseModel`),
      "verdict": {"enough": bool, "predicted_std": {"translation_m": [3],
          "rotation_deg": [3]}, "target": {"translation_m": float, "rotation_deg": float},
          "advice": [str]},
      "sigmas": {"plane": m, "edge": m, "corner": m, "pixel": px},
      "reduced_chi2": float, "reasons": {reason kind: count},
      "warnings": [str], "lidar_ring_corrections": {...}|null,
      "ring_stage": {"mode": "auto"|"on"|"off", "estimated": bool, "reason": str,
          "test": {...} (auto: the held-out test's numbers, :class:`.ring_corrections.RingGate`)},
      "timing_s": {...}
    }

A run that fails (too few usable captures) writes the first part only: "tool" to "mean",
"covariance": null and "warnings".
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from lidarcam import __version__
from lidarcam.io import write_json

from .capture_errors import CaptureError

ERROR_KEYS = ("translation_error_m", "rotation_error_deg", "reprojection_error_px")


RING_CONVENTION = (
    "corrected range = range + correction of the point's ring (metres, along its ray); "
    "T_cam_lidar was fitted to the corrected clouds"
)


def ring_corrections_document(corrections: dict | None, std: dict | None) -> dict | None:
    """The per-ring range corrections as written to ``report.json`` / ``extrinsics.yaml``."""
    if not corrections:
        return None
    std = std or {}
    rings = sorted(int(k) for k in corrections)
    return {
        "convention": RING_CONVENTION,
        "ring": rings,
        "correction_m": [float(corrections[k]) for k in rings],
        "std_m": [float(std.get(k, float("nan"))) for k in rings],
    }


@dataclass(frozen=True)
class CaptureRow:
    """One capture in the report (errors in m, deg, px; None when not computable).

    ``reason`` says why a capture is not used; ``loo_*``: its errors under the extrinsic
    fitted without it (for a capture the fit did not use, its errors under the fit).
    """

    id: str
    used: bool = False
    reason: str | None = None
    image: str | None = None
    cloud: str | None = None
    translation_error_m: float | None = None
    rotation_error_deg: float | None = None
    reprojection_error_px: float | None = None
    plane_rms_m: float | None = None
    loo_translation_error_m: float | None = None
    loo_rotation_error_deg: float | None = None
    loo_reprojection_error_px: float | None = None
    lidar_points: int | None = None
    lidar_board_size_m: tuple[float, float] | None = None
    image_rms_px: float | None = None
    note: str | None = None  # how its LiDAR board was found when not the usual way

    def to_dict(self) -> dict:
        """The ``report.json`` row."""
        out = asdict(self)
        if self.lidar_board_size_m is not None:
            out["lidar_board_size_m"] = list(self.lidar_board_size_m)
        return out


def capture_row(
    outcome,
    error: CaptureError | None = None,
    used: bool = False,
    rejected: str | None = None,
    loo: CaptureError | None = None,
) -> CaptureRow:
    """The row of one pipeline ``CaptureOutcome``.

    Args:
        error: its errors under the final extrinsic (None: it had no features, or no
            solve); used: the final fit used it; rejected: why the fit did not (with an
            ``error``; default "not used").
        loo: its errors under the fit without it (a used capture's; an unused one's are
            ``error``).
    """
    row = {"id": outcome.id, "reason": outcome.reason, "note": outcome.note}
    row["image"] = str(outcome.image_path) if outcome.image_path else None
    row["cloud"] = str(outcome.cloud_path) if outcome.cloud_path else None
    if outcome.features is not None:
        li, im = outcome.features.lidar, outcome.features.image
        row["lidar_points"] = int(len(li.points))
        row["lidar_board_size_m"] = tuple(float(v) for v in li.size_m)
        row["image_rms_px"] = float(im.reprojection_rms_px)
    if error is not None:
        row.update(_errors(error))
        if used:
            row["used"] = True
        else:
            row["reason"] = "not used" if rejected is None else rejected
            loo = error  # the final fit did not use it: its errors are left-out errors
        if loo is not None:
            row.update({"loo_" + k: v for k, v in _errors(loo).items() if k in ERROR_KEYS})
    return CaptureRow(**row)


def _errors(e: CaptureError) -> dict:
    return {
        "translation_error_m": e.translation_error_m,
        "rotation_error_deg": e.rotation_error_deg,
        "reprojection_error_px": e.reprojection_error_px,
        "plane_rms_m": e.plane_rms_m,
    }


def capture_rows(outcomes, result=None, index_of=None, loo=None) -> list[CaptureRow]:
    """The rows of every outcome.

    Args:
        result: the ``ExtrinsicResult`` (None: the solve failed); index_of: {capture id:
            index into the result's captures}; loo: {that index: leave-one-out errors}.
    """
    index_of, loo = index_of or {}, loo or {}
    rows = []
    for o in outcomes:
        k = index_of.get(o.id)
        if result is None or k is None:
            rows.append(capture_row(o))
            continue
        rows.append(
            capture_row(
                o,
                result.errors[k],
                k in result.used,
                result.rejected.get(k, "not used"),
                loo.get(k),
            )
        )
    return rows


def mean_of(captures: Sequence[CaptureRow], used_only: bool = True) -> dict:
    """Means of the error keys (and their loo_ versions) over the used captures."""
    rows = [c for c in captures if c.used or not used_only]
    out = {}
    for key in ERROR_KEYS + tuple("loo_" + k for k in ERROR_KEYS):
        vals = [getattr(c, key) for c in rows]
        vals = np.array([v for v in vals if v is not None], dtype=np.float64)
        vals = vals[np.isfinite(vals)]
        out[key] = float(vals.mean()) if vals.size else None
    return out


@dataclass(frozen=True)
class CalibrationReport:
    """What ``report.json`` holds (see the module docstring); ``to_dict`` is that mapping.

    A failed run has no ``T_cam_lidar`` (None) and only the fields up to ``mean`` and
    ``warnings``. Arrays: ``T_cam_lidar`` (4, 4), ``covariance`` and
    ``covariance_statistical`` (6, 6) (rx, ry, rz, tx, ty, tz; rad, m).
    """

    n_captures: int
    camera: str | None
    board: dict
    captures: tuple[CaptureRow, ...]
    warnings: tuple[str, ...] = ()
    n_used: int = 0
    T_cam_lidar: np.ndarray | None = None
    covariance: np.ndarray | None = None
    covariance_method: str | None = None
    covariance_statistical: np.ndarray | None = None
    sigmas: dict = field(default_factory=dict)
    reduced_chi2: float = float("nan")
    lidar_ring_corrections: dict | None = None
    ring_stage: dict | None = None  # why the ring corrections were estimated or not
    covariance_jackknife: np.ndarray | None = None
    noise_model: dict | None = None
    verdict: dict | None = None
    verdict_line: str | None = None
    timing_s: dict | None = None
    tool: str = f"lidarcam {__version__}"

    @property
    def mean(self) -> dict:
        """Mean errors of the used captures (:func:`mean_of`)."""
        return mean_of(self.captures)

    @property
    def std(self) -> dict:
        """Standard deviations of ``covariance``: rotation (deg, (3,)), translation (m)."""
        std = np.sqrt(np.clip(np.diag(self.covariance), 0, None))
        return {"rotation_deg": np.degrees(std[:3]), "translation_m": std[3:]}

    @property
    def reasons(self) -> dict[str, int]:
        """How many captures are not used, per kind of reason (the text before ':')."""
        return dict(Counter(r.reason.split(":")[0] for r in self.captures if r.reason))

    def with_timing(self, timing_s: dict) -> CalibrationReport:
        return replace(self, timing_s=dict(timing_s))

    def to_dict(self) -> dict:
        """The ``report.json`` mapping (arrays as numpy arrays)."""
        out = {
            "tool": self.tool,
            "n_captures": self.n_captures,
            "n_used": self.n_used,
            "camera": self.camera,
            "board": self.board,
            "captures": [r.to_dict() for r in self.captures],
            "mean": self.mean,
        }
        if self.T_cam_lidar is None:
            out.update(covariance=None, warnings=list(self.warnings))
            return out
        out.update(
            T_cam_lidar=self.T_cam_lidar,
            covariance=self.covariance,
            covariance_method=self.covariance_method,
            covariance_statistical=self.covariance_statistical,
            std=self.std,
            sigmas=self.sigmas,
            reduced_chi2=self.reduced_chi2,
            reasons=self.reasons,
            warnings=list(self.warnings),
            lidar_ring_corrections=self.lidar_ring_corrections,
        )
        if self.ring_stage is not None:
            out["ring_stage"] = self.ring_stage
        if self.covariance_jackknife is not None:  # the cross-check of the predicted std
            out["covariance_jackknife"] = self.covariance_jackknife
            std = np.sqrt(np.clip(np.diag(self.covariance_jackknife), 0, None))
            out["std_jackknife"] = {"rotation_deg": np.degrees(std[:3]), "translation_m": std[3:]}
        if self.noise_model is not None:
            out["noise_model"] = self.noise_model
        if self.verdict is not None:
            out["verdict"] = self.verdict
        if self.timing_s is not None:
            out["timing_s"] = self.timing_s
        return out


def write_report(path: str | os.PathLike, report: CalibrationReport | dict) -> Path:
    """Write ``report.json`` atomically."""
    return write_json(path, report.to_dict() if isinstance(report, CalibrationReport) else report)
