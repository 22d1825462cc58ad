"""2-D box files for fusion: what ``lidarcam detect`` writes, a plain CSV, KITTI label lines.

Three formats, told apart by the suffix (``.json``, ``.csv``) or, for any other suffix, by
the first line that is not blank or a ``#`` comment (``{``/``[``: JSON; a comma: CSV;
otherwise KITTI label lines):

- **detections JSON**: the ``detections.json`` of ``lidarcam detect``
  (``{"images": [{"image", "detections": [{"box_xyxy", "score", "label", ...}], "error"}]}``;
  the entry of the image being fused is picked by its file name), or a bare list of such
  detections, or ``{"detections": [...]}``, or a fused frame's ``{"objects": [...]}``.
- **CSV**: one box per line, ``x1,y1,x2,y2[,label[,score]]`` in image pixels; an optional
  header line (``x1,y1,x2,y2,label,score``, columns in any order when named); label
  defaults to ``object``, score to 1.
- **KITTI label lines** (``label_2`` files, or detections with a 16th score field);
  DontCare lines are skipped.

Boxes are read as they are: NaN or inverted coordinates reach the fusion, which gives such
boxes a per-object reason. A row that cannot be read at all is a :class:`DataError` naming
the file and line.
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path

from lidarcam.datasets.kitti import read_labels
from lidarcam.errors import DataError
from lidarcam.text_io import is_float, read_text

log = logging.getLogger(__name__)

BOX_FILE_FORMATS = ("json", "csv", "kitti")
CSV_COLUMNS = ("x1", "y1", "x2", "y2", "label", "score")
DEFAULT_LABEL = "object"


@dataclass(frozen=True)
class Box:
    """A 2-D box to fuse: pixels of the image, a class name, a score."""

    box_xyxy: tuple[float, float, float, float]
    label: str
    score: float = 1.0


def box_file_format(path: str | os.PathLike) -> str:
    """``"json"``, ``"csv"`` or ``"kitti"`` (see the module docstring).

    Raises:
        DataError: the file is missing or unreadable.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".json", ".csv"):
        return suffix[1:]
    for line in read_text(path, "box file").splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        if line[0] in "{[":
            return "json"
        return "csv" if "," in line else "kitti"
    return "kitti"  # an empty file: no boxes in any format


def read_box_file(path: str | os.PathLike, image: str | os.PathLike | None = None) -> list[Box]:
    """The 2-D boxes of one image from a box file, in file order.

    Args:
        path: a detections JSON, CSV or KITTI label file.
        image: the image the boxes belong to (a path or a file name): picks its entry in a
            detections JSON holding several images (matched by file name, then by stem).
            Without it, such a file must hold exactly one image.
    Raises:
        DataError: the file is missing, a row or entry is malformed (naming the file and the
            line or the JSON entry), the JSON has no entry for ``image`` or its detector
            failed on it.
    """
    path = Path(path)
    fmt = box_file_format(path)
    if fmt == "json":
        return _json_boxes(path, image)
    if fmt == "csv":
        return _csv_boxes(path)
    return [
        Box(tuple(lab.box_xyxy), lab.type, 1.0 if lab.score is None else float(lab.score))
        for lab in read_labels(path)
        if not lab.is_dontcare
    ]


