"""Per-capture feature extraction: image sides in worker processes, the guided LiDAR
search, the reasons a capture fails, the summaries of the failures."""

from __future__ import annotations

import numpy as np
import pytest

from lidarcam.board import Board
from lidarcam.calibration.extraction import (
    CaptureOutcome,
    board_size_warning,
    detect_lidar_side,
    failure_summary,
    image_side,
    lidar_side,
    process_capture,
)
from lidarcam.calibration.features import CaptureRejected
from lidarcam.calibration.settings import CalibrationSettings
from lidarcam.camera import CameraModel
from lidarcam.clouds import PointCloud
from lidarcam.datasets.captures import pair_captures
from lidarcam.geometry import invert_transform


def test_image_side_in_worker_processes_same_as_in_one(sim_folder, monkeypatch):
    import concurrent.futures

    from lidarcam.board import Board
    from lidarcam.calibration.extraction import image_sides
    from lidarcam.camera import CameraModel

    pairs = pair_captures(sim_folder / "images", sim_folder / "clouds")[:3]
    camera = CameraModel.from_file(sim_folder / "camera.yaml")
    board = Board.from_file(sim_folder / "board.yaml")
    one = image_sides(pairs, camera, board, CalibrationSettings(jobs=1))
    two = image_sides(pairs, camera, board, CalibrationSettings(jobs=2))
    assert sorted(one) == sorted(two) == [p.id for p in pairs]
    for k in one:
        assert one[k][1] is None and np.allclose(one[k][0].corners_px, two[k][0].corners_px)

    def no_pool(*args, **kwargs):
        raise OSError("no semaphores here")

    monkeypatch.setattr(concurrent.futures, "ProcessPoolExecutor", no_pool)
    fallback = image_sides(pairs, camera, board, CalibrationSettings(jobs=2))
    assert all(fallback[k][1] is None for k in one)


@pytest.fixture(scope="module")
def first_capture(sim_folder):
    from lidarcam.datasets.sim.simulator import read_ground_truth

    pair = pair_captures(sim_folder / "images", sim_folder / "clouds")[0]
    camera = CameraModel.from_file(sim_folder / "camera.yaml")
    board = Board.from_file(sim_folder / "board.yaml")
    T_cam_lidar = read_ground_truth(sim_folder)["T_cam_lidar"]
    free = process_capture(pair, camera, board, CalibrationSettings())  # no guess
    return pair, camera, board, T_cam_lidar, free


def test_process_capture_and_the_guided_search(first_capture):
    pair, camera, board, T_cam_lidar, free = first_capture
    settings = CalibrationSettings()
    assert free.reason is None and free.features is not None
    guided = process_capture(pair, camera, board, settings, invert_transform(T_cam_lidar))
    assert guided.reason is None
    assert np.allclose(
        guided.features.lidar.center_lidar, free.features.lidar.center_lidar, atol=0.02
    )
    # a wrong guess: the guided search fails, the whole sweep finds the board again
    wrong = invert_transform(T_cam_lidar).copy()
    wrong[:3, 3] += [0.0, 5.0, 0.0]
    li = detect_lidar_side(free.cloud, board, free.image_board, settings, pair.id, wrong)
    assert np.allclose(li.center_lidar, free.features.lidar.center_lidar, atol=0.02)
    with pytest.raises(CaptureRejected, match="no board where the image and the extrinsic put"):
        detect_lidar_side(free.cloud, board, free.image_board, settings, pair.id, wrong, False)


def test_rejections_are_reasons_not_errors(first_capture):
    pair, camera, board, _, ok = first_capture
    settings = CalibrationSettings()
    blank = np.zeros((camera.height, camera.width, 3), np.uint8)
    found, reason = image_side(blank, camera, board, settings, "blank.png")
    assert found is None and reason.startswith("image: ") and "blank.png" not in reason[:7]
    small = np.zeros((10, 10, 3), np.uint8)  # a DataError of the image check
    found, reason = image_side(small, camera, board, settings, "small.png")
    assert found is None and reason.startswith("image: ") and "small.png" in reason
    empty = CaptureOutcome("c", None, None, cloud=PointCloud(np.zeros((0, 3))))
    empty.image_board = ok.image_board
    lidar_side(empty, board, settings)
    # CaptureRejected is a DataError: it must still read "LiDAR: <reason>", not "cloud: ..."
    assert empty.features is None and empty.reason.startswith("LiDAR: ")


def test_failure_summary_groups_reasons():
    outs = [
        CaptureOutcome(f"pose{i}", None, None, reason="LiDAR: no plane") for i in range(1, 9)
    ] + [
        CaptureOutcome("pose9", None, None, reason="image: blurry"),
        CaptureOutcome("x", None, None),
    ]
    assert failure_summary(outs) == (
        "pose1, pose2, pose3, pose4, pose5, pose6 and 2 more: LiDAR: no plane; pose9: image: blurry"
    )


def test_board_size_warning_needs_three_boards_beyond_tolerance():
    board = Board((5, 7), 0.095, (0.61, 0.85), (0.0, 0.0))

    class Lidar:
        def __init__(self, size):
            self.size_m = size

    class Features:
        def __init__(self, size):
            self.lidar = Lidar(size)

    def outs(size, n):
        return [CaptureOutcome("c", None, None, features=Features(size)) for _ in range(n)]

    assert board_size_warning(outs((0.70, 0.95), 2), board, 0.06) is None
    assert board_size_warning(outs((0.63, 0.87), 5), board, 0.06) is None
    text = board_size_warning(outs((0.70, 0.95), 3), board, 0.06)
    assert "board.yaml says 0.610 x 0.850 m but the LiDAR measures 0.700 x 0.950 m" in text


