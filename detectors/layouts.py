"""Output layouts of detector families: recognising them from shapes, and decoding.

Every decoder takes the outputs of ONE image (batch dimension removed) and returns boxes in
network-input pixels, scores and class ids, after the score threshold:
``(boxes_xyxy (N, 4) float32, scores (N,) float32, class_ids (N,) int64)``.

Layouts (C = number of classes, "cells" = sum over strides of (H/s)·(W/s)):

- ``yolov5``: ultralytics YOLOv5 ``[1, N, 5+C]``, N = 3 anchors × cells(8, 16, 32);
  rows cx, cy, w, h, objectness, C class scores; score = objectness × class.
- ``yolov8``: ultralytics YOLOv8/YOLO11 ``[1, 4+C, N]``, N = cells(8, 16, 32); no objectness.
- ``end2end``: ultralytics YOLOv10/YOLO26 ``[1, K, 6]`` = x1, y1, x2, y2, score, class;
  already NMS-free (no NMS applied).
- ``yolo-fastestv2``: ``[cells(16, 32), 15+C]``: per cell 3 anchors × 4 box terms, 3
  objectness, C shared class scores, all sigmoided.
- ``nanodet``: per stride 8/16/32 a class-score output ``[cells_s, C]`` (sigmoided) and a
  box-distribution output ``[cells_s, 32]`` (4 sides × 8 bins, raw: softmax, expectation,
  × stride), paired by shape (output names are not trusted).
- ``nanodet-plus``: one output ``[cells(8, 16, 32, 64), C+32]`` (scores then distributions).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from lidarcam.detectors.preprocess import NANODET, ULTRALYTICS, YOLO_FASTEST, PreprocessSpec
from lidarcam.errors import ConfigError, DataError

LAYOUTS = ("yolov5", "yolov8", "end2end", "yolo-fastestv2", "nanodet", "nanodet-plus")
LAYOUT_ALIASES = {
    "yolo11": "yolov8",
    "yolov10": "end2end",
    "yolo26": "end2end",
    "e2e": "end2end",
    "fastestv2": "yolo-fastestv2",
    "yolo-fastest": "yolo-fastestv2",
}
EXPECTED_TEXT = (
    "yolov5 [1, 3*cells, 5+C]; yolov8/yolo11 [1, 4+C, cells]; end2end (yolov10/yolo26) "
    "[1, K, 6]; yolo-fastestv2 [cells16+cells32, 15+C]; nanodet 3 x ([cells_s, C] + "
    "[cells_s, 32]) for strides 8/16/32; nanodet-plus [1, cells8..64, C+32] "
    "(cells = sum over strides s of (H/s)*(W/s))"
)
# YOLO-FastestV2 anchors (w, h) in input pixels of its 352 model, per stride.
FASTEST_ANCHORS = {
    16: ((12.64, 19.39), (37.88, 51.48), (55.71, 138.31)),
    32: ((126.91, 78.23), (131.57, 214.55), (279.92, 258.87)),
}
NANODET_BINS = 8  # reg_max + 1


def _cells(input_hw: tuple[int, int], strides: Sequence[int]) -> list[int]:
    H, W = input_hw
    return [math.ceil(H / s) * math.ceil(W / s) for s in strides]


@dataclass(frozen=True)
class Layout:
    """A recognised output layout of one model.

    Attributes:
        name: one of :data:`LAYOUTS`.
        num_classes: C.
        input_hw: network input (H, W) the layout was matched for.
        preprocess: the family's pre-processing.
        needs_nms: False for end-to-end models.
        output_roles: for ``nanodet``: per stride (cls output index, box output index).
    """

    name: str
    num_classes: int
    input_hw: tuple[int, int]
    preprocess: PreprocessSpec
    needs_nms: bool = True
    output_roles: tuple = field(default=())

    def decode(self, outputs: Sequence[np.ndarray], conf: float):
        """One image's outputs (no batch dim) -> (boxes (N, 4), scores (N,), class_ids (N,))."""
        fn = _DECODERS[self.name]
        boxes, scores, cls = fn(self, [np.asarray(o, dtype=np.float32) for o in outputs], conf)
        return boxes.astype(np.float32), scores.astype(np.float32), cls.astype(np.int64)


def per_image_shape(shape: Sequence) -> tuple:
    """Output shape without its leading batch dimension (rank-3 outputs only)."""
    shape = tuple(shape)
    return shape[1:] if len(shape) == 3 else shape


