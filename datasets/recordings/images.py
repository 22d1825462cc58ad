"""``sensor_msgs/Image`` and ``CompressedImage`` -> OpenCV arrays (BGR or grey uint8).

Encodings: ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8``, ``mono8``, ``mono16`` (kept uint16),
``bayer_{rggb,bggr,gbrg,grbg}8`` (demosaiced to BGR). Depth and float images (``16UC1``,
``32FC1``) are refused with the reason: a checkerboard or a detector needs intensities.
"""

from __future__ import annotations

import numpy as np

from lidarcam.errors import DataError

# ROS Bayer names -> OpenCV codes (OpenCV names the pattern by the second row's pixels,
# as cv_bridge maps them)
BAYER_CODES = {
    "bayer_rggb8": "COLOR_BayerBG2BGR",
    "bayer_bggr8": "COLOR_BayerRG2BGR",
    "bayer_gbrg8": "COLOR_BayerGR2BGR",
    "bayer_grbg8": "COLOR_BayerGB2BGR",
}
CHANNELS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1, "8UC1": 1, "8UC3": 3}
REFUSED = {
    "16UC1": "a 16-bit depth image (no intensities to find a board or objects in)",
    "32FC1": "a float depth image (no intensities to find a board or objects in)",
}
ENCODINGS = (*CHANNELS, "mono16", *BAYER_CODES)


def image_from_msg(msg, source: str = "Image") -> np.ndarray:
    """(H, W, 3) BGR or (H, W) grey array (a copy) from a deserialised ``sensor_msgs/Image``.

    Raises:
        DataError: a refused or unknown encoding, or data shorter than ``height * step``.
    """
    enc = str(msg.encoding)
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if enc in REFUSED:
        raise DataError(f"{source}: encoding {enc} refused: {REFUSED[enc]}")
    if enc not in ENCODINGS:
        raise DataError(f"{source}: unknown image encoding {enc!r}, expected one of {ENCODINGS}")
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    if data.size < h * step:
        raise DataError(f"{source}: {data.size} bytes of image data, expected {h} x {step}")
    import cv2

    rows = data[: h * step].reshape(h, step)
    if enc == "mono16":
        dt = ">u2" if msg.is_bigendian else "<u2"
        return rows[:, : w * 2].copy().view(dt).astype(np.uint16).reshape(h, w)
    if enc in BAYER_CODES:
        return cv2.cvtColor(np.ascontiguousarray(rows[:, :w]), getattr(cv2, BAYER_CODES[enc]))
    c = CHANNELS[enc]
    img = rows[:, : w * c].reshape(h, w, c) if c > 1 else rows[:, :w]
    if enc == "rgb8":
        return cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    if enc == "rgba8":
        return cv2.cvtColor(img, cv2.COLOR_RGBA2BGR)
    if enc == "bgra8":
        return cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    return np.ascontiguousarray(img).copy()


def image_from_compressed(msg, source: str = "CompressedImage") -> np.ndarray:
    """BGR or grey array from a ``sensor_msgs/CompressedImage`` (JPEG, PNG, ...)."""
    import cv2

    from lidarcam.images import decode_image_bytes

    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1).tobytes()
    try:  # the checks of image files too: size from the header, data complete
        img = decode_image_bytes(data, source, cv2.IMREAD_UNCHANGED)
    except DataError as exc:
        raise DataError(
            f"{source}: compressed image ({msg.format!r}) cannot be decoded: "
            f"{str(exc).removeprefix(f'{source}: ')}"
        ) from None
    if img.ndim == 3 and img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    return img


def image_payload(image: np.ndarray, encoding: str = "bgr8") -> tuple[int, int, int, np.ndarray]:
    """(height, width, step, data uint8) of a BGR/grey array as ``sensor_msgs/Image`` with
    ``encoding`` (``bgr8``, ``rgb8``, ``mono8`` or a ``bayer_*8`` mosaic of a BGR image)."""
    import cv2

    img = np.asarray(image)
    if img.dtype != np.uint8:
        raise DataError(f"image_payload: expected uint8, got {img.dtype}")
    grey = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    bgr = img if img.ndim == 3 else cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    if encoding == "bgr8":
        out = bgr
    elif encoding == "rgb8":
        out = bgr[:, :, ::-1]
    elif encoding == "mono8":
        out = grey
    elif encoding in BAYER_CODES:
        # channel index (B=0, G=1, R=2) at each position of the 2x2 ROS pattern
        pattern = {"r": 2, "g": 1, "b": 0}
        letters = encoding[6:10]
        out = np.empty(bgr.shape[:2], np.uint8)
        for k, (dy, dx) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
            out[dy::2, dx::2] = bgr[dy::2, dx::2, pattern[letters[k]]]
    else:
        raise DataError(f"image_payload: unsupported encoding {encoding!r}")
    out = np.ascontiguousarray(out)
    h, w = out.shape[:2]
    return h, w, out.strides[0], out.reshape(-1)
