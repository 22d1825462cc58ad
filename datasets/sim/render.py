"""Camera images of the simulated scene, through the camera's distortion.

The static background (walls, boxes, ground, sky) is ray-cast once per run on a coarse
pixel lattice and upsampled; the board and its stand are shaded per pixel at the pixel
centre and with ``supersample**2`` rays per pixel next to edges (anti-aliasing). Rays come
from :meth:`CameraModel.normalised_from_pixels` (undistortion) of a pixel-corner lattice,
interpolated bilinearly inside each pixel (:class:`PixelRays`). Then exposure, vignetting,
blur and pixel noise (:func:`finish_image`).

Pixel convention: OpenCV's, pixel (u, v) integer = pixel centre, pixel u covers
[u - 0.5, u + 0.5].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidarcam.camera import CameraModel
from lidarcam.datasets.sim.raycast import (
    BOARD,
    BOX,
    GROUND_HIT,
    NO_HIT,
    STAND,
    WALL,
    Ground,
    Planes,
    cast_rays,
)
from lidarcam.errors import ConfigError

# Grey levels (0-255) of the materials in the image, before shading and texture.
BOARD_WHITE, BOARD_BLACK = 225.0, 28.0
IMAGE_GREY = {STAND: 70.0, WALL: 150.0, BOX: 115.0}
GROUND_GREY, SKY_GREY = 95.0, 195.0


# ---------------------------------------------------------------- camera rays


class PixelRays:
    """Normalised ray coordinates (x/z, y/z) anywhere in a camera's image.

    Undistorts a lattice of nodes every ``step`` pixels once (covering [-0.5, W - 0.5] x
    [-0.5, H - 0.5]) and interpolates bilinearly between them: the distortion is smooth, so
    with step 4 the round-trip error is below 0.001 px for the default pinhole camera and
    0.03 px at the far corners of the default fisheye (measured).
    """

    def __init__(self, camera: CameraModel, step: int = 4):
        self.camera = camera
        self.step = int(step)
        self.origin = -float(step)  # pixel coordinate of node 0
        nu = int(np.ceil((camera.width + 2 * step) / step)) + 1
        nv = int(np.ceil((camera.height + 2 * step) / step)) + 1
        u, v = np.meshgrid(self.origin + step * np.arange(nu), self.origin + step * np.arange(nv))
        xy = camera.normalised_from_pixels(np.stack([u.ravel(), v.ravel()], axis=1))
        self.nodes = xy.reshape(nv, nu, 2)
        self.node_u = u[0]
        self.node_v = v[:, 0]

    def normalised(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Normalised coordinates (x, y) of pixel positions ``u``, ``v`` (same shape, float)."""
        fu = (np.asarray(u, np.float64) - self.origin) / self.step
        fv = (np.asarray(v, np.float64) - self.origin) / self.step
        iu = np.clip(np.floor(fu).astype(np.int64), 0, self.nodes.shape[1] - 2)
        iv = np.clip(np.floor(fv).astype(np.int64), 0, self.nodes.shape[0] - 2)
        au, av = fu - iu, fv - iv
        out = []
        for c in range(2):
            g = self.nodes[..., c]
            top = (1 - au) * g[iv, iu] + au * g[iv, iu + 1]
            bottom = (1 - au) * g[iv + 1, iu] + au * g[iv + 1, iu + 1]
            out.append((1 - av) * top + av * bottom)
        return out[0], out[1]


# ---------------------------------------------------------------- shading


def board_pattern_grey(x_board: np.ndarray, y_board: np.ndarray, board) -> np.ndarray:
    """Grey level (float32) of board-frame points (metres) on the board's front face.

    Checker squares inside the pattern, square (i, j) black when i + j is even (the square at
    the pattern's -x, -y corner is black), white margin elsewhere.
    """
    nx, ny = board.inner_corners
    s = board.square_size_m
    px, py = x_board + (nx + 1) * s / 2, y_board + (ny + 1) * s / 2
    i, j = np.floor(px / s), np.floor(py / s)
    in_pattern = (i >= 0) & (i <= nx) & (j >= 0) & (j <= ny)
    black = in_pattern & ((i + j) % 2 == 0)
    return np.where(black, BOARD_BLACK, BOARD_WHITE).astype(np.float32)


def is_black_square(x_board: np.ndarray, y_board: np.ndarray, board) -> np.ndarray:
    """(N,) bool: board-frame point on a black square."""
    return board_pattern_grey(x_board, y_board, board) < 0.5 * (BOARD_WHITE + BOARD_BLACK)


@dataclass(frozen=True)
class Texture:
    """A smooth procedural grey texture of world positions: a few random plane waves."""

    wavevectors: np.ndarray  # (K, 3) rad/m
    phases: np.ndarray  # (K,)

    @staticmethod
    def random(rng: np.random.Generator, n: int = 8, k_min: float = 1.5, k_max: float = 12.0):
        k = rng.normal(size=(n, 3))
        k *= (rng.uniform(k_min, k_max, n) / np.linalg.norm(k, axis=1))[:, None]
        return Texture(k, rng.uniform(0, 2 * np.pi, n))

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """(N,) float32 values in about [-1, 1]."""
        arg = points @ self.wavevectors.T + self.phases
        return (np.cos(arg).sum(axis=1) / np.sqrt(len(self.phases) / 2)).astype(np.float32) / 2


