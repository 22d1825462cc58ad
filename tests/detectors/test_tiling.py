"""Tile planning for wide images and the merge of the tiles' detections."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.detectors.tiling import Tile, TileSettings, merge_tiles, needs_tiling, plan_tiles
from lidarcam.errors import ConfigError


@pytest.mark.parametrize("wh", [(1242, 375), (1224, 370), (3000, 500), (400, 1600), (2048, 1536)])
def test_tiles_cover_the_image_with_overlap(wh):
    tiles = plan_tiles(wh, (320, 320), TileSettings(mode="on"))
    w, h = wh
    assert min(t.x0 for t in tiles) == 0 and max(t.x1 for t in tiles) == w
    assert min(t.y0 for t in tiles) == 0 and max(t.y1 for t in tiles) == h
    assert len(tiles) <= 3
    for a, b in zip(tiles, tiles[1:]):
        assert (a.x1 - b.x0 > 0) if w > h else (a.y1 - b.y0 > 0)
    if max(wh) / min(wh) > 1.5:
        assert len(tiles) > 1


def test_tile_count_at_model_aspect_when_allowed():
    tiles = plan_tiles((1242, 375), (320, 320), TileSettings(mode="on", max_tiles=6))
    assert len(tiles) == 4 and all(t.x1 - t.x0 == 375 for t in tiles)
    with pytest.raises(ConfigError, match="overlap"):
        TileSettings(overlap=0.95)


def test_merge_drops_cut_box_covered_by_whole_box():
    tiles = [Tile(0, 0, 400, 300), Tile(300, 0, 700, 300)]
    boxes = np.array([[250, 50, 400, 150], [250, 50, 450, 150]], float)  # partial, whole
    out_boxes, scores, classes = merge_tiles(
        boxes, [0.9, 0.6], [0, 0], [0, 1], tiles, (700, 300), iou=0.5
    )
    np.testing.assert_allclose(out_boxes, [[250, 50, 450, 150]])
    assert scores.tolist() == [0.6]
    # a different class is never merged
    out_boxes, _, _ = merge_tiles(boxes, [0.9, 0.6], [0, 1], [0, 1], tiles, (700, 300), 0.5)
    assert len(out_boxes) == 2


def test_needs_tiling_by_mode_and_aspect():
    assert not needs_tiling((1242, 375), (320, 320), TileSettings(mode="off"))
    assert needs_tiling((320, 320), (320, 320), TileSettings(mode="on"))
    assert needs_tiling((1242, 375), (320, 320), TileSettings())  # aspect 3.3 > 1.5
    assert not needs_tiling((640, 480), (320, 320), TileSettings())  # 1.33
    assert not needs_tiling((1242, 375), (640, 192), TileSettings())  # the model's aspect


def test_full_image_tile_and_cut_edges():
    tiles = plan_tiles((1242, 375), (320, 320), TileSettings(mode="on", full_image=True))
    assert tiles[-1] == Tile(0, 0, 1242, 375, full=True)
    assert tiles[0].cut_edges((1242, 375)) == (False, False, True, False)
    assert tiles[1].cut_edges((1242, 375)) == (True, False, True, False)


def test_settings_validation():
    with pytest.raises(ConfigError, match="tile mode 'always'"):
        TileSettings(mode="always")
    with pytest.raises(ConfigError, match="expected max_tiles >= 1"):
        TileSettings(max_tiles=0)
