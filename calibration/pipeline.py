"""``calibrate``: capture files -> extrinsic + report, the library call behind
``lidarcam calibrate``.

Stages: pair image and cloud files by number -> per capture, the board in the image (PnP)
and in the cloud -> solve (initial estimate, robust refinement, rejection of inconsistent
captures) -> MATLAB errors and leave-one-out errors -> ``extrinsics.yaml``, ``report.json``,
figures. A capture that fails at any stage is listed in the report with the reason; it never
stops the batch. Fewer than 3 usable captures raise ``CalibrationError`` naming the captures
and their reasons, after ``report.json`` has been written for what could be read.
"""

from __future__ import annotations

import inspect
import logging
import os
import time
from collections import Counter
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from lidarcam import __version__
from lidarcam.board import Board
from lidarcam.camera import CameraModel
from lidarcam.errors import CalibrationError, ConfigError, DataError
from lidarcam.geometry import invert_transform, transform_points

from .capture_errors import CaptureError, capture_error
from .extrinsic import (
    CaptureFeatures,
    ExtrinsicResult,
    SolverSettings,
    jackknife_covariance,
    leave_one_out_transforms,
    solve_extrinsic,
)
from .features import CaptureRejected

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CalibrationSettings:
    """Settings of one calibration run (dumped into ``extrinsics.yaml``).

    Attributes:
        solver: extrinsic solver settings.
        image, lidar: settings objects of the image / LiDAR board detectors (None = theirs).
        leave_one_out: compute the errors of each used capture under a fit without it.
        figures: write the error bar charts and the coverage plot.
        overlays: write one overlay image per capture with features (``overlays/``).
        overlay_scale: overlay image size relative to the input image.
        export_kitti, export_ros: also write ``calib_velo_to_cam.txt`` /
            ``static_transform_publisher.txt``.
        guide_lidar, guide_after, guide_margin_m: once ``guide_after`` captures have
            features, estimate the extrinsic (again at 2x, 4x ... as many) and look for the
            board in the next clouds first inside a box of half-size board half-diagonal +
            ``guide_margin_m`` around where the image puts it (whole sweep as fallback).
        board_size_tolerance_m: warn when the LiDAR's median board size differs from
            ``board.yaml`` by more than this (either side).
        ring_corrections: ``"auto"`` (default), ``"on"`` or ``"off"``: estimate one range
            correction per LiDAR ring with the extrinsic (:mod:`.ring_corrections`);
            ``auto``: when the clouds have a ``ring`` field and at least
            ``ring_min_captures`` captures have features.
        ring_iterations: estimate / correct / re-detect passes; ring_prior_m: the Gaussian
            prior (sigma, m) that keeps rings seen by few boards near 0; ring_mean_sigma_m:
            a prior (sigma, m) on the mean correction (None: the data decide).
        jobs: worker processes for the image side (0: the CPU count, at most 4).
    """

    solver: SolverSettings = field(default_factory=SolverSettings)
    image: object | None = None
    lidar: object | None = None
    leave_one_out: bool = True
    figures: bool = True
    overlays: bool = True
    overlay_scale: float = 0.5
    export_kitti: bool = False
    export_ros: bool = False
    board_size_tolerance_m: float = 0.06
    guide_lidar: bool = True
    guide_after: int = 4
    guide_margin_m: float = 0.4
    ring_corrections: str = "auto"
    ring_min_captures: int = 10
    ring_iterations: int = 2
    ring_prior_m: float = 0.03
    ring_mean_sigma_m: float | None = None
    jobs: int = 0

    def __post_init__(self):
        if self.ring_corrections not in ("auto", "on", "off"):
            raise ConfigError(
                f"ring_corrections must be auto, on or off, got {self.ring_corrections!r}"
            )

    def to_dict(self) -> dict:
        out = {k: v for k, v in self.__dict__.items() if k not in ("solver", "image", "lidar")}
        out["solver"] = asdict(self.solver)
        for k in ("image", "lidar"):
            v = getattr(self, k)
            out[k] = asdict(v) if v is not None and hasattr(v, "__dataclass_fields__") else v
        return out


