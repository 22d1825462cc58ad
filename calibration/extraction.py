"""Per-capture feature extraction of a calibration run: the board in each image (in worker
processes) and in each cloud (guided by an early extrinsic once enough captures have
features), each capture's outcome (features or the reason it failed), and a second LiDAR
pass guided by a solution from many captures.
"""

from __future__ import annotations

import inspect
import logging
import time
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

import numpy as np

from lidarcam.batch import cpu_count, run_batch
from lidarcam.board import Board
from lidarcam.camera import CameraModel
from lidarcam.errors import CalibrationError, ConfigError, DataError
from lidarcam.geometry import invert_transform, transform_points

from .extrinsic import solve_extrinsic
from .features import CaptureFeatures, CaptureRejected
from .settings import CalibrationSettings

log = logging.getLogger(__name__)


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
    note: str | None = None  # how the features were found when not the usual way


def unexpected(exc: Exception, where: str) -> str:
    """The one-line reason of an unexpected exception of one capture (not a LidarcamError:
    a bug or a reader's miss); its traceback goes to the debug log."""
    log.debug("%s: unexpected %s", where, type(exc).__name__, exc_info=exc)
    text = f"{exc}".strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def call_detector(fn, *args, **hints):
    """Call a detector with the optional keyword hints it accepts."""
    params = inspect.signature(fn).parameters
    accepted = {k: v for k, v in hints.items() if k in params}
    return fn(*args, **accepted)


def detect_lidar_side(
    cloud, board, image_board, settings, source, T_lidar_cam_guess, fallback: bool = True
):
    """LiDAR board detection; with a guess of the extrinsic, first inside a box around where
    the image says the board is (about 20x faster on a full sweep), then on the whole sweep
    when that fails."""
    from .lidar_board import LidarBoardSettings, detect_lidar_board

    base = settings.lidar if settings.lidar is not None else LidarBoardSettings()
    if T_lidar_cam_guess is None:
        return call_detector(detect_lidar_board, cloud, board, base, source=source)
    centre = transform_points(T_lidar_cam_guess, image_board.center_cam[None])[0]
    return detect_lidar_near(
        cloud, board, base, centre, T_lidar_cam_guess, settings.guide_margin_m, source, fallback
    )


def detect_lidar_near(
    cloud,
    board: Board,
    base,
    centre_lidar: np.ndarray,
    T_lidar_cam: np.ndarray,
    margin_m: float,
    source: str,
    fallback: bool = True,
):
    """LiDAR board detection inside a box ``margin_m`` wider than the board around
    ``centre_lidar`` (where the image and an extrinsic put the board), then, with
    ``fallback``, on the whole sweep when that fails; ``base``: the LidarBoardSettings."""
    from .lidar_board import detect_lidar_board

    r = 0.5 * float(np.hypot(*board.board_size_m)) + margin_m
    guided = replace(base, region_lidar=(tuple(centre_lidar - r), tuple(centre_lidar + r)))
    try:
        return call_detector(
            detect_lidar_board,
            cloud,
            board,
            guided,
            source=source,
            board_hint_lidar=centre_lidar,
            T_lidar_cam_hint=T_lidar_cam,
        )
    except CaptureRejected as exc:
        if not fallback:
            raise CaptureRejected(
                f"no board where the image and the extrinsic put it ({exc.reason})"
            ) from exc
        log.debug(
            "%s: guided LiDAR detection failed (%s), trying the whole sweep", source, exc.reason
        )
    return call_detector(detect_lidar_board, cloud, board, base, source=source)


