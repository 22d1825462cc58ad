"""Checks of the camera and board files against what the images show, run once after the
image side of every capture: a mistake that spoils every capture is said once, with its
likely cause, instead of as many per-capture reasons.

* :func:`squares_counted_warning`: no image shows ``inner_corners`` but the images show
  ``inner_corners - 1`` each way (``board.yaml`` counted the squares).
* :func:`distortion_model_warning`: the PnP residuals of the inner corners are large on
  most captures. On good intrinsics they are 0.1-0.4 px (the 40 ACFR fisheye images: median
  0.16 px, max 0.37 px; simulated captures ~0.1 px), and one bad image (blur, a bent board)
  raises only its own capture's. So: a median above :data:`MEDIAN_PNP_RMS_LIMIT_PX` (0.5 px)
  over >= 3 captures is the camera file; from :data:`SUSPECT_PNP_RMS_PX` (0.25 px) on, the
  same K and D are tried under the other distortion model (and a pinhole file as a fisheye
  with D = 0), and a model that fits at least twice better (and below 0.5 px) is named: a
  fisheye labelled ``plumb_bob`` or the reverse. Otherwise the cause said is whether the
  residuals grow towards the image edges (the lens distortion is not modelled) or not
  (another camera's intrinsics, resized images).
"""

from __future__ import annotations

import logging
import re

import cv2
import numpy as np

from lidarcam.board import SQUARES_COUNTED_HINT, Board
from lidarcam.camera import CameraModel
from lidarcam.errors import ConfigError, DataError

from .image_board import ImageBoardSettings, board_pose_from_corners, find_board_corners

log = logging.getLogger(__name__)

MEDIAN_PNP_RMS_LIMIT_PX = 0.5  # median PnP RMS over the captures above this: the camera file
SUSPECT_PNP_RMS_PX = 0.25  # above this, other distortion models are tried on the corners
MAX_REDETECTED = 6  # captures rejected for their PnP residual whose corners are found again
MAX_TRIED = 12  # captures the other distortion models are tried on
_PNP_REASON = re.compile(r"large PnP residual: RMS ([0-9.]+) px")


def file_warnings(
    outcomes,
    camera: CameraModel,
    board: Board,
    image_settings: ImageBoardSettings | None = None,
    camera_source: str = "camera.yaml",
    board_source: str = "board.yaml",
) -> list[str]:
    """The warnings of :func:`squares_counted_warning` and :func:`distortion_model_warning`
    (each at most once) for the captures' image sides.

    Args:
        outcomes: the captures (``CaptureOutcome``: ``image_board``, ``reason``,
            ``image_path``) after the image side.
        camera, board: the models the images were searched with.
        image_settings: the image-side settings used (None: the defaults).
        camera_source, board_source: the files' names for the messages.
    """
    found = [
        squares_counted_warning(outcomes, board, board_source),
        distortion_model_warning(outcomes, camera, board, image_settings, camera_source),
    ]
    return [w for w in found if w]


def squares_counted_warning(outcomes, board: Board, board_source: str = "board.yaml") -> str:
    """One line when no image showed the board with ``inner_corners`` and at least half of
    the images showed it with one fewer each way; "" otherwise."""
    reasons = [o.reason or "" for o in outcomes if _image_tried(o)]
    if not reasons or any(o.image_board is not None for o in outcomes):
        return ""
    fewer = sum(SQUARES_COUNTED_HINT in r for r in reasons)
    if fewer == 0 or 2 * fewer < len(reasons):
        return ""
    nx, ny = board.inner_corners
    return (
        f"{board_source} says {nx}x{ny} inner corners; the images show {nx - 1}x{ny - 1} "
        f"({fewer} of {len(reasons)} images): {SQUARES_COUNTED_HINT}"
    )


