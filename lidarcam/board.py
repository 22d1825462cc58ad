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
        if max(self.board_size_m) > MAX_BOARD_SIZE_M:
            raise ConfigError(
                f"board: board_size_m {self.board_size_m} beyond {MAX_BOARD_SIZE_M:g} m: "
                "metres expected"
            )
        pattern_w, pattern_h = (nx + 1) * self.square_size_m, (ny + 1) * self.square_size_m
        if pattern_w > self.board_size_m[0] + 1e-6 or pattern_h > self.board_size_m[1] + 1e-6:
            raise ConfigError(
                f"board: the pattern ({pattern_w:.3f} x {pattern_h:.3f} m) does not fit on the "
                f"board ({self.board_size_m[0]:.3f} x {self.board_size_m[1]:.3f} m); are "
                "inner_corners given as (width, height)?"
            )
        ox, oy = self.pattern_offset_m
        if (
            abs(ox) + pattern_w / 2 > self.board_size_m[0] / 2 + 1e-6
            or abs(oy) + pattern_h / 2 > self.board_size_m[1] / 2 + 1e-6
        ):
            raise ConfigError(
                f"board: pattern_offset_m {self.pattern_offset_m} moves the pattern "
                f"({pattern_w:.3f} x {pattern_h:.3f} m) off the board "
                f"({self.board_size_m[0]:.3f} x {self.board_size_m[1]:.3f} m)"
            )

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> Board:
        from lidarcam.io import read_yaml

        path = Path(path)
        data = read_yaml(path)
        if not isinstance(data, dict):
            raise DataError(
                f"{path}: expected a mapping with inner_corners, square_size_m, board_size_m"
            )
        try:
            return cls.from_dict(data)
        except (KeyError, TypeError, ValueError, ConfigError) as exc:
            raise ConfigError(f"{path}: {exc}") from exc

    @classmethod
    def from_dict(cls, data: dict) -> Board:
        """A board from a ``board.yaml`` mapping; ConfigError naming the bad key."""
        from lidarcam.text_io import yaml_integer, yaml_numbers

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
