"""The calibration target: a checkerboard printed on a rectangular backing board.

Board frame (used by every part of calibration and by the simulator): origin at the centre
of the checkerboard *pattern*, x along the board's width (the ``inner_corners[0]`` direction),
y along its height, z = x cross y (into the board, away from a camera that sees the pattern
from the front). Inner corner (i, j) sits at
``((i - (nx - 1) / 2) * s, (j - (ny - 1) / 2) * s, 0)``, i fastest, as OpenCV orders them.
The backing board's centre is at ``-pattern_offset_m`` (pattern centre minus board centre).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lidarcam.errors import ConfigError, DataError

MAX_INNER_CORNERS = 1000
MAX_BOARD_SIZE_M = 20.0  # a backing board larger than this is a unit mistake
MAX_SQUARE_SIZE_M = 1.0  # a checkerboard square this large is a unit mistake
# the reason's hint for an image that shows (nx - 1, ny - 1) inner corners but not (nx, ny)
SQUARES_COUNTED_HINT = "inner_corners counts the corners where 4 squares meet, not the squares"


@dataclass(frozen=True)
class Board:
    """Checkerboard settings from ``board.yaml``.

    Attributes:
        inner_corners: (nx, ny) inner corners along the board's width and height.
        square_size_m: side of one square (metres).
        board_size_m: (width, height) of the physical backing board the LiDAR sees (metres).
        pattern_offset_m: pattern centre minus board centre along (width, height), metres.
    """

    inner_corners: tuple[int, int]
    square_size_m: float
    board_size_m: tuple[float, float]
    pattern_offset_m: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        values = (*self.inner_corners, self.square_size_m, *self.board_size_m)
        if len(self.inner_corners) != 2 or len(self.board_size_m) != 2:
            raise ConfigError("board: inner_corners and board_size_m need two values each")
        if len(self.pattern_offset_m) != 2:
            raise ConfigError("board: pattern_offset_m needs two values (width, height)")
        if not np.isfinite(np.asarray((*values, *self.pattern_offset_m), dtype=float)).all():
            raise ConfigError(
                f"board: NaN/inf in inner_corners {self.inner_corners}, square_size_m "
                f"{self.square_size_m}, board_size_m {self.board_size_m} or pattern_offset_m "
                f"{self.pattern_offset_m}"
            )
        nx, ny = self.inner_corners
        if any(n != int(n) for n in (nx, ny)):
            raise ConfigError(
                f"board: inner_corners must be whole numbers, got {self.inner_corners}"
            )
        if nx < 2 or ny < 2:
            raise ConfigError(f"board: inner_corners must be >= 2 each, got {self.inner_corners}")
        if max(nx, ny) > MAX_INNER_CORNERS:
            raise ConfigError(
                f"board: inner_corners must be <= {MAX_INNER_CORNERS} each, got "
                f"{self.inner_corners}"
            )
        if self.square_size_m <= 0 or min(self.board_size_m) <= 0:
            raise ConfigError("board: square_size_m and board_size_m must be positive")
        _check_units(self)
        _check_pattern_fits(self)

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> Board:
        from lidarcam.io import read_yaml

        path = Path(path)
        data = read_yaml(path)
        if not isinstance(data, dict):
            raise DataError(
                f"{path}: expected a mapping with inner_corners, square_size_m, board_size_m "
                "(or an ACFR params.yaml with a chessboard section)"
            )
        try:
            return cls.from_dict(data)
        except (KeyError, TypeError, ValueError, ConfigError) as exc:
            raise ConfigError(f"{path}: {str(exc).removeprefix('board: ')}") from exc

    @classmethod
    def from_dict(cls, data: dict) -> Board:
        """A board from a ``board.yaml`` mapping, or from the ACFR cam_lidar_calibration
        ``params.yaml`` mapping (its ``chessboard`` section, see :func:`acfr_board_dict`);
        ConfigError naming the bad key."""
        from lidarcam.text_io import yaml_integer, yaml_numbers

        if "chessboard" in data and "inner_corners" not in data:
            data = acfr_board_dict(data)
        missing = [k for k in ("inner_corners", "square_size_m", "board_size_m") if k not in data]
        if missing:
            raise ConfigError(f"missing keys {missing}")
        try:
            corners = data["inner_corners"]
            if not isinstance(corners, list | tuple) or len(corners) != 2:
                raise ConfigError(f"inner_corners: expected [width, height], got {corners!r}")
            nx, ny = (
                yaml_integer(v, "board", "inner_corners", 2, MAX_INNER_CORNERS) for v in corners
            )
            bw, bh = yaml_numbers(data["board_size_m"], "board", "board_size_m", size=2)
            ox, oy = yaml_numbers(
                data.get("pattern_offset_m", (0.0, 0.0)), "board", "pattern_offset_m", size=2
            )
            square = yaml_numbers(data["square_size_m"], "board", "square_size_m", size=1)[0]
        except DataError as exc:
            raise ConfigError(str(exc).removeprefix("board: ")) from None
        return cls((nx, ny), float(square), (float(bw), float(bh)), (float(ox), float(oy)))

    def to_dict(self) -> dict:
        return {
            "inner_corners": list(self.inner_corners),
            "square_size_m": self.square_size_m,
            "board_size_m": list(self.board_size_m),
            "pattern_offset_m": list(self.pattern_offset_m),
        }

    def inner_corner_points(self) -> np.ndarray:
        """(nx*ny, 3) float64 inner corners in the board frame, OpenCV order (x fastest)."""
        nx, ny = self.inner_corners
        s = self.square_size_m
        i, j = np.meshgrid(np.arange(nx), np.arange(ny))
        return np.stack(
            [(i.ravel() - (nx - 1) / 2) * s, (j.ravel() - (ny - 1) / 2) * s, np.zeros(nx * ny)],
            axis=1,
        )

    @property
    def board_center(self) -> np.ndarray:
        """(3,) centre of the backing board in the board frame."""
        return np.array([-self.pattern_offset_m[0], -self.pattern_offset_m[1], 0.0])

    def outer_corner_points(self) -> np.ndarray:
        """(4, 3) corners of the backing board in the board frame: (-x,-y), (+x,-y), (+x,+y),
        (-x,+y) about its centre (counter-clockwise seen from +z)."""
        w, h = self.board_size_m
        c = self.board_center
        return c + np.array(
            [[-w / 2, -h / 2, 0], [w / 2, -h / 2, 0], [w / 2, h / 2, 0], [-w / 2, h / 2, 0]]
        )


ACFR_KEYS = (
    "pattern_size.width",
    "pattern_size.height",
    "square_length",
    "board_dimension.width",
    "board_dimension.height",
)


def acfr_board_dict(params: dict) -> dict:
    """``board.yaml`` values from the ``chessboard`` section of an ACFR cam_lidar_calibration
    ``params.yaml`` (sizes in millimetres).

    ``pattern_size`` {width, height} are inner corners already; ``square_length`` and
    ``board_dimension`` {width, height} are millimetres; ``translation_error`` {x, y} (mm,
    optional) is read as that tool's code uses it: the backing board's centre sits at
    ``-translation_error / 2`` from the pattern centre, so
    ``pattern_offset_m = translation_error / 2000``.

    Raises:
        ConfigError: a key missing or not a number, named ``chessboard.<key>``.
    """
    section = params.get("chessboard")
    if not isinstance(section, dict):
        raise ConfigError("chessboard: expected a mapping (ACFR params.yaml)")

    def value(dotted: str, default=None):
        node = section
        for part in dotted.split("."):
            if not isinstance(node, dict) or part not in node:
                if default is not None:
                    return default
                raise ConfigError(f"chessboard.{dotted}: missing (ACFR params.yaml)")
            node = node[part]
        if isinstance(node, bool) or not isinstance(node, int | float):
            raise ConfigError(f"chessboard.{dotted}: expected a number, got {node!r}")
        return node

    nx, ny, square, width, height = (value(k) for k in ACFR_KEYS)
    ex, ey = value("translation_error.x", 0.0), value("translation_error.y", 0.0)
    return {
        "inner_corners": [nx, ny],
        "square_size_m": square / 1000.0,
        "board_size_m": [width / 1000.0, height / 1000.0],
        "pattern_offset_m": [ex / 2000.0, ey / 2000.0],
    }


def _fmt_m(values) -> str:
    return " x ".join(f"{v:g}" for v in values)


def _unit_hint(values, plausible_m: tuple[float, float]) -> str:
    """'; millimetres? 610 x 850 mm = 0.61 x 0.85 m' for sizes that read as mm (or cm)."""
    hints = [
        f"{unit}? {_fmt_m(values)} {short} = {_fmt_m([v / div for v in values])} m"
        for unit, short, div in (("millimetres", "mm", 1000.0), ("centimetres", "cm", 100.0))
        if plausible_m[0] <= max(abs(v) for v in values) / div <= plausible_m[1]
    ]
    return ("; " + " or ".join(hints)) if hints else ""


def _check_units(board: Board) -> None:
    """Sizes written in millimetres (or centimetres) instead of metres: one line naming
    every such size."""
    s = board.square_size_m
    problems = []
    if s >= MAX_SQUARE_SIZE_M:
        problems.append(
            f"square_size_m {s:g} is not a size in metres (a checkerboard square is "
            f"< {MAX_SQUARE_SIZE_M:g} m){_unit_hint([s], (0.005, 0.5))}"
        )
    if max(board.board_size_m) > MAX_BOARD_SIZE_M:
        problems.append(
            f"board_size_m {_fmt_m(board.board_size_m)} beyond {MAX_BOARD_SIZE_M:g} m: "
            f"metres expected{_unit_hint(board.board_size_m, (0.15, 5.0))}"
        )
    if problems:
        raise ConfigError("board: " + "; and ".join(problems))


def _check_pattern_fits(board: Board) -> None:
    """The printed pattern ((nx + 1) x (ny + 1) squares), moved by ``pattern_offset_m``, lies
    on the backing board; when it does not, say the likely mistake: inner_corners counting
    the squares, given as (height, width), or the offset in millimetres."""
    nx, ny = board.inner_corners
    s = board.square_size_m
    bw, bh = board.board_size_m
    eps = 1e-6
    pattern_w, pattern_h = (nx + 1) * s, (ny + 1) * s
    if pattern_w > bw + eps or pattern_h > bh + eps:
        if (ny + 1) * s <= bw + eps and (nx + 1) * s <= bh + eps:
            hint = (
                f"inner_corners looks like (height, width): it is (width, height), width "
                f"along board_size_m[0]: [{ny}, {nx}] fits"
            )
        elif nx * s <= bw + eps and ny * s <= bh + eps:
            hint = (
                f"inner_corners looks like the number of squares ({nx} x {ny}): it counts "
                "the inner corners, where 4 squares meet, one fewer than the squares along "
                f"each side: [{nx - 1}, {ny - 1}]"
            )
        elif ny * s <= bw + eps and nx * s <= bh + eps:
            hint = (
                f"inner_corners looks like the number of squares as (height, width) "
                f"({nx} x {ny}): it counts the inner corners, where 4 squares meet, as "
                f"(width, height): [{ny - 1}, {nx - 1}]"
            )
        else:
            hint = "check inner_corners, square_size_m and board_size_m"
        raise ConfigError(
            f"board: inner_corners [{nx}, {ny}] with square_size_m {s:g} make a "
            f"{pattern_w:.3f} x {pattern_h:.3f} m pattern ({nx + 1} x {ny + 1} squares), which "
            f"does not fit on the board ({bw:.3f} x {bh:.3f} m); {hint}"
        )
    ox, oy = board.pattern_offset_m
    if abs(ox) + pattern_w / 2 > bw / 2 + eps or abs(oy) + pattern_h / 2 > bh / 2 + eps:
        margins = ((bw - pattern_w) / 2, (bh - pattern_h) / 2)
        hint = (
            _unit_hint(board.pattern_offset_m, (0.0, max(margins)))
            if max(abs(ox), abs(oy)) >= 1
            else ""
        )
        raise ConfigError(
            f"board: pattern_offset_m {list(board.pattern_offset_m)} moves the pattern "
            f"({pattern_w:.3f} x {pattern_h:.3f} m) off the board ({bw:.3f} x {bh:.3f} m): "
            f"it can be at most {margins[0]:.3f} m along the width and {margins[1]:.3f} m "
            f"along the height{hint}"
        )


def box_sdf(local: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Signed distance (metres, > 0 outside) of 2-D points (N, 2), given in a rectangle's own
    axes about its centre, to the rectangle of half sizes ``half`` (2,)."""
    a = np.abs(local) - half
    outside = np.hypot(np.maximum(a[:, 0], 0.0), np.maximum(a[:, 1], 0.0))
    return outside + np.minimum(a.max(axis=1), 0.0)


def box_sdf_gradient(local: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(N, 2) gradient of :func:`box_sdf` w.r.t. the points: outside, towards the nearest
    boundary point; inside, along the axis of the nearest side (x on a tie)."""
    a = np.abs(local) - half
    o = np.maximum(a, 0.0)
    out = np.hypot(o[:, 0], o[:, 1])
    outside = out > 0
    sign = np.sign(local)
    grad = np.where(outside[:, None], sign * o / np.where(outside, out, 1.0)[:, None], 0.0)
    along_x = ~outside & (a[:, 0] >= a[:, 1])
    along_y = ~outside & ~along_x
    grad[along_x, 0] = sign[along_x, 0]
    grad[along_y, 1] = sign[along_y, 1]
    return grad