def distortion_model_warning(
    outcomes,
    camera: CameraModel,
    board: Board,
    image_settings: ImageBoardSettings | None = None,
    camera_source: str = "camera.yaml",
) -> str:
    """One line when the camera file does not fit the images, naming the likely cause; ""
    otherwise (module docstring): at least 3 captures whose corners were found, and their
    median PnP RMS above :data:`MEDIAN_PNP_RMS_LIMIT_PX`, or above
    :data:`SUSPECT_PNP_RMS_PX` with another distortion model fitting twice better. Only
    past :data:`SUSPECT_PNP_RMS_PX`: the corners of up to :data:`MAX_REDETECTED` captures
    rejected for their residual are found again, and the other models are tried on up to
    :data:`MAX_TRIED` captures."""
    settings = image_settings or ImageBoardSettings()
    rms, corners, rejected = [], [], []
    for o in outcomes:
        if o.image_board is not None:
            rms.append(o.image_board.reprojection_rms_px)
            corners.append(o.image_board.corners_px)
        elif (match := _PNP_REASON.search(o.reason or "")) is not None:
            rms.append(float(match.group(1)))
            rejected.append(o.image_path)
    median = float(np.median(rms)) if rms else 0.0
    if len(rms) < 3 or median <= SUSPECT_PNP_RMS_PX:
        return ""
    for path in [p for p in rejected if p is not None][:MAX_REDETECTED]:
        found = _corners_again(path, board, settings)
        if found is not None:
            corners.append(found)
    corners = corners[:: max(1, -(-len(corners) // MAX_TRIED))]  # at most MAX_TRIED, spread
    tried = [(_median_rms(corners, alt, board), n, kept) for n, kept, alt in _alternatives(camera)]
    best = min(tried, default=None)
    other_fits = best is not None and best[0] <= min(MEDIAN_PNP_RMS_LIMIT_PX, median / 2)
    if median <= MEDIAN_PNP_RMS_LIMIT_PX and not other_fits:
        return ""
    name = camera.to_dict()["distortion_model"]
    head = (
        f"{camera_source}: distortion_model {name} does not fit the images: PnP residual "
        f"median {median:.2f} px over {len(rms)} captures ({len(rejected)} rejected for it)"
    )
    if other_fits:
        lens = "a fisheye" if best[1] == "equidistant" else "not a fisheye"
        return (
            f"{head}; with distortion_model {best[1]} and {best[2]} the corners fit to "
            f"{best[0]:.2f} px (median): the lens is likely {lens}; set distortion_model: "
            f"{best[1]} (or calibrate the intrinsics again)"
        )
    cause = _likely_cause(corners, camera, board, name)
    return f"{head}, more than {MEDIAN_PNP_RMS_LIMIT_PX:g} px; {cause}"


def _image_tried(o) -> bool:
    return o.image_board is not None or (o.reason or "").startswith("image:")


def _corners_again(path, board: Board, settings: ImageBoardSettings) -> np.ndarray | None:
    from lidarcam.io import read_image

    try:
        return find_board_corners(read_image(path), board, settings, str(path)).corners_px
    except DataError:  # CaptureRejected included
        return None


def _median_rms(corners: list[np.ndarray], camera: CameraModel, board: Board) -> float:
    values = []
    for c in corners:
        try:
            values.append(board_pose_from_corners(c, camera, board)[1])
        except (DataError, cv2.error):  # PnP failed: this model cannot explain the corners
            values.append(np.inf)
    return float(np.median(values)) if values else np.inf


def _alternatives(camera: CameraModel) -> list[tuple[str, str, CameraModel]]:
    """(model name, what is kept, model): the same K and D under the other distortion model
    (for a pinhole file also a fisheye with D = 0)."""
    K, D, w, h = camera.K, camera.D, camera.width, camera.height
    if camera.is_fisheye:
        candidates = [("plumb_bob", "the same K and D", "pinhole", np.pad(D, (0, 1)))]
    else:
        candidates = [("equidistant", "the same K, D = 0", "fisheye", np.zeros(4))]
        if D.size >= 4 and D.any():
            candidates.insert(0, ("equidistant", "the same K and D", "fisheye", D[:4]))
    out = []
    for name, kept, model, coefficients in candidates:
        try:
            out.append((name, kept, CameraModel(K, coefficients, model, w, h)))
        except ConfigError:  # not invertible over the image: not a candidate
            continue
    return out


def _likely_cause(corners, camera: CameraModel, board: Board, name: str) -> str:
    if not corners:
        return "no corners found again to look for the cause"
    centre, far = _radial_trend(corners, camera, board)
    if far > 1.5 * centre:
        return (
            f"the residuals grow towards the image edges ({centre:.2f} px for the boards "
            f"nearest the centre, {far:.2f} px for the farthest): the lens distortion is not "
            f"what {name} with these coefficients describes (a fisheye lens labelled "
            f"{name}?); calibrate the intrinsics again with the right model"
        )
    return (
        "the residuals do not grow towards the image edges: the intrinsics are likely of "
        "another camera or another image size"
    )


def _radial_trend(corners, camera: CameraModel, board: Board) -> tuple[float, float]:
    """Median PnP RMS of the boards nearest the principal point vs the farthest half."""
    radius = np.array([np.linalg.norm(c.mean(axis=0) - camera.K[:2, 2]) for c in corners])
    rms = np.array([_median_rms([c], camera, board) for c in corners])
    order = np.argsort(radius)
    half = max(1, len(order) // 2)
    return float(np.median(rms[order[:half]])), float(np.median(rms[order[-half:]]))
