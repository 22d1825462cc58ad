"""Class names (model metadata, names files, COCO) and the label-file "detector"."""

from __future__ import annotations

import ast
import os
from collections.abc import Iterable, Sequence
from functools import lru_cache
from pathlib import Path

from lidarcam.detectors.detection import Detection
from lidarcam.errors import ConfigError, DataError

MODELS_DIR = Path(__file__).resolve().parent / "models"
COCO_NAMES_FILE = MODELS_DIR / "coco.names"


@lru_cache(maxsize=1)
def coco_names() -> tuple[str, ...]:
    """The 80 COCO class names in model order (``person``, ``bicycle``, ``car``, ...)."""
    return read_names_file(COCO_NAMES_FILE)


def read_names_file(path: str | os.PathLike) -> tuple[str, ...]:
    """Class names from a file: one name per line (darknet ``.names``/``classes.txt``), or
    a YAML file with ``names:`` as a list or an ``{id: name}`` mapping (ultralytics data.yaml).
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: names file not found")
    text = path.read_text(encoding="utf-8")
    if path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise DataError(f"{path}: not valid YAML ({exc})") from None
        names = data.get("names") if isinstance(data, dict) else None
        if names is None:
            raise DataError(f"{path}: no 'names' key (expected a list or an id -> name map)")
        return names_from_metadata(names, str(path))
    names = tuple(line.strip() for line in text.splitlines() if line.strip())
    if not names:
        raise DataError(f"{path}: no class names (expected one name per line)")
    return names


def names_from_metadata(value, source: str = "model metadata") -> tuple[str, ...]:
    """Class names from an ultralytics ``names`` value: ``"{0: 'person', ...}"``, a dict or a list.

    Ids must be 0..C-1 with no gaps.
    """
    if isinstance(value, str):
        try:
            value = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            raise DataError(f"{source}: names {value[:60]!r} is not a dict or list") from None
    if isinstance(value, dict):
        try:
            by_id = {int(k): str(v) for k, v in value.items()}
        except (TypeError, ValueError):
            raise DataError(f"{source}: names keys must be integer class ids") from None
        if sorted(by_id) != list(range(len(by_id))):
            raise DataError(
                f"{source}: names ids {sorted(by_id)[:10]}... are not 0..{len(by_id) - 1}"
            )
        return tuple(by_id[i] for i in range(len(by_id)))
    if isinstance(value, list | tuple):
        return tuple(str(v) for v in value)
    raise DataError(f"{source}: names must be a dict or list, got {type(value).__name__}")


def resolve_names(
    num_classes: int,
    names: str | os.PathLike | Sequence[str] | None = None,
    metadata: dict[str, str] | None = None,
    model_path: Path | None = None,
) -> tuple[str, ...]:
    """Choose the class names of a model with ``num_classes`` outputs.

    Order: explicit ``names`` (a sequence, or a names/YAML file) > the model's metadata
    ``names`` (ultralytics) > ``<model stem>.names`` beside the model > COCO when C = 80 >
    ``class0``, ``class1``, ...

    Raises:
        ConfigError: explicit names whose count is not ``num_classes``.
    """
    chosen: tuple[str, ...] | None = None
    source = "names"
    if names is not None:
        if isinstance(names, str | os.PathLike):
            chosen, source = read_names_file(names), str(names)
        else:
            chosen = tuple(str(n) for n in names)
        if num_classes and len(chosen) != num_classes:
            raise ConfigError(
                f"{source}: {len(chosen)} class names but the model has {num_classes} classes"
            )
        return chosen
    if metadata and "names" in metadata:
        chosen = names_from_metadata(metadata["names"], f"{model_path}: metadata")
        if len(chosen) == num_classes or not num_classes:
            return chosen
    if model_path is not None:
        sibling = model_path.with_suffix(".names")
        if sibling.is_file():
            chosen = read_names_file(sibling)
            if len(chosen) == num_classes:
                return chosen
    if num_classes in (0, len(coco_names())):  # 0 = unknown (end-to-end outputs)
        return coco_names()
    return tuple(f"class{i}" for i in range(num_classes))


def class_ids_for(
    classes: Iterable[int | str] | None, names: Sequence[str], source: str = "classes"
) -> frozenset[int] | None:
    """Class filter (ids or names) -> set of class ids, or None for "all classes"."""
    if classes is None:
        return None
    if isinstance(classes, str | int):
        classes = [classes]
    ids = set()
    for c in classes:
        if isinstance(c, str) and not c.isdigit():
            if c not in names:
                raise ConfigError(f"{source}: unknown class {c!r}; known: {', '.join(names)}")
            ids.add(list(names).index(c))
        else:
            cid = int(c)
            if not 0 <= cid < len(names):
                raise ConfigError(f"{source}: class id {cid} outside 0..{len(names) - 1}")
            ids.add(cid)
    return frozenset(ids)


def label_detections(labels, classes: Iterable[str] | None = None) -> list[Detection]:
    """The label-file "detector": KITTI labels -> Detections.

    Args:
        labels: :class:`lidarcam.datasets.kitti.KittiLabel` objects (anything with ``type``
            and ``box_xyxy``).
        classes: keep only these KITTI types (e.g. ``["Car", "Pedestrian"]``); None = all.

    Returns one Detection per label (score 1.0, ``label`` = KITTI type, ``class_id`` = index
    of the type in ``classes`` when given, else in :data:`KITTI_TYPES`, -1 if unlisted);
    DontCare regions are skipped.
    """
    wanted = None if classes is None else list(classes)
    order = wanted if wanted is not None else list(KITTI_TYPES)
    out = []
    for lab in labels:
        if lab.type == "DontCare" or (wanted is not None and lab.type not in wanted):
            continue
        box = tuple(float(v) for v in lab.box_xyxy)
        if len(box) != 4:
            raise DataError(f"label {lab.type}: box_xyxy has {len(box)} values, expected 4")
        cid = order.index(lab.type) if lab.type in order else -1
        out.append(Detection(box, 1.0, cid, lab.type))
    return out


KITTI_TYPES = ("Car", "Van", "Truck", "Pedestrian", "Person_sitting", "Cyclist", "Tram", "Misc")