@dataclass
class CaptureOutcome:
    """What happened to one capture on its way to the solver."""

    id: str
    image_path: Path | None
    cloud_path: Path | None
    reason: str | None = None
    features: CaptureFeatures | None = None
    cloud: object | None = None  # the PointCloud, kept for the second LiDAR pass and overlays
    image_board: object | None = None  # the ImageBoard when the image side succeeded
    seconds: float = 0.0


@dataclass
class CalibrationResult:
    """The run's result: the extrinsic, the report mapping (``report.json``), the files."""

    T_cam_lidar: np.ndarray
    covariance: np.ndarray
    report: dict
    extrinsic: ExtrinsicResult
    outcomes: list[CaptureOutcome]
    outputs: list[Path]


def _call(fn, *args, **hints):
    """Call a detector with the optional keyword hints it accepts."""
    params = inspect.signature(fn).parameters
    accepted = {k: v for k, v in hints.items() if k in params}
    return fn(*args, **accepted)


def _detect_lidar(
    cloud, board, image_board, settings, source, T_lidar_cam_guess, fallback: bool = True
):
    """LiDAR board detection; with a guess of the extrinsic, first inside a box around where
    the image says the board is (about 20x faster on a full sweep), then on the whole sweep
    when that fails."""
    from dataclasses import replace

    from .lidar_board import LidarBoardSettings, detect_lidar_board

    base = settings.lidar if settings.lidar is not None else LidarBoardSettings()
    if T_lidar_cam_guess is not None:
        centre = transform_points(T_lidar_cam_guess, image_board.center_cam[None])[0]
        r = 0.5 * float(np.hypot(*board.board_size_m)) + settings.guide_margin_m
        guided = replace(base, region_lidar=(tuple(centre - r), tuple(centre + r)))
        try:
            return _call(
                detect_lidar_board,
                cloud,
                board,
                guided,
                source=source,
                board_hint_lidar=centre,
                T_lidar_cam_hint=T_lidar_cam_guess,
            )
        except CaptureRejected as exc:
            if not fallback:
                raise CaptureRejected(
                    f"no board where the image and the extrinsic put it ({exc.reason})"
                ) from exc
            log.debug(
                "%s: guided LiDAR detection failed (%s), trying the whole sweep", source, exc.reason
            )
    return _call(detect_lidar_board, cloud, board, base, source=source)


def lidar_side(
    out: CaptureOutcome, board: Board, settings, T_lidar_cam_guess=None, fallback: bool = True
) -> None:
    """Detect the LiDAR board of a capture whose image side succeeded (sets features or
    reason in place); ``fallback``: search the whole sweep when the guided search fails."""
    out.features = None
    try:
        lidar_board = _detect_lidar(
            out.cloud,
            board,
            out.image_board,
            settings,
            str(out.cloud_path or out.id),
            T_lidar_cam_guess,
            fallback,
        )
        out.features = CaptureFeatures(out.id, out.image_board, lidar_board)
        out.reason = None
    except (DataError, ConfigError) as exc:
        out.reason = f"cloud: {exc}"
    except CaptureRejected as exc:
        out.reason = f"LiDAR: {exc.reason}"


def process_arrays(
    capture_id: str,
    image_bgr: np.ndarray,
    cloud,
    camera: CameraModel,
    board: Board,
    settings: CalibrationSettings,
    T_lidar_cam_guess: np.ndarray | None = None,
    image_path: Path | None = None,
    cloud_path: Path | None = None,
) -> CaptureOutcome:
    """Image side then LiDAR side of one in-memory capture (image (H, W, 3) uint8 BGR,
    cloud a PointCloud in the LiDAR frame) -> CaptureOutcome (features or reason)."""
    t0 = time.perf_counter()
    out = CaptureOutcome(capture_id, image_path, cloud_path, cloud=cloud)
    out.image_board, out.reason = image_side(
        image_bgr, camera, board, settings, str(image_path or capture_id)
    )
    if out.reason is None:
        lidar_side(out, board, settings, T_lidar_cam_guess)
    out.seconds = time.perf_counter() - t0
    return out


