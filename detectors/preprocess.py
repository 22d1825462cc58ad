"""Image pre-processing for detector inputs and the exact map back to image pixels.

Two resize modes, each family's channel order, normalisation and interpolation as its
upstream demo does it:

- ``letterbox``: keep the aspect ratio, resize so the image fits the input, pad the rest
  with gray 114. Ultralytics YOLO centres the image (RGB, / 255); YOLOX pastes it at the
  TOP-LEFT of the canvas (``anchor="top-left"``: no padding on the left/top; BGR, raw 0-255,
  new size ``int(w * r)`` as its ``preproc``).
- ``stretch`` (NanoDet, YOLO-FastestV2, FastestDet, PP-PicoDet): plain resize to the input
  size (aspect ratio not kept); NanoDet/FastestDet BGR, PicoDet RGB with ImageNet mean/std
  after / 255 and bicubic interpolation (PaddleDetection's ``Resize: interp: 2``).

Box coordinates are edge coordinates (pixel ``i`` spans ``[i, i+1)``); a resize by factor
``s`` maps edge coordinate ``x`` to ``x * s`` exactly, which is what OpenCV's resize does to
the image content, so un-mapping is exact up to the network's own error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lidarcam.errors import ConfigError, DataError

RESIZE_MODES = ("letterbox", "stretch")
CHANNEL_ORDERS = ("rgb", "bgr")
ANCHORS = ("centre", "top-left")
# resize filters by name -> the OpenCV flag (looked up when used: OpenCV loads on first use)
INTERPOLATIONS = {"linear": "INTER_LINEAR", "cubic": "INTER_CUBIC", "area": "INTER_AREA"}


@dataclass(frozen=True)
class PreprocessSpec:
    """How a model wants its input image.

    Attributes:
        resize: ``"letterbox"`` (keep aspect, pad) or ``"stretch"`` (plain resize).
        channels: channel order of the input tensor, ``"rgb"`` or ``"bgr"``.
        mean: per-channel value subtracted, in tensor channel order, 0..255 units.
        std: per-channel divisor, in tensor channel order, 0..255 units (255 = "/255").
        pad_value: gray level of letterbox padding (0..255).
        anchor: where the letterbox puts the resized image: ``"centre"`` (ultralytics,
            rounded sizes) or ``"top-left"`` (YOLOX, truncated sizes).
        interpolation: resize filter, a key of :data:`INTERPOLATIONS`.
    """

    resize: str = "letterbox"
    channels: str = "rgb"
    mean: tuple[float, float, float] = (0.0, 0.0, 0.0)
    std: tuple[float, float, float] = (255.0, 255.0, 255.0)
    pad_value: int = 114
    anchor: str = "centre"
    interpolation: str = "linear"

    def __post_init__(self):
        if self.resize not in RESIZE_MODES:
            raise ConfigError(f"preprocess resize {self.resize!r}: expected one of {RESIZE_MODES}")
        if self.channels not in CHANNEL_ORDERS:
            raise ConfigError(
                f"preprocess channels {self.channels!r}: expected one of {CHANNEL_ORDERS}"
            )
        if self.anchor not in ANCHORS or self.interpolation not in INTERPOLATIONS:
            raise ConfigError(
                f"preprocess anchor {self.anchor!r} / interpolation {self.interpolation!r}: "
                f"expected one of {ANCHORS} / {tuple(INTERPOLATIONS)}"
            )
        if len(self.mean) != 3 or len(self.std) != 3 or min(self.std) <= 0:
            raise ConfigError(
                f"preprocess mean/std: expected 3 values each, std > 0; got {self.mean}, {self.std}"
            )


ULTRALYTICS = PreprocessSpec("letterbox", "rgb", (0.0, 0.0, 0.0), (255.0, 255.0, 255.0), 114)
YOLO_FASTEST = PreprocessSpec("stretch", "bgr", (0.0, 0.0, 0.0), (255.0, 255.0, 255.0), 0)
NANODET = PreprocessSpec("stretch", "bgr", (103.53, 116.28, 123.675), (57.375, 57.12, 58.395), 0)
YOLOX = PreprocessSpec("letterbox", "bgr", (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), 114, "top-left")
FASTESTDET = YOLO_FASTEST
# ImageNet mean/std (RGB, 0..1 units) x 255
PICODET = PreprocessSpec(
    "stretch", "rgb", (123.675, 116.28, 103.53), (58.395, 57.12, 57.375), 0, interpolation="cubic"
)


@dataclass(frozen=True)
class ImageMap:
    """Maps network-input pixels back to source-image pixels.

    ``x_image = (x_input - pad_x) / scale_x + origin_x`` (same for y). ``origin`` is the
    top-left corner of the crop (tile) in the full image.
    """

    scale_x: float
    scale_y: float
    pad_x: float = 0.0
    pad_y: float = 0.0
    origin_x: float = 0.0
    origin_y: float = 0.0

    def boxes_to_image(self, boxes_xyxy_input: np.ndarray) -> np.ndarray:
        """(N, 4) boxes in input pixels -> (N, 4) float64 boxes in image pixels."""
        b = np.asarray(boxes_xyxy_input, dtype=np.float64).reshape(-1, 4).copy()
        b[:, [0, 2]] = (b[:, [0, 2]] - self.pad_x) / self.scale_x + self.origin_x
        b[:, [1, 3]] = (b[:, [1, 3]] - self.pad_y) / self.scale_y + self.origin_y
        return b


def check_image(image_bgr, source: str = "image") -> np.ndarray:
    """Validate a BGR uint8 (H, W, 3) image; raise DataError saying what was expected."""
    if not isinstance(image_bgr, np.ndarray):
        raise DataError(f"{source}: expected a numpy BGR image, got {type(image_bgr).__name__}")
    if image_bgr.size == 0:
        raise DataError(f"{source}: empty image (shape {image_bgr.shape})")
    if image_bgr.ndim == 2 or (image_bgr.ndim == 3 and image_bgr.shape[2] == 1):
        raise DataError(
            f"{source}: grayscale image of shape {image_bgr.shape}; expected a 3-channel BGR "
            "image (H, W, 3) (convert with cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))"
        )
    if image_bgr.ndim != 3 or image_bgr.shape[2] != 3:
        raise DataError(
            f"{source}: image of shape {image_bgr.shape}; expected a 3-channel BGR image "
            "(H, W, 3) (drop alpha with cv2.cvtColor(img, cv2.COLOR_BGRA2BGR))"
        )
    if image_bgr.dtype != np.uint8:
        raise DataError(f"{source}: image dtype {image_bgr.dtype}; expected uint8")
    return image_bgr


def letterbox_geometry(
    image_hw: tuple[int, int], input_hw: tuple[int, int], anchor: str = "centre"
):
    """(new_h, new_w, top, left) of ultralytics' letterbox (centred, ``auto=False``) or of
    YOLOX's ``preproc`` (``anchor="top-left"``: ``int(w * r)``, pasted at (0, 0))."""
    h, w = image_hw
    H, W = input_hw
    r = min(H / h, W / w)
    if anchor == "top-left":
        return min(H, int(h * r)), min(W, int(w * r)), 0, 0
    new_w, new_h = int(round(w * r)), int(round(h * r))
    left = int(round((W - new_w) / 2 - 0.1))
    top = int(round((H - new_h) / 2 - 0.1))
    return new_h, new_w, top, left


