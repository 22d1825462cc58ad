"""``extract --mode frames``: synchronised (image, sweep) frames out of a recording.

Two streaming passes, so memory stays flat with the recording's size: the first reads only
the stamps (straight from the serialised headers), pairs images with sweeps
(:func:`~lidarcam.datasets.recordings.pairing.pair_by_stamp`); the second decodes just the
paired messages and writes them as they come:

    OUT/images/frame_000000.png   OUT/clouds/frame_000000.pcd   OUT/camera.yaml
    OUT/frames.json   (stamps, residuals, unpaired images with reasons)   OUT/pairing.png

A sweep is de-skewed to its image's stamp when a ``deskew`` callable is given (the motion
compensation of :mod:`~lidarcam.datasets.recordings.deskew`); otherwise written as it is.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from lidarcam.errors import DataError

from .messages import CameraInfoMismatch
from .pairing import PairingSettings, check_monotonic, pair_by_stamp, residual_histogram
from .source import (
    CAMERA_INFO_TYPES,
    CLOUD_TYPES,
    IMAGE_TYPES,
    check_type,
    decode_camera,
    decode_image,
    decode_sweep,
    open_recording,
)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Topics:
    """The topics (or folder streams) to read."""

    image: str
    cloud: str
    camera_info: str = ""


@dataclass
class StampTable:
    """Stamps of one pass: per topic, the items' indices, header stamps and log times."""

    index: dict[str, list[int]] = field(default_factory=dict)
    stamp_ns: dict[str, list[int]] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    camera_info_index: int | None = None


def check_topics(rec, topics: Topics) -> None:
    rec.require([t for t in (topics.image, topics.cloud, topics.camera_info) if t])
    check_type(rec, topics.image, IMAGE_TYPES, "an image")
    check_type(rec, topics.cloud, CLOUD_TYPES, "a point cloud")
    if topics.camera_info:
        check_type(rec, topics.camera_info, CAMERA_INFO_TYPES, "camera info")


def read_stamps(rec, topics: Topics, progress: bool = False) -> StampTable:
    """Pass 1: header stamps of the image and cloud topics (nothing decoded)."""
    table = StampTable()
    wanted = [t for t in (topics.image, topics.cloud, topics.camera_info) if t]
    for item in rec.messages(wanted, progress=progress, what="stamps"):
        if item.topic == topics.camera_info:
            if table.camera_info_index is None:
                table.camera_info_index = item.index
            continue
        try:
            stamp = item.stamp_ns
        except DataError as exc:
            table.problems.append(f"{item.topic} message {item.index}: {exc}")
            continue
        table.index.setdefault(item.topic, []).append(item.index)
        table.stamp_ns.setdefault(item.topic, []).append(stamp)
    for t in (topics.image, topics.cloud):
        table.problems += check_monotonic(table.stamp_ns.get(t, []), f"{rec.path}:{t}")
    return table


def camera_of(rec, topics: Topics, index: int | None):
    """The CameraModel of the first camera_info message (None without that topic)."""
    if not topics.camera_info or index is None:
        return None
    for item in rec.messages([topics.camera_info]):
        return decode_camera(rec, item)
    return None


DeskewHook = Callable[[object, int], object]  # (Sweep, t_ref_ns) -> PointCloud


