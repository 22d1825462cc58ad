"""Tiling of wide (or tall) images into overlapping crops of the model's aspect ratio.

A KITTI frame (1242×375) squashed into a square input shrinks a 25-px pedestrian to ~8 px.
Instead the image is cut into overlapping tiles of the model's aspect ratio that span the
short side, optionally plus one whole-image pass for objects larger than a tile. The
detections of all crops are merged by class-wise NMS, and boxes cut by a tile edge are
dropped when a detection from another crop covers them, or joined with their other half.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lidarcam.detectors.nms import batched_nms, box_area, box_intersection
from lidarcam.errors import ConfigError


@dataclass(frozen=True)
class TileSettings:
    """When and how to tile.

    Attributes:
        mode: ``"auto"`` (tile when the image aspect ratio differs from the model's by more
            than ``aspect_threshold``), ``"on"`` or ``"off"``.
        overlap: fraction of a tile's long side shared with its neighbour.
        full_image: also run the whole image (objects larger than a tile); off by default:
            on the KITTI frames it cost a crop per frame and added false positives.
        aspect_threshold: ratio of aspect ratios above which ``auto`` tiles.
        max_tiles: upper bound on the number of tiles; when more would be needed at the
            model's aspect ratio the tiles get wider (stretched or padded into the input).
        edge_px: a box side within this many pixels of a tile's interior edge counts as cut.
        cover_fraction: a cut box is dropped when this fraction of its area lies inside a
            larger kept box of the same class.
    """

    mode: str = "auto"
    overlap: float = 0.2
    full_image: bool = False
    aspect_threshold: float = 1.5
    max_tiles: int = 3
    edge_px: float = 3.0
    cover_fraction: float = 0.7

    def __post_init__(self):
        if self.mode not in ("auto", "on", "off"):
            raise ConfigError(f"tile mode {self.mode!r}: expected 'auto', 'on' or 'off'")
        if not 0.0 <= self.overlap < 0.9:
            raise ConfigError(f"tile overlap {self.overlap}: expected a fraction in [0, 0.9)")
        if self.max_tiles < 1 or self.aspect_threshold < 1.0:
            raise ConfigError(
                f"tile max_tiles {self.max_tiles} / aspect_threshold {self.aspect_threshold}: "
                "expected max_tiles >= 1 and aspect_threshold >= 1"
            )


@dataclass(frozen=True)
class Tile:
    """A crop ``image[y0:y1, x0:x1]``; ``cut_*`` says which sides lie inside the image."""

    x0: int
    y0: int
    x1: int
    y1: int
    full: bool = False

    def cut_edges(self, image_wh: tuple[int, int]) -> tuple[bool, bool, bool, bool]:
        """(left, top, right, bottom): True where the side is not on the image border."""
        w, h = image_wh
        return (self.x0 > 0, self.y0 > 0, self.x1 < w, self.y1 < h)


def needs_tiling(
    image_wh: tuple[int, int], model_wh: tuple[int, int], settings: TileSettings
) -> bool:
    """Whether ``settings`` asks for tiles for this image and model input size."""
    if settings.mode == "off":
        return False
    if settings.mode == "on":
        return True
    ratio = (image_wh[0] / image_wh[1]) / (model_wh[0] / model_wh[1])
    return max(ratio, 1.0 / ratio) > settings.aspect_threshold


def _spans(length: int, tile: int, overlap: float, max_tiles: int) -> list[tuple[int, int]]:
    """Start/end of ``n`` tiles covering ``length`` with ``overlap``; wider tiles when capped."""
    if tile >= length:
        return [(0, length)]
    n = max(2, math.ceil((length - tile) / (tile * (1.0 - overlap))) + 1)
    if n > max_tiles:  # fewer, wider tiles (stretched to the model input) keeping the overlap
        n = max_tiles
        tile = min(length, math.ceil(length / (n - (n - 1) * overlap)))
        if n == 1:
            return [(0, length)]
    starts = np.round(np.linspace(0, length - tile, n)).astype(int)
    return [(int(s), int(s) + tile) for s in starts]


def plan_tiles(
    image_wh: tuple[int, int], model_wh: tuple[int, int], settings: TileSettings = TileSettings()
) -> list[Tile]:
    """Tiles of the model's aspect ratio spanning the image's short side.

    Args:
        image_wh: (width, height) of the image in pixels.
        model_wh: (width, height) of the network input in pixels (only its ratio matters).

    Returns the tiles left-to-right (or top-to-bottom), then the whole image when
    ``settings.full_image``.
    """
    w, h = image_wh
    aspect = model_wh[0] / model_wh[1]
    if w / h >= aspect:
        tile_w = min(w, int(round(h * aspect)))
        tiles = [
            Tile(a, 0, b, h) for a, b in _spans(w, tile_w, settings.overlap, settings.max_tiles)
        ]
    else:
        tile_h = min(h, int(round(w / aspect)))
        tiles = [
            Tile(0, a, w, b) for a, b in _spans(h, tile_h, settings.overlap, settings.max_tiles)
        ]
    if settings.full_image and len(tiles) > 1:
        tiles.append(Tile(0, 0, w, h, full=True))
    return tiles


def _touches_cut(box: np.ndarray, tile: Tile, image_wh, edge_px: float) -> np.ndarray:
    """(4,) bools: box side within edge_px of the tile's interior (left, top, right, bottom)."""
    left, top, right, bottom = tile.cut_edges(image_wh)
    return np.array(
        [
            left and box[0] - tile.x0 <= edge_px,
            top and box[1] - tile.y0 <= edge_px,
            right and tile.x1 - box[2] <= edge_px,
            bottom and tile.y1 - box[3] <= edge_px,
        ]
    )


