"""File helpers shared by every part: atomic writes, YAML/JSON, images.

Point clouds have their own module, :mod:`lidarcam.clouds`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from lidarcam.errors import DataError

log = logging.getLogger(__name__)

PathLike = str | os.PathLike


@contextlib.contextmanager
def atomic_path(path: PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success.

    Use for writers that need a file name (``cv2.imwrite``, ``fig.savefig``)::

        with atomic_path(out / "fig.png") as tmp:
            fig.savefig(tmp)
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_text_atomic(path: PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically (temp file + rename). Returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


def to_serialisable(obj: Any) -> Any:
    """Convert numpy arrays/scalars, dataclasses, paths and tuples to plain JSON/YAML types.

    Non-finite floats become ``None`` (JSON has no NaN).
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return to_serialisable(dataclasses.asdict(obj))
    if isinstance(obj, dict):
        return {str(k): to_serialisable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_serialisable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_serialisable(obj.tolist())
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating | float):
        value = float(obj)
        return value if np.isfinite(value) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json(path: PathLike, obj: Any) -> Path:
    """Write ``obj`` as indented JSON, atomically. numpy types are converted."""
    text = json.dumps(to_serialisable(obj), indent=2, allow_nan=False)
    return write_text_atomic(path, text + "\n")


def read_json(path: PathLike) -> Any:
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise DataError(f"{path}: file not found") from exc
    except json.JSONDecodeError as exc:
        raise DataError(f"{path}: not valid JSON ({exc})") from exc


def write_yaml(path: PathLike, obj: Any) -> Path:
    """Write ``obj`` as block-style YAML, atomically. numpy types are converted."""
    import yaml

    text = yaml.safe_dump(to_serialisable(obj), sort_keys=False, default_flow_style=None)
    return write_text_atomic(path, text)


def read_yaml(path: PathLike) -> Any:
    """Read a YAML file (plain YAML; OpenCV ``%YAML:1.0`` headers are tolerated)."""
    import yaml

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise DataError(f"{path}: file not found") from exc
    if text.startswith("%YAML:1.0"):
        raise DataError(f"{path}: OpenCV FileStorage YAML, read it with cv2.FileStorage")
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise DataError(f"{path}: not valid YAML ({exc})") from exc


def read_image(path: PathLike, flags: int | None = None) -> np.ndarray:
    """Read an image as a uint8 BGR array (H, W, 3), or as ``cv2.imread`` ``flags`` say.

    Raises DataError naming the file when it is missing or cannot be decoded.
    """
    import cv2

    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: image file not found")
    image = cv2.imread(str(path), cv2.IMREAD_COLOR if flags is None else flags)
    if image is None or image.size == 0:
        raise DataError(f"{path}: cannot decode image (not an image file, or corrupt)")
    return image


def write_image(path: PathLike, image: np.ndarray) -> Path:
    """Write an image atomically (format from the suffix)."""
    import cv2

    path = Path(path)
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), image):
            raise DataError(f"{path}: OpenCV could not write the image")
    return path


def save_figure(fig: Any, path: PathLike, dpi: int = 110) -> Path:
    """Save a matplotlib figure atomically and close it."""
    import matplotlib.pyplot as plt

    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return path


def read_ring_corrections(path: PathLike) -> dict[int, float] | None:
    """The LiDAR's per-ring range corrections from ``extrinsics.yaml``
    (``lidar_ring_corrections``: ``ring`` and ``correction_m`` lists, written by ``lidarcam
    calibrate``), as {ring: metres to add to its ranges}; None when the file has none (or is
    a KITTI text file)."""
    path = Path(path)
    if path.suffix == ".txt" or not path.is_file():
        return None
    data = read_yaml(path)
    doc = data.get("lidar_ring_corrections") if isinstance(data, dict) else None
    if not doc:
        return None
    try:
        rings = [int(r) for r in doc["ring"]]
        values = [float(v) for v in doc["correction_m"]]
    except (KeyError, TypeError, ValueError) as exc:
        raise DataError(
            f"{path}: lidar_ring_corrections needs 'ring' and 'correction_m' lists"
        ) from exc
    if len(rings) != len(values):
        raise DataError(f"{path}: lidar_ring_corrections: {len(rings)} rings, {len(values)} values")
    return dict(zip(rings, values))


def read_extrinsics(path: PathLike) -> np.ndarray:
    """``T_cam_lidar`` (4, 4) from ``extrinsics.yaml`` (key ``T_cam_lidar``) or from a KITTI
    ``calib_velo_to_cam.txt`` (``R:`` and ``T:`` lines)."""
    from lidarcam.geometry import check_transform

    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: extrinsics file not found")
    if path.suffix == ".txt":
        values = {}
        for line in path.read_text().splitlines():
            key, _, rest = line.partition(":")
            values[key.strip()] = rest.split()
        try:
            R = np.array(values["R"], dtype=np.float64).reshape(3, 3)
            t = np.array(values["T"], dtype=np.float64).reshape(3)
        except (KeyError, ValueError) as exc:
            raise DataError(f"{path}: expected KITTI 'R:' (9 numbers) and 'T:' (3) lines") from exc
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, t
    else:
        data = read_yaml(path)
        if not isinstance(data, dict) or "T_cam_lidar" not in data:
            raise DataError(f"{path}: no T_cam_lidar key (4 rows of 4 numbers)")
        try:
            T = np.array(data["T_cam_lidar"], dtype=np.float64).reshape(4, 4)
        except ValueError as exc:
            raise DataError(f"{path}: T_cam_lidar must be 4 rows of 4 numbers") from exc
    try:
        return check_transform(T, f"{path}: T_cam_lidar", tol=1e-4)
    except DataError as exc:
        raise DataError(str(exc)) from None
