"""The next-pose planner: the plan's board frame, feasibility of every proposal, a plan that
fixes a degenerate direction, the JSON, the scan pattern read off clouds, the CLI."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from lidarcam.calibration.plan import candidate_poses, feasible, plan_next_poses
from lidarcam.calibration.plan_features import (
    ScanPattern,
    canonical_from_plan,
    detection_weight,
    plan_from_canonical,
    pose_hint,
    ring_counts,
    ring_hits,
    scan_pattern,
    synthesize_capture,
)
from lidarcam.calibration.plan_figures import write_plan
from lidarcam.calibration.predicted import estimate_noise
from lidarcam.calibration.settings import PlanSettings
from lidarcam.clouds import PointCloud
from lidarcam.datasets.sim import default_camera
from lidarcam.datasets.sim.settings import ACFR_BOARD
from lidarcam.errors import CalibrationError, ConfigError, DataError
from lidarcam.geometry import invert_transform, make_transform, transform_points

BOARD = ACFR_BOARD  # pattern 2 mm off the board centre: the two frames differ
CAMERA = default_camera("pinhole")
R_AXES = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
T_CAM_LIDAR = make_transform(R_AXES, [0.1, -0.14, -0.05])
SCAN = ScanPattern(np.radians(np.arange(-15.0, 16.0, 2.0)), np.radians(0.2))
LIMITS = PlanSettings(
    n_poses=2, range_m=(2.0, 5.0), max_tilt_deg=35.0, min_rings=5, max_candidates=40
)


def facing(x: float, y: float, z: float) -> np.ndarray:
    """A plan-frame board squarely facing the camera (identity rotation) at (x, y, z)."""
    return make_transform(np.eye(3), [x, y, z])


@pytest.fixture(scope="module")
def parallel_plan():
    """Three parallel boards (all facing the camera), then a plan of 2 more."""
    caps = [
        synthesize_capture(
            f"c{k}", canonical_from_plan(T, BOARD), T_CAM_LIDAR, CAMERA, BOARD, SCAN, 0.1, 0.01
        )
        for k, T in enumerate([facing(-0.6, 0.0, 3.0), facing(0.5, -0.1, 2.5), facing(0.0, 0.2, 4)])
    ]
    # exact features have no residuals: give the noise of real captures (the solver's sigmas)
    noise = replace(
        estimate_noise(caps, T_CAM_LIDAR, CAMERA, BOARD),
        sigmas={"image": 0.1, "plane": 0.02, "edge": 0.03, "corner": 0.05},
    )
    return caps, plan_next_poses(caps, T_CAM_LIDAR, CAMERA, BOARD, SCAN, LIMITS, noise=noise)


def test_identity_board_is_the_plan_frame():
    T_plan = facing(0.0, 0.0, 3.0)
    cap = synthesize_capture(
        "c", canonical_from_plan(T_plan, BOARD), T_CAM_LIDAR, CAMERA, BOARD, SCAN
    )
    np.testing.assert_allclose(cap.image.center_cam, [0, 0, 3], atol=1e-12)  # board centre
    np.testing.assert_allclose(cap.image.normal_cam, [0, 0, -1], atol=1e-12)  # towards camera
    corners = cap.image.corners_cam
    np.testing.assert_allclose(np.ptp(corners, axis=0), [*BOARD.board_size_m, 0], atol=1e-12)
    # the canonical frame's origin is the pattern centre: pattern_offset_m (+2 mm along the
    # width) from the board centre
    T_canon = canonical_from_plan(T_plan, BOARD)
    np.testing.assert_allclose(T_canon[:3, 3], [0.002, 0, 3], atol=1e-12)
    np.testing.assert_allclose(plan_from_canonical(T_canon, BOARD), T_plan, atol=1e-12)
    assert pose_hint(T_plan) == "3.0 m, straight ahead, facing the camera"


def test_hint_words_follow_the_pose():
    yaw = np.radians(40)  # right edge nearer the camera: the normal (away) turns to +x
    R = np.array([[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]])
    T = make_transform(R, 2.5 * np.array([-np.sin(np.radians(15)), 0, np.cos(np.radians(15))]))
    hint = pose_hint(T)
    assert hint.startswith("2.5 m, 15° left of centre")
    assert "right edge towards the camera" in hint
    corners = transform_points(T, BOARD.outer_corner_points() - BOARD.board_center)
    right = corners[np.argmax(corners[:, 0])]
    left = corners[np.argmin(corners[:, 0])]
    assert np.linalg.norm(right) < np.linalg.norm(left)


def test_every_proposal_is_feasible(parallel_plan):
    _, plan = parallel_plan
    cands = candidate_poses(T_CAM_LIDAR, CAMERA, BOARD, SCAN, LIMITS)
    assert cands and len(plan.poses) == 2
    T_lidar_cam = invert_transform(T_CAM_LIDAR)
    for T in cands[::10] + [p.T_cam_board for p in plan.poses]:
        dist = np.linalg.norm(T[:3, 3])
        assert 2.0 - 1e-9 <= dist <= 5.0 + 1e-9
        view = np.degrees(np.arccos(np.clip(T[:3, 2] @ T[:3, 3] / dist, -1, 1)))
        assert view <= 35.0 + 1e-6
        corners = transform_points(canonical_from_plan(T, BOARD), BOARD.outer_corner_points())
        uv, ok = CAMERA.project(corners)
        assert ok.all() and uv.min() >= 20 and (uv.max(axis=0) <= [1280 - 21, 960 - 21]).all()
        _, _, ring = ring_hits(SCAN, BOARD, T_lidar_cam @ canonical_from_plan(T, BOARD))
        assert (ring_counts(ring, 16) >= 3).sum() >= 5
    too_far = facing(0.0, 0.0, 5.5)
    assert feasible(too_far, T_CAM_LIDAR, CAMERA, BOARD, SCAN, LIMITS) == (
        False,
        "distance 5.50 m outside (2.0, 5.0)",
    )


def test_parallel_boards_get_a_tilted_proposal(parallel_plan):
    caps, plan = parallel_plan
    # parallel boards leave the rotation about their normal weak: the worst axis
    assert np.argmax(plan.predicted_std_now["rotation_deg"]) == 2
    normal = plan.poses[0].T_cam_board[:3, 2]
    assert np.degrees(np.arccos(normal @ [0, 0, 1])) > 25  # not parallel to the others

    def worst(std):
        return max(max(std["translation_m"]) / 0.01, max(std["rotation_deg"]) / 0.2)

    assert worst(plan.poses[0].predicted_std_after) < worst(plan.predicted_std_now)
    assert worst(plan.poses[1].predicted_std_after) <= worst(plan.poses[0].predicted_std_after)
    a, b = (p.T_cam_board for p in plan.poses)  # two different things to do
    angle = np.degrees(np.arccos(np.clip(a[:3, 2] @ b[:3, 2], -1, 1)))
    assert angle >= 10 or np.linalg.norm(a[:3, 3] - b[:3, 3]) >= 0.3


def test_the_plan_ranks_with_the_common_terms_at_their_floors(parallel_plan):
    """A large common-term estimate (from few captures: mostly noise) changes the reported
    std, not the choice, unless rank_common_estimate asks for it."""
    caps, _ = parallel_plan
    noise = replace(
        estimate_noise(caps, T_CAM_LIDAR, CAMERA, BOARD),
        sigmas={"image": 0.1, "plane": 0.02, "edge": 0.03, "corner": 0.05},
    )
    big = replace(noise, common=np.diag([0.2, 0.03, 0.1]) ** 2)  # range offset 20 cm ...
    args = (caps, T_CAM_LIDAR, CAMERA, BOARD, SCAN)
    plain = plan_next_poses(*args, LIMITS, noise=replace(noise, common=None))
    floors = plan_next_poses(*args, LIMITS, noise=big)
    chased = plan_next_poses(*args, replace(LIMITS, rank_common_estimate=True), noise=big)
    for a, b in zip(plain.poses, floors.poses):
        assert np.allclose(a.T_cam_board, b.T_cam_board)
    assert max(floors.predicted_std_now["translation_m"]) > max(
        plain.predicted_std_now["translation_m"]
    )
    assert not all(
        np.allclose(a.T_cam_board, b.T_cam_board) for a, b in zip(floors.poses, chased.poses)
    )


def test_next_poses_json_schema(parallel_plan, tmp_path):
    caps, plan = parallel_plan
    (path,) = write_plan(tmp_path, plan, caps, T_CAM_LIDAR, CAMERA, BOARD, None, figure=False)
    doc = json.loads(path.read_text())
    assert set(doc) == {"predicted_std_now", "enough", "poses"}
    assert isinstance(doc["enough"], bool)
    for std in [doc["predicted_std_now"]] + [p["predicted_std_after"] for p in doc["poses"]]:
        assert set(std) == {"translation_m", "rotation_deg"}
        assert len(std["translation_m"]) == 3 and len(std["rotation_deg"]) == 3
    for p in doc["poses"]:
        assert set(p) == {"T_cam_board", "predicted_std_after", "hint"}
        T = np.array(p["T_cam_board"])
        assert T.shape == (4, 4)
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)
        assert p["hint"].endswith(("camera", "clockwise")) and " m, " in p["hint"]


def test_scan_pattern_from_ring_field_and_histogram():
    rng = np.random.default_rng(0)
    elev = np.radians(np.arange(-15.0, 16.0, 2.0))
    az = np.radians(np.arange(-180, 180, 0.2))
    E, A = np.meshgrid(elev, az, indexing="ij")
    r = rng.uniform(3, 10, E.shape)
    xyz = np.stack([r * np.cos(E) * np.cos(A), r * np.cos(E) * np.sin(A), r * np.sin(E)], -1)
    ring = np.repeat(np.arange(16), az.size)
    with_ring = scan_pattern([PointCloud(xyz.reshape(-1, 3), {"ring": ring})])
    without = scan_pattern([PointCloud(xyz.reshape(-1, 3))])
    for s in (with_ring, without):
        np.testing.assert_allclose(s.elevations_rad, elev, atol=np.radians(0.05))
        assert s.azimuth_step_rad == pytest.approx(np.radians(0.2), rel=1e-3)
    assert without.source == "elevation histogram"
    with pytest.raises(DataError, match="rings cannot be inferred"):
        scan_pattern([PointCloud(np.zeros((5, 3)))])


def test_the_ground_of_a_cluttered_room():
    """A lab: the floor 1.2 m below the sensor holds under a third of the low returns (walls,
    cupboards and people in most directions hold the rest): it is the ground the plan keeps
    boards above; a bench top with the floor under it is not taken for the ground."""
    rng = np.random.default_rng(1)
    elev = np.radians(np.arange(-15.0, 16.0, 2.0))
    az = np.radians(np.arange(-180, 180, 0.4))
    E, A = np.meshgrid(elev, az, indexing="ij")
    dirs = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
    to_floor = np.where(dirs[:, 2] < 0, -1.2 / np.minimum(dirs[:, 2], -1e-9), np.inf)
    # vertical surfaces 2-5 m away in 80 % of the 10-degree sectors, open floor in the rest
    sector = (np.degrees(A.reshape(-1)) // 10).astype(int) + 18
    wall_r = np.where(rng.uniform(size=36) < 0.8, rng.uniform(2.0, 5.0, 36), np.inf)[sector]
    wall_r = wall_r / np.maximum(np.cos(E.reshape(-1)), 1e-9)  # along the ray
    r = np.minimum(np.minimum(to_floor, wall_r), 30.0)
    xyz = dirs * r[:, None] + rng.normal(0, 0.01, dirs.shape)
    on_floor = to_floor < wall_r
    low = dirs[:, 2] < np.sin(np.radians(-3.0))
    assert 0.1 < on_floor[low].mean() < 0.3  # the old rule wanted 30 %
    scan = scan_pattern([PointCloud(xyz)])
    assert scan.ground_lidar is not None
    n, d = scan.ground_lidar
    assert n[2] > 0.999 and d == pytest.approx(-1.2, abs=0.03)
    # a bench top 0.6 m below the sensor, better supported than the floor under it
    bench = np.column_stack(
        [rng.uniform(2, 4, 3000), rng.uniform(-2, 2, 3000), np.full(3000, -0.6)]
    )
    floor = np.column_stack([rng.uniform(4, 6, 500), rng.uniform(-2, 2, 500), np.full(500, -1.2)])
    scan = scan_pattern([PointCloud(np.vstack([xyz[~on_floor], bench, floor]))])
    assert scan.ground_lidar is None or scan.ground_lidar[1] == pytest.approx(-1.2, abs=0.03)


def test_detection_weight_discounts_boards_few_rings_cross():
    """A near board crossed by many rings keeps its information; the same board farther
    away, crossed by fewer rings, is discounted, the more the farther."""

    s = PlanSettings()

    def weight(z, power=s.weight_power):
        cap = synthesize_capture(
            "c", canonical_from_plan(facing(0, 0, z), BOARD), T_CAM_LIDAR, CAMERA, BOARD, SCAN
        )
        return cap.lidar.n_rings, detection_weight(
            cap, s.reliable_rings, s.reliable_ring_points, power
        )

    (r_near, w_near), (r_mid, w_mid), (r_far, w_far) = weight(1.5), weight(4.0), weight(8.0)
    assert r_near >= s.reliable_rings and w_near == 1.0
    assert r_far < r_mid < r_near and w_far < w_mid < 1.0
    assert w_far == pytest.approx((r_far / s.reliable_rings) ** s.weight_power)
    assert weight(8.0, power=0.0)[1] == 1.0


def test_validation():
    with pytest.raises(ConfigError, match="range_m must be"):
        PlanSettings(range_m=(3.0, 2.0))
    with pytest.raises(ConfigError, match="max_tilt_deg must be"):
        PlanSettings(max_tilt_deg=90.0)
    with pytest.raises(ConfigError, match="n_poses must be"):
        PlanSettings(n_poses=0)
    with pytest.raises(ConfigError, match="reliable_rings/_ring_points must be"):
        PlanSettings(reliable_rings=0)
    cap = synthesize_capture(
        "c", canonical_from_plan(facing(0, 0, 3), BOARD), T_CAM_LIDAR, CAMERA, BOARD, SCAN
    )
    with pytest.raises(CalibrationError, match="needs >= 3 calibrated captures"):
        plan_next_poses([cap, cap], T_CAM_LIDAR, CAMERA, BOARD, SCAN)
    with pytest.raises(CalibrationError, match="no feasible board pose"):
        plan_next_poses(
            [cap] * 3, T_CAM_LIDAR, CAMERA, BOARD, SCAN, PlanSettings(max_tilt_deg=0, min_rings=40)
        )


def test_cli_plan_and_calibrate_plan(sim_folder, tmp_path, capsys):
    from lidarcam.cli import main

    images, clouds = str(sim_folder / "images" / "pose[1-3].png"), str(sim_folder / "clouds")
    common = ["--images", images, "--clouds", clouds, "--camera", str(sim_folder / "camera.yaml")]
    common += ["--board", str(sim_folder / "board.yaml"), "--candidates", "20", "--jobs", "1"]
    out = tmp_path / "plan"
    assert main(["plan", *common, "--n", "1", "--range-m", "2", "4", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "predicted 1-sigma now" in text and "next pose 1: " in text
    doc = json.loads((out / "next_poses.json").read_text())
    assert len(doc["poses"]) == 1
    assert 2.0 <= np.linalg.norm(np.array(doc["poses"][0]["T_cam_board"])[:3, 3]) <= 4.0
    assert (out / "next_poses.png").stat().st_size > 10_000
    assert main(["plan", *common, "--range-m", "4", "2", "--out", str(tmp_path / "bad")]) == 2
    assert "range_m must be" in capsys.readouterr().err
    calib = tmp_path / "calib"
    args = ["calibrate", *common, "--plan", "2", "--no-overlays", "--no-loo", "--no-figures"]
    args += ["--out", str(calib)]
    assert main(args) == 0
    assert "next pose 2: " in capsys.readouterr().out
    assert len(json.loads((calib / "next_poses.json").read_text())["poses"]) == 2
    assert (calib / "extrinsics.yaml").is_file() and not (calib / "next_poses.png").exists()