def extract_frames(
    path: str | os.PathLike,
    topics: Topics,
    out: str | os.PathLike,
    pairing: PairingSettings = PairingSettings(),
    deskew: DeskewHook | None = None,
    progress: bool = False,
    figures: bool = True,
) -> dict:
    """Write the synchronised frames of a recording to ``out``; returns the report (also
    ``out/frames.json``).

    Raises:
        DataError: a missing topic (the ones there are listed), a topic of the wrong type,
            no stamps to pair, a CameraInfo whose size disagrees with the images.
    """
    from lidarcam.clouds import PointCloud, write_pcd
    from lidarcam.io import write_image, write_json, write_yaml

    out = Path(out)
    with open_recording(path) as rec:
        check_topics(rec, topics)
        table = read_stamps(rec, topics, progress)
        img_st = np.array(table.stamp_ns.get(topics.image, []), dtype=np.int64)
        cld_st = np.array(table.stamp_ns.get(topics.cloud, []), dtype=np.int64)
        if img_st.size == 0 or cld_st.size == 0:
            raise DataError(
                f"{rec.path}: {img_st.size} images on {topics.image} and {cld_st.size} sweeps "
                f"on {topics.cloud}: nothing to pair"
                + (f" ({rec.broken.describe(str(rec.path))})" if rec.broken else "")
            )
        result = pair_by_stamp(img_st, cld_st, pairing)
        camera = camera_of(rec, topics, table.camera_info_index)
        want_img = {table.index[topics.image][i]: k for k, (i, _, _) in enumerate(result.pairs)}
        want_cld = {table.index[topics.cloud][j]: k for k, (_, j, _) in enumerate(result.pairs)}
        (out / "images").mkdir(parents=True, exist_ok=True)
        (out / "clouds").mkdir(parents=True, exist_ok=True)
        frames, problems = [], list(table.problems)
        pending: dict[int, int] = {}  # frame -> image stamp, for the de-skew reference
        frame_ids: dict[str, str] = {}
        for k, (i, j, r) in enumerate(result.pairs):
            frames.append(
                {
                    "frame": f"frame_{k:06d}",
                    "image_stamp_ns": int(img_st[i]),
                    "sweep_stamp_ns": int(cld_st[j]),
                    "residual_s": r,
                    "written": False,
                }
            )
            pending[k] = int(img_st[i])
        for item in rec.messages([topics.image, topics.cloud], progress, "frames"):
            is_img = item.topic == topics.image
            k = (want_img if is_img else want_cld).get(item.index)
            if k is None:
                continue
            name = frames[k]["frame"]
            try:
                if is_img:
                    image = decode_image(rec, item)
                    if camera is not None:
                        from .messages import check_image_size

                        check_image_size(camera, image, f"{rec.path}:{topics.camera_info}")
                    write_image(out / "images" / f"{name}.png", image)
                    frames[k]["image"] = f"images/{name}.png"
                    if "camera" not in frame_ids and hasattr(item, "raw"):
                        frame_ids["camera"] = str(item.message().header.frame_id)
                else:
                    sweep = decode_sweep(rec, item)
                    cloud = sweep.cloud
                    if deskew is not None:
                        cloud = deskew(sweep, pending[k])
                        frames[k]["deskewed"] = cloud is not sweep.cloud
                    if not isinstance(cloud, PointCloud):
                        raise DataError(f"{name}: de-skew returned {type(cloud).__name__}")
                    write_pcd(out / "clouds" / f"{name}.pcd", cloud)
                    frames[k]["cloud"] = f"clouds/{name}.pcd"
                    frame_ids.setdefault("lidar", sweep.frame_id)
            except CameraInfoMismatch:
                raise
            except DataError as exc:
                frames[k]["reason"] = str(exc)
                problems.append(str(exc))
            except Exception as exc:  # one message's failure is its frame's reason, not fatal
                log.debug("%s: unexpected", name, exc_info=exc)
                first = (str(exc).strip().splitlines() or [""])[0]
                why = f"{rec.path}:{item.topic}[{item.index}]: {type(exc).__name__}: {first}"
                frames[k]["reason"] = why
                problems.append(why)
        for f in frames:
            f["written"] = "image" in f and "cloud" in f
        if camera is not None:
            write_yaml(out / "camera.yaml", camera.to_dict())
        tf_note = write_tf_static_extrinsic(rec, frame_ids, out / "tf_static_extrinsics.yaml")
        if tf_note:
            problems.append(tf_note)
        report = {
            "recording": str(rec.path),
            "topics": asdict(topics),
            "pairing_settings": asdict(pairing),
            "pairing": result.summary(),
            "frames": frames,
            "unpaired_images": {
                str(table.index[topics.image][i]): why for i, why in result.unpaired.items()
            },
            "problems": problems,
            "broken": rec.broken.describe(str(rec.path)) if rec.broken else None,
            "recovered_without_index": rec.recovered or None,
            "deskewed": deskew is not None,
            "ego_motion": (
                getattr(deskew, "describe", lambda: "LiDAR odometry")() if deskew else None
            ),
            "deskew_notes": list(getattr(deskew, "notes", [])),
        }
    write_json(out / "frames.json", report)
    if figures and result.pairs:
        residual_histogram(result, out / "pairing.png")
    return report


def tf_static_extrinsic(rec, frame_ids: dict[str, str]) -> tuple[np.ndarray | None, str, str]:
    """``(T_cam_lidar, source, note)`` from the recording's ``/tf_static`` chained between the
    image's (``frame_ids["camera"]``) and the cloud's (``frame_ids["lidar"]``) frame ids;
    ``(None, "", note)`` when it does not link them (``note`` empty: no ``/tf_static``)."""
    from .messages import static_transforms, transform_between

    if "/tf_static" not in rec.topics() or len(frame_ids) < 2:
        return None, "", ""
    try:
        tfs = static_transforms(i.message() for i in rec.messages(["/tf_static"]))
        T = transform_between(tfs, frame_ids["camera"], frame_ids["lidar"])
    except DataError as exc:
        return None, "", f"no starting extrinsic: {exc}"
    return T, f"{rec.path}: /tf_static, {frame_ids['camera']} <- {frame_ids['lidar']}", ""


def write_tf_static_extrinsic(rec, frame_ids: dict[str, str], path: Path) -> str:
    """Write ``T_cam_lidar`` from the recording's ``/tf_static`` (a starting extrinsic)
    when it links the image's and the cloud's frames; returns a note when it does not."""
    from lidarcam.io import write_yaml

    T, source, note = tf_static_extrinsic(rec, frame_ids)
    if T is not None:
        write_yaml(path, {"T_cam_lidar": T.tolist(), "source": source})
    return note
