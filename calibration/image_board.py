"""The checkerboard in one camera image: inner corners, board pose, plane and outer corners.

Pipeline (:func:`detect_image_board`):

1. :func:`find_board_corners`: ``cv2.findChessboardCornersSB`` on a downscaled copy (fast),
   then again at full resolution on a crop around the board (accurate; SB corners are
   sub-pixel by construction, ``CALIB_CB_ACCURACY``). Fallbacks: the transposed pattern
   (``inner_corners`` given as (height, width)), the full image at full resolution, and
   optionally ``CALIB_CB_EXHAUSTIVE``. Rejections: not found, partial (only a sub-pattern
   is visible or corners touch the image border), too blurry (mean edge width from
   ``cv2.estimateChessboardSharpness`` above ``max_edge_width_px``).
2. :func:`board_pose_from_corners`: PnP. Pinhole: ``cv2.solvePnP`` (IPPE) on the distorted
   pixels + ``cv2.solvePnPRefineLM``. Fisheye: corners undistorted to normalised coordinates
   with ``CameraModel.normalised_from_pixels``, IPPE with an identity K, then a
   Levenberg-Marquardt refinement of the pixel residual through the fisheye projection.
   The residual is always reported in pixels of the original (distorted) image.
3. :func:`canonical_board_pose`: one board frame among the equivalent corner orderings.

Canonical board frame (the corner-order / pose ambiguity). A checkerboard with an even
number of squares along both sides (e.g. 5x7 inner corners = 6x8 squares) looks the same
after a 180 degree turn, so ``findChessboardCornersSB`` may start from any of its corners;
the ordering can also be mirrored (which makes PnP return the board seen from behind). Every
ordering that maps the grid onto itself gives an equally good pose, related by
``R' = R @ M`` with ``M`` a grid symmetry (identity, 180 degrees about z, or a mirror combined
with flipping z; for square grids also the transposes). We pick, among them:

* those whose board +z axis points away from the camera (``R[:, 2] . t > 0``), so the normal
  towards the camera is ``normal_cam = -R[:, 2]``;
* of those, the one whose board x axis is closest to the camera's +x (right) and board y
  closest to camera +y (down): maximal ``R[0, 0] + R[1, 1]``.

``corners_px`` is re-indexed to match, so ``corners_px[k]`` is the image of
``board.inner_corner_points()[k]``. The backing board (centre ``-pattern_offset_m``, outer
corners :meth:`Board.outer_corner_points`) is placed in this canonical frame. The pattern
itself cannot tell a 180 degree turn apart, so if the board was physically held upside down
(its offset side pointing left/up in the image) the estimated backing board is shifted by
``2 * pattern_offset_m`` in the board plane (4 mm for the ACFR board's 2 mm offset). Hold an
offset board the same way up in every capture (or make the offset zero) to avoid that.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import cv2
import numpy as np

from lidarcam.board import SQUARES_COUNTED_HINT, Board
from lidarcam.calibration.features import CaptureRejected, ImageBoard
from lidarcam.camera import CameraModel
from lidarcam.errors import DataError
from lidarcam.geometry import make_transform, transform_points

log = logging.getLogger(__name__)

SB_FLAGS_DEFAULT = int(cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_ACCURACY)


@dataclass(frozen=True)
class ImageBoardSettings:
    """Settings of the image-side board detection (defaults in one place).

    Attributes:
        detect_max_side_px, first_try_side_px: the corner search runs first on a copy
            downscaled so that its longer side is ``first_try_side_px`` (2-3x faster than
            at 1000 px, and it finds the 40 ACFR boards), then, when that fails, at
            ``detect_max_side_px`` (pixels; 0 = skip that size; both 0 = full resolution).
        refine_full_res: after a downscaled find, search again at full resolution on a crop
            around the board (more accurate corners); falls back to the upscaled ones.
        sb_flags: ``cv2.findChessboardCornersSB`` flags (int).
        try_exhaustive: when nothing is found, retry with ``CALIB_CB_EXHAUSTIVE`` (slow:
            several seconds on a 2-Mpixel image; never needed on the ACFR captures).
        try_transposed: when nothing is found, retry with the pattern size transposed
            (``inner_corners`` written as (height, width)); the corners are re-ordered to the
            board's (width, height) layout.
        partial_pattern: the sub-pattern (inner corners) searched for when the full pattern
            is not found, to tell "partial" from "not found"; None = skip that check.
        border_margin_px: corners closer than this to the image border make the capture
            "partial" (the board is cut by the border).
        max_edge_width_px: reject as too blurry when the mean black/white edge width
            (``cv2.estimateChessboardSharpness``, full-resolution pixels) is above this.
        max_pnp_rms_px: reject when the RMS PnP residual of the inner corners is above this.
    """

    detect_max_side_px: int = 1000
    first_try_side_px: int = 640
    refine_full_res: bool = True
    sb_flags: int = SB_FLAGS_DEFAULT
    try_exhaustive: bool = False
    try_transposed: bool = True
    partial_pattern: tuple[int, int] | None = (3, 3)
    border_margin_px: float = 2.0
    max_edge_width_px: float = 5.0
    max_pnp_rms_px: float = 1.0


@dataclass(frozen=True)
class BoardCorners:
    """Inner corners found in one image.

    Attributes:
        corners_px: (nx*ny, 2) float64 sub-pixel corners, board (width, height) layout with
            x fastest; which corner is first is as the detector returned it (not canonical).
        edge_width_px: mean width of the pattern's edges (blur measure, pixels).
        sharpness: variance of the Laplacian inside the board (the ``ImageBoard`` field).
        method: which search found them (for logs and reports).
    """

    corners_px: np.ndarray
    edge_width_px: float
    sharpness: float
    method: str


# ---------------------------------------------------------------------- corner finding
def to_gray(image: np.ndarray, source: str = "image") -> np.ndarray:
    """(H, W) uint8 grey image from a (H, W) or (H, W, 3|4) BGR(A) uint8/uint16 array."""
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] not in (3, 4)):
        raise DataError(f"{source}: expected an (H, W) or (H, W, 3) image, got shape {img.shape}")
    if img.shape[0] < 16 or img.shape[1] < 16:
        raise DataError(f"{source}: image too small ({img.shape[1]}x{img.shape[0]})")
    if img.dtype == np.uint16:
        img = (img / 257).astype(np.uint8)
    elif img.dtype != np.uint8:
        raise DataError(f"{source}: expected a uint8 (or uint16) image, got {img.dtype}")
    if img.ndim == 3:
        code = cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY
        img = cv2.cvtColor(img, code)
    return np.ascontiguousarray(img)


def _find_sb(gray: np.ndarray, pattern: tuple[int, int], flags: int) -> np.ndarray | None:
    ok, corners = cv2.findChessboardCornersSB(gray, pattern, flags=flags)
    if not ok or corners is None:
        return None
    return corners.reshape(-1, 2).astype(np.float64)


def _transpose_order(corners: np.ndarray, pattern: tuple[int, int]) -> np.ndarray:
    """Corners found for pattern (ny, nx) re-ordered to the (nx, ny) layout, x fastest."""
    ny, nx = pattern  # the pattern that was searched: ny fastest
    return corners.reshape(nx, ny, 2).transpose(1, 0, 2).reshape(-1, 2)


def _square_px(corners: np.ndarray, nx: int, ny: int) -> float:
    grid = corners.reshape(ny, nx, 2)
    steps = np.concatenate(
        [
            np.linalg.norm(np.diff(grid, axis=1), axis=2).ravel(),
            np.linalg.norm(np.diff(grid, axis=0), axis=2).ravel(),
        ]
    )
    return float(np.median(steps))


def _search(
    gray: np.ndarray, board: Board, flags: int, transposed: bool
) -> tuple[np.ndarray | None, str]:
    """One SB search for the board's pattern (or its transpose); corners in board layout."""
    nx, ny = board.inner_corners
    pattern = (ny, nx) if transposed else (nx, ny)
    corners = _find_sb(gray, pattern, flags)
    if corners is None:
        return None, ""
    if transposed:
        corners = _transpose_order(corners, pattern)
    return corners, "transposed" if transposed else "sb"