def merge_tiles(
    boxes_xyxy: np.ndarray,
    scores: np.ndarray,
    class_ids: np.ndarray,
    tile_index: np.ndarray,
    tiles: list[Tile],
    image_wh: tuple[int, int],
    iou: float,
    settings: TileSettings = TileSettings(),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Merge detections of all crops (boxes already in full-image pixels).

    1. a box cut by its tile's interior edge is dropped when ``cover_fraction`` of it lies
       in a larger box of the same class from another crop (the object's whole box);
    2. class-wise NMS over all crops;
    3. two cut halves of one object from neighbouring tiles (same class, touching their
       shared cut, overlapping, vertical (or horizontal) IoU >= 0.5) are joined.

    Returns (boxes (M, 4) float64, scores (M,), class_ids (M,)) sorted by score.
    """
    boxes = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    class_ids = np.asarray(class_ids, dtype=np.int64).reshape(-1)
    tile_index = np.asarray(tile_index, dtype=np.int64).reshape(-1)
    if len(boxes) < 2:
        return boxes, scores, class_ids
    cut = np.array(
        [_touches_cut(b, tiles[t], image_wh, settings.edge_px) for b, t in zip(boxes, tile_index)]
    )
    # 1. cut boxes covered by a larger same-class box (before NMS, which could keep the cut
    #    box when it scores higher than the whole one)
    areas = box_area(boxes)
    inter = box_intersection(boxes, boxes)
    same = class_ids[:, None] == class_ids[None, :]
    alive = np.ones(len(boxes), dtype=bool)
    for i in np.flatnonzero(cut.any(axis=1)):
        if areas[i] <= 0:
            alive[i] = False
            continue
        cover = (inter[i] / areas[i] >= settings.cover_fraction) & same[i] & (areas > areas[i])
        cover &= tile_index != tile_index[i]
        if (cover & alive).any():
            alive[i] = False
    boxes, scores, class_ids = boxes[alive], scores[alive], class_ids[alive]
    tile_index, cut = tile_index[alive], cut[alive]
    # 2. class-wise NMS over all crops
    keep = batched_nms(boxes, scores, class_ids, iou)
    boxes, scores, class_ids = boxes[keep], scores[keep], class_ids[keep]
    tile_index, cut = tile_index[keep], cut[keep]
    inter = box_intersection(boxes, boxes)
    same = class_ids[:, None] == class_ids[None, :]
    alive = np.ones(len(boxes), dtype=bool)
    # 3. join two halves across a shared cut
    for i in np.flatnonzero(alive & cut.any(axis=1)):
        for j in np.flatnonzero(alive & cut.any(axis=1)):
            if j <= i or not alive[i] or not same[i, j] or tile_index[i] == tile_index[j]:
                continue
            if inter[i, j] <= 0 and not _abut(boxes[i], boxes[j]):
                continue
            if _halves(boxes[i], cut[i], boxes[j], cut[j]):
                boxes[i] = [
                    min(boxes[i, 0], boxes[j, 0]),
                    min(boxes[i, 1], boxes[j, 1]),
                    max(boxes[i, 2], boxes[j, 2]),
                    max(boxes[i, 3], boxes[j, 3]),
                ]
                scores[i] = max(scores[i], scores[j])
                alive[j] = False
    order = np.argsort(-scores[alive], kind="stable")
    return boxes[alive][order], scores[alive][order], class_ids[alive][order]


def _abut(a: np.ndarray, b: np.ndarray, gap_px: float = 2.0) -> bool:
    return (
        a[0] <= b[2] + gap_px
        and b[0] <= a[2] + gap_px
        and a[1] <= b[3] + gap_px
        and (b[1] <= a[3] + gap_px)
    )


def _interval_iou(a0, a1, b0, b1) -> float:
    inter = max(0.0, min(a1, b1) - max(a0, b0))
    union = max(a1, b1) - min(a0, b0)
    return inter / union if union > 0 else 0.0


def _halves(a, cut_a, b, cut_b) -> bool:
    """a is cut on its right and b on its left (or top/bottom), and they line up."""
    if a[0] > b[0]:
        a, cut_a, b, cut_b = b, cut_b, a, cut_a
    if cut_a[2] and cut_b[0] and _interval_iou(a[1], a[3], b[1], b[3]) >= 0.5:
        return True
    if a[1] > b[1]:
        a, cut_a, b, cut_b = b, cut_b, a, cut_a
    return bool(cut_a[3] and cut_b[1] and _interval_iou(a[0], a[2], b[0], b[2]) >= 0.5)