def _match_single(name, shape, input_hw, end2end_hint):
    """(num_classes) if the one-output ``shape`` (per image, rank 2) fits layout ``name``."""
    if len(shape) != 2:
        return None
    a, b = shape
    cells3, cells4 = sum(_cells(input_hw, (8, 16, 32))), sum(_cells(input_hw, (8, 16, 32, 64)))
    anchor_counts = {cells3, cells4, 3 * cells3, 3 * cells4}
    if name == "end2end":
        if b == 6 and a >= 1 and (end2end_hint or a not in anchor_counts):
            return 0
    elif name == "yolov8":
        if b in (cells3, cells4) and a >= 5:
            return a - 4
    elif name == "yolov5":
        if a in (3 * cells3, 3 * cells4) and b >= 6:
            return b - 5
    elif name == "yolo-fastestv2":
        if a == sum(_cells(input_hw, (16, 32))) and b >= 16:
            return b - 15
    elif name == "nanodet-plus":
        if a == cells4 and b > 4 * NANODET_BINS:
            return b - 4 * NANODET_BINS
    return None


def _match_nanodet(shapes, names, input_hw):
    """((cls, box) index pairs per stride, C) if the outputs are NanoDet's, else None."""
    if len(shapes) != 6 or any(len(s) != 2 for s in shapes):
        return None
    roles, num_classes = [], None
    for n_cells in _cells(input_hw, (8, 16, 32)):
        idx = [i for i, s in enumerate(shapes) if s[0] == n_cells]
        if len(idx) != 2:
            return None
        box = [i for i in idx if shapes[i][1] == 4 * NANODET_BINS]
        if len(box) == 2:  # C == 32: fall back on the names
            box = [i for i in idx if not any(k in names[i].lower() for k in ("cls", "score"))]
        if len(box) != 1:
            return None
        (cls,) = [i for i in idx if i != box[0]]
        if num_classes not in (None, shapes[cls][1]):
            return None
        num_classes = shapes[cls][1]
        roles.append((cls, box[0]))
    return tuple(roles), num_classes


_PREPROCESS = {
    "yolov5": ULTRALYTICS,
    "yolov8": ULTRALYTICS,
    "end2end": ULTRALYTICS,
    "yolo-fastestv2": YOLO_FASTEST,
    "nanodet": NANODET,
    "nanodet-plus": NANODET,
}


def identify_layout(
    output_shapes: Sequence[Sequence[int]],
    input_hw: tuple[int, int],
    output_names: Sequence[str] = (),
    layout: str = "auto",
    end2end_hint: bool = False,
    source: str = "model",
) -> Layout:
    """Recognise the layout from concrete output shapes (with their batch dimension).

    Args:
        output_shapes: shape of each output as run (e.g. ``[(1, 84, 8400)]``).
        input_hw: network input (H, W).
        output_names: the outputs' names (only used to break a NanoDet C == 32 tie).
        layout: ``"auto"`` or a name of :data:`LAYOUTS` (or an alias) to force.
        end2end_hint: the model metadata says it is end-to-end (ultralytics ``end2end``).
        source: file name for messages.

    Raises:
        ConfigError: an unknown forced layout, or one that does not fit the outputs.
        DataError: ``auto`` and no layout fits.
    """
    requested = LAYOUT_ALIASES.get(layout.lower(), layout.lower())
    if requested != "auto" and requested not in LAYOUTS:
        raise ConfigError(f"layout {layout!r}: expected 'auto' or one of {LAYOUTS}")
    shapes = [per_image_shape(s) for s in output_shapes]
    names = list(output_names) or [""] * len(shapes)
    order = ["yolov8", "yolov5", "yolo-fastestv2", "nanodet-plus", "end2end", "nanodet"]
    if end2end_hint:
        order.remove("end2end")
        order.insert(0, "end2end")
    for name in [c for c in order if requested in ("auto", c)]:
        if name == "nanodet":
            match = _match_nanodet(shapes, names, input_hw)
            if match:
                return Layout(name, match[1], input_hw, _PREPROCESS[name], True, match[0])
            continue
        if len(shapes) != 1:
            continue
        nc = _match_single(name, shapes[0], input_hw, end2end_hint)
        if nc is not None:
            return Layout(name, nc, input_hw, _PREPROCESS[name], name != "end2end")
    seen = ", ".join(f"{n or '?'} {list(s)}" for n, s in zip(names, output_shapes))
    if requested != "auto":
        raise ConfigError(
            f"{source}: layout {requested!r} does not fit the outputs [{seen}] for input "
            f"{input_hw[0]}x{input_hw[1]}; expected {EXPECTED_TEXT}"
        )
    raise DataError(
        f"{source}: outputs [{seen}] for input {input_hw[0]}x{input_hw[1]} match no known "
        f"detector layout; expected one of: {EXPECTED_TEXT}"
    )


# ------------------------------------------------------------------ decoders


def _xywh_to_xyxy(xywh: np.ndarray) -> np.ndarray:
    half = xywh[:, 2:4] / 2.0
    return np.concatenate([xywh[:, :2] - half, xywh[:, :2] + half], axis=1)


def _decode_yolov5(layout: Layout, outputs, conf):
    rows = outputs[0]
    rows = rows[rows[:, 4] > conf]
    cls = rows[:, 5:].argmax(axis=1)
    scores = rows[:, 4] * rows[np.arange(len(rows)), 5 + cls]
    ok = scores > conf
    return _xywh_to_xyxy(rows[ok, :4]), scores[ok], cls[ok]


