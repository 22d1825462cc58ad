"""``calibrate``: capture files -> extrinsic + report, the library call behind
``lidarcam calibrate``.

Stages: pair image and cloud files by number -> per capture, the board in the image (PnP)
and in the cloud (:mod:`.extraction`) -> solve (initial estimate, robust refinement,
rejection of inconsistent captures, :mod:`.extrinsic`; a guided second LiDAR pass and the
per-ring range corrections, :mod:`.ring_corrections`) -> MATLAB errors, leave-one-out errors
and the covariance (:mod:`.uncertainty`) -> ``extrinsics.yaml`` (:mod:`.exports`),
``report.json`` (:mod:`.report`), figures (:mod:`.figures`). A capture that fails at any
stage is listed in the report with the reason; it never stops the batch. Fewer than 3 usable
captures raise ``CalibrationError`` naming the captures and their reasons, after
``report.json`` has been written for what could be read.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from lidarcam.board import Board
from lidarcam.camera import CameraModel
from lidarcam.errors import CalibrationError

from .extraction import (
    CaptureOutcome,
    board_size_warning,
    extract_all,
    failure_summary,
    image_sides,
    process_capture,
    second_pass,
)
from .extrinsic import ExtrinsicResult, solve_extrinsic
from .predicted import METHOD as PREDICTED
from .predicted import NoiseModel, estimate_noise, predict_std
from .report import CalibrationReport, capture_rows, ring_corrections_document, write_report
from .ring_corrections import board_rings, estimate_ring_corrections, has_rings, ring_gate
from .settings import CalibrationSettings
from .uncertainty import STATISTICAL, extrinsic_uncertainty
from .verdict import make_verdict

log = logging.getLogger(__name__)


@dataclass
class CalibrationResult:
    """The run's result: the extrinsic, the report (``report.to_dict()`` is what
    ``report.json`` holds), the outcome of every capture, the files written."""

    T_cam_lidar: np.ndarray
    covariance: np.ndarray
    report: CalibrationReport
    extrinsic: ExtrinsicResult
    outcomes: list[CaptureOutcome]
    outputs: list[Path]
    noise_model: NoiseModel | None = None  # the predicted accuracy's (report.json noise_model)


def solve_outcomes(
    outcomes: list[CaptureOutcome],
    camera: CameraModel,
    board: Board,
    settings: CalibrationSettings,
) -> tuple[ExtrinsicResult, list[CaptureOutcome]]:
    """Solve from the captures with features; with ``guide_lidar``, first a quick
    fixed-plane solve that guides a re-detection of every LiDAR board (:func:`second_pass`);
    when wanted (``settings.ring_corrections``), the LiDAR's per-ring range corrections
    (:mod:`.ring_corrections`: the clouds are corrected and the boards re-detected); then
    the full solve. The result carries the corrections (``ring_corrections_m``).

    Returns:
        (result, the outcomes with features, in the order ``result`` indexes them).
    Raises:
        CalibrationError: too few usable captures; names the failed captures and reasons.
    """

    def solve(solver):
        good = [o for o in outcomes if o.features is not None]
        try:
            feats = [o.features for o in good]
            T0 = settings.initial_T_cam_lidar
            T0 = None if T0 is None else np.asarray(T0, dtype=np.float64)
            return solve_extrinsic(feats, camera, board, solver, T_init=T0), good
        except CalibrationError as exc:
            failed = failure_summary(outcomes)
            # the summary groups by reason with capture ids: say once where their files are
            paths = [p for o in outcomes if o.reason for p in (o.image_path, o.cloud_path)]
            folders = sorted({str(Path(p).parent) for p in paths if p})
            raise CalibrationError(
                f"{exc}: {len(good)} of {len(outcomes)} captures usable"
                + (f"; failed: {failed}" if failed else "")
                + (f" (the captures' files are in {', '.join(folders)})" if folders else "")
            ) from exc

    quick, changed = None, 0
    if settings.guide_lidar:  # a quick first solve to guide the second LiDAR pass
        quick, good = solve(replace(settings.solver, joint=False))
        changed = second_pass(outcomes, quick.T_cam_lidar, board, settings)
        fallbacks = sum(o.note is not None for o in outcomes)
        log.info(
            "second LiDAR pass guided by the first solution: %d boards changed; %d boards "
            "found another way (the capture's note)",
            changed,
            fallbacks,
        )
    why_not = _ring_stage_wanted(outcomes, settings)
    if why_not is not None:
        result, good = solve(settings.solver)
        stage = {"mode": settings.ring_corrections, "estimated": False, "reason": why_not}
        return replace(result, ring_stage=stage), good
    if quick is None or changed:  # a fixed-plane fit on the boards as they are now
        quick, good = solve(replace(settings.solver, joint=False))
    stage = {"mode": "on", "estimated": True, "reason": "ring_corrections is on"}
    if settings.ring_corrections == "auto":  # the data decide (a held-out test)
        used_ids = {good[i].id for i in quick.used}
        T, sig = quick.T_cam_lidar, quick.sigmas
        gate = ring_gate(outcomes, used_ids, T, camera, board, settings, sig)
        log.info("ring corrections: %s", gate.reason)
        stage = {"mode": "auto", "estimated": gate.wanted, "reason": gate.reason}
        stage["test"] = {k: v for k, v in gate.to_dict().items() if k != "reason"}
        if not gate.wanted:
            result, good = solve(settings.solver)
            return replace(result, ring_stage=stage), good
    corrections, std, _ = estimate_ring_corrections(
        outcomes,
        {good[i].id for i in quick.used},
        quick.T_cam_lidar,
        camera,
        board,
        settings,
        quick.sigmas,
        lambda T: second_pass(outcomes, T, board, settings),
    )
    result, good = solve(settings.solver)
    return replace(result, ring_corrections_m=corrections, ring_std_m=std, ring_stage=stage), good


def _ring_stage_wanted(outcomes, settings: CalibrationSettings) -> str | None:
    """None when the ring stage may run (``on``; ``auto``: its held-out test decides next),
    else why it does not (the report's ``ring_stage.reason``)."""
    if settings.ring_corrections == "off":
        return "ring_corrections is off"
    n = sum(o.features is not None for o in outcomes)
    if not has_rings(outcomes):
        if settings.ring_corrections == "on":
            log.warning("ring corrections: the clouds have no 'ring' field; not estimated")
        return "the clouds have no 'ring' field"
    if settings.ring_corrections == "auto" and n < settings.ring_min_captures:
        why = (  # too few to test them (their held-out test runs from this many on)
            f"{n} captures with features (< ring_min_captures {settings.ring_min_captures}): "
            "too few to test the ring corrections"
        )
        log.info("ring corrections: %s; not estimated", why)
        return why
    return None


def calibrate(
    images: str | os.PathLike,
    clouds: str | os.PathLike,
    camera: CameraModel | str | os.PathLike,
    board: Board | str | os.PathLike,
    out: str | os.PathLike | None = None,
    settings: CalibrationSettings | None = None,
) -> CalibrationResult:
    """Calibrate the LiDAR-to-camera extrinsic from checkerboard captures.

    Args:
        images: image directory, glob or file; clouds: cloud directory, glob or file (paired
            by the number in the names, see :mod:`lidarcam.datasets.captures`).
        camera: intrinsics (CameraModel or a camera.yaml / ROS camera_info path).
        board: Board or a board.yaml path.
        out: output directory (None: nothing written).
    Returns:
        CalibrationResult; ``report.to_dict()`` is what ``report.json`` holds.
    Raises:
        DataError / ConfigError: unreadable camera / board files, missing directories.
        CalibrationError: fewer than ``min_captures`` usable captures (``report.json`` is
            still written to ``out`` first).
    """
    settings = settings or CalibrationSettings()
    camera_path = None if isinstance(camera, CameraModel) else str(camera)
    board_path = None if isinstance(board, Board) else str(board)
    camera = camera if isinstance(camera, CameraModel) else CameraModel.from_file(camera)
    board = board if isinstance(board, Board) else Board.from_file(board)
    out_dir = Path(out) if out is not None else None
    timing: dict[str, float] = {}
    t_start = time.perf_counter()
    outcomes = _extract(images, clouds, camera, board, settings)
    timing["features_s"] = time.perf_counter() - t_start
    file_warnings = _file_warnings(outcomes, camera, board, settings, camera_path, board_path)
    base = {"n_captures": len(outcomes), "camera": camera_path, "board": board.to_dict()}
    t0 = time.perf_counter()
    try:
        result, good = solve_outcomes(outcomes, camera, board, settings)
    except CalibrationError as exc:
        if out_dir is not None:
            size_warning = board_size_warning(outcomes, board, settings.board_size_tolerance_m)
            warnings = file_warnings + ([size_warning] if size_warning else [])
            warnings.append(f"calibration failed: {exc}")
            failed = CalibrationReport(
                **base, captures=tuple(capture_rows(outcomes)), warnings=tuple(warnings)
            )
            write_report(out_dir / "report.json", failed)
        raise
    timing["solve_s"] = time.perf_counter() - t0
    warnings: list[str] = list(file_warnings)
    size_warning = board_size_warning(outcomes, board, settings.board_size_tolerance_m)
    if size_warning:
        warnings.append(size_warning)
        log.warning(size_warning)
    t0 = time.perf_counter()
    features = [o.features for o in good]
    unc = extrinsic_uncertainty(
        features,
        result.used,
        result.T_cam_lidar,
        result.covariance,
        camera,
        board,
        settings.solver,
        result.sigmas,
        result.loo_transforms,
        settings.leave_one_out,
    )
    timing["leave_one_out_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    used = [features[i] for i in result.used]
    used_outcomes = [good[i] for i in result.used]
    pred, noise, found = _prediction(used, result, camera, board, settings, used_outcomes)
    timing["prediction_s"] = time.perf_counter() - t0
    for w in result.warnings:
        log.warning(w)
    warnings += result.warnings
    index_of = {o.id: k for k, o in enumerate(good)}
    report = CalibrationReport(
        **base,
        captures=tuple(capture_rows(outcomes, result, index_of, unc.loo_errors)),
        warnings=tuple(warnings),
        n_used=len(result.used),
        T_cam_lidar=result.T_cam_lidar,
        covariance=pred.covariance,
        covariance_method=PREDICTED,
        covariance_statistical=result.covariance,
        covariance_jackknife=unc.covariance if unc.method != STATISTICAL else None,
        noise_model=noise.to_dict(),
        verdict=found.to_dict(),
        verdict_line=found.line(),
        sigmas=result.sigmas,
        reduced_chi2=result.reduced_chi2,
        lidar_ring_corrections=ring_corrections_document(
            result.ring_corrections_m, result.ring_std_m
        ),
        ring_stage=result.ring_stage,
    )
    outputs: list[Path] = []
    if out_dir is not None:
        inputs = {
            "images": str(images),
            "clouds": str(clouds),
            "camera": camera_path or camera.to_dict(),
            "board": board_path or board.to_dict(),
            "board_settings": board.to_dict(),
            "captures_used": [good[k].id for k in result.used],
        }
        outputs += _write_outputs(out_dir, report, inputs, outcomes, camera, settings, timing)
    timing["total_s"] = time.perf_counter() - t_start
    report = report.with_timing(timing)
    if out_dir is not None:
        outputs.insert(0, write_report(out_dir / "report.json", report))
    return CalibrationResult(
        result.T_cam_lidar, pred.covariance, report, result, outcomes, outputs, noise
    )


def _prediction(used, result: ExtrinsicResult, camera, board, settings, outcomes=None):
    """(predicted accuracy, its noise model, the verdict) of the fit to the ``used`` features
    (:mod:`.predicted`, :mod:`.verdict`); when the ring corrections were estimated, their
    uncertainty is in it (the rings of the ``outcomes`` of ``used``)."""
    prediction = replace(settings.prediction, solver=settings.solver)
    noise = estimate_noise(used, result.T_cam_lidar, camera, board, prediction, result.sigmas)
    rings = None
    if (result.ring_stage or {}).get("estimated") and outcomes is not None:
        rings = [board_rings(o.cloud, o.features.lidar) for o in outcomes]
    pred = predict_std(
        used,
        result.T_cam_lidar,
        camera,
        board,
        prediction,
        noise,
        rings=rings,
        ring_prior_m=settings.ring_prior_m,
        ring_mean_sigma_m=settings.ring_mean_sigma_m,
    )
    found = make_verdict(
        pred, settings.target_translation_m, settings.target_rotation_deg, len(used)
    )
    return pred, noise, found


def _file_warnings(outcomes, camera, board, settings, camera_path, board_path) -> list[str]:
    """Camera / board file mistakes the images show (:mod:`.file_checks`), logged once."""
    from .file_checks import file_warnings

    found = file_warnings(
        outcomes, camera, board, settings.image, camera_path or "camera", board_path or "board"
    )
    for w in found:
        log.warning(w)
    return found


def _extract(images, clouds, camera, board, settings) -> list[CaptureOutcome]:
    """Pair the files, then the features of every capture (image sides in parallel)."""
    from lidarcam.datasets.captures import pair_captures

    pairs = pair_captures(images, clouds)
    n_paired = sum(p.paired for p in pairs)
    log.info("%d captures paired (%d files unpaired)", n_paired, len(pairs) - n_paired)
    images_done = image_sides(pairs, camera, board, settings)
    return extract_all(
        [
            lambda g, p=pair: process_capture(p, camera, board, settings, g, images_done.get(p.id))
            for pair in pairs
        ],
        camera,
        board,
        settings,
    )


def _write_outputs(out_dir, report, inputs, outcomes, camera, settings, timing) -> list[Path]:
    """``extrinsics.yaml`` (+ exports), the figures and the overlays; ``timing`` gets
    ``figures_s``."""
    from .exports import write_extrinsics
    from .figures import write_figures, write_overlays

    outputs = write_extrinsics(
        out_dir,
        report.T_cam_lidar,
        report.covariance,
        inputs,
        settings.to_dict(),
        settings.export_kitti,
        settings.export_ros,
        report.lidar_ring_corrections,
        report.covariance_method,
        settings.ros_parent_frame,
        settings.ros_child_frame,
    )
    t0 = time.perf_counter()
    if settings.figures:
        outputs += write_figures(
            out_dir,
            report.captures,
            outcomes,
            report.lidar_ring_corrections,
            camera,
            report.T_cam_lidar,
        )
    if settings.overlays:
        outputs += write_overlays(
            out_dir / "overlays",
            outcomes,
            report.captures,
            report.T_cam_lidar,
            camera,
            settings.overlay_scale,
        )
    timing["figures_s"] = time.perf_counter() - t0
    return outputs
