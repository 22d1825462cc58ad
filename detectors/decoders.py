"""Decoders of the detector output layouts (see :mod:`lidarcam.detectors.layouts`).

Each decoder takes a :class:`~lidarcam.detectors.layouts.Layout`, the outputs of ONE image
(batch dimension removed, float32) and the score threshold, and returns boxes in
network-input pixels (edge coordinates), scores and class ids of the candidates scoring
above the threshold: ``(boxes_xyxy (N, 4), scores (N,), class_ids (N,))``. NMS is the
runtime's job.
"""

from __future__ import annotations

import math

import numpy as np

# YOLO-FastestV2 anchors (w, h) in input pixels of its 352 model, per stride.
FASTEST_ANCHORS = {
    16: ((12.64, 19.39), (37.88, 51.48), (55.71, 138.31)),
    32: ((126.91, 78.23), (131.57, 214.55), (279.92, 258.87)),
}
NANODET_BINS = 8  # reg_max + 1 (NanoDet and PP-PicoDet)
NANODET_CENTRE_OFFSET = 0.5  # cell (gx, gy) centre = (gx + 0.5) * stride (measured, see docs)
PICODET_CENTRE_OFFSET = 0.5  # PaddleDetection's PicoDetPostProcess: (x + 0.5) * stride
FASTESTDET_OBJ_POWER = 0.6  # FastestDet score = obj^0.6 * cls^0.4 (its demo)
YOLOX_STRIDES = (8, 16, 32)
PICODET_STRIDES = (8, 16, 32, 64)


def grid_cells(input_hw: tuple[int, int], strides) -> list[int]:
    """Cells per stride: ceil(H / s) * ceil(W / s)."""
    H, W = input_hw
    return [math.ceil(H / s) * math.ceil(W / s) for s in strides]


def _grid(input_hw, stride):
    H, W = input_hw
    gh, gw = math.ceil(H / stride), math.ceil(W / stride)
    gy, gx = np.divmod(np.arange(gh * gw), gw)
    return gx.astype(np.float32), gy.astype(np.float32)


def _xywh_to_xyxy(xywh: np.ndarray) -> np.ndarray:
    half = xywh[:, 2:4] / 2.0
    return np.concatenate([xywh[:, :2] - half, xywh[:, :2] + half], axis=1)


def _decode_yolov5(layout, outputs, conf):
    rows = outputs[0]
    rows = rows[rows[:, 4] > conf]
    cls = rows[:, 5:].argmax(axis=1)
    scores = rows[:, 4] * rows[np.arange(len(rows)), 5 + cls]
    ok = scores > conf
    return _xywh_to_xyxy(rows[ok, :4]), scores[ok], cls[ok]


def _decode_yolov8(layout, outputs, conf):
    out = outputs[0]  # (4 + C, N)
    class_scores = out[4:]
    best = class_scores.max(axis=0)
    idx = np.flatnonzero(best > conf)
    cls = class_scores[:, idx].argmax(axis=0)
    return _xywh_to_xyxy(out[:4, idx].T), best[idx], cls


def _decode_end2end(layout, outputs, conf):
    rows = outputs[0]
    rows = rows[rows[:, 4] > conf]
    return rows[:, :4], rows[:, 4], np.rint(rows[:, 5]).astype(np.int64)


def _decode_yolox(layout, outputs, conf):
    """YOLOX ``[cells(8, 16, 32), 5 + C]``, row-major cells per level, boxes undecoded:
    cx = (tx + gx) * s, w = exp(tw) * s; score = obj * cls (both already sigmoided)."""
    rows = outputs[0]
    grids = [_grid(layout.input_hw, s) for s in YOLOX_STRIDES]
    gx = np.concatenate([g[0] for g in grids])
    gy = np.concatenate([g[1] for g in grids])
    stride = np.concatenate(
        [np.full(len(g[0]), s, np.float32) for g, s in zip(grids, YOLOX_STRIDES)]
    )
    idx = np.flatnonzero(rows[:, 4] > conf)  # score <= obj: a cheap first cut
    rows = rows[idx]
    cls = rows[:, 5:].argmax(axis=1)
    scores = rows[:, 4] * rows[np.arange(len(rows)), 5 + cls]
    ok = scores > conf
    idx, rows, cls, scores = idx[ok], rows[ok], cls[ok], scores[ok]
    s = stride[idx]
    with np.errstate(over="ignore"):
        wh = np.exp(rows[:, 2:4]) * s[:, None]
    cxcy = (rows[:, :2] + np.stack([gx[idx], gy[idx]], axis=1)) * s[:, None]
    return _xywh_to_xyxy(np.concatenate([cxcy, wh], axis=1)), scores, cls