def _decode_yolov8(layout: Layout, outputs, conf):
    out = outputs[0]  # (4 + C, N)
    class_scores = out[4:]
    best = class_scores.max(axis=0)
    idx = np.flatnonzero(best > conf)
    cls = class_scores[:, idx].argmax(axis=0)
    return _xywh_to_xyxy(out[:4, idx].T), best[idx], cls


def _decode_end2end(layout: Layout, outputs, conf):
    rows = outputs[0]
    rows = rows[rows[:, 4] > conf]
    return rows[:, :4], rows[:, 4], np.rint(rows[:, 5]).astype(np.int64)


def _grid(input_hw, stride):
    H, W = input_hw
    gh, gw = math.ceil(H / stride), math.ceil(W / stride)
    gy, gx = np.divmod(np.arange(gh * gw), gw)
    return gx.astype(np.float32), gy.astype(np.float32)


def _decode_fastest(layout: Layout, outputs, conf):
    out = outputs[0]
    n_cls = layout.num_classes
    boxes, scores, classes = [], [], []
    start = 0
    for stride in (16, 32):
        gx, gy = _grid(layout.input_hw, stride)
        rows = out[start : start + len(gx)]
        start += len(gx)
        cls_scores = rows[:, 15 : 15 + n_cls]
        cls = cls_scores.argmax(axis=1)
        cls_best = cls_scores[np.arange(len(rows)), cls]
        for a, (aw, ah) in enumerate(FASTEST_ANCHORS[stride]):
            score = rows[:, 12 + a] * cls_best
            idx = np.flatnonzero(score > conf)
            t = rows[idx, 4 * a : 4 * a + 4]
            cx = (t[:, 0] * 2.0 - 0.5 + gx[idx]) * stride
            cy = (t[:, 1] * 2.0 - 0.5 + gy[idx]) * stride
            w = (t[:, 2] * 2.0) ** 2 * aw
            h = (t[:, 3] * 2.0) ** 2 * ah
            boxes.append(np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1))
            scores.append(score[idx])
            classes.append(cls[idx])
    return np.concatenate(boxes), np.concatenate(scores), np.concatenate(classes)


def _distribution_boxes(reg: np.ndarray, cx: np.ndarray, cy: np.ndarray, stride: int):
    """(n, 32) raw side distributions -> (n, 4) xyxy boxes around centres (cx, cy)."""
    logits = reg.reshape(-1, 4, NANODET_BINS)
    logits = logits - logits.max(axis=2, keepdims=True)
    prob = np.exp(logits)
    prob /= prob.sum(axis=2, keepdims=True)
    dist = (prob * np.arange(NANODET_BINS, dtype=np.float32)).sum(axis=2) * stride  # l t r b
    return np.stack([cx - dist[:, 0], cy - dist[:, 1], cx + dist[:, 2], cy + dist[:, 3]], axis=1)


NANODET_CENTRE_OFFSET = 0.5  # cell (gx, gy) centre = (gx + 0.5) * stride (measured, see docs)


def _decode_nanodet(layout: Layout, outputs, conf):
    boxes, scores, classes = [], [], []
    for stride, (ci, bi) in zip((8, 16, 32), layout.output_roles):
        cls_scores, reg = outputs[ci], outputs[bi]
        best = cls_scores.max(axis=1)
        idx = np.flatnonzero(best > conf)
        gx, gy = _grid(layout.input_hw, stride)
        cx = (gx[idx] + NANODET_CENTRE_OFFSET) * stride
        cy = (gy[idx] + NANODET_CENTRE_OFFSET) * stride
        boxes.append(_distribution_boxes(reg[idx], cx, cy, stride))
        scores.append(best[idx])
        classes.append(cls_scores[idx].argmax(axis=1))
    return np.concatenate(boxes), np.concatenate(scores), np.concatenate(classes)


def _decode_nanodet_plus(layout: Layout, outputs, conf):
    out = outputs[0]
    n_cls = layout.num_classes
    boxes, scores, classes = [], [], []
    start = 0
    for stride in (8, 16, 32, 64):
        gx, gy = _grid(layout.input_hw, stride)
        rows = out[start : start + len(gx)]
        start += len(gx)
        best = rows[:, :n_cls].max(axis=1)
        idx = np.flatnonzero(best > conf)
        boxes.append(
            _distribution_boxes(rows[idx, n_cls:], gx[idx] * stride, gy[idx] * stride, stride)
        )
        scores.append(best[idx])
        classes.append(rows[idx, :n_cls].argmax(axis=1))
    return np.concatenate(boxes), np.concatenate(scores), np.concatenate(classes)


_DECODERS = {
    "yolov5": _decode_yolov5,
    "yolov8": _decode_yolov8,
    "end2end": _decode_end2end,
    "yolo-fastestv2": _decode_fastest,
    "nanodet": _decode_nanodet,
    "nanodet-plus": _decode_nanodet_plus,
}