def _refine_on_crop(
    gray: np.ndarray, coarse: np.ndarray, board: Board, flags: int, transposed: bool
) -> np.ndarray | None:
    """Full-resolution SB search on a crop around coarse corners; same corner order."""
    nx, ny = board.inner_corners
    margin = 2.0 * _square_px(coarse, nx, ny)
    h, w = gray.shape
    x0, y0 = np.maximum(np.floor(coarse.min(axis=0) - margin), 0).astype(int)
    x1, y1 = np.minimum(np.ceil(coarse.max(axis=0) + margin), [w, h]).astype(int)
    crop = np.ascontiguousarray(gray[y0:y1, x0:x1])
    fine, _ = _search(crop, board, flags, transposed)
    if fine is None:
        return None
    fine = fine + [x0, y0]
    # same grid, maybe another starting corner: align to the coarse ordering
    candidates = _grid_permutations(board)
    errors = [np.abs(fine[perm] - coarse).max() for _, perm in candidates]
    best = int(np.argmin(errors))
    if errors[best] > 0.25 * _square_px(coarse, nx, ny):
        return None
    return fine[candidates[best][1]]


def _laplacian_variance(gray: np.ndarray, corners: np.ndarray) -> float:
    hull = cv2.convexHull(corners.astype(np.float32)).astype(np.int32)
    mask = np.zeros(gray.shape, np.uint8)
    cv2.fillConvexPoly(mask, hull, 255)
    lap = cv2.Laplacian(gray, cv2.CV_64F)
    values = lap[mask > 0]
    return float(values.var()) if values.size else float("nan")