def _decode_fastest(layout, outputs, conf):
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


def _decode_fastestdet(layout, outputs, conf):
    """FastestDet ``[5 + C, gh, gw]``: obj, dx, dy, w, h, C class scores (obj and cls
    activated); cx = (gx + tanh(dx)) / gw, w = sigmoid(w) as fractions of the input;
    score = obj^0.6 * cls^0.4 (as dog-qiuqiu/FastestDet's demo)."""
    out = outputs[0]
    _, gh, gw = out.shape
    H, W = layout.input_hw
    flat = out.reshape(out.shape[0], -1)  # (5 + C, cells), row-major cells
    cls = flat[5:].argmax(axis=0)
    cls_best = flat[5:].max(axis=0)
    obj = np.clip(flat[0], 0.0, None)
    score = obj**FASTESTDET_OBJ_POWER * np.clip(cls_best, 0.0, None) ** (1 - FASTESTDET_OBJ_POWER)
    idx = np.flatnonzero(score > conf)
    gy, gx = np.divmod(idx, gw)
    t = flat[1:5, idx]
    cx = (gx + np.tanh(t[0])) / gw * W
    cy = (gy + np.tanh(t[1])) / gh * H
    w = 1.0 / (1.0 + np.exp(-t[2])) * W
    h = 1.0 / (1.0 + np.exp(-t[3])) * H
    boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1)
    return boxes, score[idx], cls[idx]


def distribution_boxes(reg: np.ndarray, cx: np.ndarray, cy: np.ndarray, stride: int):
    """(n, 32) raw side distributions -> (n, 4) xyxy boxes around centres (cx, cy)."""
    logits = reg.reshape(-1, 4, NANODET_BINS)
    logits = logits - logits.max(axis=2, keepdims=True)
    prob = np.exp(logits)
    prob /= prob.sum(axis=2, keepdims=True)
    dist = (prob * np.arange(NANODET_BINS, dtype=np.float32)).sum(axis=2) * stride  # l t r b
    return np.stack([cx - dist[:, 0], cy - dist[:, 1], cx + dist[:, 2], cy + dist[:, 3]], axis=1)


def _decode_score_and_distribution_maps(layout, outputs, conf, strides, offset):
    boxes, scores, classes = [], [], []
    for stride, (ci, bi) in zip(strides, layout.output_roles):
        cls_scores, reg = outputs[ci], outputs[bi]
        best = cls_scores.max(axis=1)
        idx = np.flatnonzero(best > conf)
        gx, gy = _grid(layout.input_hw, stride)
        cx = (gx[idx] + offset) * stride
        cy = (gy[idx] + offset) * stride
        boxes.append(distribution_boxes(reg[idx], cx, cy, stride))
        scores.append(best[idx])
        classes.append(cls_scores[idx].argmax(axis=1))
    return np.concatenate(boxes), np.concatenate(scores), np.concatenate(classes)


def _decode_nanodet(layout, outputs, conf):
    return _decode_score_and_distribution_maps(
        layout, outputs, conf, (8, 16, 32), NANODET_CENTRE_OFFSET
    )


def _decode_picodet(layout, outputs, conf):
    return _decode_score_and_distribution_maps(
        layout, outputs, conf, PICODET_STRIDES, PICODET_CENTRE_OFFSET
    )


def _decode_nanodet_plus(layout, outputs, conf):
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
            distribution_boxes(rows[idx, n_cls:], gx[idx] * stride, gy[idx] * stride, stride)
        )
        scores.append(best[idx])
        classes.append(rows[idx, :n_cls].argmax(axis=1))
    return np.concatenate(boxes), np.concatenate(scores), np.concatenate(classes)


DECODERS = {
    "yolov5": _decode_yolov5,
    "yolov8": _decode_yolov8,
    "end2end": _decode_end2end,
    "yolox": _decode_yolox,
    "yolo-fastestv2": _decode_fastest,
    "fastestdet": _decode_fastestdet,
    "nanodet": _decode_nanodet,
    "nanodet-plus": _decode_nanodet_plus,
    "picodet": _decode_picodet,
}
