"""Image encodings, CameraInfo -> camera.yaml, Imu, Odometry and /tf_static."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from lidarcam.datasets.recordings import (
    Bag,
    RecordingWriter,
    camera_from_info,
    check_image_size,
    image_from_compressed,
    image_from_msg,
    image_payload,
    imu_sample,
    odometry_sample,
    static_transforms,
    transform_between,
)
from lidarcam.errors import DataError
from lidarcam.geometry import make_transform

STORE = get_typestore(Stores.ROS2_HUMBLE)


def image_msg(img, encoding):
    h, w, step, data = image_payload(img, encoding)
    T = STORE.types
    hdr = T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="c"
    )
    return T["sensor_msgs/msg/Image"](
        header=hdr, height=h, width=w, encoding=encoding, is_bigendian=0, step=step, data=data
    )


@pytest.fixture
def bgr(rng):
    # smooth colours: demosaicing a mosaic of them gives them back closely
    y, x = np.mgrid[0:48, 0:64]
    return np.stack([x * 3, y * 4, (x + y) * 2], axis=2).astype(np.uint8)


@pytest.mark.parametrize("encoding", ["bgr8", "rgb8"])
def test_colour_encodings_round_trip(bgr, encoding):
    np.testing.assert_array_equal(image_from_msg(image_msg(bgr, encoding)), bgr)


def test_mono8(bgr):
    out = image_from_msg(image_msg(bgr, "mono8"))
    assert out.shape == (48, 64) and out.dtype == np.uint8


@pytest.mark.parametrize("encoding", ["bayer_rggb8", "bayer_bggr8", "bayer_gbrg8", "bayer_grbg8"])
def test_bayer_is_demosaiced_to_the_right_colours(bgr, encoding):
    out = image_from_msg(image_msg(bgr, encoding))
    inner = (slice(4, -4), slice(4, -4))
    err = np.abs(out[inner].astype(int) - bgr[inner].astype(int))
    assert out.shape == bgr.shape and np.median(err) <= 2


def test_16uc1_is_refused_with_a_reason(bgr):
    msg = image_msg(bgr, "mono8")
    msg.encoding = "16UC1"
    with pytest.raises(DataError, match="/cam: encoding 16UC1 refused: a 16-bit depth image"):
        image_from_msg(msg, "/cam")


def test_unknown_encoding_and_short_data(bgr):
    msg = image_msg(bgr, "bgr8")
    msg.encoding = "yuv422_weird"
    with pytest.raises(DataError, match="unknown image encoding 'yuv422_weird'"):
        image_from_msg(msg)
    msg = image_msg(bgr, "bgr8")
    msg.data = msg.data[:10]
    with pytest.raises(DataError, match="10 bytes of image data"):
        image_from_msg(msg)


def test_compressed_png(tmp_path, bgr):
    path = tmp_path / "c_mcap"
    with RecordingWriter(path) as w:
        w.compressed_image("/cam/compressed", 10**18, bgr)
    with Bag(path) as bag:
        (item,) = list(bag.messages())
        np.testing.assert_array_equal(image_from_compressed(item.message()), bgr)
        msg = item.message()
        msg.data = msg.data[:20]
        with pytest.raises(DataError, match="cannot be decoded"):
            image_from_compressed(msg)


@pytest.mark.parametrize("storage", ["ros1", "mcap"])
def test_camera_info_to_camera_model(tmp_path, storage):
    from lidarcam.camera import CameraModel

    cam = CameraModel(
        np.array([[800.0, 0, 640], [0, 801, 360], [0, 0, 1]]),
        [-0.05, -0.08, 0.09, -0.05],
        "fisheye",
        1280,
        720,
    )
    path = tmp_path / ("c.bag" if storage == "ros1" else "c")
    with RecordingWriter(path, storage) as w:
        w.camera_info("/cam/info", 10**18, cam)
    with Bag(path) as bag:
        (item,) = list(bag.messages())
        got = camera_from_info(item.message())
    assert got.model == "fisheye" and (got.width, got.height) == (1280, 720)
    np.testing.assert_allclose(got.K, cam.K)
    np.testing.assert_allclose(got.D, cam.D)
    with pytest.raises(DataError, match=r"image is 640x480 but the camera_info says 1280x720"):
        check_image_size(got, np.zeros((480, 640, 3), np.uint8), "/cam/info")


def test_camera_info_without_k_is_an_error():
    T = STORE.types
    msg = T["sensor_msgs/msg/CameraInfo"](
        header=T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="c"
        ),
        height=10,
        width=10,
        distortion_model="plumb_bob",
        d=np.zeros(5),
        k=np.zeros(9),
        r=np.eye(3).ravel(),
        p=np.zeros(12),
        binning_x=0,
        binning_y=0,
        roi=T["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        ),
    )
    with pytest.raises(DataError, match="K is all zeros"):
        camera_from_info(msg, "/cam/info")


def test_imu_odometry_and_tf_static(tmp_path):
    T_base_lidar = make_transform(np.eye(3), [1.0, 0.0, 1.5])
    R = np.array([[0.0, -1, 0], [0, 0, -1], [1, 0, 0]])  # camera axes seen from the base
    T_base_cam = make_transform(R, [1.2, 0.1, 1.3])
    path = tmp_path / "tf"
    with RecordingWriter(path, "mcap") as w:
        w.tf_static(
            10**18, {("base_link", "lidar"): T_base_lidar, ("base_link", "camera"): T_base_cam}
        )
        w.imu("/imu", 10**18 + 5, [0.1, 0.2, 0.3], [0.0, 0.0, 9.81])
    with Bag(path) as bag:
        msgs = {i.topic: i.message() for i in bag.messages()}
    tfs = static_transforms([msgs["/tf_static"]])
    T_cam_lidar = transform_between(tfs, "camera", "lidar")
    np.testing.assert_allclose(T_cam_lidar, np.linalg.inv(T_base_cam) @ T_base_lidar, atol=1e-9)
    with pytest.raises(DataError, match="no transform between 'camera' and 'gps'"):
        transform_between(tfs, "camera", "gps")
    imu = imu_sample(msgs["/imu"])
    assert imu.stamp_ns == 10**18 + 5
    np.testing.assert_allclose(imu.angular_velocity_rad_s, [0.1, 0.2, 0.3])


def test_real_odometry_messages():
    from conftest import shared_path

    path = shared_path("data", "recordings", "embag_luminar", "test", "test.bag")
    with Bag(path) as bag:
        odo = [odometry_sample(m.message()) for m in bag.messages(["/base_pose_ground_truth"])]
    assert len(odo) == 5
    for o in odo:
        np.testing.assert_allclose(
            o.T_parent_child[:3, :3] @ o.T_parent_child[:3, :3].T, np.eye(3), atol=1e-9
        )
