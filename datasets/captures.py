"""Capture folders: image + point-cloud pairs of a checkerboard, paired by the number in the
file names (``pose12.png`` <-> ``pose12_full.pcd``, ``000012.jpg`` <-> ``12.bin``).

The number is the last run of digits in the file's stem; numbers compare as integers, so
``pose01`` pairs with ``pose1``. Files with a number on one side only, and files without a
number, are kept as unpaired entries with a reason: the calibration report lists them.

A clouds directory that holds several *families* of files for the same numbers (for example
``pose#_full.pcd`` and ``pose#_target.pcd``) is ambiguous; pass a glob such as
``pcd/*_full.pcd`` to pick one family (a ConfigError says so).
"""

from __future__ import annotations

import glob
import os
import re
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

from lidarcam.clouds import CLOUD_SUFFIXES
from lidarcam.errors import ConfigError, DataError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm")
_NUMBER = re.compile(r"(\d+)(?!.*\d)")
_GLOB_CHARS = set("*?[")


@dataclass(frozen=True)
class CapturePair:
    """One capture: an image and a cloud with the same number (either may be missing).

    Attributes:
        id: the capture's name in reports: the image stem (else the cloud stem).
        number: the number both file names carry (-1 when the name has none).
        image_path, cloud_path: the files, ``None`` for the side that is missing.
        reason: why the capture cannot be used (unpaired, ambiguous), ``None`` when paired.
    """

    id: str
    number: int
    image_path: Path | None
    cloud_path: Path | None
    reason: str | None = None

    @property
    def paired(self) -> bool:
        return self.reason is None


def file_number(path: str | os.PathLike) -> int | None:
    """The last run of digits in the file's stem as an int, or None when there is none."""
    match = _NUMBER.search(Path(path).stem)
    return int(match.group(1)) if match else None


def family(path: str | os.PathLike) -> str:
    """The file name with its number replaced by ``#``: pose12_full.pcd -> pose#_full.pcd."""
    name = Path(path).name
    stem = Path(path).stem
    match = _NUMBER.search(stem)
    if not match:
        return name
    return stem[: match.start()] + "#" + stem[match.end() :] + Path(path).suffix


def list_files(spec: str | os.PathLike, suffixes: tuple[str, ...], what: str) -> list[Path]:
    """Files named by a directory (files with one of ``suffixes``), a glob, or one file.

    Raises:
        DataError: the directory does not exist or the glob / directory matches nothing.
    """
    text = str(spec)
    if any(c in text for c in _GLOB_CHARS):
        files = [Path(p) for p in sorted(glob.glob(os.path.expanduser(text))) if Path(p).is_file()]
        if not files:
            raise DataError(f"{text}: the {what} glob matches no file")
        return files
    path = Path(text).expanduser()
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise DataError(f"{path}: {what} directory not found")
    files = sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in suffixes)
    if not files:
        raise DataError(f"{path}: no {what} files ({', '.join(suffixes)}) in this directory")
    return files


def _by_number(
    files: list[Path], what: str, spec: str
) -> tuple[dict[int, Path], list[CapturePair]]:
    """Index files by number; files without a number become unpaired entries."""
    families: dict[str, list[Path]] = defaultdict(list)
    for f in files:
        families[family(f)].append(f)
    numbered = {k: v for k, v in families.items() if "#" in k}
    if len(numbered) > 1:
        counts = ", ".join(f"{k}: {len(v)}" for k, v in sorted(numbered.items()))
        fam = sorted(numbered)[0]
        raise ConfigError(
            f"{spec}: the {what} files form several families ({counts}); pass a glob that "
            f"picks one, e.g. '{Path(spec) / fam.replace('#', '*')}'"
        )
    index: dict[int, Path] = {}
    bad: list[CapturePair] = []
    for f in files:
        number = file_number(f)
        if number is None:
            side = (
                {"image_path": f, "cloud_path": None}
                if what == "image"
                else {"image_path": None, "cloud_path": f}
            )
            bad.append(
                CapturePair(
                    f.stem,
                    -1,
                    reason=f"no number in the {what} file name {f.name}: cannot pair it",
                    **side,
                )
            )
            continue
        if number in index:  # same family, same number: e.g. pose1.png and pose01.png
            raise ConfigError(
                f"{spec}: {index[number].name} and {f.name} carry the same number {number}"
            )
        index[number] = f
    return index, bad


def pair_captures(images: str | os.PathLike, clouds: str | os.PathLike) -> list[CapturePair]:
    """Pair image and cloud files by the number in their names.

    Args:
        images: a directory of images, a glob, or one file.
        clouds: a directory of clouds (PCD/PLY/.bin/.npy), a glob (``pcd/*_full.pcd``), or
            one file.
    Returns:
        Every capture sorted by number: paired ones first in number order, unpaired and
        unnumbered files after them with their ``reason``.
    Raises:
        DataError: a directory is missing or empty, a glob matches nothing.
        ConfigError: a directory mixes several file families, two files share a number.
    """
    image_files = list_files(images, IMAGE_SUFFIXES, "image")
    cloud_files = list_files(clouds, CLOUD_SUFFIXES, "cloud")
    image_index, bad_images = _by_number(image_files, "image", str(images))
    cloud_index, bad_clouds = _by_number(cloud_files, "cloud", str(clouds))
    pairs: list[CapturePair] = []
    unpaired: list[CapturePair] = []
    for number in sorted(set(image_index) | set(cloud_index)):
        image, cloud = image_index.get(number), cloud_index.get(number)
        if image is not None and cloud is not None:
            pairs.append(CapturePair(image.stem, number, image, cloud))
        elif image is not None:
            unpaired.append(
                CapturePair(
                    image.stem,
                    number,
                    image,
                    None,
                    reason=f"no cloud with number {number} for image {image.name}",
                )
            )
        else:
            unpaired.append(
                CapturePair(
                    cloud.stem,
                    number,
                    None,
                    cloud,
                    reason=f"no image with number {number} for cloud {cloud.name}",
                )
            )
    return pairs + unpaired + bad_images + bad_clouds


@dataclass(frozen=True)
class CaptureFolder:
    """The files of a capture folder (see DESIGN.md): images, clouds, camera and board."""

    images: Path
    clouds: Path
    camera: Path | None
    board: Path | None


def find_capture_folder(folder: str | os.PathLike) -> CaptureFolder:
    """Locate ``images/``, ``clouds/`` (or ``pcd/``, ``velodyne/``), ``camera.yaml`` (or
    ``camera_info.yaml``) and ``board.yaml`` inside a capture folder.

    Raises:
        DataError: the folder or its images / clouds sub-folder is missing.
    """
    root = Path(folder)
    if not root.is_dir():
        raise DataError(f"{root}: capture folder not found")

    def first(names, kind):
        for name in names:
            p = root / name
            if p.is_dir() if kind == "dir" else p.is_file():
                return p
        return None

    images = first(["images", "image", "img"], "dir")
    clouds = first(["clouds", "pcd", "velodyne", "lidar", "points"], "dir")
    if images is None or clouds is None:
        raise DataError(
            f"{root}: expected an images/ and a clouds/ (or pcd/) sub-folder, found "
            f"{sorted(p.name for p in root.iterdir() if p.is_dir())}"
        )
    return CaptureFolder(
        images,
        clouds,
        first(["camera.yaml", "camera_info.yaml", "camera.yml"], "file"),
        first(["board.yaml", "board.yml"], "file"),
    )
