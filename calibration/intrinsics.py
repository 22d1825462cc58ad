"""Camera intrinsics from checkerboard images (``lidarcam intrinsics``).

The same captures as the extrinsic calibration (or any set of board images): inner corners
by :func:`lidarcam.calibration.image_board.find_board_corners` (same rejections: not found,
partial, too blurry), then ``cv2.calibrateCameraExtended`` (pinhole, ``plumb_bob`` or the
8-coefficient ``rational_polynomial``) or ``cv2.fisheye.calibrate`` (equidistant). Images
the fisheye solver finds ill-conditioned, and images whose own RMS reprojection error after
the first solve is above ``max_image_rms_px``, are rejected with the reason and the camera
is solved again without them. Every image appears in the result, used or rejected.

RMS values are the root mean square of the per-corner pixel distance (as
``cv2.calibrateCamera`` reports it), over all corners of the used images.
"""

from __future__ import annotations

import logging
import os
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from lidarcam.board import Board
from lidarcam.camera import CameraModel
from lidarcam.errors import CalibrationError, ConfigError, DataError, LidarcamError

from .features import CaptureRejected
from .image_board import ImageBoardSettings, find_board_corners

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")


@dataclass(frozen=True)
class IntrinsicsSettings:
    """Settings of the intrinsic calibration (defaults in one place).

    Attributes:
        image: corner detection and rejection settings (PnP settings unused here).
        rational: pinhole only: estimate the 8-coefficient rational model (k1..k6, p1, p2).
        fix_k3: pinhole plumb_bob only: keep k3 = 0 (often better for narrow lenses).
        fix_principal_point: keep cx, cy at the image centre.
        max_image_rms_px: after the first solve, reject images whose own RMS is above this
            and solve again (one pass); 0 disables the check.
        min_images: fewest usable images for a solve.
        max_iterations: solver iteration limit.
    """

    image: ImageBoardSettings = field(default_factory=ImageBoardSettings)
    rational: bool = False
    fix_k3: bool = False
    fix_principal_point: bool = False
    max_image_rms_px: float = 1.0
    min_images: int = 5
    max_iterations: int = 100

    def __post_init__(self):
        if self.min_images < 3:
            raise ConfigError(f"intrinsics: min_images must be >= 3, got {self.min_images}")
        if self.max_image_rms_px < 0:
            raise ConfigError("intrinsics: max_image_rms_px must be >= 0")


@dataclass
class ImageResult:
    """One image of the calibration: used (with its error) or rejected (with the reason).

    Attributes:
        image: path of the image.
        used: whether the final solve used it.
        reason: why not (empty when used).
        rms_px: its RMS reprojection error under the final model (NaN when not solved).
        edge_width_px: blur measure of the board (NaN when not found).
        detection: which corner search found the board.
    """

    image: str
    used: bool = False
    reason: str = ""
    rms_px: float = float("nan")
    edge_width_px: float = float("nan")
    detection: str = ""


