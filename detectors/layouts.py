"""Output layouts of detector families: recognising them from shapes.

Every decoder (:mod:`lidarcam.detectors.decoders`) takes the outputs of ONE image (batch
dimension removed) and returns boxes in network-input pixels, scores and class ids, after
the score threshold: ``(boxes_xyxy (N, 4) float32, scores (N,) float32, class_ids (N,) int64)``.

Layouts (C = number of classes, "cells" = sum over strides of (H/s)·(W/s)):

- ``yolov5``: ultralytics YOLOv5 ``[1, N, 5+C]``, N = 3 anchors × cells(8, 16, 32);
  rows cx, cy, w, h, objectness, C class scores; score = objectness × class.
- ``yolov8``: ultralytics YOLOv8/YOLO11 ``[1, 4+C, N]``, N = cells(8, 16, 32); no objectness.
- ``end2end``: ultralytics YOLOv10/YOLO26 ``[1, K, 6]`` = x1, y1, x2, y2, score, class;
  already NMS-free (no NMS applied).
- ``yolox``: YOLOX ``[1, cells(8, 16, 32), 5+C]`` (one row per cell, no anchors), boxes not
  decoded: cx = (tx + gx)·s, w = exp(tw)·s; score = obj × cls (sigmoided).
- ``yolo-fastestv2``: ``[cells(16, 32), 15+C]``: per cell 3 anchors × 4 box terms, 3
  objectness, C shared class scores, all sigmoided.
- ``fastestdet``: FastestDet ``[1, 5+C, H/16, W/16]``: obj, dx, dy, w, h, C classes;
  cx = (gx + tanh(dx))/gw, w = sigmoid(w) (fractions of the input); score = obj^0.6·cls^0.4.
- ``nanodet``: per stride 8/16/32 a class-score output ``[cells_s, C]`` (sigmoided) and a
  box-distribution output ``[cells_s, 32]`` (4 sides × 8 bins, raw: softmax, expectation,
  × stride), paired by shape (output names are not trusted).
- ``nanodet-plus``: one output ``[cells(8, 16, 32, 64), C+32]`` (scores then distributions).
- ``picodet``: PP-PicoDet, as ``nanodet`` but 4 strides 8/16/32/64 (8 outputs), centres
  (x + 0.5)·s, RGB input with ImageNet mean/std.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from lidarcam.detectors.decoders import (
    DECODERS,
    FASTEST_ANCHORS,
    NANODET_BINS,
    PICODET_STRIDES,
    YOLOX_STRIDES,
    grid_cells,
)
from lidarcam.detectors.preprocess import (
    FASTESTDET,
    NANODET,
    PICODET,
    ULTRALYTICS,
    YOLO_FASTEST,
    YOLOX,
    PreprocessSpec,
)
from lidarcam.errors import ConfigError, DataError

LAYOUTS = (
    "yolov5",
    "yolov8",
    "end2end",
    "yolox",
    "yolo-fastestv2",
    "fastestdet",
    "nanodet",
    "nanodet-plus",
    "picodet",
)
LAYOUT_ALIASES = {
    "yolo11": "yolov8",
    "yolov10": "end2end",
    "yolo26": "end2end",
    "e2e": "end2end",
    "fastestv2": "yolo-fastestv2",
    "yolo-fastest": "yolo-fastestv2",
    "pp-picodet": "picodet",
}
EXPECTED_TEXT = (
    "yolov5 [1, 3*cells, 5+C]; yolov8/yolo11 [1, 4+C, cells]; end2end (yolov10/yolo26) "
    "[1, K, 6]; yolo-fastestv2 [cells16+cells32, 15+C]; nanodet 3 x ([cells_s, C] + "
    "[cells_s, 32]) for strides 8/16/32; nanodet-plus [1, cells8..64, C+32]; "
    "yolox [1, cells, 5+C]; fastestdet [1, 5+C, H/16, W/16]; picodet 4 x [1, cells_s, C] + "
    "4 x [1, cells_s, 32] for strides 8/16/32/64 "
    "(cells = sum over strides s of (H/s)*(W/s))"
)
__all__ = ["FASTEST_ANCHORS", "LAYOUTS", "Layout", "identify_layout", "per_image_shape"]
_cells = grid_cells


@dataclass(frozen=True)
class Layout:
    """A recognised output layout of one model.

    Attributes:
        name: one of :data:`LAYOUTS`.
        num_classes: C.
        input_hw: network input (H, W) the layout was matched for.
        preprocess: the family's pre-processing.
        needs_nms: False for end-to-end models.
        output_roles: for ``nanodet``/``picodet``: per stride (cls output index, box output
            index).
    """

    name: str
    num_classes: int
    input_hw: tuple[int, int]
    preprocess: PreprocessSpec
    needs_nms: bool = True
    output_roles: tuple = field(default=())

    def decode(self, outputs: Sequence[np.ndarray], conf: float):
        """One image's outputs (no batch dim) -> (boxes (N, 4), scores (N,), class_ids (N,))."""
        fn = DECODERS[self.name]
        boxes, scores, cls = fn(self, [np.asarray(o, dtype=np.float32) for o in outputs], conf)
        return boxes.astype(np.float32), scores.astype(np.float32), cls.astype(np.int64)


def per_image_shape(shape: Sequence) -> tuple:
    """Output shape without its leading batch dimension (rank-3 and rank-4 outputs; rank-2
    outputs have none: NanoDet-m 320, YOLO-FastestV2)."""
    shape = tuple(shape)
    return shape[1:] if len(shape) in (3, 4) else shape


def _match_single(name, shape, input_hw, end2end_hint):
    """(num_classes) if the one-output ``shape`` (per image) fits layout ``name``."""
    if name == "fastestdet":
        H, W = input_hw
        grid = (math.ceil(H / 16), math.ceil(W / 16))
        if len(shape) == 3 and tuple(shape[1:]) == grid and shape[0] >= 6:
            return shape[0] - 5
        return None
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
    elif name == "yolox":
        if a == sum(_cells(input_hw, YOLOX_STRIDES)) and b >= 6:
            return b - 5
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


def _match_score_maps(shapes, names, input_hw, strides=(8, 16, 32)):
    """((cls, box) index pairs per stride, C) if the outputs are per-stride class-score and
    box-distribution maps (NanoDet: strides 8/16/32, PicoDet: 8/16/32/64), else None."""
    if len(shapes) != 2 * len(strides) or any(len(s) != 2 for s in shapes):
        return None
    roles, num_classes = [], None
    for n_cells in _cells(input_hw, strides):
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
    "yolox": YOLOX,
    "fastestdet": FASTESTDET,
    "picodet": PICODET,
}
_SCORE_MAP_STRIDES = {"nanodet": (8, 16, 32), "picodet": PICODET_STRIDES}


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
        output_names: the outputs' names (only used to break a NanoDet/PicoDet C == 32 tie).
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
    order = [
        "yolov8",
        "yolov5",
        "yolox",
        "yolo-fastestv2",
        "fastestdet",
        "nanodet-plus",
        "end2end",
        "nanodet",
        "picodet",
    ]
    if end2end_hint:
        order.remove("end2end")
        order.insert(0, "end2end")
    for name in [c for c in order if requested in ("auto", c)]:
        if name in _SCORE_MAP_STRIDES:
            match = _match_score_maps(shapes, names, input_hw, _SCORE_MAP_STRIDES[name])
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
