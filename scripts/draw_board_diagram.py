"""Draw docs/img/board.png: what the fields of board.yaml measure.

The board as the camera sees it from the front: the backing board (``board_size_m``), the
printed pattern of (nx + 1) x (ny + 1) squares (``square_size_m``), its nx x ny inner
corners (``inner_corners``, where 4 squares meet), the board frame (origin at the pattern's
centre, x along the width to the right, y along the height downwards, z away from the
camera) and ``pattern_offset_m`` (pattern centre minus board centre; drawn exaggerated).

    .venv/bin/python scripts/draw_board_diagram.py [--out docs/img/board.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

from lidarcam.board import Board
from lidarcam.figures import pyplot
from lidarcam.io import save_figure

# the ACFR board, with its 2 mm offset exaggerated to 15 x 30 mm so the arrow shows
BOARD = Board((5, 7), 0.095, (0.61, 0.85), (0.015, 0.03))


def draw(board: Board, out: Path) -> Path:
    plt = pyplot()
    nx, ny = board.inner_corners
    s = board.square_size_m
    bw, bh = board.board_size_m
    ox, oy = board.pattern_offset_m
    fig, ax = plt.subplots(figsize=(8.6, 7.6))
    # board frame: x right, y down (seen from the camera); the backing board about -offset
    cx, cy = -ox, -oy
    left, top, right, bottom = cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2
    ax.add_patch(plt.Rectangle((left, top), bw, bh, fc="#d9c7a3", ec="k", lw=1.5))
    x0, y0 = -(nx + 1) * s / 2, -(ny + 1) * s / 2
    for i in range(nx + 1):
        for j in range(ny + 1):
            colour = "0.1" if (i + j) % 2 == 0 else "w"
            ax.add_patch(plt.Rectangle((x0 + i * s, y0 + j * s), s, s, fc=colour, ec="0.5", lw=0.3))
    corners = board.inner_corner_points()
    ax.scatter(corners[:, 0], corners[:, 1], s=26, c="tab:red", zorder=5)
    note = {"fontsize": 9, "va": "center"}
    ax.annotate(
        f"inner_corners: [{nx}, {ny}]: the corners where\n4 squares meet ({nx} along the "
        f"width,\n{ny} along the height), not the {nx + 1} x {ny + 1}\nsquares",
        xy=corners[nx - 1, :2], xytext=(right + 0.05, y0 + s), color="tab:red",
        arrowprops={"arrowstyle": "->", "color": "tab:red"}, **note,
    )  # fmt: skip
    ax.annotate(
        "board frame origin: the pattern's\ncentre; x along the width, y along\n"
        "the height, z away from the camera",
        xy=(0, 0), xytext=(right + 0.05, 0.0), color="tab:blue",
        arrowprops={"arrowstyle": "->", "color": "tab:blue"}, **note,
    )  # fmt: skip
    ax.annotate(
        f"pattern_offset_m: [{ox:g}, {oy:g}] =\npattern centre minus board centre\n"
        "(+x: the pattern sits right of the\nboard's centre, +y: below it, as the\n"
        "camera sees it; exaggerated here,\nthe ACFR board's is [0.001, 0])",
        xy=(cx, cy), xytext=(right + 0.05, 0.2), color="tab:purple",
        arrowprops={"arrowstyle": "->", "color": "tab:purple"}, **note,
    )  # fmt: skip
    # dimensions
    both = {"arrowstyle": "<->"}
    ax.annotate("", xy=(left, top - 0.03), xytext=(right, top - 0.03), arrowprops=both)
    ax.text(cx, top - 0.045, f"board_size_m[0] = {bw:g} (width)", ha="center", va="bottom")
    ax.annotate("", xy=(left - 0.03, top), xytext=(left - 0.03, bottom), arrowprops=both)
    ax.text(left - 0.045, cy, f"board_size_m[1] = {bh:g} (height)", rotation=90,
            ha="right", va="center")  # fmt: skip
    sx, sy = x0, y0 + (ny + 1) * s + 0.03
    ax.annotate("", xy=(sx, sy), xytext=(sx + s, sy), arrowprops=both)
    ax.text(sx + s + 0.01, sy, f"square_size_m = {s:g}", va="center", fontsize=9)
    # board frame axes at the pattern centre, the offset from the board centre to it
    arrow = {"width": 0.005, "head_width": 0.02, "length_includes_head": True, "zorder": 6}
    ax.arrow(0, 0, 0.14, 0, color="tab:blue", **arrow)
    ax.arrow(0, 0, 0, 0.14, color="tab:blue", **arrow)
    box = {"fc": "white", "ec": "none", "pad": 1}
    ax.text(0.15, 0.0, "x", color="tab:blue", fontsize=12, weight="bold", va="center", bbox=box)
    ax.text(0.0, 0.165, "y", color="tab:blue", fontsize=12, weight="bold", ha="center", bbox=box)
    ax.plot([cx], [cy], "x", color="tab:purple", ms=10, mew=2.5, zorder=7)
    ax.annotate("", xy=(0, 0), xytext=(cx, cy),
                arrowprops={"arrowstyle": "->", "color": "tab:purple", "lw": 2})  # fmt: skip
    ax.set_xlim(left - 0.1, right + 0.48)
    ax.set_ylim(bottom + 0.08, top - 0.08)  # y down, as the camera sees it
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title("board.yaml: the board seen from the camera (metres)", fontsize=11)
    return save_figure(fig, out, dpi=90)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/img/board.png"))
    args = parser.parse_args()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    path = draw(BOARD, args.out)
    print(f"wrote {path} ({path.stat().st_size // 1024} KB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