def image_side(image_bgr, camera: CameraModel, board: Board, settings, source: str):
    """The board in one image: ``(ImageBoard, None)`` or ``(None, reason)``."""
    from .image_board import detect_image_board

    try:
        camera.check_image(image_bgr, source)
        found = _call(
            detect_image_board,
            image_bgr,
            camera,
            board,
            source=source,
            **({"settings": settings.image} if settings.image is not None else {}),
        )
        return found, None
    except (DataError, ConfigError) as exc:
        return None, f"image: {exc}"
    except CaptureRejected as exc:
        return None, f"image: {exc.reason}"


def _image_file_side(pair, camera, board, settings):
    """:func:`image_side` of a capture's image file -> (ImageBoard | None, reason | None,
    seconds); a worker-process task (everything in and out pickles)."""
    from lidarcam.io import read_image

    t0 = time.perf_counter()
    try:
        image = read_image(pair.image_path)
    except DataError as exc:
        return None, f"image: {exc}", time.perf_counter() - t0
    found, reason = image_side(image, camera, board, settings, str(pair.image_path))
    return found, reason, time.perf_counter() - t0


def image_sides(pairs, camera, board, settings) -> dict[str, tuple]:
    """The image side of every paired capture, in ``settings.jobs`` worker processes
    (the chessboard search is most of a capture's time and the images are independent).
    Returns {capture id: (ImageBoard | None, reason | None, seconds)}."""
    todo = [p for p in pairs if not p.reason]
    jobs = settings.jobs or min(os.cpu_count() or 1, 4)
    jobs = max(1, min(jobs, len(todo)))
    out: dict[str, tuple] = {}
    if jobs > 1:
        from concurrent.futures import ProcessPoolExecutor, as_completed
        from concurrent.futures.process import BrokenProcessPool

        try:
            with ProcessPoolExecutor(max_workers=jobs) as pool:
                futures = {
                    pool.submit(_image_file_side, p, camera, board, settings): p.id for p in todo
                }
                for k, fut in enumerate(as_completed(futures), 1):
                    out[futures[fut]] = fut.result()
                    _log_image(k, len(todo), futures[fut], out[futures[fut]])
            return out
        except (OSError, BrokenProcessPool) as exc:  # no worker processes here: go on in one
            log.warning("image side: worker processes failed (%s); continuing in one", exc)
    for k, p in enumerate([p for p in todo if p.id not in out], len(out) + 1):
        out[p.id] = _image_file_side(p, camera, board, settings)
        _log_image(k, len(todo), p.id, out[p.id])
    return out


def _log_image(k: int, n: int, capture_id: str, result: tuple) -> None:
    found, reason, seconds = result
    if reason:
        log.info("[%d/%d] %s: image: skipped: %s", k, n, capture_id, reason.removeprefix("image: "))
    else:
        log.info(
            "[%d/%d] %s: image board ok (PnP rms %.2f px) in %.2f s",
            k,
            n,
            capture_id,
            found.reprojection_rms_px,
            seconds,
        )


