"""KITTI readers: calibration, labels, frames, raw folders, and their bad-input branches."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from conftest import shared_path

from lidarcam.datasets.kitti import (
    KittiCalib,
    KittiObject,
    KittiRawCalib,
    KittiRawFrames,
    parse_label_line,
    read_labels,
)
from lidarcam.errors import DataError
from lidarcam.projection import project_points


def test_sample_frames_and_chain(sample_kitti):
    ds = KittiObject(sample_kitti.parent)  # the parent of training/ works too
    assert ds.frames() == ["000114", "000134"]
    calib = ds.calib("000134")
    assert set(calib.P) == {0, 1, 2, 3}
    assert abs(calib.stereo_baseline_m - 0.54) < 0.01
    pts = ds.velodyne("000134")
    image = ds.image("000134")
    cam, _ = calib.camera(2, image.shape[1], image.shape[0])
    proj = project_points(pts, calib.T_cam_velo(2), cam)
    # The KITTI chain P2 . R0_rect . Tr_velo_to_cam, written out.
    R0 = np.eye(4)
    R0[:3, :3] = calib.R0_rect
    h = np.hstack([pts[:, :3], np.ones((len(pts), 1))]) @ (calib.P[2] @ R0 @ calib.T_cam0_velo).T
    # float32 sweeps are projected in float32: within a thousandth of a pixel.
    np.testing.assert_allclose(proj.uv, h[proj.index, :2] / h[proj.index, 2:3], atol=1e-3)
    assert len(proj) > 0.95 * len(pts)  # the bundled sweeps are cropped to the camera view


def test_labels_keep_every_field_and_dontcare(sample_kitti):
    labels = read_labels(sample_kitti / "label_2" / "000114.txt")
    assert [lab.type for lab in labels].count("DontCare") == 2
    car = labels[0]
    assert car.type == "Car" and car.occluded == 0
    assert car.box_xyxy == (589.01, 187.21, 668.42, 253.27)
    assert car.dimensions_hwl == (1.36, 1.69, 3.38)
    np.testing.assert_allclose(car.center_m, [0.35, 1.73 - 0.68, 17.14])
    # Nearest point of the box: its rear face, 17.14 - 3.38 / 2 ahead (rotation_y = -pi/2).
    assert abs(car.nearest_surface_distance_m() - np.hypot(17.14 - 1.69, 0.35 - 0.0)) < 0.05
    assert parse_label_line("Car 0 0 0 1 2 3 4 1 1 1 0 0 5 0 0.9").score == 0.9


def test_label_wrong_field_count(tmp_path):
    (tmp_path / "l.txt").write_text("Car 0 0 0 1 2 3 4 1 1 1 0 0 5\n")
    with pytest.raises(DataError, match=r"l\.txt:1: 14 fields, expected 15"):
        read_labels(tmp_path / "l.txt")
    (tmp_path / "m.txt").write_text("Car 0 0 zero 1 2 3 4 1 1 1 0 0 5 0\n")
    with pytest.raises(DataError, match=r"m\.txt:1: non-numeric field"):
        read_labels(tmp_path / "m.txt")


def test_calib_missing_key(tmp_path, sample_kitti):
    text = (sample_kitti / "calib" / "000134.txt").read_text()
    kept = [line for line in text.splitlines() if not line.startswith("Tr_velo_to_cam")]
    (tmp_path / "c.txt").write_text("\n".join(kept))
    with pytest.raises(DataError, match=r"c\.txt: missing key 'Tr_velo_to_cam'"):
        KittiCalib.from_file(tmp_path / "c.txt")
    (tmp_path / "d.txt").write_text(text.replace("P2: ", "P2: 1 "))
    with pytest.raises(DataError, match=r"d\.txt:3: P2 has 13 numbers, expected 12"):
        KittiCalib.from_file(tmp_path / "d.txt")


def test_not_a_kitti_folder(tmp_path):
    with pytest.raises(DataError, match="not a KITTI object folder"):
        KittiObject(tmp_path)


def test_raw_day_calibration_and_sequence():
    day = shared_path("data", "kitti_raw", "2011_09_26")
    calib = KittiRawCalib.from_dir(day)
    cam, _ = calib.camera(2)
    assert (cam.width, cam.height) == (1242, 375)
    frames = KittiRawFrames(day / "sequence_sfnd")
    ids = frames.frames()
    assert len(ids) == 10
    pts = frames.velodyne(ids[0])
    proj = project_points(pts, calib.T_cam_velo(2), cam)
    assert 10000 < len(proj) < len(pts)


def test_raw_missing_folder(tmp_path):
    shutil.copytree(shared_path("data", "kitti_raw", "2011_09_26"), tmp_path / "day")
    with pytest.raises(DataError, match=r"image_02/data: folder not found"):
        KittiRawFrames(tmp_path / "day")
    (tmp_path / "day" / "calib_velo_to_cam.txt").write_text("R: 1 0 0 0 1 0 0 0 1\n")
    with pytest.raises(DataError, match=r"calib_velo_to_cam\.txt: missing key 'T'"):
        KittiRawCalib.from_dir(tmp_path / "day")


def test_full_raw_drive_through_pykitti(tmp_path):
    from lidarcam.datasets.kitti import load_raw_drive

    day = shared_path("data", "kitti_raw", "2011_09_26")
    drive = tmp_path / "2011_09_26" / "2011_09_26_drive_0001_sync"
    drive.mkdir(parents=True)
    for name in ("calib_cam_to_cam.txt", "calib_velo_to_cam.txt", "calib_imu_to_velo.txt"):
        shutil.copy(day / name, drive.parent / name)
    for kind in ("image_02", "velodyne_points"):
        shutil.copytree(day / "sequence_sfnd" / kind, drive / kind)
    (drive / "oxts").mkdir()
    stamps = (day / "drive_0001_timestamps" / "oxts_timestamps.txt").read_text().splitlines()
    (drive / "oxts" / "timestamps.txt").write_text("\n".join(stamps[:10]) + "\n")
    data = load_raw_drive(tmp_path, "2011_09_26", "0001")
    assert len(data.velo_files) == 10
    ours = KittiRawCalib.from_dir(day)
    # pykitti keeps only the x part of P_rect_02's translation; ours is K^-1 P[:, 3] (exact),
    # a few millimetres apart.
    np.testing.assert_allclose(data.calib.T_cam2_velo, ours.T_cam_velo(2), atol=5e-3)
    with pytest.raises(DataError, match="drive_0002_sync: KITTI raw drive folder not found"):
        load_raw_drive(tmp_path, "2011_09_26", "0002")


# ------------------------------------------------------------- issue 14: bad KITTI input

LINE = "Car 0.00 0 -1.59 589.01 187.21 668.42 253.27 1.36 1.69 3.38 0.35 1.73 17.14 -1.57"


def _replace(field: int, value: str) -> str:
    parts = LINE.split()
    parts[field] = value
    return " ".join(parts) + "\n"


@pytest.mark.parametrize(
    "field, value, message",
    [
        (2, "nan", r"l\.txt:1: occluded is nan, expected a finite number"),
        (2, "inf", r"l\.txt:1: occluded is inf"),
        (2, "2.5", r"l\.txt:1: occluded 2\.5, expected 0, 1, 2, 3"),
        (12, "nan", r"l\.txt:1: location y is nan"),
        (9, "inf", r"l\.txt:1: width is inf"),
        (14, "-inf", r"l\.txt:1: rotation_y is -inf"),
        (8, "-1.5", r"l\.txt:1: dimensions \[-1\.5, 1\.69, 3\.38\] .* negative"),
        (1, "1.5", r"l\.txt:1: truncated 1\.5, expected 0\.\.1"),
        (6, "1e30", r"l\.txt:1: box \[589\.01, 187\.21, 1e\+30, 253\.27\] beyond"),
        (6, "500", r"l\.txt:1: box .* is not x1 <= x2"),
        (14, "7", r"l\.txt:1: rotation_y 7 rad"),
    ],
)
def test_bad_label_values_are_named(tmp_path, field, value, message):
    (tmp_path / "l.txt").write_text(_replace(field, value))
    with pytest.raises(DataError, match=message):
        read_labels(tmp_path / "l.txt")


def test_label_files_decoding_dontcare_and_size(tmp_path):
    dontcare = "DontCare -1 -1 -10 503.89 169.71 590.61 190.13 -1 -1 -1 -1000 -1000 -1000 -10"
    (tmp_path / "ok.txt").write_text(f"{LINE}\r\n{dontcare}\r\n")
    assert [lab.type for lab in read_labels(tmp_path / "ok.txt")] == ["Car", "DontCare"]
    (tmp_path / "bin.txt").write_bytes(LINE.encode() + b"\n\xc3(\n")
    with pytest.raises(
        DataError, match=r"bin\.txt: not UTF-8 text: byte 0xc3 at offset 82 \(line 2"
    ):
        read_labels(tmp_path / "bin.txt")
    (tmp_path / "many.txt").write_text((LINE + "\n") * 10_000)
    assert len(read_labels(tmp_path / "many.txt")) == 10_000  # ~0.2 s
    (tmp_path / "huge.txt").write_text("\n" * 500_001)
    with pytest.raises(DataError, match=r"huge\.txt: 500001 lines, more than the limit"):
        read_labels(tmp_path / "huge.txt")


def test_singular_or_unrectified_p2_is_named(tmp_path, sample_kitti):
    text = (sample_kitti / "calib" / "000134.txt").read_text()
    lines = text.splitlines()
    p2 = next(k for k, line in enumerate(lines) if line.startswith("P2:"))
    lines[p2] = "P2: " + " ".join(["0"] * 12)
    (tmp_path / "s.txt").write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"s\.txt:3: P2 is not a rectified projection matrix"):
        KittiCalib.from_file(tmp_path / "s.txt")
    lines[p2] = "P2: 700 0 600 0 0 700 180 0 0 0 0 0"  # K[2][2] = 0: singular
    (tmp_path / "s.txt").write_text("\n".join(lines) + "\n")
    with pytest.raises(DataError, match=r"s\.txt:3: P2 is not a rectified"):
        KittiCalib.from_file(tmp_path / "s.txt")
    (tmp_path / "r.txt").write_text(text.replace("R0_rect: 9.999", "R0_rect: 2.999"))
    with pytest.raises(DataError, match=r"r\.txt:5: R0_rect: not a rotation"):
        KittiCalib.from_file(tmp_path / "r.txt")
    (tmp_path / "n.txt").write_text(text.replace("P3: 7.070493000000e+02", "P3: nan"))
    with pytest.raises(DataError, match=r"n\.txt:4: P3: 'nan' is not a finite number"):
        KittiCalib.from_file(tmp_path / "n.txt")
    (tmp_path / "d.txt").write_text(text + text.splitlines()[0] + "\n")
    with pytest.raises(DataError, match=r"d\.txt:9: key 'P0' repeats line 1"):
        KittiCalib.from_file(tmp_path / "d.txt")
