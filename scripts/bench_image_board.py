#!/usr/bin/env python3
"""Measure detect_image_board on the 40 ACFR fisheye captures vs the original tool's poses.csv.

    .venv/bin/python scripts/bench_image_board.py [board.yaml [camera.yaml]]

Without arguments: the ACFR board (5 x 7 inner corners of 95 mm on a 610 x 850 mm board,
pattern offset 2 mm) and ../shared/data/acfr_vlp16_checkerboard/camera_info.yaml.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from lidarcam.board import Board
from lidarcam.calibration.features import CaptureRejected
from lidarcam.calibration.image_board import ImageBoardSettings, detect_image_board
from lidarcam.camera import CameraModel
from lidarcam.io import read_image

D = str(Path(__file__).resolve().parents[2] / "shared/data/acfr_vlp16_checkerboard") + "/"
ACFR_BOARD = Board((5, 7), 0.095, (0.61, 0.85), (0.002, 0.0))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("board", nargs="?", default=None, help="board.yaml (default: ACFR)")
    parser.add_argument("camera", nargs="?", default=D + "camera_info.yaml", help="camera.yaml")
    args = parser.parse_args()
    cam = CameraModel.from_file(args.camera)
    board = Board.from_file(args.board) if args.board else ACFR_BOARD
    rows = np.loadtxt(D + "poses.csv", delimiter=",").reshape(-1, 19, 3)
    ref = {int(r[18, 0]): r for r in rows}
    settings = ImageBoardSettings()
    rms, times, dc, dn, dcorner, found = [], [], [], [], [], 0
    for n in range(1, 41):
        img = read_image(f"{D}images/pose{n}.png")
        t = time.perf_counter()
        try:
            ib = detect_image_board(img, cam, board, settings, f"pose{n}.png")
        except CaptureRejected as exc:
            times.append(time.perf_counter() - t)
            print(f"pose{n}: rejected: {exc.reason}")
            continue
        times.append(time.perf_counter() - t)
        found += 1
        rms.append(ib.reprojection_rms_px)
        line = (
            f"pose{n}: rms {ib.reprojection_rms_px:.3f} px sharp {ib.sharpness:.0f} "
            f"t {times[-1]:.2f}s"
        )
        if n in ref:
            r = ref[n]
            c_ref, n_ref, k_ref = r[0] / 1000, r[1] / np.linalg.norm(r[1]), r[2:6] / 1000
            dc.append(np.linalg.norm(ib.center_cam - c_ref))
            dn.append(np.degrees(np.arccos(np.clip(ib.normal_cam @ n_ref, -1, 1))))
            # corners: match as sets (the original's order differs)
            d = np.linalg.norm(ib.corners_cam[:, None] - k_ref[None], axis=2)
            dcorner.append(d.min(axis=1).mean())
            line += (
                f" | d_centre {dc[-1] * 1000:.1f} mm d_normal {dn[-1]:.2f} deg"
                f" d_corner {dcorner[-1] * 1000:.1f} mm"
            )
        print(line)
    print(
        f"found {found}/40; PnP RMS median {np.median(rms):.3f} max {np.max(rms):.3f} px; "
        f"time/image median {np.median(times):.2f} max {np.max(times):.2f} s"
    )
    print(
        f"vs poses.csv ({len(dc)} poses): centre median {np.median(dc) * 1000:.1f} mm "
        f"(max {np.max(dc) * 1000:.1f}), normal median {np.median(dn):.2f} deg "
        f"(max {np.max(dn):.2f}), corners mean-nearest median {np.median(dcorner) * 1000:.1f} mm"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