def lidar_side(
    out: CaptureOutcome, board: Board, settings, T_lidar_cam_guess=None, fallback: bool = True
) -> None:
    """Detect the LiDAR board of a capture whose image side succeeded (sets features or
    reason in place); ``fallback``: search the whole sweep when the guided search fails."""
    out.features = None
    try:
        lidar_board = detect_lidar_side(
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
    except CaptureRejected as exc:  # a DataError: caught first
        out.reason = f"LiDAR: {exc.reason}"
    except (DataError, ConfigError) as exc:
        out.reason = f"cloud: {exc}"
    except Exception as exc:  # one capture's failure is its reason, never the run's
        out.reason = f"LiDAR: {unexpected(exc, str(out.cloud_path or out.id))}"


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
        found = call_detector(
            detect_image_board,
            image_bgr,
            camera,
            board,
            source=source,
            **({"settings": settings.image} if settings.image is not None else {}),
        )
        return found, None
    except CaptureRejected as exc:  # a DataError: caught first
        return None, f"image: {exc.reason}"
    except (DataError, ConfigError) as exc:
        return None, f"image: {exc}"
    except Exception as exc:  # one capture's failure is its reason, never the run's
        return None, f"image: {unexpected(exc, source)}"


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
    jobs = settings.jobs or min(cpu_count(), 4)
    task = partial(_image_file_side, camera=camera, board=board, settings=settings)

    def outcome(r) -> tuple:  # an unexpected failure of one image: its reason, not fatal
        return r.value if r.ok else (None, f"image: {r.error}", 0.0)

    results = run_batch(
        task, todo, jobs, on_result=lambda k, n, r: _log_image(k, n, r.item.id, outcome(r))
    )
    return {r.item.id: outcome(r) for r in results}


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
        except Exception as exc:  # a reader's miss: this capture's reason
            out.reason = f"image: {pair.image_path}: {unexpected(exc, str(pair.image_path))}"
            return out
    try:
        cloud = read_cloud(pair.cloud_path, nonfinite="drop")
    except DataError as exc:
        out.reason = f"cloud: {exc}"
        return out
    except Exception as exc:  # a reader's miss: this capture's reason
        out.reason = f"cloud: {pair.cloud_path}: {unexpected(exc, str(pair.cloud_path))}"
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


def lidar_outcomes(image_outcomes, clouds, camera, board, settings) -> list[CaptureOutcome]:
    """The LiDAR sides of captures whose image sides are known (``image_outcomes``: one
    :class:`CaptureOutcome` per capture with ``image_board`` or a ``reason``; ``clouds``
    aligned), detected as :func:`extract_all` does (guided once enough captures have
    features). For studies that detect the images once and the LiDAR many times."""
    image_outcomes, clouds = list(image_outcomes), list(clouds)
    if len(image_outcomes) != len(clouds):
        raise ConfigError(
            f"lidar_outcomes: {len(image_outcomes)} image sides for {len(clouds)} clouds"
        )

    def make(o, cloud):
        def f(guess):
            out = CaptureOutcome(
                o.id, None, None, reason=o.reason, cloud=cloud, image_board=o.image_board
            )
            if o.image_board is not None:
                lidar_side(out, board, settings, guess)
            return out

        return f

    makers = [make(o, c) for o, c in zip(image_outcomes, clouds)]
    return extract_all(makers, camera, board, settings)


def second_pass(outcomes, T_cam_lidar, board, settings) -> int:
    """Re-detect every capture's LiDAR board guided by ``T_cam_lidar`` (a solution from
    many captures), as the captures detected before the first guess or on a wrong object.
    A board not found where the image and the solution put it (a solution a few cm / deg
    off) falls back to the whole sweep. With fewer than half (and than 3) found, the
    solution is not trusted (a wrong board pulled it off): each capture keeps its earlier
    board. Then, whatever the solution, a board the others contradict (:func:`rigid_mismatch_m`
    beyond ``settings.guide_margin_m``, with 2+ others) is dropped. Fallbacks are said in
    the capture's ``note`` and the log. Returns how many captures changed."""
    T_lidar_cam = invert_transform(T_cam_lidar)
    before = {}
    for o in outcomes:
        if o.image_board is None or o.cloud is None:
            continue
        before[id(o)] = (o.features, o.reason)
        o.note = None
        lidar_side(o, board, settings, T_lidar_cam, fallback=False)
    tried = [o for o in outcomes if id(o) in before]
    n_found = sum(o.features is not None for o in tried)
    trusted = n_found >= min(3, (len(tried) + 1) // 2)
    missed = {id(o): o.reason for o in tried if o.features is None}
    for o in tried:
        guided_reason = o.reason
        if not trusted:
            o.features, o.reason = before[id(o)]
            if o.features is not None:
                o.note = f"earlier board kept (the guided search found {n_found} of {len(tried)})"
        elif o.features is None and guided_reason.startswith("LiDAR: "):
            lidar_side(o, board, settings, None)  # the whole sweep
            if o.features is None:
                o.reason = guided_reason
            else:
                o.note = f"whole-sweep board (the guided search: {guided_reason[7:]})"
        if o.note:
            log.info("%s: %s", o.id, o.note)
    kept = [o for o in tried if o.features is not None]
    feats = [o.features for o in kept]
    for k, o in enumerate(kept):
        m = rigid_mismatch_m(o.features, feats[:k] + feats[k + 1 :]) if len(kept) > 2 else None
        if m is not None and m > settings.guide_margin_m:
            o.features, o.note = None, None
            o.reason = f"LiDAR: the board is {m:.2f} m off where the other captures put it" + (
                f" (the guided search: {missed[id(o)][7:]})" if missed.get(id(o)) else ""
            )
    changed = 0
    for o in tried:
        prev, after = before[id(o)][0], o.features
        if (prev is None) != (after is None) or (
            prev is not None
            and np.linalg.norm(after.lidar.center_lidar - prev.lidar.center_lidar) > 1e-3
        ):
            changed += 1
    return changed


def rigid_mismatch_m(features: CaptureFeatures, others) -> float | None:
    """How far (m) a capture's LiDAR board is from where the ``others`` (CaptureFeatures)
    put it, whatever the extrinsic (a rigid transform keeps distances): per other board,
    the largest LiDAR-camera difference of the centres' distance and of each centre's
    offset along the other's normal; the lower median of those (of two: the smaller, so
    one wrong board does not condemn a good one). None without others."""
    if not others:
        return None
    cl, cc = features.lidar.center_lidar, features.image.center_cam
    nl, nc = features.lidar.normal_lidar, features.image.normal_cam
    gaps = []
    for f in others:
        dl, dc = cl - f.lidar.center_lidar, cc - f.image.center_cam
        gaps.append(
            max(
                abs(np.linalg.norm(dl) - np.linalg.norm(dc)),
                abs(abs(dl @ f.lidar.normal_lidar) - abs(dc @ f.image.normal_cam)),
                abs(abs(dl @ nl) - abs(dc @ nc)),
            )
        )
    return float(np.sort(gaps)[(len(gaps) - 1) // 2])


def _guess(outcomes, camera, board, settings) -> np.ndarray | None:
    """A quick extrinsic (as T_lidar_cam) from the captures so far, or None if it fails."""
    feats = [o.features for o in outcomes if o.features is not None]
    try:
        res = solve_extrinsic(feats, camera, board, replace(settings.solver, joint=False))
    except CalibrationError:
        return None
    return invert_transform(res.T_cam_lidar)


def board_size_warning(outcomes, board: Board, tol_m: float) -> str | None:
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


def failure_summary(outcomes) -> str:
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
