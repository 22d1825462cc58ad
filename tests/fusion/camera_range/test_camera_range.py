"""Camera-only range: synthetic stereo pairs with known disparity, boxes on a known ground."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from lidarcam.datasets.kitti import KittiCalib, KittiLabel
from lidarcam.errors import ConfigError, DataError
from lidarcam.fusion.camera_range import (
    DEFAULT_CLASS_SIZES,
    CameraRangeEstimate,
    MonoSettings,
    StereoSettings,
    camera_ranges,
    class_size,
    foreground_cluster,
    horizon_row_px,
    mono_ranges,
    stereo_depth_m,
    stereo_disparity,
    stereo_ranges,
)

# velo (x fwd, y left, z up) -> camera (x right, y down, z fwd), no offset: a level rig
R_CAM_VELO = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def make_calib(f, cx, cy, baseline_m=0.5, t2_x=0.06, pitch_deg=0.0) -> KittiCalib:
    """A rectified KITTI-like calibration: cam2 at +t2_x of cam0_rect, cam3 a baseline left."""
    K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])

    def P(tx):
        return np.hstack([K, (K @ np.array([tx, 0.0, 0.0]))[:, None]])

    a = np.radians(pitch_deg)  # camera pitched down by a: the road normal tilts towards +z
    R_pitch = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    T = np.eye(4)
    T[:3, :3] = R_pitch @ R_CAM_VELO
    return KittiCalib(
        {0: P(0.0), 1: P(-baseline_m), 2: P(t2_x), 3: P(t2_x - baseline_m)},
        np.eye(3),
        T,
        np.eye(4),
        "synthetic",
    )


# ---------------------------------------------------------------- stereo


W, H, F = 320, 160, 400.0
D_BG, D_FG = 10, 25  # px: fB = 400 * 0.5 = 200 -> 20 m and 8 m
FG_BOX = (140, 50, 220, 120)  # x1 y1 x2 y2 in the left image


def texture(rng, height, width):
    noise = rng.random((height, width)).astype(np.float32)
    noise = cv2.GaussianBlur(noise, (0, 0), 1.2)
    noise = (noise - noise.min()) / (noise.max() - noise.min())
    return cv2.cvtColor((noise * 255).astype(np.uint8), cv2.COLOR_GRAY2BGR)


@pytest.fixture(scope="module")
def stereo_scene():
    """Background plane at disparity 10 px, a fronto-parallel patch at 25 px."""
    rng = np.random.default_rng(7)
    bg = texture(rng, H, W + D_BG)
    fg = texture(rng, H, W)
    left = bg[:, :W].copy()
    right = bg[:, D_BG : D_BG + W].copy()  # right(u - d) = left(u)
    x1, y1, x2, y2 = FG_BOX
    left[y1:y2, x1:x2] = fg[y1:y2, x1:x2]
    right[y1:y2, x1 - D_FG : x2 - D_FG] = fg[y1:y2, x1:x2]
    calib = make_calib(F, W / 2, H / 2)
    settings = StereoSettings(num_disparities=48, block_size=5)
    disparity = stereo_disparity(left, right, settings)
    return left, right, calib, settings, disparity


def test_disparity_recovers_known_planes(stereo_scene):
    _, _, _, settings, disp = stereo_scene
    x1, y1, x2, y2 = FG_BOX
    fg = disp[y1 + 5 : y2 - 5, x1 + 5 : x2 - 5]
    bg = disp[10:40, 80:130]
    assert np.isfinite(fg).mean() > 0.9 and np.isfinite(bg).mean() > 0.9
    assert abs(np.nanmedian(fg) - D_FG) < 0.25
    assert abs(np.nanmedian(bg) - D_BG) < 0.25
    # no match possible left of min_disparity + num_disparities
    assert np.isnan(disp[:, : settings.num_disparities - 1]).mean() > 0.9
    assert disp.dtype == np.float32 and disp.shape == (H, W)


def test_stereo_depth_is_f_b_over_d(stereo_scene):
    _, _, calib, _, disp = stereo_scene
    depth = stereo_depth_m(disp, calib)
    x1, y1, x2, y2 = FG_BOX
    assert np.nanmedian(depth[y1 + 5 : y2 - 5, x1 + 5 : x2 - 5]) == pytest.approx(8.0, rel=0.01)


def test_stereo_box_rejects_background_and_finds_near_surface(stereo_scene):
    _, _, calib, settings, disp = stereo_scene
    # a box larger than the patch: its core holds background (20 m) around the object (8 m)
    box = np.array([[120, 35, 240, 135]], float)
    (est,) = stereo_ranges(disp, calib, box, ["Car"], settings)
    assert est.method == "stereo" and est.reliable, est.note
    assert est.depth_m == pytest.approx(8.0, rel=0.02)
    # nearest point of the patch plane z = 8 m to the cam0_rect origin, in cam2 coordinates
    xn = (np.array([FG_BOX[0], FG_BOX[2]]) - W / 2) / F * 8.0
    yn = (np.array([FG_BOX[1], FG_BOX[3]]) - H / 2) / F * 8.0
    near = np.array([np.clip(0.06, *xn), np.clip(0.0, *yn), 8.0]) - [0.06, 0, 0]
    assert est.distance_m == pytest.approx(np.linalg.norm(near), abs=0.2)
    # centre: behind the surface by about half a car length (object straight ahead)
    assert 9.0 < est.center_m[2] < 10.5
    assert est.n_pixels > 0.5 * (0.6 * 80) * (0.6 * 70)


def test_stereo_box_without_disparity_has_no_estimate(stereo_scene):
    _, _, calib, settings, disp = stereo_scene
    (est,) = stereo_ranges(disp, calib, [[0, 40, 30, 80]], ["Car"], settings)
    assert est.distance_m is None and est.center_m is None and not est.reliable
    assert "valid disparities" in est.note


def test_camera_ranges_stereo_entry_point(stereo_scene):
    left, right, calib, settings, disp = stereo_scene
    boxes = [list(FG_BOX)]
    a = camera_ranges(
        "stereo", calib, left, right, boxes_xyxy=boxes, labels=["car"], stereo_settings=settings
    )
    b = camera_ranges(
        "stereo",
        calib,
        left,
        boxes_xyxy=boxes,
        labels=["car"],
        stereo_settings=settings,
        disparity=disp,
    )
    assert a[0].distance_m == pytest.approx(b[0].distance_m)
    assert isinstance(a[0], CameraRangeEstimate)
    d = a[0].to_dict()
    assert set(d) >= {"distance_m", "center_m", "method", "n_pixels", "reliable"}
    with pytest.raises(ConfigError, match="right image"):
        camera_ranges("stereo", calib, left, boxes_xyxy=boxes, labels=["car"])
    with pytest.raises(DataError, match="disparity is"):
        camera_ranges("stereo", calib, left, boxes_xyxy=boxes, labels=["car"], disparity=disp[:10])


def test_wls_fills_more_pixels(stereo_scene):
    left, right, _, settings, disp = stereo_scene
    from dataclasses import replace

    filled = stereo_disparity(left, right, replace(settings, wls=True))
    assert np.isfinite(filled).mean() >= np.isfinite(disp).mean()
    x1, y1, x2, y2 = FG_BOX
    assert abs(np.nanmedian(filled[y1 + 5 : y2 - 5, x1 + 5 : x2 - 5]) - D_FG) < 0.3


def test_stereo_validation(stereo_scene):
    left, right, calib, settings, disp = stereo_scene
    with pytest.raises(DataError, match="left image is"):
        stereo_disparity(left, right[:, :-1], settings)
    with pytest.raises(DataError, match="uint8"):
        stereo_disparity(left.astype(np.float32), right, settings)
    with pytest.raises(DataError, match=r"shape \(H, W\)"):
        stereo_ranges(disp[None], calib, [FG_BOX], ["Car"], settings)
    with pytest.raises(ConfigError, match="multiple of 16"):
        StereoSettings(num_disparities=50)
    with pytest.raises(ConfigError, match="odd"):
        StereoSettings(block_size=4)
    with pytest.raises(ConfigError, match="mode"):
        StereoSettings(mode="bm")
    with pytest.raises(ConfigError, match="cluster_rule"):
        StereoSettings(cluster_rule="median")
    with pytest.raises(ConfigError, match="core_fraction"):
        StereoSettings(core_fraction=(0.0, 0.5))


def test_foreground_cluster_prefers_near_cluster_with_share(rng):
    near = rng.normal(8.0, 0.1, 300)
    far = rng.normal(30.0, 0.5, 700)
    depth = np.concatenate([near, far])
    mask = foreground_cluster(depth, 0.04, 0.2)
    assert mask[:300].all() and not mask[300:].any()
    # a near cluster below the share is noise: the largest wins
    mask = foreground_cluster(np.concatenate([near[:50], far]), 0.04, 0.2)
    assert not mask[:50].any() and mask[50:].mean() > 0.95
    # the rules: largest, prior (closest to an expected depth), nearest
    both = np.concatenate([near, far])
    assert foreground_cluster(both, 0.04, 0.2, rule="largest")[300:].all()
    assert foreground_cluster(both, 0.04, 0.2, 27.0, rule="prior")[300:].all()
    assert foreground_cluster(both, 0.04, 0.2, 9.0, rule="prior")[:300].all()
    assert foreground_cluster(both, 0.04, 0.2, None, rule="prior")[:300].all()
    # two touching clusters split at the valley
    touching = np.concatenate([rng.normal(10.0, 0.3, 400), rng.normal(13.0, 0.3, 600)])
    mask = foreground_cluster(touching, 0.04, 0.2)
    assert mask[:400].mean() > 0.95 and mask[400:].mean() < 0.05


# ---------------------------------------------------------------- mono

KW, KH, KF, KCX, KCY = 1242, 375, 721.5377, 609.5593, 172.854


def project_label(calib, label: KittiLabel) -> tuple[float, float, float, float]:
    P2 = calib.P[2]
    corners = label.corners_m()
    h = np.hstack([corners, np.ones((8, 1))]) @ P2.T
    uv = h[:, :2] / h[:, 2:3]
    return (uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max())


def car_on_ground(x, z, size, height_m=1.65, ry=-np.pi / 2) -> KittiLabel:
    return KittiLabel(
        "Car",
        0.0,
        0,
        0.0,
        (0, 0, 0, 0),
        (size.height_m, size.width_m, size.length_m),
        (x, height_m, z),
        ry,
    )


@pytest.fixture
def level_calib():
    return make_calib(KF, KCX, KCY)


@pytest.mark.parametrize("x, z", [(0.5, 12.0), (-4.0, 25.0), (3.0, 40.0)])
def test_ground_and_height_on_a_level_road(level_calib, x, z):
    size = class_size("Car", DEFAULT_CLASS_SIZES)
    label = car_on_ground(x, z, size)
    box = project_label(level_calib, label)
    truth = label.nearest_surface_distance_m()
    for method, tol in (("ground", 0.03), ("height", 0.06), ("auto", 0.05)):
        (est,) = mono_ranges(
            level_calib, (KW, KH), [box], ["Car"], MonoSettings(method=method, ground_up="velo")
        )
        assert est.distance_m == pytest.approx(truth, rel=tol), method
        assert np.linalg.norm(est.center_m - label.center_m) < 0.05 * z + 0.3, method
        assert est.method == method and est.n_pixels == 0
    # COCO name, same size table entry
    (coco,) = mono_ranges(level_calib, (KW, KH), [box], ["car"], MonoSettings(method="ground"))
    assert coco.distance_m == pytest.approx(truth, rel=0.03)


def test_auto_is_between_and_tighter(level_calib):
    size = class_size("Pedestrian", DEFAULT_CLASS_SIZES)
    label = KittiLabel(
        "Pedestrian", 0, 0, 0, (0, 0, 0, 0), (1.9, 0.66, 0.84), (1.0, 1.65, 20.0), 0.0
    )  # taller than the class prior: height method reads too near
    box = project_label(level_calib, label)
    g, h, a = (
        mono_ranges(level_calib, (KW, KH), [box], ["Pedestrian"], MonoSettings(method=m))[0]
        for m in ("ground", "height", "auto")
    )
    assert h.depth_m < g.depth_m
    assert h.depth_m < a.depth_m < g.depth_m
    assert a.sd_m < min(g.sd_m, h.sd_m)
    assert size.height_m < 1.9


def test_ground_uses_the_calibrated_pitch():
    pitched = make_calib(KF, KCX, KCY, pitch_deg=1.0)
    level = make_calib(KF, KCX, KCY)
    assert horizon_row_px(level, KW, KH) == pytest.approx(KCY, abs=1e-6)
    # pitched down: the horizon moves up in the image by about f * tan(1 deg)
    assert horizon_row_px(pitched, KW, KH) == pytest.approx(
        KCY - KF * np.tan(np.radians(1)), abs=0.5
    )
    # a ground point seen through the pitched camera is recovered only with ground_up="velo"
    a = np.radians(1.0)
    R_pitch = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    ground_level = np.array([0.0, 1.65, 30.0])  # road point in the level frame
    p = R_pitch @ ground_level
    u = KCX + KF * (p[0] + 0.06) / p[2]
    v = KCY + KF * p[1] / p[2]
    box = [[u - 20, v - 30, u + 20, v]]
    (velo,) = mono_ranges(pitched, (KW, KH), box, ["Car"], MonoSettings(method="ground"))
    (flat,) = mono_ranges(
        pitched, (KW, KH), box, ["Car"], MonoSettings(method="ground", ground_up="level")
    )
    assert velo.depth_m == pytest.approx(p[2], rel=0.01)
    assert abs(flat.depth_m - p[2]) > 3.0


def test_truncated_and_unknown_boxes(level_calib):
    boxes = [[500, 200, 900, KH - 1], [600, 150, 640, 200], [0, 0, 100, 120]]
    ground, unknown, top_cut = mono_ranges(
        level_calib, (KW, KH), boxes, ["Car", "Giraffe", "Pedestrian"], MonoSettings(method="auto")
    )
    assert not ground.reliable and "bottom" in ground.note
    assert unknown.distance_m is None and "Giraffe" in unknown.note
    # top cut: height is cut, the bottom edge is above the horizon (no ground hit): the cut
    # height estimate is still given, flagged
    assert top_cut.method == "auto:height" and not top_cut.reliable and "cut" in top_cut.note
    (none,) = mono_ranges(
        level_calib, (KW, KH), boxes[2:], ["Pedestrian"], MonoSettings(method="ground")
    )
    assert none.distance_m is None and "horizon" in none.note
    (g,) = mono_ranges(level_calib, (KW, KH), boxes[:1], ["Car"], MonoSettings(method="ground"))
    assert g.distance_m is not None and not g.reliable


def test_mono_validation(level_calib):
    with pytest.raises(DataError, match=r"shape \(N, 4\)"):
        mono_ranges(level_calib, (KW, KH), [[1, 2, 3]], ["Car"])
    with pytest.raises(DataError, match="labels"):
        mono_ranges(level_calib, (KW, KH), [[1, 2, 3, 4]], ["Car", "Van"])
    with pytest.raises(DataError, match="empty"):
        mono_ranges(level_calib, (KW, KH), [[5, 2, 3, 4]], ["Car"])
    with pytest.raises(DataError, match="non-finite"):
        mono_ranges(level_calib, (KW, KH), [[np.nan, 2, 3, 4]], ["Car"])
    with pytest.raises(DataError, match="image_size"):
        mono_ranges(level_calib, (0, KH), [[1, 2, 3, 4]], ["Car"])
    with pytest.raises(ConfigError, match="method"):
        MonoSettings(method="sonar")
    with pytest.raises(ConfigError, match="ground_up"):
        MonoSettings(ground_up="imu")
    with pytest.raises(ConfigError, match="camera range method"):
        camera_ranges(
            "lidar", level_calib, np.zeros((KH, KW, 3), np.uint8), boxes_xyxy=[], labels=[]
        )
    assert mono_ranges(level_calib, (KW, KH), np.zeros((0, 4)), []) == []


def test_camera_ranges_mono_methods(level_calib):
    image = np.zeros((KH, KW, 3), np.uint8)
    size = class_size("Car", DEFAULT_CLASS_SIZES)
    box = [project_label(level_calib, car_on_ground(1.0, 15.0, size))]
    g = camera_ranges("ground", level_calib, image, boxes_xyxy=box, labels=["Car"])[0]
    m = camera_ranges(
        "mono",
        level_calib,
        image,
        boxes_xyxy=box,
        labels=["Car"],
        mono_settings=MonoSettings(method="ground"),
    )[0]
    assert g.method == m.method == "ground" and g.distance_m == pytest.approx(m.distance_m)


# ---------------------------------------------------------------- real KITTI (../shared)


def test_kitti_stereo_frame_matches_lidar_on_a_near_car():
    from conftest import shared_path

    from lidarcam.datasets.kitti import KittiObject

    kitti = KittiObject(shared_path("data", "kitti_stereo", "training"))
    calib = kitti.calib("000000")
    left, right = kitti.image("000000", 2), kitti.image("000000", 3)
    # the dark hatchback parked on the right (hand-picked box); LiDAR median depth 8.08 m
    (est,) = camera_ranges(
        "stereo", calib, left, right, boxes_xyxy=[[735, 185, 907, 308]], labels=["Car"]
    )
    assert est.reliable and est.depth_m == pytest.approx(8.08, abs=0.4)


def test_kitti_labelled_pedestrian_mono():
    from conftest import shared_path

    from lidarcam.datasets.kitti import KittiObject

    kitti = KittiObject(shared_path("data", "kitti_object", "training"))
    (label,) = [lab for lab in kitti.labels("000000") if lab.type == "Pedestrian"]
    image = kitti.image("000000")
    (est,) = camera_ranges(
        "auto", kitti.calib("000000"), image, boxes_xyxy=[label.box_xyxy], labels=[label.type]
    )
    assert est.distance_m == pytest.approx(label.nearest_surface_distance_m(), abs=0.6)


def test_kitti_bench_source_with_sample_frames(sample_kitti):
    from lidarcam.datasets.kitti import KittiObject
    from lidarcam.fusion.camera_range import kitti_camera_range_source

    class Obj:
        def __init__(self, lab):
            self.box_xyxy, self.label = lab.box_xyxy, lab.type

    dataset = KittiObject(sample_kitti)
    frame = dataset.frames()[0]
    labels = [lab for lab in dataset.labels(frame) if not lab.is_dontcare]
    objects = [Obj(lab) for lab in labels]
    objects[0] = None
    args = (dataset, frame, dataset.calib(frame), dataset.image(frame), objects, labels)
    mono = kitti_camera_range_source("mono")(*args)
    assert mono[0] is None and all(e is not None for e in mono[1:])
    stereo = kitti_camera_range_source("stereo")(*args)  # the samples have no image_3
    assert all(e.distance_m is None and "image_3" in e.note for e in stereo[1:])
    with pytest.raises(ConfigError, match="camera range"):
        kitti_camera_range_source("sonar")
