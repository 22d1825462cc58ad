"""Stamped folders (KITTI raw with its real timestamps, stamps in names), pairing in time,
still periods."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import shared_path

from lidarcam.datasets.recordings import (
    PairingSettings,
    StillSettings,
    Topics,
    extract_frames,
    find_streams,
    grid_change_fraction,
    kitti_stamp_offsets,
    open_recording,
    pair_by_stamp,
    parse_kitti_stamp,
    range_grid,
    read_kitti_timestamps,
    residual_histogram,
    stamp_from_name,
    still_runs,
)
from lidarcam.errors import ConfigError, DataError

KITTI = ("data", "kitti_raw")


def test_parse_kitti_stamp():
    assert parse_kitti_stamp("2011-09-26 13:02:25.961661696") == 1317042145961661696
    assert parse_kitti_stamp("1970-01-01 00:00:01") == 10**9
    with pytest.raises(DataError, match="x.txt:3: not a KITTI stamp"):
        parse_kitti_stamp("26/09/2011", "x.txt:3")


def test_stamp_from_name():
    assert stamp_from_name("1317046545.123456789.png") == 1317046545123456789
    assert stamp_from_name("cloud_1699999999123456789.pcd") == 1699999999123456789
    assert stamp_from_name("scan_1699999999.5.pcd") == 1699999999500000000
    assert stamp_from_name("pose12.png") is None


def test_real_kitti_stamp_offsets():
    """The real drive-0001 stamps: the camera fires when the laser faces forward."""
    for day, lo, hi in (("2011_09_26", 9.0, 12.0), ("2011_09_28", -2.0, 0.0)):
        r = kitti_stamp_offsets(shared_path(*KITTI, day, "drive_0001_timestamps"))
        fwd = r["camera_minus_lidar_forward"]
        assert lo < fwd["median_ms"] < hi and fwd["std_ms"] < 1.0
        assert 100 < r["sweep_duration"]["median_ms"] < 106
        # start / end bracket the camera stamp by about half a sweep each
        assert r["camera_minus_lidar_start"]["median_ms"] > 45
        assert r["camera_minus_lidar_end"]["median_ms"] < -35


@pytest.fixture(scope="module")
def kitti_drive(tmp_path_factory):
    """The shared KITTI raw sequence laid out as a drive with the real timestamp files."""
    seq = shared_path(*KITTI, "2011_09_26", "sequence_sfnd")
    stamps = shared_path(*KITTI, "2011_09_26", "drive_0001_timestamps")
    root = tmp_path_factory.mktemp("kitti_drive")
    for name in ("image_02", "velodyne_points"):
        files = sorted((seq / name / "data").iterdir())
        (root / name / "data").mkdir(parents=True)
        for f in files:
            (root / name / "data" / f.name).symlink_to(f)
        for which in ("", "_start", "_end"):
            src = stamps / f"{name}_timestamps{which}.txt"
            if src.is_file():
                lines = src.read_text().splitlines()[: len(files)]
                (root / name / f"timestamps{which}.txt").write_text("\n".join(lines) + "\n")
    return root


def test_kitti_drive_folder_as_recording(kitti_drive, tmp_path):
    streams = find_streams(kitti_drive)
    assert {n: (s.kind, len(s.files)) for n, s in streams.items()} == {
        "image_02": ("image", 10),
        "velodyne_points": ("cloud", 10),
    }
    assert streams["velodyne_points"].start_ns is not None
    rep = extract_frames(kitti_drive, Topics("image_02", "velodyne_points"), tmp_path / "f")
    assert sum(f["written"] for f in rep["frames"]) == 10
    resid = [f["residual_s"] for f in rep["frames"]]
    assert np.median(resid) == pytest.approx(0.0105, abs=0.001)  # the real camera - forward
    assert (tmp_path / "f" / "clouds" / "frame_000009.pcd").is_file()
    assert (tmp_path / "f" / "pairing.png").is_file()
    with open_recording(kitti_drive) as rec:
        from lidarcam.datasets.recordings import decode_sweep

        item = next(iter(rec.messages(["velodyne_points"])))
        sweep = decode_sweep(rec, item)
    t = sweep.cloud.fields["time_s"]  # from the azimuth and the start / end stamps
    assert -0.06 < t.min() < -0.045 and 0.045 < t.max() < 0.06


def test_folder_without_stamps_and_missing_stream(tmp_path, kitti_drive):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "pose1.png").write_bytes(b"")
    with pytest.raises(DataError, match="no stamped streams"):
        find_streams(tmp_path)
    with (
        open_recording(kitti_drive) as rec,
        pytest.raises(
            DataError, match=r"no stream image_03; the folder has: image_02 \(image, 10\)"
        ),
    ):
        rec.require(["image_03"])


def test_malformed_timestamps_file(tmp_path):
    p = tmp_path / "timestamps.txt"
    p.write_text("2011-09-26 13:02:25.9\nnot a stamp\n")
    with pytest.raises(DataError, match=r"timestamps.txt:2: not a KITTI stamp"):
        read_kitti_timestamps(p)


def test_pairing_tolerance_latency_and_uniqueness():
    ms = 1_000_000
    img = np.arange(0, 1000, 1000 / 15) * ms  # 15 Hz
    swp = (np.arange(0, 1000, 100) + 13) * ms  # 10 Hz
    p = pair_by_stamp(img.astype(np.int64), swp.astype(np.int64))
    assert p.tolerance_s == pytest.approx(0.05)
    assert len(p.pairs) == 10  # each sweep used once
    assert len({j for _, j, _ in p.pairs}) == 10
    assert np.abs(p.residuals_s).max() <= 0.05
    assert all("nearer another image" in r or "no LiDAR sweep" in r for r in p.unpaired.values())
    # a 13 ms LiDAR latency moves every sweep onto an image stamp (i * 200 ms)
    q = pair_by_stamp(
        img.astype(np.int64), swp.astype(np.int64), PairingSettings(lidar_latency_s=0.013)
    )
    assert min(abs(r) for _, _, r in q.pairs) < 1e-9
    strict = pair_by_stamp(
        img.astype(np.int64), swp.astype(np.int64), PairingSettings(tolerance_s=0.005)
    )
    assert any("no LiDAR sweep within 5.0 ms" in r for r in strict.unpaired.values())


def test_pairing_bad_input(tmp_path):
    with pytest.raises(DataError, match="0 image and 3 sweep stamps"):
        pair_by_stamp([], [1, 2, 3])
    with pytest.raises(ConfigError, match="tolerance_s must be >= 0"):
        PairingSettings(tolerance_s=-1)
    p = pair_by_stamp([0, 100_000_000], [10_000_000, 90_000_000])
    assert residual_histogram(p, tmp_path / "h.png").is_file()


def test_still_runs():
    stamps = (np.arange(30) * 1e9 / 15).astype(np.int64)
    base = np.random.default_rng(1).uniform(0, 500, (35, 2))
    corners = []
    for i in range(30):
        if i < 12:
            corners.append(base + 0.1 * (i % 2))  # still (0.1 px noise)
        elif i < 16:
            corners.append(base + 5.0 * (i - 11))  # moving
        elif i < 18:
            corners.append(None)  # board lost
        else:
            corners.append(base + 50)  # still again
    runs, reasons, motion = still_runs(stamps, corners, StillSettings())
    assert [(r.first, r.last) for r in runs] == [(0, 11), (18, 29)]
    assert reasons[12] == "moving" and reasons[16] == "board not found"
    assert motion[13] == pytest.approx(5 * np.sqrt(2))
    with pytest.raises(ConfigError, match="max_corner_motion_px must be > 0"):
        StillSettings(max_corner_motion_px=0)


def test_range_grid_change(rng):
    xyz = rng.normal(0, 10, (5000, 3))
    ring = rng.integers(0, 16, 5000)
    a = range_grid(xyz, ring, 360)
    assert grid_change_fraction(a, range_grid(xyz, ring, 360), 0.05) == 0.0
    moved = xyz.copy()
    moved[:500] *= 1.2  # a tenth of the points move away
    frac = grid_change_fraction(a, range_grid(moved, ring, 360), 0.05)
    assert 0.05 < frac < 0.15