def _number(text: str, what: str, where: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise DataError(f"{where}: {what} {text!r} is not a number") from None


def _csv_boxes(path: Path) -> list[Box]:
    import csv
    import io

    boxes: list[Box] = []
    columns: dict[str, int] | None = None
    rows = csv.reader(io.StringIO(read_text(path, "box file")))
    for row in rows:
        line_no = rows.line_num
        fields = [f.strip() for f in row]
        if not any(fields) or fields[0].startswith("#"):
            continue
        where = f"{path}:{line_no}"
        if columns is None and not boxes and not is_float(fields[0]):
            columns = _csv_header(fields, where)
            continue
        if columns is None and not 4 <= len(fields) <= 6:
            raise DataError(
                f"{where}: expected x1,y1,x2,y2[,label[,score]] (4 to 6 fields), got "
                f"{len(fields)}: {','.join(fields)!r}"
            )
        index = columns or {name: k for k, name in enumerate(CSV_COLUMNS[: len(fields)])}
        if columns is not None and len(fields) < max(index.values()) + 1:
            raise DataError(
                f"{where}: expected {max(index.values()) + 1} fields as in the header, "
                f"got {len(fields)}"
            )
        xyxy = tuple(_number(fields[index[c]], c, where) for c in CSV_COLUMNS[:4])
        label = fields[index["label"]] if "label" in index else ""
        score = _number(fields[index["score"]], "score", where) if "score" in index else 1.0
        boxes.append(Box(xyxy, label or DEFAULT_LABEL, score))
    return boxes


def _csv_header(fields: list[str], where: str) -> dict[str, int]:
    names = [f.lower() for f in fields]
    index = {name: names.index(name) for name in CSV_COLUMNS if name in names}
    if not all(c in index for c in CSV_COLUMNS[:4]):
        raise DataError(
            f"{where}: expected a header naming x1,y1,x2,y2[,label[,score]] or a box row, got "
            f"{','.join(fields)!r}"
        )
    return index


def _json_boxes(path: Path, image) -> list[Box]:
    try:
        data = json.loads(read_text(path, "box file"))
    except json.JSONDecodeError as exc:
        raise DataError(f"{path}:{exc.lineno}: not valid JSON ({exc.msg})") from None
    if isinstance(data, list):
        return _detections(data, f"{path}")
    if not isinstance(data, dict):
        raise DataError(f"{path}: expected a JSON object or list of detections")
    if "images" in data:
        k, entry = _image_entry(data["images"], path, image)
        if entry.get("error"):
            raise DataError(
                f"{path}: the detector failed on {entry.get('image')}: {entry['error']}"
            )
        return _detections(entry.get("detections", []), f"{path}: images[{k}].detections")
    for key in ("detections", "objects"):
        if key in data:
            return _detections(data[key], f"{path}: {key}")
    raise DataError(f"{path}: expected 'images' (lidarcam detect), 'detections' or 'objects'")


def _image_entry(entries, path: Path, image) -> tuple[int, dict]:
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise DataError(f"{path}: 'images' must be a list of objects")
    if image is None:
        if len(entries) != 1:
            raise DataError(
                f"{path}: holds {len(entries)} images; say which image the boxes are for"
            )
        return 0, entries[0]
    want = Path(image)
    for key in (lambda p: p.name, lambda p: p.stem):
        hits = [k for k, e in enumerate(entries) if key(Path(str(e.get("image", "")))) == key(want)]
        if len(hits) == 1:
            return hits[0], entries[hits[0]]
        if len(hits) > 1:
            raise DataError(f"{path}: {len(hits)} entries for image {want.name}; expected one")
    shown = ", ".join(Path(str(e.get("image", "?"))).name for e in entries[:3])
    more = f" and {len(entries) - 3} more" if len(entries) > 3 else ""
    raise DataError(f"{path}: no detections for image {want.name} (it has {shown}{more})")


def _detections(items, where: str) -> list[Box]:
    if not isinstance(items, list):
        raise DataError(f"{where}: expected a list of detections")
    boxes = []
    for k, d in enumerate(items):
        at = f"{where}[{k}]"
        if not isinstance(d, dict) or "box_xyxy" not in d:
            raise DataError(f"{at}: expected an object with 'box_xyxy' (and 'label', 'score')")
        xyxy = d["box_xyxy"]
        if not isinstance(xyxy, list) or len(xyxy) != 4:
            raise DataError(f"{at}: box_xyxy must be 4 numbers, got {xyxy!r}")
        try:
            xyxy = tuple(float(v) for v in xyxy)
            score = float(d.get("score", 1.0))
        except (TypeError, ValueError):
            raise DataError(f"{at}: box_xyxy and score must be numbers") from None
        boxes.append(Box(xyxy, str(d.get("label") or DEFAULT_LABEL), score))
    return boxes
