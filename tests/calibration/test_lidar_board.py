"""LiDAR-side board detection (detect_lidar_board): synthetic 16-beam sweeps (recovery,
rejections, hints, input validation), the simulator and real ACFR VLP-16 sweeps. The
helpers have their own test files (rectangle, ring edges, segmentation, candidates,
settings; the plane fitter in tests/lidarcam/test_plane.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import shared_path

from lidarcam.board import Board
from lidarcam.calibration.features import CaptureRejected
from lidarcam.calibration.lidar_board import LidarBoardSettings, detect_lidar_board
from lidarcam.clouds import PointCloud
from lidarcam.errors import DataError

BOARD = Board((5, 7), 0.095, (0.61, 0.85))
VLP16_ELEVATIONS_DEG = np.arange(-15.0, 16.0, 2.0)
GROUND_Z = -1.2


# ---------------------------------------------------------------- a tiny ray caster


@dataclasses.dataclass
class Rect:
    """A rectangle in the LiDAR frame: centre, unit in-plane axes u, v, half sizes."""

    centre: np.ndarray
    u: np.ndarray
    v: np.ndarray
    half_u: float
    half_v: float

    @property
    def normal(self) -> np.ndarray:
        return np.cross(self.u, self.v)

    def corners(self) -> np.ndarray:
        s = [(-1, -1), (1, -1), (1, 1), (-1, 1)]
        return np.array(
            [self.centre + a * self.half_u * self.u + b * self.half_v * self.v for a, b in s]
        )


def board_rect(
    centre, yaw_deg: float = 0.0, roll_deg: float = 0.0, size=BOARD.board_size_m
) -> Rect:
    """A board facing the sensor, turned by yaw about the vertical and roll in its plane."""
    centre = np.asarray(centre, dtype=np.float64)
    towards = -centre / np.linalg.norm(centre)
    yaw = np.radians(yaw_deg)
    rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    normal = rz @ np.array([towards[0], towards[1], 0.0])
    normal /= np.linalg.norm(normal)
    up = np.array([0.0, 0.0, 1.0])
    horiz = np.cross(up, normal)
    roll = np.radians(roll_deg)
    u = np.cos(roll) * horiz + np.sin(roll) * up
    v = -np.sin(roll) * horiz + np.cos(roll) * up
    return Rect(centre, u, v, size[0] / 2, size[1] / 2)


def room(ahead_m: float = 7.0) -> list[Rect]:
    """Walls ahead, 5 m to the left and right, and a 0.4 m box (two faces) on the ground."""
    x, y, z = np.eye(3)
    box = np.array([2.0, -3.0, GROUND_Z + 0.2])
    return [
        Rect(np.array([ahead_m, 0.0, 0.3]), y, z, 8.0, 1.5),
        Rect(np.array([0.0, 5.0, 0.3]), x, z, 8.0, 1.5),
        Rect(np.array([0.0, -5.0, 0.3]), x, z, 8.0, 1.5),
        Rect(box - 0.2 * x, y, z, 0.2, 0.2),
        Rect(box + 0.2 * y, x, z, 0.2, 0.2),
    ]


def sweep(
    objects: list[Rect],
    rng: np.random.Generator,
    noise_m: float = 0.01,
    azimuth_step_deg: float = 0.2,
    with_ring: bool = True,
) -> tuple[PointCloud, np.ndarray]:
    """Ray-cast a 16-beam sweep; returns the cloud and the object id per point (-1 ground)."""
    az = np.radians(np.arange(0.0, 360.0, azimuth_step_deg) + rng.uniform(0, azimuth_step_deg))
    el = np.radians(VLP16_ELEVATIONS_DEG)
    ee, aa = np.meshgrid(el, az, indexing="ij")
    ring = np.repeat(np.arange(len(el)), len(az))
    dirs = np.stack([np.cos(ee) * np.cos(aa), np.cos(ee) * np.sin(aa), np.sin(ee)], -1).reshape(
        -1, 3
    )
    t_best = np.full(len(dirs), np.inf)
    hit = np.full(len(dirs), -2)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ground = np.where(dirs[:, 2] < 0, GROUND_Z / dirs[:, 2], np.inf)
    better = t_ground < t_best
    t_best[better], hit[better] = t_ground[better], -1
    for k, obj in enumerate(objects):
        n = obj.normal
        denom = dirs @ n
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (obj.centre @ n) / denom
        p = dirs * t[:, None] - obj.centre
        inside = (np.abs(p @ obj.u) <= obj.half_u) & (np.abs(p @ obj.v) <= obj.half_v)
        better = inside & (t > 0.3) & (t < t_best)
        t_best[better], hit[better] = t[better], k
    keep = np.isfinite(t_best) & (t_best < 30.0)
    r = t_best[keep] + rng.normal(0.0, noise_m, keep.sum())
    xyz = dirs[keep] * r[:, None]
    fields = {"intensity": np.full(len(xyz), 50.0, np.float32)}
    if with_ring:
        fields["ring"] = ring[keep].astype(np.uint16)
    return PointCloud(xyz, fields, "synthetic"), hit[keep]


def normal_error_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(b), -1, 1))))


def corner_error_m(found: np.ndarray, true: np.ndarray) -> float:
    """Largest corner distance, best over the 4 cyclic shifts of the (same-handed) order."""
    return min(np.linalg.norm(np.roll(found, k, axis=0) - true, axis=1).max() for k in range(4))


# ---------------------------------------------------------------- recovery


@pytest.mark.parametrize(
    "centre, yaw_deg, roll_deg",
    [
        ((2.5, 0.3, -0.1), 0.0, 0.0),  # upright, facing the sensor
        ((3.0, -0.8, 0.0), 20.0, 45.0),  # the usual 45 degree diamond, turned
        ((4.5, 1.5, 0.2), -30.0, 30.0),  # far, few rings
        ((-2.5, 1.0, 0.0), 10.0, 90.0),  # behind the sensor, on its side
    ],
)
def test_recovers_board_pose_in_a_16_beam_sweep(centre, yaw_deg, roll_deg):
    rng = np.random.default_rng(7)
    true = board_rect(centre, yaw_deg, roll_deg)
    cloud, hit = sweep([true, *room()], rng)
    found = detect_lidar_board(cloud, BOARD)
    assert np.linalg.norm(found.center_lidar - true.centre) <= 0.02
    n_true = true.normal if true.normal @ true.centre < 0 else -true.normal
    assert normal_error_deg(found.normal_lidar, n_true) <= 1.0
    assert found.normal_lidar @ found.center_lidar < 0  # points to the LiDAR
    assert (
        corner_error_m(found.corners_lidar, true.corners()) <= 0.04
        or corner_error_m(found.corners_lidar, true.corners()[::-1]) <= 0.04
    )
    w, h = found.size_m
    assert 0.61 - 0.08 - 0.6 < w < 0.61 + 0.08 and 0.85 - 0.08 - 0.6 < h < 0.85 + 0.08
    board_idx = np.flatnonzero(hit == 0)
    assert np.isin(found.indices, board_idx).mean() >= 0.99  # what we took is board
    assert np.isin(board_idx, found.indices).mean() >= 0.95  # and we took most of it
    np.testing.assert_allclose(found.points, cloud.xyz[found.indices])
    assert found.n_rings >= 3 and found.fit_rms_m < 0.02
    # corners counter-clockwise seen from the sensor (normal towards the viewer)
    c = found.corners_lidar
    assert np.cross(c[1] - c[0], c[2] - c[1]) @ found.normal_lidar > 0
    assert np.abs((c - found.center_lidar) @ found.normal_lidar).max() < 1e-9
    assert len(found.edge_points) == 2 * found.n_rings


def test_upright_board_size_and_edges_are_measured():
    rng = np.random.default_rng(3)
    true = board_rect((2.0, 0.0, 0.0))
    cloud, _ = sweep([true, *room()], rng, noise_m=0.005)
    found = detect_lidar_board(cloud, BOARD)
    w, h = found.size_m
    assert w == pytest.approx(0.61, abs=0.015)  # along the rings: end points, compensated
    assert 0.85 - 2 * 0.07 <= h <= 0.85  # across the rings: the outermost rings' distance
    # edge points lie on the left/right edges (|u| = w/2) within a azimuth step
    u = (found.edge_points - true.centre) @ true.u
    assert np.abs(np.abs(u) - 0.305).max() < 0.01


def test_works_without_a_ring_field():
    rng = np.random.default_rng(11)
    true = board_rect((3.0, 1.0, 0.0), 15.0, 45.0)
    cloud, _ = sweep([true, *room()], rng, with_ring=False)
    assert "ring" not in cloud.fields
    found = detect_lidar_board(cloud, BOARD)
    assert np.linalg.norm(found.center_lidar - true.centre) <= 0.02
    assert found.n_rings >= 8


def test_edge_compensation_moves_end_points_outward():
    rng = np.random.default_rng(5)
    true = board_rect((2.5, 0.0, 0.0))
    cloud, _ = sweep([true, *room()], rng, noise_m=0.0, azimuth_step_deg=0.8)
    step = 2.5 * np.radians(0.8)  # 3.5 cm between samples along a ring

    def width_along_true_axis(compensation: float) -> float:
        found = detect_lidar_board(cloud, BOARD, LidarBoardSettings(edge_compensation=compensation))
        u = (found.edge_points - true.centre) @ true.u
        return float(u.max() - u.min())

    raw, half = width_along_true_axis(0.0), width_along_true_axis(0.5)
    # raw end points lie inside the true edges; half a step outward per end restores the width
    assert 0.61 - 2 * step < raw < 0.61 - 0.5 * step
    assert half == pytest.approx(raw + step, abs=0.01 * step)
    assert abs(half - 0.61) < abs(raw - 0.61)


def test_board_on_a_stand_and_a_board_sized_box_on_the_ground():
    rng = np.random.default_rng(21)
    true = board_rect((3.0, 0.5, -0.1), 10.0, 45.0)
    behind = -true.normal if true.normal @ true.centre < 0 else true.normal
    top = true.centre + 0.07 * behind
    post_half = (top[2] - GROUND_Z) / 2
    side = np.cross([0.0, 0.0, 1.0], behind)
    post = Rect(np.r_[top[:2], GROUND_Z + post_half], side, np.array([0, 0, 1.0]), 0.025, post_half)
    # a box face of the board's size (rotated a quarter turn), standing on the ground
    box = Rect(
        np.array([2.5, -2.0, GROUND_Z + 0.3]), np.array([0.6, 0.8, 0]), np.eye(3)[2], 0.42, 0.3
    )
    cloud, hit = sweep([true, post, box, *room()], rng)
    assert (hit == 1).sum() > 5  # the post is seen below the board
    found = detect_lidar_board(cloud, BOARD)
    assert np.linalg.norm(found.center_lidar - true.centre) <= 0.02
    assert np.isin(found.indices, np.flatnonzero(hit == 0)).mean() >= 0.98


def test_ground_removal_takes_the_floor_and_leaves_the_board():
    from lidarcam.calibration.lidar_board import _ground_mask

    rng = np.random.default_rng(17)
    true = board_rect((3.0, 0.5, -0.3), 0.0, 45.0)
    cloud, hit = sweep([true, *room()], rng)
    up = np.array([0.0, 0.0, 1.0])
    mask, (normal, d) = _ground_mask(cloud.xyz, LidarBoardSettings(), up, rng)
    np.testing.assert_allclose(normal, up, atol=5e-3)
    assert d == pytest.approx(GROUND_Z, abs=0.01)  # n . p = d, the ground below the sensor
    assert mask[hit == -1].mean() > 0.99 and not mask[hit == 0].any()
    high = LidarBoardSettings(ground_min_depth_m=2.0)  # the ground must lie 2 m down: none
    mask, plane = _ground_mask(cloud.xyz, high, up, rng)
    assert plane is None and not mask.any()


# ---------------------------------------------------------------- rejections


def test_rejects_a_scene_without_a_board():
    cloud, _ = sweep(room(), np.random.default_rng(1))
    with pytest.raises(CaptureRejected, match="no plane of the board's size") as info:
        detect_lidar_board(cloud, BOARD)
    assert info.value.reason.startswith("no plane of the board's size")


def test_rejects_a_panel_of_the_wrong_size():
    panel = board_rect((2.5, 0.5, 0.0), size=(1.2, 1.0))
    cloud, _ = sweep([panel, *room()], np.random.default_rng(2))
    with pytest.raises(CaptureRejected, match="no plane of the board's size"):
        detect_lidar_board(cloud, BOARD)


def test_rejects_a_board_crossed_by_too_few_rings():
    # 10 m away, upright, between the +1 and +3 deg rings only: 2 rings cross it
    true = board_rect((10.0, 0.0, 0.35))
    cloud, hit = sweep([true, *room(ahead_m=14.0)], np.random.default_rng(3), noise_m=0.005)
    assert len(np.unique(cloud.fields["ring"][hit == 0])) == 2
    with pytest.raises(CaptureRejected, match=r"too few rings on the board \(2 < 3\)"):
        detect_lidar_board(cloud, BOARD, LidarBoardSettings(max_range_m=20.0))


def test_rejects_a_board_with_too_few_points():
    true = board_rect((3.0, 0.0, 0.0), 0.0, 45.0)
    cloud, hit = sweep([true, *room()], np.random.default_rng(4))
    n_board = int((hit == 0).sum())
    with pytest.raises(CaptureRejected, match="too few points on the board"):
        detect_lidar_board(cloud, BOARD, LidarBoardSettings(min_points=n_board + 100))


# ---------------------------------------------------------------- hints and region


def two_boards_cloud():
    left, right = board_rect((2.0, 2.5, 0.0), 0, 45), board_rect((2.0, -2.5, 0.0), 0, 30)
    cloud, _ = sweep([left, right, *room()], np.random.default_rng(9))
    return cloud, left, right


def test_board_hint_picks_the_nearest_candidate():
    cloud, left, right = two_boards_cloud()
    for target in (left, right):
        found = detect_lidar_board(cloud, BOARD, board_hint_lidar=target.centre + 0.2)
        assert np.linalg.norm(found.center_lidar - target.centre) < 0.02
    found = detect_lidar_board(cloud, BOARD, board_hint_lidar=[right.centre, -right.normal])
    assert np.linalg.norm(found.center_lidar - right.centre) < 0.02


def test_extrinsic_hint_keeps_boards_in_front_of_the_camera():
    cloud, left, right = two_boards_cloud()
    z_cam = right.centre / np.linalg.norm(right.centre)  # optical axis towards `right`
    y_cam = np.array([0.0, 0.0, -1.0])
    x_cam = np.cross(y_cam, z_cam)
    T_lidar_cam = np.eye(4)
    T_lidar_cam[:3, :3] = np.stack([x_cam, y_cam, z_cam], axis=1)
    T_lidar_cam[:3, 3] = [0.1, 0.0, -0.1]
    found = detect_lidar_board(cloud, BOARD, T_lidar_cam_hint=T_lidar_cam)
    assert np.linalg.norm(found.center_lidar - right.centre) < 0.02


def test_region_box_limits_the_search():
    cloud, left, right = two_boards_cloud()
    box = (tuple(left.centre - 0.8), tuple(left.centre + 0.8))
    found = detect_lidar_board(cloud, BOARD, LidarBoardSettings(region_lidar=box))
    assert np.linalg.norm(found.center_lidar - left.centre) < 0.02
    empty = ((-1.0, -1.0, -1.0), (-0.5, -0.5, -0.5))
    with pytest.raises(CaptureRejected, match="no plane of the board's size"):
        detect_lidar_board(cloud, BOARD, LidarBoardSettings(region_lidar=empty))


def test_tight_region_without_ground_keeps_the_lowest_ring():
    # The pipeline's guided pass: a box around the board that holds no ground. The board's
    # level lowest ring must not be taken for the ground and removed.
    true = board_rect((4.0, 0.0, -0.55), 0.0, 0.0)
    cloud, hit = sweep([true, *room()], np.random.default_rng(13), noise_m=0.005)
    box = (tuple(true.centre - 0.6), tuple(true.centre + 0.6))
    full = detect_lidar_board(cloud, BOARD)
    guided = detect_lidar_board(cloud, BOARD, LidarBoardSettings(region_lidar=box))
    assert guided.n_rings == full.n_rings == len(np.unique(cloud.fields["ring"][hit == 0]))
    assert np.linalg.norm(guided.center_lidar - true.centre) <= 0.04


# ---------------------------------------------------------------- validation


def test_invalid_inputs_raise():
    good = board_rect((2.5, 0.0, 0.0))
    cloud, _ = sweep([good], np.random.default_rng(0))
    with pytest.raises(DataError, match=r"expected an \(N, 3\) array"):
        detect_lidar_board(PointCloud(np.zeros((10, 2))), BOARD)
    nan = cloud.xyz.copy()
    nan[0] = np.nan
    with pytest.raises(DataError, match="NaN"):
        detect_lidar_board(PointCloud(nan), BOARD)
    bad_ring = PointCloud(cloud.xyz, {"ring": np.zeros(3)})
    with pytest.raises(DataError, match="ring field has shape"):
        detect_lidar_board(bad_ring, BOARD)
    with pytest.raises(DataError, match="board_hint_lidar"):
        detect_lidar_board(cloud, BOARD, board_hint_lidar=np.zeros(4))
    with pytest.raises(DataError, match="T_lidar_cam_hint"):
        detect_lidar_board(cloud, BOARD, T_lidar_cam_hint=np.zeros((4, 4)))


# ---------------------------------------------------------------- simulator and real data


def test_simulated_vlp16_captures():
    from lidarcam.datasets.sim.simulator import SimSettings, Simulation

    sim = Simulation.prepare(SimSettings(lidar="vlp16", n_poses=4, seed=3, render_images=False))
    for i in range(4):
        cap = sim.capture(i)
        found = detect_lidar_board(cap.cloud, sim.board)
        R, t = cap.T_lidar_board[:3, :3], cap.T_lidar_board[:3, 3]
        centre = R @ sim.board.board_center + t
        assert np.linalg.norm(found.center_lidar - centre) <= 0.03, cap.name
        assert normal_error_deg(found.normal_lidar, -R[:, 2]) <= 1.5, cap.name
        assert np.isin(found.indices, cap.board_indices).mean() > 0.98


def test_real_vlp16_sweep_matches_the_original_tool():
    from lidarcam.clouds import read_cloud

    data = shared_path("data", "acfr_vlp16_checkerboard")
    poses = np.loadtxt(data / "poses.csv", delimiter=",").reshape(-1, 19, 3)
    for n in (20, 40):
        cloud = read_cloud(data / "pcd" / f"pose{n}_full.pcd")
        target = read_cloud(data / "pcd" / f"pose{n}_target.pcd").xyz
        found = detect_lidar_board(cloud, BOARD, source=f"pose{n}")
        centre_ref, normal_ref = poses[n - 1, 6] / 1000.0, poses[n - 1, 7]
        assert np.linalg.norm(found.center_lidar - centre_ref) < 0.02
        assert normal_error_deg(found.normal_lidar, normal_ref) < 3.0
        ours = {tuple(p) for p in np.round(found.points, 4)}
        theirs = {tuple(p) for p in np.round(target, 4)}
        assert len(ours & theirs) / len(theirs) > 0.95
        assert len(ours & theirs) / len(ours) > 0.95