def process_capture(
    pair,
    camera: CameraModel,
    board: Board,
    settings: CalibrationSettings,
    T_lidar_cam_guess: np.ndarray | None = None,
    image_result: tuple | None = None,
) -> CaptureOutcome:
    """Read one paired capture's files and run :func:`process_arrays` on them; with
    ``image_result`` (from :func:`image_sides`), only the cloud is read and searched."""
    from lidarcam.clouds import read_cloud
    from lidarcam.io import read_image

    out = CaptureOutcome(pair.id, pair.image_path, pair.cloud_path, reason=pair.reason)
    if pair.reason:
        return out
    if image_result is not None:
        out.image_board, out.reason, out.seconds = image_result
        if out.reason:
            return out
    else:
        try:
            image = read_image(pair.image_path)
        except DataError as exc:
            out.reason = f"image: {exc}"
            return out
    try:
        cloud = read_cloud(pair.cloud_path, nonfinite="drop")
    except DataError as exc:
        out.reason = f"cloud: {exc}"
        return out
    if image_result is None:
        return process_arrays(
            pair.id,
            image,
            cloud,
            camera,
            board,
            settings,
            T_lidar_cam_guess,
            pair.image_path,
            pair.cloud_path,
        )
    t0 = time.perf_counter()
    out.cloud = cloud
    lidar_side(out, board, settings, T_lidar_cam_guess)
    out.seconds += time.perf_counter() - t0
    return out


def _log_outcome(k: int, n: int, o: CaptureOutcome) -> None:
    if o.reason:
        log.info("[%d/%d] %s: skipped: %s", k, n, o.id, o.reason)
        return
    li, im = o.features.lidar, o.features.image
    log.info(
        "[%d/%d] %s: image board ok (PnP rms %.2f px), LiDAR board ok (%d points on %d rings, "
        "%.3f x %.3f m) in %.2f s",
        k,
        n,
        o.id,
        im.reprojection_rms_px,
        len(li.points),
        li.n_rings,
        li.size_m[0],
        li.size_m[1],
        o.seconds,
    )


def extract_all(captures, camera, board, settings) -> list[CaptureOutcome]:
    """Features of every capture, with the guided LiDAR detection once enough captures have
    features (see ``CalibrationSettings.guide_*``).

    Args:
        captures: iterable of callables ``f(T_lidar_cam_guess) -> CaptureOutcome`` (one per
            capture), so files can be read lazily.
    """
    outcomes: list[CaptureOutcome] = []
    guess, next_guess = None, settings.guide_after
    captures = list(captures)
    for k, make in enumerate(captures, 1):
        o = make(guess)
        outcomes.append(o)
        _log_outcome(k, len(captures), o)
        n_ok = sum(x.features is not None for x in outcomes)
        if settings.guide_lidar and o.features is not None and n_ok >= max(next_guess, 3):
            new_guess = _guess(outcomes, camera, board, settings)
            guess = guess if new_guess is None else new_guess
            next_guess *= 2
    return outcomes


def second_pass(outcomes, T_cam_lidar, board, settings) -> int:
    """Re-detect every capture's LiDAR board guided by ``T_cam_lidar`` (a solution from
    many captures): captures detected before the first guess, or on the wrong object, get
    the same guided treatment as the rest; a board not found where the image and the
    solution put it is reported as such (no whole-sweep fallback). Returns how many
    captures changed."""
    T_lidar_cam = invert_transform(T_cam_lidar)
    changed = 0
    for o in outcomes:
        if o.image_board is None or o.cloud is None:
            continue
        before = o.features
        lidar_side(o, board, settings, T_lidar_cam, fallback=False)
        after = o.features
        if (before is None) != (after is None) or (
            before is not None
            and np.linalg.norm(after.lidar.center_lidar - before.lidar.center_lidar) > 1e-3
        ):
            changed += 1
    return changed


def _guess(outcomes, camera, board, settings) -> np.ndarray | None:
    """A quick extrinsic (as T_lidar_cam) from the captures so far, or None if it fails."""
    feats = [o.features for o in outcomes if o.features is not None]
    try:
        res = solve_extrinsic(feats, camera, board, replace(settings.solver, joint=False))
    except CalibrationError:
        return None
    return invert_transform(res.T_cam_lidar)