def preprocess(
    image_bgr: np.ndarray,
    input_hw: tuple[int, int],
    spec: PreprocessSpec,
    origin_xy: tuple[float, float] = (0.0, 0.0),
) -> tuple[np.ndarray, ImageMap]:
    """One image (or tile) -> ((3, H, W) float32 tensor, ImageMap back to the full image).

    Args:
        image_bgr: (h, w, 3) uint8 BGR image or crop.
        input_hw: network input (H, W) in pixels.
        spec: the model family's :class:`PreprocessSpec`.
        origin_xy: top-left of this crop in the full image (pixels), for tiles.
    """
    import cv2

    h, w = image_bgr.shape[:2]
    H, W = input_hw
    interpolation = getattr(cv2, INTERPOLATIONS[spec.interpolation])
    if spec.resize == "letterbox":
        new_h, new_w, top, left = letterbox_geometry((h, w), (H, W), spec.anchor)
        resized = image_bgr
        if (new_h, new_w) != (h, w):
            resized = cv2.resize(image_bgr, (new_w, new_h), interpolation=interpolation)
        canvas = np.full((H, W, 3), spec.pad_value, dtype=np.uint8)
        canvas[top : top + new_h, left : left + new_w] = resized
        image_map = ImageMap(new_w / w, new_h / h, left, top, *origin_xy)
    else:
        canvas = image_bgr
        if (h, w) != (H, W):
            canvas = cv2.resize(image_bgr, (W, H), interpolation=interpolation)
        image_map = ImageMap(W / w, H / h, 0.0, 0.0, *origin_xy)
    lut = _normalisation_lut(spec)  # (3, 256): exact per-channel (v - mean) / std, fast
    order = (2, 1, 0) if spec.channels == "rgb" else (0, 1, 2)  # source BGR channel per plane
    tensor = np.empty((3, H, W), dtype=np.float32)
    planes = cv2.split(canvas)
    for plane, src in enumerate(order):
        np.take(lut[plane], planes[src], out=tensor[plane])
    return tensor, image_map


_LUTS: dict[PreprocessSpec, np.ndarray] = {}


def _normalisation_lut(spec: PreprocessSpec) -> np.ndarray:
    if spec not in _LUTS:
        values = np.arange(256, dtype=np.float32)[None, :]
        mean = np.asarray(spec.mean, dtype=np.float32)[:, None]
        std = np.asarray(spec.std, dtype=np.float32)[:, None]
        _LUTS[spec] = ((values - mean) / std).astype(np.float32)
    return _LUTS[spec]