def find_board_corners(
    image: np.ndarray,
    board: Board,
    settings: ImageBoardSettings = ImageBoardSettings(),
    source: str = "",
) -> BoardCorners:
    """Find the board's inner corners in one image.

    Args:
        image: (H, W[, 3]) uint8 BGR or grey image.
        board: the target (``inner_corners`` = (width, height)).
        settings: search and rejection settings.
        source: name for messages (file name).
    Returns:
        The corners in board layout (x fastest), detector's starting corner.
    Raises:
        CaptureRejected: not found, partial, or too blurry (``reason`` says which).
        DataError: not an image.
    """
    gray = to_gray(image, source or "image")
    nx, ny = board.inner_corners
    flags = int(settings.sb_flags)
    h, w = gray.shape
    sides = sorted({int(v) for v in (settings.first_try_side_px, settings.detect_max_side_px) if v})
    scales = [side / max(h, w) for side in sides if side < max(h, w)]
    orientations = [False, True] if settings.try_transposed and nx != ny else [False]

    corners, method = None, ""
    for scale in scales:
        small = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        for transposed in orientations:
            coarse, method = _search(small, board, flags, transposed)
            if coarse is None:
                continue
            coarse = (coarse + 0.5) / scale - 0.5  # pixel centres of the full image
            fine = None
            if settings.refine_full_res:
                fine = _refine_on_crop(gray, coarse, board, flags, transposed)
            corners = fine if fine is not None else coarse
            method = f"{method}-{'fullres' if fine is not None else f'x{scale:.2f}'}"
            break
        if corners is not None:
            break
    if corners is None:
        # full image at full resolution (the transposed pattern only if not tried above:
        # each full-resolution search of a large image costs about a second)
        full_orientations = [False] if scales else orientations
        attempts = [(flags, t) for t in full_orientations]
        if settings.try_exhaustive and not flags & cv2.CALIB_CB_EXHAUSTIVE:
            attempts += [(flags | cv2.CALIB_CB_EXHAUSTIVE, t) for t in full_orientations]
        for attempt_flags, transposed in attempts:
            corners, method = _search(gray, board, attempt_flags, transposed)
            if corners is not None:
                method += "-fullimage" + ("-exhaustive" if attempt_flags != flags else "")
                break
    if corners is None:
        raise CaptureRejected(_not_found_reason(gray, board, settings))

    margin = settings.border_margin_px
    near = (
        (corners[:, 0] < margin)
        | (corners[:, 1] < margin)
        | (corners[:, 0] > w - 1 - margin)
        | (corners[:, 1] > h - 1 - margin)
    )
    if near.any():
        raise CaptureRejected(
            f"partial board: {int(near.sum())} inner corners within {margin:g} px of the "
            "image border"
        )
    sharp = cv2.estimateChessboardSharpness(
        gray, (nx, ny), corners.astype(np.float32).reshape(-1, 1, 2)
    )
    edge_width = float(sharp[0][0])
    if not np.isfinite(edge_width) or edge_width > settings.max_edge_width_px:
        raise CaptureRejected(
            f"too blurry: board edges {edge_width:.1f} px wide "
            f"(max_edge_width_px {settings.max_edge_width_px:g})"
        )
    return BoardCorners(corners, edge_width, _laplacian_variance(gray, corners), method)


