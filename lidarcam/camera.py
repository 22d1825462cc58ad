"""Camera models: pinhole (OpenCV plumb_bob / rational_polynomial) and fisheye (equidistant).

One :class:`CameraModel` type projects camera-frame points to pixels and unprojects pixels
to rays, for either model. Camera frame = OpenCV: x right, y down, z forward; metres.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lidarcam.errors import ConfigError, DataError

PINHOLE_MODELS = ("plumb_bob", "rational_polynomial", "pinhole")
FISHEYE_MODELS = ("fisheye", "equidistant")
MAX_IMAGE_SIDE = 1_000_000  # pixels; width x height is bounded by limits().max_image_pixels
MAX_DISTORTION = 1e4  # |coefficient|: beyond any lens model in use


def _image_size(width, height) -> tuple[int, int]:
    from lidarcam.limits import limits

    size = []
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
            raise ConfigError(f"camera {name} must be a number of pixels, got {value!r}")
        if value != value or value != int(value) or value < 0:
            raise ConfigError(f"camera {name} must be a whole number of pixels, got {value!r}")
        size.append(int(value))
    if size[0] * size[1] > limits().max_image_pixels:
        raise ConfigError(
            f"camera image {size[0]}x{size[1]} is larger than the limit "
            f"(max_image_pixels = {limits().max_image_pixels})"
        )
    return size[0], size[1]


def _check_against_image(camera: CameraModel, source: str) -> None:
    """A camera read from a file: focal lengths and principal point plausible for its image
    (fx, fy up to 100x the image side, a field of view of ~0.6 deg; principal point within
    one image size of the image)."""
    K, w, h = camera.K, camera.width, camera.height
    side = max(w, h)
    if max(K[0, 0], K[1, 1]) > 100 * side or abs(K[0, 1]) > 100 * side:
        raise DataError(
            f"{source}: K: fx {K[0, 0]:g}, fy {K[1, 1]:g} (skew {K[0, 1]:g}) px are implausible "
            f"for a {w}x{h} image (more than 100x its size)"
        )
    if not (-w <= K[0, 2] <= 2 * w and -h <= K[1, 2] <= 2 * h):
        raise DataError(
            f"{source}: K: principal point ({K[0, 2]:g}, {K[1, 2]:g}) px is more than one "
            f"image size outside the {w}x{h} image"
        )


def _check_matrices(K: np.ndarray, D: np.ndarray) -> None:
    if not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ConfigError(f"camera matrix K is not valid (fx, fy > 0, finite): {K.tolist()}")
    if (
        abs(K[1, 0]) > 1e-9
        or abs(K[2, 0]) > 1e-12
        or abs(K[2, 1]) > 1e-12
        or abs(K[2, 2] - 1) > 1e-9
    ):
        raise ConfigError(
            f"camera matrix K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]], got {K.tolist()}"
        )
    if not np.isfinite(D).all():
        raise ConfigError(f"camera distortion D has NaN/inf: {D.tolist()}")
    if D.size and np.abs(D).max() > MAX_DISTORTION:
        raise ConfigError(
            f"camera distortion D = {D.tolist()}: a coefficient beyond {MAX_DISTORTION:g}"
        )


@dataclass(frozen=True, eq=False)
class CameraModel:
    """Intrinsics of one camera.

    Attributes:
        K: (3, 3) float64 camera matrix (pixels).
        D: distortion coefficients: pinhole k1 k2 p1 p2 [k3 [k4 k5 k6]], fisheye k1..k4.
        model: ``"pinhole"`` or ``"fisheye"``.
        width, height: image size in pixels.
    """

    K: np.ndarray
    D: np.ndarray
    model: str
    width: int
    height: int

    def __post_init__(self):
        if self.model not in ("pinhole", "fisheye"):
            raise ConfigError(f"camera model must be 'pinhole' or 'fisheye', got {self.model!r}")
        try:
            K = np.asarray(self.K, dtype=np.float64).reshape(3, 3)
            D = np.asarray(self.D, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"camera K must be 9 numbers and D numbers ({exc})") from None
        if self.model == "fisheye":
            if D.size not in (0, 4) and not (D.size > 4 and not D[4:].any()):
                raise ConfigError(
                    f"fisheye (equidistant) distortion has 4 coefficients k1..k4 (or none), "
                    f"got {D.size}: {D.tolist()}"
                )
            D = np.pad(D, (0, max(0, 4 - D.size)))[:4]
        elif D.size not in (0, 4, 5, 8, 12, 14):
            raise ConfigError(
                f"pinhole distortion needs 4, 5, 8, 12 or 14 coefficients, got {D.size}"
            )
        width, height = _image_size(self.width, self.height)
        _check_matrices(K, D)
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "D", D)
        object.__setattr__(self, "width", width)
        object.__setattr__(self, "height", height)
        object.__setattr__(self, "_max_radius", self._valid_radius())
        if not np.isfinite(self._max_radius) and self.D.any():
            raise ConfigError(
                f"camera distortion D = {self.D.tolist()} cannot be inverted over the "
                f"{width}x{height} image"
            )

    # ------------------------------------------------------------------ construction
    @classmethod
    def pinhole(cls, K, width: int, height: int, D=None) -> CameraModel:
        return cls(
            np.asarray(K), np.zeros(5) if D is None else np.asarray(D), "pinhole", width, height
        )

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> CameraModel:
        """Read ``camera.yaml``: ROS ``camera_info`` keys (``K``/``D`` or ``camera_matrix``/
        ``distortion_coefficients`` with ``data``; a ``rostopic echo``/``ros2 topic echo``
        of a ``camera_info`` message, trailing ``---`` included), or OpenCV FileStorage YAML
        (``%YAML:1.0``, ``image_width``/``image_height``).

        Raises:
            DataError: naming the file and the field: a missing or malformed field, K not a
                camera matrix (fx, fy > 0, last row 0 0 1), D not finite or too large,
                a size that is not a positive integer, an unknown distortion model.
        """
        from lidarcam.io import read_yaml

        path = Path(path)
        data = read_yaml(path)
        if not isinstance(data, dict):
            raise DataError(f"{path}: expected a mapping of camera settings")
        return cls.from_dict(data, str(path))

    @classmethod
    def from_dict(cls, data: dict, source: str = "camera") -> CameraModel:
        """A camera from a ``camera_info``-style mapping (see :meth:`from_file`)."""
        from lidarcam.text_io import yaml_integer, yaml_numbers

        def matrix(*keys):
            for key in keys:
                if key in data:
                    value = data[key]
                    if not isinstance(value, dict):
                        return yaml_numbers(value, source, key)
                    numbers = yaml_numbers(value.get("data"), source, f"{key}.data")
                    if "rows" in value or "cols" in value:  # cross-check the header fields
                        rows = yaml_integer(value.get("rows"), source, f"{key}.rows", 0, 1000)
                        cols = yaml_integer(value.get("cols"), source, f"{key}.cols", 0, 1000)
                        if rows * cols != numbers.size:
                            raise DataError(
                                f"{source}: {key}: rows x cols = {rows} x {cols} but "
                                f"{numbers.size} numbers in data"
                            )
                    return numbers
            return None

        K = matrix("K", "k", "camera_matrix")
        D = matrix("D", "d", "distortion_coefficients")
        if K is None:
            raise DataError(f"{source}: no camera matrix (expected key K or camera_matrix)")
        if K.size != 9:
            raise DataError(f"{source}: K must have 9 numbers, got {K.size}")
        size = []
        for keys in (("width", "image_width"), ("height", "image_height")):
            key = next((k for k in keys if k in data), None)
            if key is None:
                raise DataError(f"{source}: {keys[0]} (or {keys[1]}) missing")
            size.append(yaml_integer(data[key], source, key, 1, MAX_IMAGE_SIDE))
        name = data.get("distortion_model", data.get("model", "plumb_bob"))
        if not isinstance(name, str):
            raise DataError(f"{source}: distortion_model must be a name, got {name!r}")
        name = name.strip().lower() or "plumb_bob"
        if name in FISHEYE_MODELS:
            model = "fisheye"
        elif name in PINHOLE_MODELS:
            model = "pinhole"
        else:
            raise DataError(
                f"{source}: unknown distortion_model {name!r}, expected one of "
                f"{PINHOLE_MODELS + FISHEYE_MODELS}"
            )
        try:
            camera = cls(K.reshape(3, 3), np.zeros(0) if D is None else D, model, *size)
        except ConfigError as exc:
            raise DataError(f"{source}: {exc}") from None
        _check_against_image(camera, source)
        return camera

    def to_dict(self) -> dict:
        """ROS ``camera_info``-style mapping (what ``camera.yaml`` holds)."""
        return {
            "width": self.width,
            "height": self.height,
            "distortion_model": "equidistant"  # ROS's name; "fisheye" is read too
            if self.model == "fisheye"
            else ("rational_polynomial" if self.D.size >= 8 else "plumb_bob"),
            "K": self.K.reshape(-1).tolist(),
            "D": self.D.tolist(),
        }

    # ------------------------------------------------------------------ geometry
    @property
    def is_fisheye(self) -> bool:
        return self.model == "fisheye"

    def _valid_radius(self) -> float:
        """Largest normalised radius (pinhole) / angle (fisheye) that maps into the image with
        some margin. Beyond it, distortion polynomials fold points back into the image."""
        w, h = self.width, self.height
        if w <= 0 or h <= 0 or not self.D.any():
            return np.inf
        corners = np.array(
            [[0, 0], [w, 0], [0, h], [w, h], [w / 2, 0], [0, h / 2], [w, h / 2], [w / 2, h]],
            dtype=np.float64,
        )
        rays = self.normalised_from_pixels(corners)
        if self.is_fisheye:
            theta = np.arctan(np.linalg.norm(rays, axis=1))
            return float(min(theta.max() * 1.15, np.pi / 2))
        return float(np.linalg.norm(rays, axis=1).max() * 1.15)

    def project(self, points_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project camera-frame points to pixels.

        Args:
            points_cam: (N, 3) float metres, camera frame.
        Returns:
            uv: (N, 2) float64 pixels (NaN where not projectable);
            ok: (N,) bool, point in front of the camera and within the model's valid field of
            view (not yet checked against the image bounds).
        """
        import cv2

        pts = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
        z = pts[:, 2]
        ok = z > 1e-6
        uv = np.full((pts.shape[0], 2), np.nan)
        if not ok.any():
            return uv, ok
        p = pts[ok]
        xy = p[:, :2] / p[:, 2:3]
        if np.isinf(self._max_radius):
            in_fov = np.ones(p.shape[0], dtype=bool)
        else:
            r = np.sqrt(xy[:, 0] ** 2 + xy[:, 1] ** 2)
            in_fov = (np.arctan(r) if self.is_fisheye else r) <= self._max_radius
        idx = np.flatnonzero(ok)
        ok[idx[~in_fov]] = False
        p = p[in_fov]
        if p.shape[0] == 0:
            return uv, ok
        zero = np.zeros(3)
        if self.is_fisheye:
            proj, _ = cv2.fisheye.projectPoints(p.reshape(-1, 1, 3), zero, zero, self.K, self.D)
        elif self.D.size == 0 or not self.D.any():
            K = self.K
            proj = np.empty((p.shape[0], 2))
            proj[:, 0] = K[0, 0] * xy[in_fov, 0] + K[0, 1] * xy[in_fov, 1] + K[0, 2]
            proj[:, 1] = K[1, 1] * xy[in_fov, 1] + K[1, 2]
        else:
            proj, _ = cv2.projectPoints(p.reshape(-1, 1, 3), zero, zero, self.K, self.D)
        uv[ok] = proj.reshape(-1, 2)
        return uv, ok

    def normalised_from_pixels(self, uv: np.ndarray) -> np.ndarray:
        """Undistort pixels to normalised image coordinates (x/z, y/z): (N, 2) float64."""
        import cv2

        pix = np.asarray(uv, dtype=np.float64).reshape(-1, 1, 2)
        if self.is_fisheye:
            out = cv2.fisheye.undistortPoints(pix, self.K, self.D)
        elif self.D.size == 0 or not self.D.any():
            k_inv = np.linalg.inv(self.K)
            h = np.hstack([pix.reshape(-1, 2), np.ones((pix.shape[0], 1))]) @ k_inv.T
            return h[:, :2] / h[:, 2:3]
        else:
            criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)
            if hasattr(cv2, "undistortPointsIter"):  # OpenCV 4
                out = cv2.undistortPointsIter(pix, self.K, self.D, np.eye(3), np.eye(3), criteria)
            else:  # OpenCV 5: undistortPoints takes the criteria
                out = cv2.undistortPoints(pix, self.K, self.D, None, np.eye(3), np.eye(3), criteria)
        return out.reshape(-1, 2)

    def unproject(self, uv: np.ndarray, depth: np.ndarray | float | None = None) -> np.ndarray:
        """Pixels to camera-frame points.

        With ``depth`` (z in metres, scalar or (N,)) returns (N, 3) points; without it, unit
        rays (N, 3).
        """
        xy = self.normalised_from_pixels(uv)
        rays = np.hstack([xy, np.ones((xy.shape[0], 1))])
        if depth is None:
            return rays / np.linalg.norm(rays, axis=1, keepdims=True)
        return rays * np.asarray(depth, dtype=np.float64).reshape(-1, 1)

    def in_image(self, uv: np.ndarray) -> np.ndarray:
        """(N,) bool: pixel inside [0, width) x [0, height)."""
        u, v = uv[:, 0], uv[:, 1]
        with np.errstate(invalid="ignore"):
            return (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)

    def check_image(self, image: np.ndarray, source: str = "image") -> None:
        """Raise DataError when an image's size does not match these intrinsics."""
        h, w = image.shape[:2]
        if (w, h) != (self.width, self.height):
            raise DataError(
                f"{source}: image is {w}x{h} but the camera intrinsics are for "
                f"{self.width}x{self.height}"
            )