@dataclass
class IntrinsicsResult:
    """Outcome of :func:`calibrate_intrinsics`.

    Attributes:
        camera: the calibrated model.
        rms_px: RMS reprojection error over all corners of the used images (pixels).
        images: every input image, used or rejected, in input order.
        board: the target.
        settings: the settings used.
        seconds: wall time.
        std_intrinsics: pinhole only: standard deviations of fx, fy, cx, cy, k1, k2, p1, p2,
            k3, k4, k5, k6 (OpenCV order; NaN for fisheye).
    """

    camera: CameraModel
    rms_px: float
    images: list[ImageResult]
    board: Board
    settings: IntrinsicsSettings
    seconds: float = 0.0
    std_intrinsics: np.ndarray = field(default_factory=lambda: np.full(12, np.nan))

    @property
    def used(self) -> list[ImageResult]:
        return [r for r in self.images if r.used]

    @property
    def rejected(self) -> list[ImageResult]:
        return [r for r in self.images if not r.used]

    def report(self) -> dict:
        """The JSON report (schema in the README)."""
        from lidarcam import __version__

        rms = np.array([r.rms_px for r in self.used])
        return {
            "tool": f"lidarcam {__version__} intrinsics",
            "model": self.camera.model,
            "camera": self.camera.to_dict(),
            "rms_px": self.rms_px,
            "image_rms_px": {
                "median": float(np.median(rms)) if rms.size else None,
                "max": float(np.max(rms)) if rms.size else None,
            },
            "std_intrinsics": {
                name: float(v)
                for name, v in zip(
                    ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"),
                    self.std_intrinsics,
                    strict=False,
                )
                if np.isfinite(v)
            },
            "n_images": len(self.images),
            "n_used": len(self.used),
            "images": [
                {
                    "image": r.image,
                    "used": r.used,
                    "reason": r.reason or None,
                    "rms_px": r.rms_px,
                    "edge_width_px": r.edge_width_px,
                    "detection": r.detection or None,
                }
                for r in self.images
            ],
            "board": self.board.to_dict(),
            "settings": _settings_dict(self.settings),
            "seconds": self.seconds,
        }


def _settings_dict(settings: IntrinsicsSettings) -> dict:
    from dataclasses import asdict

    return asdict(settings)


def natural_key(path: Path) -> list:
    """Sort key of a file name with its digit runs as numbers (pose2 before pose10)."""
    return [int(p) if p.isdigit() else p.lower() for p in re.split(r"(\d+)", path.name)]