def _not_found_reason(gray: np.ndarray, board: Board, settings: ImageBoardSettings) -> str:
    nx, ny = board.inner_corners
    sub = settings.partial_pattern
    h, w = gray.shape
    small = gray
    if settings.detect_max_side_px and max(h, w) > settings.detect_max_side_px:
        f = settings.detect_max_side_px / max(h, w)
        small = cv2.resize(gray, None, fx=f, fy=f, interpolation=cv2.INTER_AREA)
    if min(nx, ny) > 2:  # inner_corners counted the squares? (nx-1, ny-1) is then visible
        fewer = [(nx - 1, ny - 1)] + ([(ny - 1, nx - 1)] if nx != ny else [])
        if any(_find_sb(small, size, int(settings.sb_flags)) is not None for size in fewer):
            return (
                f"board.yaml says {nx}x{ny} inner corners; the image shows {nx - 1}x{ny - 1}: "
                f"{SQUARES_COUNTED_HINT} (or the board is cut by the image border)"
            )
    if sub is not None and (sub[0] < nx or sub[1] < ny):
        size = (min(sub[0], nx), min(sub[1], ny))
        if _find_sb(small, size, int(settings.sb_flags)) is not None:
            return (
                f"partial board: a {size[0]}x{size[1]} part of the pattern is visible but not "
                f"all {nx}x{ny} inner corners (cut by the image border, occluded, or "
                "inner_corners wrong in board.yaml)"
            )
    return f"checkerboard not found ({nx}x{ny} inner corners)"


# ---------------------------------------------------------------------- pose
def _grid_permutations(board: Board) -> list[tuple[np.ndarray, np.ndarray]]:
    """Symmetries of the inner-corner grid: (M (3, 3) proper rotation, perm (N,) int).

    ``pts[perm[k]] == M @ pts[k]`` on the board plane (z = 0), ``pts`` =
    ``board.inner_corner_points()``. M is the 2-D grid map with z flipped when it mirrors,
    so det M = +1 and ``R @ M`` is again a rotation.
    """
    pts = board.inner_corner_points()
    nx, ny = board.inner_corners
    s = board.square_size_m
    index = {}
    for k, (x, y, _) in enumerate(pts):
        index[(round(x / s * 2), round(y / s * 2))] = k
    maps = [np.diag([a, b]) for a in (1, -1) for b in (1, -1)]
    if nx == ny:
        maps += [np.array([[0, a], [b, 0]]) for a in (1, -1) for b in (1, -1)]
    out = []
    for A in maps:
        M = np.eye(3)
        M[:2, :2] = A
        M[2, 2] = np.linalg.det(A)
        mapped = pts[:, :2] @ A.T
        perm = np.array([index[(round(x / s * 2), round(y / s * 2))] for x, y in mapped])
        out.append((M, perm))
    return out


