"""File helpers shared by every part: atomic writes, YAML/JSON, images.

Point clouds have their own module, :mod:`lidarcam.clouds`. The text inputs are read
through one validation layer, :mod:`lidarcam.text_io` (sizes, UTF-8, numbers); YAML in
:mod:`lidarcam.yaml_io` and the extrinsics files in :mod:`lidarcam.extrinsics_io`, whose
readers are re-exported here (``from lidarcam.io import read_yaml, read_extrinsics``).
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
from lidarcam.extrinsics_io import read_extrinsics, read_ring_corrections  # noqa: F401
from lidarcam.text_io import read_text
from lidarcam.yaml_io import read_yaml  # noqa: F401

log = logging.getLogger(__name__)

PathLike = str | os.PathLike


def current_umask() -> int:
    """The process's umask (from /proc on Linux, which does not change it; else set and
    restored)."""
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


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
    os.chmod(tmp, 0o666 & ~current_umask())  # mkstemp makes 0600: give the umask's mode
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
    """Read a JSON file (checked like every text input: size, UTF-8; see
    :mod:`lidarcam.text_io`). Raises DataError naming the file, line and column."""
    path = Path(path)
    text = read_text(path, "file")
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataError(
            f"{path}: not valid JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}"
        ) from None
    except RecursionError:
        raise DataError(f"{path}: JSON nested too deeply to read") from None


def write_yaml(path: PathLike, obj: Any) -> Path:
    """Write ``obj`` as block-style YAML, atomically. numpy types are converted."""
    import yaml

    text = yaml.safe_dump(to_serialisable(obj), sort_keys=False, default_flow_style=None)
    return write_text_atomic(path, text)


def read_image(path: PathLike, flags: int | None = None) -> np.ndarray:
    """Read an image as a uint8 BGR array (H, W, 3), or as ``cv2.imread`` ``flags`` say.

    Raises DataError naming the file when it is missing, larger than the limits
    (``max_file_bytes``, ``max_image_pixels``, checked from the header before decoding), cut
    short (:func:`lidarcam.images.check_image_bytes`) or cannot be decoded.
    """
    from lidarcam.filecheck import check_file_size
    from lidarcam.images import decode_image_bytes

    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: image file not found")
    check_file_size(path, "image file")
    return decode_image_bytes(path.read_bytes(), path, flags)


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