def _board_size_warning(outcomes, board: Board, tol_m: float) -> str | None:
    sizes = np.array(
        [o.features.lidar.size_m for o in outcomes if o.features is not None], dtype=np.float64
    ).reshape(-1, 2)
    sizes = sizes[np.isfinite(sizes).all(axis=1)]
    if sizes.shape[0] < 3:
        return None
    med = np.median(sizes, axis=0)
    expected = np.array(board.board_size_m)
    if np.abs(med - expected).max() > tol_m:
        return (
            f"board size: board.yaml says {expected[0]:.3f} x {expected[1]:.3f} m but the LiDAR "
            f"measures {med[0]:.3f} x {med[1]:.3f} m (median of {sizes.shape[0]} captures): "
            "check board_size_m in board.yaml"
        )
    return None


def _failure_summary(outcomes) -> str:
    """One line: failed captures grouped by reason."""
    groups: dict[str, list[str]] = {}
    for o in outcomes:
        if o.reason:
            key = o.reason
            for path in (o.image_path, o.cloud_path):  # group "same reason, other file"
                key = key.replace(f"{path}: ", "") if path else key
            groups.setdefault(key, []).append(o.id)
    parts = []
    for reason, ids in sorted(groups.items(), key=lambda kv: -len(kv[1])):
        shown = ", ".join(ids[:6]) + (f" and {len(ids) - 6} more" if len(ids) > 6 else "")
        parts.append(f"{shown}: {reason}")
    return "; ".join(parts)