def canonical_board_pose(
    T_cam_board: np.ndarray, corners_px: np.ndarray, board: Board
) -> tuple[np.ndarray, np.ndarray]:
    """Pick the canonical one of the equivalent board frames (see the module docstring).

    Args:
        T_cam_board: (4, 4) pose solved with the corners in ``corners_px`` order.
        corners_px: (N, 2) the corners that pose was solved with.
        board: the target.
    Returns:
        (T_cam_board, corners_px) for the canonical frame: board +z away from the camera,
        board x closest to camera right, y closest to camera down.
    """
    R, t = T_cam_board[:3, :3], T_cam_board[:3, 3]
    best = None
    for M, perm in _grid_permutations(board):
        R2 = R @ M
        if R2[:, 2] @ t <= 0:
            continue  # board +z would point at the camera
        score = R2[0, 0] + R2[1, 1]
        if best is None or score > best[0] + 1e-12:
            best = (score, R2, perm)
    if best is None:  # cannot happen for a board in front of the camera; keep as solved
        return T_cam_board, corners_px
    _, R2, perm = best
    return make_transform(R2, t), corners_px[perm]


def _reprojection_rms_px(
    T_cam_board: np.ndarray, corners_px: np.ndarray, camera: CameraModel, board: Board
) -> float:
    uv, ok = camera.project(transform_points(T_cam_board, board.inner_corner_points()))
    if not ok.all():
        return float("inf")
    return float(np.sqrt(np.mean(np.sum((uv - corners_px) ** 2, axis=1))))


def _refine_fisheye_px(
    rvec: np.ndarray, tvec: np.ndarray, corners_px: np.ndarray, camera: CameraModel, board: Board
) -> tuple[np.ndarray, np.ndarray]:
    """Levenberg-Marquardt on the fisheye pixel residual (cv2.fisheye.projectPoints)."""
    from scipy.optimize import least_squares

    obj = board.inner_corner_points().reshape(-1, 1, 3)

    def residual(x):
        proj, _ = cv2.fisheye.projectPoints(obj, x[:3], x[3:], camera.K, camera.D)
        return (proj.reshape(-1, 2) - corners_px).ravel()

    def jacobian(x):
        # columns of the fisheye jacobian: f (2), c (2), k (4), rvec (3), tvec (3), alpha (1)
        _, jac = cv2.fisheye.projectPoints(obj, x[:3], x[3:], camera.K, camera.D)
        return jac[:, 8:14]

    x0 = np.concatenate([rvec.ravel(), tvec.ravel()])
    try:
        res = least_squares(residual, x0, jac=jacobian, method="lm")
    except (ValueError, cv2.error):  # keep the normalised-plane solution
        return rvec, tvec
    return res.x[:3].reshape(3, 1), res.x[3:].reshape(3, 1)