def test_an_unexpected_exception_of_one_capture_is_its_reason(first_capture, monkeypatch):
    """Any exception of one capture (not only a LidarcamError) is listed as that capture's
    reason; the others still run."""
    import lidarcam.calibration.image_board as image_board
    import lidarcam.calibration.lidar_board as lidar_board
    import lidarcam.clouds as clouds

    pair, camera, board, _, ok = first_capture
    settings = CalibrationSettings()
    real_image, real_lidar = image_board.detect_image_board, lidar_board.detect_lidar_board

    def image_fails(*args, source=None, **kwargs):
        if source == "bad.png":
            raise ZeroDivisionError("division by zero")
        return real_image(*args, **kwargs)

    def lidar_fails(cloud, *args, source=None, **kwargs):
        if source == "bad.pcd":
            raise np.linalg.LinAlgError("Singular matrix\nsecond line")
        return real_lidar(cloud, *args, **kwargs)

    def read_fails(path, **kwargs):
        raise IndexError("list index out of range")

    monkeypatch.setattr(image_board, "detect_image_board", image_fails)
    monkeypatch.setattr(lidar_board, "detect_lidar_board", lidar_fails)
    blank = np.zeros((camera.height, camera.width, 3), np.uint8)
    found, reason = image_side(blank, camera, board, settings, "bad.png")
    assert found is None and reason == "image: ZeroDivisionError: division by zero"
    out = CaptureOutcome("c", None, "bad.pcd", cloud=ok.cloud)
    out.image_board = ok.image_board
    lidar_side(out, board, settings)
    assert out.features is None and out.reason == "LiDAR: LinAlgError: Singular matrix"
    again = CaptureOutcome("d", None, "good.pcd", cloud=ok.cloud)
    again.image_board = ok.image_board
    lidar_side(again, board, settings)  # the next capture is not affected
    assert again.reason is None and again.features is not None
    monkeypatch.setattr(clouds, "read_cloud", read_fails)
    failed = process_capture(pair, camera, board, settings)
    assert failed.features is None
    assert failed.reason == f"cloud: {pair.cloud_path}: IndexError: list index out of range"
    assert "cloud" in failure_summary([failed])


def test_second_pass_falls_back_to_the_whole_sweep(sim_folder, monkeypatch):
    """A board the guided search misses is looked for on the whole sweep: kept when it is
    where the found boards put it (rigid distances), else the capture fails with both
    reasons; when the guided search finds almost none, the earlier boards are kept."""
    from dataclasses import replace

    import lidarcam.calibration.extraction as extraction
    from lidarcam.datasets.sim.simulator import read_ground_truth

    pairs = pair_captures(sim_folder / "images", sim_folder / "clouds")[:4]
    camera = CameraModel.from_file(sim_folder / "camera.yaml")
    board = Board.from_file(sim_folder / "board.yaml")
    T_cam_lidar = read_ground_truth(sim_folder)["T_cam_lidar"]
    settings = CalibrationSettings()
    outs = [process_capture(p, camera, board, settings) for p in pairs]
    assert all(o.features is not None for o in outs)
    feats = [o.features for o in outs]
    found = [f.lidar.center_lidar.copy() for f in feats]
    real_near = extraction.detect_lidar_near

    def near_misses_first(cloud, board, base, centre, T, margin, source, fallback=True):
        if source == str(pairs[0].cloud_path):
            raise CaptureRejected("no board where the image and the extrinsic put it (test)")
        return real_near(cloud, board, base, centre, T, margin, source, fallback)

    monkeypatch.setattr(extraction, "detect_lidar_near", near_misses_first)
    assert extraction.second_pass(outs, T_cam_lidar, board, settings) == 0
    assert np.allclose(outs[0].features.lidar.center_lidar, found[0])
    assert outs[0].note.startswith("whole-sweep board (the guided search: no board where")
    assert all(o.note is None for o in outs[1:])
    # its image says the board is 1.5 m to the side: the whole sweep's board does not fit
    moved = outs[0].image_board
    outs[0].image_board = replace(moved, center_cam=moved.center_cam + [1.5, 0.0, 0.0])
    assert extraction.second_pass(outs, T_cam_lidar, board, settings) == 1
    assert outs[0].features is None
    assert outs[0].reason.startswith("LiDAR: the board is ")
    assert "m off where the other captures put it (the guided search: no board" in outs[0].reason
    # every guided search fails (the solution 3 m off): not trusted, the earlier boards
    # kept, less one the others contradict (capture 1 given capture 2's LiDAR board)
    outs[0].image_board = moved
    outs[0].features, outs[0].reason = feats[0], None
    outs[1].features = replace(feats[1], lidar=feats[2].lidar)
    far = T_cam_lidar.copy()
    far[:3, 3] += [3.0, 0.0, 0.0]
    assert extraction.second_pass(outs, far, board, settings) == 1
    assert outs[1].features is None and "off where the other captures put it" in outs[1].reason
    for o, c in zip([outs[0]] + outs[2:], [found[0]] + found[2:]):
        assert np.allclose(o.features.lidar.center_lidar, c, atol=0.02)
        assert o.note == "earlier board kept (the guided search found 0 of 4)"
    assert extraction.rigid_mismatch_m(feats[0], feats[1:]) < 0.05
    assert extraction.rigid_mismatch_m(feats[0], []) is None