def _capture_rows(outcomes, result: ExtrinsicResult | None, index_of, loo) -> list[dict]:
    rows = []
    for o in outcomes:
        row = {
            "id": o.id,
            "used": False,
            "reason": o.reason,
            "image": str(o.image_path) if o.image_path else None,
            "cloud": str(o.cloud_path) if o.cloud_path else None,
            "translation_error_m": None,
            "rotation_error_deg": None,
            "reprojection_error_px": None,
            "plane_rms_m": None,
            "loo_translation_error_m": None,
            "loo_rotation_error_deg": None,
            "loo_reprojection_error_px": None,
            "lidar_points": None,
            "lidar_board_size_m": None,
            "image_rms_px": None,
        }
        if o.features is not None:
            li, im = o.features.lidar, o.features.image
            row["lidar_points"] = int(len(li.points))
            row["lidar_board_size_m"] = [float(v) for v in li.size_m]
            row["image_rms_px"] = float(im.reprojection_rms_px)
        k = index_of.get(o.id)
        if result is not None and k is not None:
            e: CaptureError = result.errors[k]
            row.update(
                translation_error_m=e.translation_error_m,
                rotation_error_deg=e.rotation_error_deg,
                reprojection_error_px=e.reprojection_error_px,
                plane_rms_m=e.plane_rms_m,
            )
            if k in result.used:
                row["used"] = True
                le = loo.get(k)
            else:
                row["reason"] = result.rejected.get(k, "not used")
                le = e  # the final fit did not use it: its errors are left-out errors
            if le is not None:
                row.update(
                    loo_translation_error_m=le.translation_error_m,
                    loo_rotation_error_deg=le.rotation_error_deg,
                    loo_reprojection_error_px=le.reprojection_error_px,
                )
        rows.append(row)
    return rows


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
            return solve_extrinsic([o.features for o in good], camera, board, solver), good
        except CalibrationError as exc:
            failed = _failure_summary(outcomes)
            raise CalibrationError(
                f"{exc}: {len(good)} of {len(outcomes)} captures usable"
                + (f"; failed: {failed}" if failed else "")
            ) from exc

    quick, changed = None, 0
    if settings.guide_lidar:  # a quick first solve to guide the second LiDAR pass
        quick, good = solve(replace(settings.solver, joint=False))
        changed = second_pass(outcomes, quick.T_cam_lidar, board, settings)
        log.info("second LiDAR pass guided by the first solution: %d boards changed", changed)
    if not _ring_stage_wanted(outcomes, settings):
        return solve(settings.solver)
    from . import ring_corrections

    if quick is None or changed:  # a fixed-plane fit on the boards as they are now
        quick, good = solve(replace(settings.solver, joint=False))
    corrections, std, _ = ring_corrections.estimate(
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
    return replace(result, ring_corrections_m=corrections, ring_std_m=std), good


def _ring_stage_wanted(outcomes, settings: CalibrationSettings) -> bool:
    if settings.ring_corrections == "off":
        return False
    from .ring_corrections import has_rings

    n = sum(o.features is not None for o in outcomes)
    if not has_rings(outcomes):
        if settings.ring_corrections == "on":
            log.warning("ring corrections: the clouds have no 'ring' field; not estimated")
        return False
    if settings.ring_corrections == "auto" and n < settings.ring_min_captures:
        log.info(
            "ring corrections: %d captures with features (< %d); not estimated",
            n,
            settings.ring_min_captures,
        )
        return False
    return True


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
        CalibrationResult; ``report`` is what ``report.json`` holds.
    Raises:
        DataError / ConfigError: unreadable camera / board files, missing directories.
        CalibrationError: fewer than ``min_captures`` usable captures (``report.json`` is
            still written to ``out`` first).
    """
    from lidarcam.datasets.captures import pair_captures

    from . import report as rep

    settings = settings or CalibrationSettings()
    camera_path = None if isinstance(camera, CameraModel) else str(camera)
    board_path = None if isinstance(board, Board) else str(board)
    camera = camera if isinstance(camera, CameraModel) else CameraModel.from_file(camera)
    board = board if isinstance(board, Board) else Board.from_file(board)
    timing: dict[str, float] = {}
    t_start = time.perf_counter()
    pairs = pair_captures(images, clouds)
    n_paired = sum(p.paired for p in pairs)
    log.info("%d captures paired (%d files unpaired)", n_paired, len(pairs) - n_paired)
    images_done = image_sides(pairs, camera, board, settings)
    outcomes = extract_all(
        [
            lambda g, p=pair: process_capture(p, camera, board, settings, g, images_done.get(p.id))
            for pair in pairs
        ],
        camera,
        board,
        settings,
    )
    timing["features_s"] = time.perf_counter() - t_start
    warnings: list[str] = []
    out_dir = Path(out) if out is not None else None
    base_report = {
        "tool": f"lidarcam {__version__}",
        "n_captures": len(outcomes),
        "n_used": 0,
        "camera": camera_path,
        "board": board.to_dict(),
    }
    t0 = time.perf_counter()
    try:
        result, good = solve_outcomes(outcomes, camera, board, settings)
    except CalibrationError as exc:
        rows = _capture_rows(outcomes, None, {}, {})
        size_warning = _board_size_warning(outcomes, board, settings.board_size_tolerance_m)
        if out_dir is not None:
            rep.write_report(
                out_dir / "report.json",
                {
                    **base_report,
                    "captures": rows,
                    "mean": rep.mean_of(rows),
                    "covariance": None,
                    "warnings": ([size_warning] if size_warning else [])
                    + [f"calibration failed: {exc}"],
                },
            )
        raise
    timing["solve_s"] = time.perf_counter() - t0
    features = [o.features for o in good]
    index_of = {o.id: k for k, o in enumerate(good)}
    size_warning = _board_size_warning(outcomes, board, settings.board_size_tolerance_m)
    if size_warning:
        warnings.append(size_warning)
        log.warning(size_warning)
    t0 = time.perf_counter()
    loo_T: dict[int, np.ndarray] = {}
    if settings.leave_one_out and len(result.used) >= 4:  # leaving one out keeps >= 3 boards
        if result.loo_transforms is not None:
            transforms = result.loo_transforms()
        else:
            transforms = leave_one_out_transforms(
                [features[j] for j in result.used],
                result.T_cam_lidar,
                camera,
                board,
                settings.solver,
                result.sigmas,
            )
        loo_T = dict(zip(result.used, transforms))
    loo = {
        i: capture_error(T, features[i].image, features[i].lidar, camera) for i, T in loo_T.items()
    }
    covariance, covariance_method = result.covariance, "statistical (Jacobian of the fit)"
    if len(loo_T) >= 4:
        covariance = jackknife_covariance(result.T_cam_lidar, list(loo_T.values()))
        covariance_method = f"jackknife over the {len(loo_T)} leave-one-out fits"
    timing["leave_one_out_s"] = time.perf_counter() - t0
    for w in result.warnings:
        log.warning(w)
    warnings += result.warnings
    rows = _capture_rows(outcomes, result, index_of, loo)
    std = np.sqrt(np.clip(np.diag(covariance), 0, None))
    report = {
        **base_report,
        "n_used": len(result.used),
        "captures": rows,
        "mean": rep.mean_of(rows),
        "T_cam_lidar": result.T_cam_lidar,
        "covariance": covariance,
        "covariance_method": covariance_method,
        "covariance_statistical": result.covariance,
        "std": {"rotation_deg": np.degrees(std[:3]), "translation_m": std[3:]},
        "sigmas": result.sigmas,
        "reduced_chi2": result.reduced_chi2,
        "reasons": dict(Counter(r["reason"].split(":")[0] for r in rows if r["reason"])),
        "warnings": warnings,
        "lidar_ring_corrections": rep.ring_corrections_document(
            result.ring_corrections_m, result.ring_std_m
        ),
    }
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
        outputs += rep.write_extrinsics(
            out_dir,
            result.T_cam_lidar,
            covariance,
            inputs,
            settings.to_dict(),
            settings.export_kitti,
            settings.export_ros,
            report["lidar_ring_corrections"],
            covariance_method,
        )
        t0 = time.perf_counter()
        if settings.figures:
            outputs.append(rep.plot_errors(rows, out_dir / "errors.png"))
            boards = [
                (o.id, o.features.image.corners_cam, rows[i]["used"])
                for i, o in enumerate(outcomes)
                if o.features is not None
            ]
            if boards:
                outputs.append(rep.plot_coverage(boards, out_dir / "coverage.png"))
            if report["lidar_ring_corrections"]:
                outputs.append(
                    rep.plot_ring_corrections(
                        report["lidar_ring_corrections"], out_dir / "ring_corrections.png"
                    )
                )
        if settings.overlays:
            outputs += _write_overlays(
                out_dir / "overlays", outcomes, rows, result, camera, settings.overlay_scale
            )
        timing["figures_s"] = time.perf_counter() - t0
        timing["total_s"] = time.perf_counter() - t_start
        report["timing_s"] = timing
        outputs.insert(0, rep.write_report(out_dir / "report.json", report))
    else:
        timing["total_s"] = time.perf_counter() - t_start
        report["timing_s"] = timing
    return CalibrationResult(result.T_cam_lidar, covariance, report, result, outcomes, outputs)


def _write_overlays(folder: Path, outcomes, rows, result, camera, scale) -> list[Path]:
    from lidarcam.io import read_image

    from .report import overlay_image, write_overlay

    paths = []
    for o, row in zip(outcomes, rows):
        if o.features is None or o.cloud is None:
            continue
        try:
            image = read_image(o.image_path)
        except DataError:
            continue
        err = row["reprojection_error_px"]
        label = f"{o.id} {'used' if row['used'] else 'NOT USED'}" + (
            f" reproj {err:.1f} px" if err is not None else ""
        )
        img = overlay_image(
            image,
            o.cloud.xyz,
            result.T_cam_lidar,
            camera,
            o.features.image.corners_cam,
            o.features.lidar.corners_lidar,
            o.features.lidar.points,
            label,
            scale,
        )
        paths.append(write_overlay(folder / f"{o.id}.jpg", img))
    return paths