def board_pose_from_corners(
    corners_px: np.ndarray, camera: CameraModel, board: Board
) -> tuple[np.ndarray, float]:
    """PnP of the inner corners: (T_cam_board (4, 4), RMS residual in pixels).

    Args:
        corners_px: (nx*ny, 2) float pixels, board layout (x fastest), any starting corner.
        camera: intrinsics (pinhole or fisheye).
        board: the target.
    Returns:
        The pose for the given corner order (not canonical) and its RMS pixel residual.
    """
    corners_px = np.asarray(corners_px, dtype=np.float64).reshape(-1, 2)
    obj = board.inner_corner_points()
    if corners_px.shape[0] != obj.shape[0]:
        raise DataError(
            f"corners_px: expected {obj.shape[0]} corners for a {board.inner_corners} board, "
            f"got {corners_px.shape[0]}"
        )
    if camera.is_fisheye:
        normalised = camera.normalised_from_pixels(corners_px)
        eye, no_dist = np.eye(3), np.zeros(0)
        ok, rvec, tvec = cv2.solvePnP(obj, normalised, eye, no_dist, flags=cv2.SOLVEPNP_IPPE)
        if not ok:
            raise CaptureRejected("PnP failed (no pose for the corners found)")
        rvec, tvec = cv2.solvePnPRefineLM(obj, normalised, eye, no_dist, rvec, tvec)
        rvec, tvec = _refine_fisheye_px(rvec, tvec, corners_px, camera, board)
    else:
        ok, rvec, tvec = cv2.solvePnP(obj, corners_px, camera.K, camera.D, flags=cv2.SOLVEPNP_IPPE)
        if not ok:
            raise CaptureRejected("PnP failed (no pose for the corners found)")
        rvec, tvec = cv2.solvePnPRefineLM(obj, corners_px, camera.K, camera.D, rvec, tvec)
    R, _ = cv2.Rodrigues(rvec)
    T_cam_board = make_transform(R, tvec.ravel())
    return T_cam_board, _reprojection_rms_px(T_cam_board, corners_px, camera, board)


def image_board_from_pose(
    T_cam_board: np.ndarray,
    corners_px: np.ndarray,
    board: Board,
    reprojection_rms_px: float,
    sharpness: float = float("nan"),
) -> ImageBoard:
    """Board plane, normal (towards the camera), centre and outer corners in the camera frame
    from a (canonical) board pose."""
    R = T_cam_board[:3, :3]
    return ImageBoard(
        corners_px=np.asarray(corners_px, dtype=np.float64),
        T_cam_board=T_cam_board,
        normal_cam=-R[:, 2].copy(),
        center_cam=transform_points(T_cam_board, board.board_center[None])[0],
        corners_cam=transform_points(T_cam_board, board.outer_corner_points()),
        reprojection_rms_px=float(reprojection_rms_px),
        sharpness=float(sharpness),
    )


def detect_image_board(
    image_bgr: np.ndarray,
    camera: CameraModel,
    board: Board,
    settings: ImageBoardSettings = ImageBoardSettings(),
    source: str = "",
) -> ImageBoard:
    """Detect the board in one image and measure it in the camera frame.

    Args:
        image_bgr: (H, W, 3) uint8 BGR (or (H, W) grey) image, size = the camera's.
        camera: intrinsics of the image (pinhole plumb_bob/rational or fisheye).
        board: the target.
        settings: detection and rejection settings.
        source: name for messages (file name).
    Returns:
        The :class:`ImageBoard` in the canonical board frame (module docstring).
    Raises:
        DataError: the image size does not match the camera intrinsics, or not an image.
        CaptureRejected: board not found, partial, too blurry, or PnP residual too large.
    """
    image = np.asarray(image_bgr)
    if image.ndim < 2:
        raise DataError(f"{source or 'image'}: expected an image array, got shape {image.shape}")
    camera.check_image(image, source or "image")
    found = find_board_corners(image, board, settings, source)
    T_cam_board, rms = board_pose_from_corners(found.corners_px, camera, board)
    if not np.isfinite(rms) or rms > settings.max_pnp_rms_px:
        raise CaptureRejected(
            f"large PnP residual: RMS {rms:.2f} px (max_pnp_rms_px {settings.max_pnp_rms_px:g})"
        )
    T_cam_board, corners_px = canonical_board_pose(T_cam_board, found.corners_px, board)
    log.debug("%s: board found (%s), PnP RMS %.3f px", source, found.method, rms)
    return image_board_from_pose(T_cam_board, corners_px, board, rms, found.sharpness)