def list_images(folder: str | os.PathLike) -> list[Path]:
    """Image files of a folder (by suffix), in natural order (pose2 before pose10)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder}: image folder not found")
    images = sorted(
        (p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES),
        key=natural_key,
    )
    if not images:
        raise DataError(f"{folder}: no images ({', '.join(IMAGE_SUFFIXES)})")
    return images


def _solve(
    corners: list[np.ndarray],
    board: Board,
    size: tuple[int, int],
    fisheye: bool,
    settings: IntrinsicsSettings,
) -> tuple[CameraModel, np.ndarray]:
    """One solve: (camera, std of the intrinsics). Raises cv2.error on failure."""
    w, h = size
    obj = board.inner_corner_points()
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, settings.max_iterations, 1e-12)
    if fisheye:
        objs = [obj.reshape(-1, 1, 3) for _ in corners]
        imgs = [c.reshape(-1, 1, 2) for c in corners]
        flags = (
            cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC
            | cv2.fisheye.CALIB_CHECK_COND
            | cv2.fisheye.CALIB_FIX_SKEW
        )
        K0 = None
        if settings.fix_principal_point:
            flags |= cv2.fisheye.CALIB_FIX_PRINCIPAL_POINT | cv2.fisheye.CALIB_USE_INTRINSIC_GUESS
            f0 = 0.5 * max(w, h)
            K0 = np.array([[f0, 0, (w - 1) / 2], [0, f0, (h - 1) / 2], [0, 0, 1.0]])
        _, K, D, _, _ = cv2.fisheye.calibrate(
            objs, imgs, (w, h), K0, None if K0 is None else np.zeros(4), flags=flags,
            criteria=criteria,
        )  # fmt: skip
        return CameraModel(K, D.ravel(), "fisheye", w, h), np.full(12, np.nan)
    objs = [obj.astype(np.float32) for _ in corners]
    imgs = [c.astype(np.float32).reshape(-1, 1, 2) for c in corners]
    flags = 0
    if settings.rational:
        flags |= cv2.CALIB_RATIONAL_MODEL
    elif settings.fix_k3:
        flags |= cv2.CALIB_FIX_K3
    if settings.fix_principal_point:
        flags |= cv2.CALIB_FIX_PRINCIPAL_POINT
    out = cv2.calibrateCameraExtended(
        objs, imgs, (w, h), None, None, flags=flags, criteria=criteria
    )
    K, D, std = out[1], out[2], out[5]
    n_dist = 8 if settings.rational else 5
    std = np.asarray(std, dtype=np.float64).ravel()
    std_out = np.full(12, np.nan)
    std_out[: 4 + n_dist] = std[: 4 + n_dist]
    return CameraModel(K, D.ravel()[:n_dist], "pinhole", w, h), std_out


def _image_rms_px(camera: CameraModel, corners: np.ndarray, board: Board) -> float:
    """RMS residual of one image under ``camera`` with its own best board pose."""
    from .image_board import board_pose_from_corners

    try:
        _, rms = board_pose_from_corners(corners, camera, board)
    except (CaptureRejected, cv2.error, LidarcamError):
        return float("inf")
    return rms


def _ill_conditioned_index(exc: cv2.error) -> int | None:
    match = re.search(r"input array (\d+)", str(exc))
    return int(match.group(1)) if match else None


def calibrate_intrinsics(
    images: list[str | os.PathLike],
    board: Board,
    fisheye: bool = False,
    settings: IntrinsicsSettings = IntrinsicsSettings(),
    progress: bool = False,
) -> IntrinsicsResult:
    """Calibrate a camera from checkerboard images.

    Args:
        images: image files (all the same size).
        board: the target.
        fisheye: solve the OpenCV fisheye (equidistant) model instead of pinhole.
        settings: detection, model and rejection settings.
        progress: show a tqdm progress bar (stderr) over the images.
    Returns:
        The model, its RMS error, and every image used or rejected with the reason.
    Raises:
        CalibrationError: fewer than ``settings.min_images`` usable images, or no solution.
        DataError: ``images`` empty.
    """
    from tqdm import tqdm

    t0 = time.perf_counter()
    if not images:
        raise DataError("intrinsics: no images given")
    from lidarcam.io import read_image

    results = [ImageResult(str(p)) for p in images]
    corners: dict[int, np.ndarray] = {}
    size: tuple[int, int] | None = None
    for i, path in enumerate(tqdm(images, desc="corners", unit="image", disable=not progress)):
        res = results[i]
        try:
            image = read_image(path)
        except DataError as exc:
            res.reason = str(exc)
            continue
        h, w = image.shape[:2]
        if size is None:
            size = (w, h)
        elif (w, h) != size:
            res.reason = f"image is {w}x{h}, the first image was {size[0]}x{size[1]}"
            continue
        try:
            found = find_board_corners(image, board, settings.image, str(path))
        except CaptureRejected as exc:
            res.reason = exc.reason
            log.info("%s: rejected: %s", path, exc.reason)
            continue
        corners[i] = found.corners_px
        res.edge_width_px, res.detection = found.edge_width_px, found.method

    def solve(active: list[int]) -> tuple[CameraModel, np.ndarray, list[int]]:
        active = list(active)
        while True:
            if len(active) < settings.min_images:
                raise CalibrationError(
                    f"intrinsics: only {len(active)} usable images (min_images "
                    f"{settings.min_images}); rejected: "
                    + "; ".join(f"{Path(r.image).name}: {r.reason}" for r in results if r.reason)
                )
            try:
                camera, std = _solve([corners[i] for i in active], board, size, fisheye, settings)
                return camera, std, active
            except cv2.error as exc:
                bad = _ill_conditioned_index(exc) if fisheye else None
                if bad is None or bad >= len(active):
                    raise CalibrationError(f"intrinsics: the solver failed ({exc.err})") from exc
                results[active[bad]].reason = "ill-conditioned view for the fisheye solver"
                log.info("%s: ill-conditioned, dropped", results[active[bad]].image)
                del active[bad]

    camera, std, active = solve(sorted(corners))
    if settings.max_image_rms_px > 0:
        per_image = {i: _image_rms_px(camera, corners[i], board) for i in active}
        bad = [i for i in active if per_image[i] > settings.max_image_rms_px]
        if bad and len(active) - len(bad) >= settings.min_images:
            for i in bad:
                results[i].reason = (
                    f"image RMS {per_image[i]:.2f} px after the first solve "
                    f"(max_image_rms_px {settings.max_image_rms_px:g})"
                )
            camera, std, active = solve([i for i in active if i not in bad])

    squared, count = 0.0, 0
    for i in corners:
        rms = _image_rms_px(camera, corners[i], board)
        results[i].rms_px = rms
        if i in active:
            results[i].used = True
            squared += rms**2 * corners[i].shape[0]
            count += corners[i].shape[0]
    rms_all = float(np.sqrt(squared / count))
    log.info("intrinsics: RMS %.3f px from %d of %d images", rms_all, len(active), len(images))
    return IntrinsicsResult(
        camera, rms_all, results, board, settings, time.perf_counter() - t0, std
    )


def write_intrinsics(
    result: IntrinsicsResult, camera_yaml: str | os.PathLike, report_json: str | os.PathLike
) -> list[Path]:
    """Write ``camera.yaml`` (ROS camera_info style) and the JSON report, atomically."""
    from lidarcam.io import write_json, write_yaml

    return [
        write_yaml(camera_yaml, result.camera.to_dict()),
        write_json(report_json, result.report()),
    ]


def model_difference_px(
    camera_a: CameraModel,
    camera_b: CameraModel,
    step_px: int = 16,
    uv_px: np.ndarray | None = None,
) -> dict:
    """How far apart two models put the same rays: pixels of ``camera_a`` (a grid with
    ``step_px`` spacing over the whole image, or the given ``uv_px`` (N, 2)) are unprojected
    with ``a`` and projected with ``b``; returns mean / median / max distance (pixels) over
    the points that ``b`` projects into the image.

    Useful to compare intrinsics whose coefficients differ but which agree where it matters
    (pass the detected corners as ``uv_px`` for the region the images cover). The
    ``rotation_aligned_*`` keys give the same after the best common rotation of the rays
    (``rotation_deg``): what is left is the difference in the models' shape.
    """
    if (camera_a.width, camera_a.height) != (camera_b.width, camera_b.height):
        raise DataError(
            f"model_difference_px: sizes differ ({camera_a.width}x{camera_a.height} vs "
            f"{camera_b.width}x{camera_b.height})"
        )
    if uv_px is None:
        u, v = np.meshgrid(
            np.arange(0, camera_a.width, step_px, dtype=np.float64),
            np.arange(0, camera_a.height, step_px, dtype=np.float64),
        )
        uv = np.stack([u.ravel(), v.ravel()], axis=1)
    else:
        uv = np.asarray(uv_px, dtype=np.float64).reshape(-1, 2)
    rays = camera_a.unproject(uv)
    uv_b, ok = camera_b.project(rays)
    ok &= camera_b.in_image(uv_b)
    out = _distance_stats(uv_b[ok] - uv[ok], "")
    # the same after the best common rotation (a principal-point shift is almost a rotation
    # of the camera, which per-image board poses absorb)
    rays_b = camera_b.unproject(uv)
    good = ok & np.isfinite(rays_b).all(axis=1)
    if good.sum() >= 3:
        from scipy.spatial.transform import Rotation

        rot, _ = Rotation.align_vectors(rays_b[good], rays[good])
        uv_rot, ok_rot = camera_b.project(rot.apply(rays[good]))
        ok_rot &= camera_b.in_image(uv_rot)
        out.update(_distance_stats(uv_rot[ok_rot] - uv[good][ok_rot], "rotation_aligned_"))
        out["rotation_deg"] = float(np.degrees(rot.magnitude()))
    return out


def _distance_stats(diff: np.ndarray, prefix: str) -> dict:
    d = np.linalg.norm(diff, axis=1)
    if d.size == 0:
        nan = float("nan")
        return {f"{prefix}mean_px": nan, f"{prefix}median_px": nan, f"{prefix}max_px": nan}
    return {
        f"{prefix}mean_px": float(d.mean()),
        f"{prefix}median_px": float(np.median(d)),
        f"{prefix}max_px": float(d.max()),
    }
