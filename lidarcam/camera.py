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
        K = np.asarray(self.K, dtype=np.float64).reshape(3, 3)
        D = np.asarray(self.D, dtype=np.float64).reshape(-1)
        if self.model not in ("pinhole", "fisheye"):
            raise ConfigError(f"camera model must be 'pinhole' or 'fisheye', got {self.model!r}")
        if self.model == "fisheye":
            D = np.pad(D, (0, max(0, 4 - D.size)))[:4]
        elif D.size not in (0, 4, 5, 8, 12, 14):
            raise ConfigError(
                f"pinhole distortion needs 4, 5, 8, 12 or 14 coefficients, got {D.size}"
            )
        if not np.isfinite(K).all() or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ConfigError(f"camera matrix K is not valid: {K.tolist()}")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "D", D)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        object.__setattr__(self, "_max_radius", self._valid_radius())

    # ------------------------------------------------------------------ construction
    @classmethod
    def pinhole(cls, K, width: int, height: int, D=None) -> CameraModel:
        return cls(
            np.asarray(K), np.zeros(5) if D is None else np.asarray(D), "pinhole", width, height
        )

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> CameraModel:
        """Read ``camera.yaml``: ROS ``camera_info`` keys (``K``/``D`` or ``camera_matrix``/
        ``distortion_coefficients`` with ``data``), or OpenCV FileStorage YAML."""
        path = Path(path)
        if not path.is_file():
            raise DataError(f"{path}: camera file not found")
        text = path.read_text(encoding="utf-8", errors="replace")
        if text.lstrip().startswith("%YAML"):
            return cls._from_filestorage(path)
        from lidarcam.io import read_yaml

        data = read_yaml(path)
        if not isinstance(data, dict):
            raise DataError(f"{path}: expected a mapping of camera settings")
        return cls.from_dict(data, str(path))

    @classmethod
    def from_dict(cls, data: dict, source: str = "camera") -> CameraModel:
        def matrix(*keys):
            for key in keys:
                if key in data:
                    value = data[key]
                    if isinstance(value, dict):
                        value = value.get("data")
                    return np.asarray(value, dtype=np.float64).reshape(-1)
            return None

        try:
            K = matrix("K", "k", "camera_matrix")
            D = matrix("D", "d", "distortion_coefficients")
            if K is None:
                raise DataError(f"{source}: no camera matrix (expected key K or camera_matrix)")
            if K.size != 9:
                raise DataError(f"{source}: K must have 9 numbers, got {K.size}")
            width = int(data.get("width", data.get("image_width", 0)))
            height = int(data.get("height", data.get("image_height", 0)))
        except (TypeError, ValueError) as exc:
            raise DataError(f"{source}: malformed camera settings ({exc})") from exc
        if width <= 0 or height <= 0:
            raise DataError(f"{source}: width/height (or image_width/image_height) missing")
        name = str(data.get("distortion_model", data.get("model", "plumb_bob"))).lower()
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
            return cls(K.reshape(3, 3), np.zeros(0) if D is None else D, model, width, height)
        except ConfigError as exc:
            raise DataError(f"{source}: {exc}") from exc

    @classmethod
    def _from_filestorage(cls, path: Path) -> CameraModel:
        import cv2

        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        try:
            K = fs.getNode("camera_matrix").mat()
            D = fs.getNode("distortion_coefficients").mat()
            width = fs.getNode("image_width").real()
            height = fs.getNode("image_height").real()
            model = fs.getNode("distortion_model").string() or "plumb_bob"
        finally:
            fs.release()
        if K is None:
            raise DataError(f"{path}: OpenCV YAML has no camera_matrix")
        return cls.from_dict(
            {
                "K": K.reshape(-1).tolist(),
                "D": [] if D is None else D.reshape(-1).tolist(),
                "width": int(width),
                "height": int(height),
                "distortion_model": model,
            },
            str(path),
        )

    def to_dict(self) -> dict:
        """ROS ``camera_info``-style mapping (what ``camera.yaml`` holds)."""
        return {
            "width": self.width,
            "height": self.height,
            "distortion_model": "fisheye"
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