def render_static(
    pixel_rays: PixelRays,
    T_world_cam: np.ndarray,
    planes_world: Planes,
    ground_world: Ground | None,
    texture: Texture,
) -> np.ndarray:
    """Grey image (H, W) float32 of the static scene (walls, boxes, ground, sky), textured by
    world position: one ray per lattice node of ``pixel_rays``, upsampled bilinearly (the
    background needs no sharp edges)."""
    import cv2

    cam = pixel_rays.camera
    T_cam_world = np.linalg.inv(T_world_cam)
    planes = planes_world.transformed(T_cam_world)
    ground = ground_world.transformed(T_cam_world) if ground_world is not None else None
    nodes = pixel_rays.nodes.reshape(-1, 2)
    rays = np.hstack([nodes, np.ones((nodes.shape[0], 1))])
    hits = cast_rays(np.zeros(3), rays, planes, ground)
    base = np.array([IMAGE_GREY.get(int(m), 128.0) for m in planes.material], np.float32)
    grey = np.full(rays.shape[0], SKY_GREY, np.float32)
    on_plane = hits.plane >= 0
    grey[on_plane] = base[hits.plane[on_plane]]
    grey[hits.plane == GROUND_HIT] = GROUND_GREY
    hit = hits.plane != NO_HIT
    if hit.any():
        p_world = (rays[hit] * hits.t[hit, None]) @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
        amp = np.where(hits.plane[hit] == GROUND_HIT, 25.0, 30.0).astype(np.float32)
        grey[hit] += amp * texture(p_world)
        fade = np.clip(hits.t[hit] / 40.0, 0, 0.5).astype(np.float32)  # haze far away
        grey[hit] = (1 - fade) * grey[hit] + fade * SKY_GREY
    low = grey.reshape(pixel_rays.nodes.shape[:2])
    u, v = np.meshgrid(
        np.arange(cam.width, dtype=np.float32), np.arange(cam.height, dtype=np.float32)
    )
    s, o = pixel_rays.step, pixel_rays.origin
    return cv2.remap(low, (u - o) / s, (v - o) / s, cv2.INTER_LINEAR)


def projected_box(
    camera: CameraModel, outline_cam: np.ndarray, pad: int = 2
) -> tuple[int, int, int, int] | None:
    """Pixel box (u0, v0, u1, v1) holding the projection of ``outline_cam`` ((N, 3) points
    densely sampled along an object's edges, camera frame), clipped to the image; None when
    nothing projects into the image."""
    uv, ok = camera.project(outline_cam)
    if not ok.any():
        return None
    uv = uv[ok]
    u0 = int(max(0, np.floor(uv[:, 0].min()) - pad))
    v0 = int(max(0, np.floor(uv[:, 1].min()) - pad))
    u1 = int(min(camera.width, np.ceil(uv[:, 0].max()) + pad + 1))
    v1 = int(min(camera.height, np.ceil(uv[:, 1].max()) + pad + 1))
    if u1 <= u0 or v1 <= v0:
        return None
    return u0, v0, u1, v1


def _plane_homographies(planes_cam: Planes) -> np.ndarray:
    """(R, 3, 3) inverse homographies: H^-1 (x, y, 1) = (a, b, 1) / z for normalised image
    coordinates (x, y) of a point at in-plane coordinates (a, b) and camera depth z."""
    H = np.stack([planes_cam.axis_u, planes_cam.axis_v, planes_cam.centre], axis=2)
    return np.linalg.inv(H)


