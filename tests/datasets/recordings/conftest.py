"""Small recordings written with rosbags' writers, shared by the recordings tests."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import shared_path

from lidarcam.camera import CameraModel
from lidarcam.clouds import PointCloud
from lidarcam.datasets.recordings import RecordingWriter
from lidarcam.datasets.recordings.from_captures import HoldSettings, scaled_camera
from lidarcam.geometry import make_transform, rotation_from_rpy
from lidarcam.io import read_image, write_image, write_yaml

T0 = 1_700_000_000_000_000_000
CAMERA = CameraModel.pinhole(np.array([[300.0, 0, 160], [0, 300.0, 120], [0, 0, 1]]), 320, 240)
ACFR_POSES = (2, 3, 4, 5)  # poses whose boards the still search finds at half size
BOARD = {
    "inner_corners": [5, 7],
    "square_size_m": 0.095,
    "board_size_m": [0.61, 0.85],
    "pattern_offset_m": [0.002, 0.0],
}
ACFR_HOLD = HoldSettings(hold_s=0.8, move_s=0.3, seed=3)
# a starting extrinsic for the ACFR bags' /tf_static (camera <- lidar): the 40-capture ACFR
# calibration (scripts/calibrate_acfr.py, rounded) moved by ~2.4 cm and ~1 deg
_R = np.array([[0.0722, -0.9971, 0.0233], [-0.1374, -0.0331, -0.9900], [0.9879, 0.0683, -0.1394]])
_U, _, _VT = np.linalg.svd(_R)
ACFR_TF_START = make_transform(rotation_from_rpy(0.01, -0.01, 0.01), [0.02, 0.01, -0.01]) @ (
    make_transform(_U @ _VT, [0.014, -0.142, -0.104])
)


def sweep(rng, n=200, **extra) -> PointCloud:
    fields = {
        "intensity": rng.random(n).astype(np.float32),
        "ring": (np.arange(n) % 16).astype(np.uint16),
    }
    fields.update(extra)
    return PointCloud(rng.normal(0, 5, (n, 3)), fields)


def write_small(path: Path, storage: str = "", n_images=6, n_sweeps=4, jitter=True) -> Path:
    """Images at 15 Hz and sweeps at 10 Hz with Velodyne-style per-point times."""
    rng = np.random.default_rng(0)
    with RecordingWriter(path, storage=storage) as w:
        events = [("image", i, T0 + int(i * 1e9 / 15)) for i in range(n_images)]
        events += [("cloud", j, T0 + 5_000_000 + int(j * 1e8)) for j in range(n_sweeps)]
        for kind, i, stamp in sorted(events, key=lambda e: e[2]):
            if jitter:
                stamp += int(rng.integers(-1_000_000, 1_000_000))
            log = stamp + 7_000_000
            if kind == "image":
                img = np.full((240, 320, 3), 40 * i % 255, np.uint8)
                w.camera_info("/cam/info", stamp, CAMERA, log_ns=log)
                w.image("/cam/image", stamp, img, log_ns=log)
            else:
                t = np.linspace(0, 0.099, 200).astype(np.float32)
                w.cloud("/lidar", stamp, sweep(rng, time=t), log_ns=log)
    return path


@pytest.fixture(scope="session")
def make_small_bag():
    """The writer of the small recordings: ``make_small_bag(path, storage, ...)``."""
    return write_small


@pytest.fixture(scope="session")
def small_bags(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("bags")
    return {
        "ros1": write_small(root / "small.bag"),
        "mcap": write_small(root / "small_mcap", "mcap"),
        "sqlite3": write_small(root / "small_db3", "sqlite3"),
    }


@pytest.fixture(scope="session")
def acfr_half(tmp_path_factory) -> Path:
    """Four ACFR captures at half size as a capture folder (images/, clouds/, camera.yaml,
    board.yaml) plus their board points (targets/)."""
    data = shared_path("data", "acfr_vlp16_checkerboard")
    root = tmp_path_factory.mktemp("acfr_half")
    for sub in ("images", "clouds", "targets"):
        (root / sub).mkdir()
    camera = scaled_camera(CameraModel.from_file(data / "camera_info.yaml"), 0.5)
    write_yaml(root / "camera.yaml", camera.to_dict())
    write_yaml(root / "board.yaml", BOARD)
    for i in ACFR_POSES:
        img = read_image(data / "images" / f"pose{i}.png")
        small = cv2.resize(img, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
        write_image(root / "images" / f"pose{i}.png", small)
        (root / "clouds" / f"pose{i}.pcd").write_bytes(
            (data / "pcd" / f"pose{i}_full.pcd").read_bytes()
        )
        (root / "targets" / f"pose{i}.pcd").write_bytes(
            (data / "pcd" / f"pose{i}_target.pcd").read_bytes()
        )
    return root


def acfr_recording(
    folder: Path, out: Path, storage: str = "", hold: HoldSettings = ACFR_HOLD, **kw
) -> dict:
    """The ACFR poses as a hold recording (``hold``; ``kw``: write_hold_recording's)."""
    from lidarcam.datasets.recordings.from_captures import write_hold_recording

    names = [f"pose{i}" for i in ACFR_POSES]
    return write_hold_recording(
        out,
        [folder / "images" / f"{n}.png" for n in names],
        [folder / "clouds" / f"{n}.pcd" for n in names],
        CameraModel.from_file(folder / "camera.yaml"),
        [folder / "targets" / f"{n}.pcd" for n in names],
        hold,
        storage=storage,
        **kw,
    )


@pytest.fixture(scope="session")
def make_acfr_recording():
    return acfr_recording


@pytest.fixture(scope="session")
def acfr_bags(acfr_half, tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("acfr_bags")
    bags = {"ros1": root / "acfr.bag", "mcap": root / "acfr_mcap"}
    acfr_recording(acfr_half, bags["ros1"], "ros1")  # ROS 1: no tf2_msgs type, no /tf_static
    acfr_recording(acfr_half, bags["mcap"], "mcap", tf_static={("camera", "lidar"): ACFR_TF_START})
    return bags


@pytest.fixture(scope="session")
def acfr_tf_start() -> np.ndarray:
    """The ``T_cam_lidar`` of the ACFR mcap bag's /tf_static."""
    return ACFR_TF_START