def _shade_samples(
    x: np.ndarray,
    y: np.ndarray,
    background: np.ndarray,
    planes_cam: Planes,
    h_inv: np.ndarray,
    board,
    board_factor: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Grey level and a label (0 background, 1 white board, 2 black board, 3+ other
    rectangle) of image samples at normalised coordinates x, y (float arrays)."""
    best = np.zeros(x.shape, np.float32)  # 1 / depth of the nearest hit (0 = none)
    grey = background.astype(np.float32, copy=True)
    label = np.zeros(x.shape, np.int8)
    centre_board = board.board_center
    for k in range(len(planes_cam)):
        h = h_inv[k]
        q2 = h[2, 0] * x + h[2, 1] * y + h[2, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            a = (h[0, 0] * x + h[0, 1] * y + h[0, 2]) / q2
            b = (h[1, 0] * x + h[1, 1] * y + h[1, 2]) / q2
        hit = (
            (q2 > best)
            & (np.abs(a) <= planes_cam.half_size[k, 0])
            & (np.abs(b) <= planes_cam.half_size[k, 1])
        )
        if not hit.any():
            continue
        best[hit] = q2[hit]
        if planes_cam.material[k] == BOARD:
            g = board_pattern_grey(a[hit] + centre_board[0], b[hit] + centre_board[1], board)
            grey[hit] = g * board_factor
            label[hit] = np.where(g > 0.5 * (BOARD_WHITE + BOARD_BLACK), 1, 2)
        else:
            grey[hit] = IMAGE_GREY.get(int(planes_cam.material[k]), 128.0)
            label[hit] = 3 + k
    return grey, label


def render_objects(
    image: np.ndarray,
    pixel_rays: PixelRays,
    planes_cam: Planes,
    board,
    box: tuple[int, int, int, int],
    supersample: int,
) -> None:
    """Draw the board (material BOARD, axes = board x, y; centre = backing-board centre) and
    the other rectangles of ``planes_cam`` (camera frame, all in front of the camera) into
    ``image`` (H, W) float32 inside ``box``, over the background already there. In place.

    Every pixel is shaded at its centre; pixels next to an edge (label change in their 3x3
    neighbourhood) are re-shaded as the mean of ``supersample`` x ``supersample`` samples.
    """
    import cv2

    u0, v0, u1, v1 = box
    h_inv = _plane_homographies(planes_cam)
    board_rows = np.flatnonzero(planes_cam.material == BOARD)
    factor = 1.0
    if board_rows.size:  # matte board lit from the camera, a bit darker at a slant
        c = planes_cam.centre[board_rows[0]]
        cos = abs(planes_cam.normal[board_rows[0]] @ c) / np.linalg.norm(c)
        factor = 0.82 + 0.18 * cos
    background = image[v0:v1, u0:u1]
    uu, vv = np.meshgrid(np.arange(u0, u1, dtype=np.float64), np.arange(v0, v1, dtype=np.float64))
    x, y = pixel_rays.normalised(uu, vv)
    grey, label = _shade_samples(x, y, background, planes_cam, h_inv, board, factor)
    if supersample > 1:
        lab = label.astype(np.uint8)
        kernel = np.ones((3, 3), np.uint8)
        edge = cv2.dilate(lab, kernel) != cv2.erode(lab, kernel)
        rows, cols = np.nonzero(edge)
        if rows.size:
            f = (np.arange(supersample) + 0.5) / supersample - 0.5
            fu, fv = np.meshgrid(f, f)
            su = (uu[rows, cols][:, None] + fu.ravel()[None]).ravel()
            sv = (vv[rows, cols][:, None] + fv.ravel()[None]).ravel()
            sx, sy = pixel_rays.normalised(su, sv)
            bg = np.repeat(background[rows, cols], supersample * supersample)
            g, _ = _shade_samples(sx, sy, bg, planes_cam, h_inv, board, factor)
            grey[rows, cols] = g.reshape(-1, supersample * supersample).mean(axis=1)
    image[v0:v1, u0:u1] = grey


def vignetting_gain(camera: CameraModel, strength: float) -> np.ndarray:
    """(H, W) float32 gain 1 - strength * r^2, r = distance from the principal point
    relative to the farthest image corner."""
    h, w = camera.height, camera.width
    cx, cy = camera.K[0, 2], camera.K[1, 2]
    u = (np.arange(w, dtype=np.float32) - cx) ** 2
    v = (np.arange(h, dtype=np.float32) - cy) ** 2
    r2_max = max(cx, w - cx) ** 2 + max(cy, h - cy) ** 2
    return (1.0 - strength * (v[:, None] + u[None, :]) / np.float32(r2_max)).astype(np.float32)


def finish_image(
    grey: np.ndarray,
    rng: np.random.Generator,
    blur_sigma_px: float,
    noise_sigma: float,
    gain: np.ndarray | float | None = None,
) -> np.ndarray:
    """Optics and sensor: ``gain`` (exposure and vignetting: one factor or (H, W) factors),
    gaussian blur (sigma in pixels), gaussian pixel noise (sigma in grey levels); returns a
    uint8 BGR image (H, W, 3) of a monochrome camera."""
    import cv2

    img = grey.astype(np.float32)
    if gain is not None:
        img *= gain
    if blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma_px)
    if noise_sigma > 0:
        img += np.float32(noise_sigma) * rng.standard_normal(img.shape, dtype=np.float32)
    out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return cv2.cvtColor(out, cv2.COLOR_GRAY2BGR)


# ---------------------------------------------------------------- default cameras


def default_camera(kind: str) -> CameraModel:
    """The simulator's default cameras.

    ``pinhole``: 1280x960, f = 1050 px, mild barrel plumb_bob distortion.
    ``fisheye``: 1920x1208 equidistant, the intrinsics of the real ACFR capture camera.
    """
    if kind == "pinhole":
        K = np.array([[1050.0, 0.0, 641.3], [0.0, 1050.0, 478.6], [0.0, 0.0, 1.0]])
        return CameraModel(K, np.array([-0.11, 0.06, 6e-4, -4e-4, 0.0]), "pinhole", 1280, 960)
    if kind == "fisheye":
        K = np.array([[1176.93, 0.0, 962.275], [0.0, 1177.72, 612.725], [0.0, 0.0, 1.0]])
        D = np.array([-0.0540096, -0.0784275, 0.0959641, -0.0515253])
        return CameraModel(K, D, "fisheye", 1920, 1208)
    raise ConfigError(f"unknown camera {kind!r}, expected 'pinhole' or 'fisheye'")
