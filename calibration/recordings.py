"""``extract --mode calibration``: one capture per still period of a calibration recording.

Pass 1 streams the image and cloud topics: every image's board corners (the image-side
detector of this package, downscaled search, no full-resolution refinement: enough to see
a 1 px motion) and every sweep's (ring x azimuth) range grid, compared with the previous
sweep's. :func:`lidarcam.datasets.recordings.still.still_runs` finds the runs of images with
the board still; a run is a candidate when the LiDAR is stable through it and a sweep lies
within the pairing tolerance of the run's middle image. Pass 2 decodes just those messages
and the sweeps the LiDAR board check (:mod:`.recordings_board`) looks at; a candidate whose
LiDAR board moved, or was not found, is dropped; the rest is a capture folder ``lidarcam
calibrate`` reads::

    OUT/images/pose1.png  OUT/clouds/pose1.pcd  ...  OUT/camera.yaml  OUT/board.yaml
    OUT/extract_report.json   (each still period; each skipped image run with its reason)
"""

from __future__ import annotations

import logging
import os
import shutil
from dataclasses import asdict
from pathlib import Path

import numpy as np

from lidarcam.board import Board
from lidarcam.datasets.recordings import (
    CameraInfoMismatch,
    PairingSettings,
    StillSettings,
    Topics,
    check_monotonic,
    check_topics,
    decode_camera,
    decode_image,
    decode_sweep,
    grid_change_fraction,
    median_period_s,
    open_recording,
    range_grid,
    still_runs,
)
from lidarcam.errors import DataError

from .image_board import SB_FLAGS_DEFAULT, to_gray

log = logging.getLogger(__name__)

# corner search sizes (longer image side, px) for the still-period pass: the first finds
# the 40 ACFR boards at 1920 px; the second only runs when the first fails
STILL_SEARCH_SIDES_PX = (640, 1000)


def still_corners(image: np.ndarray, board: Board) -> np.ndarray | None:
    """(nx*ny, 2) board corners in full-image pixels for the still test, or None.

    A quick search on a downscaled copy (longer side ``STILL_SEARCH_SIDES_PX``): OpenCV's
    classic detector with its fast check and sub-pixel refinement, then
    ``cv2.findChessboardCornersSB``; both pattern orientations; no full-resolution
    refinement (a 1 px motion is still seen).
    """
    import cv2

    gray = to_gray(image)
    nx, ny = board.inner_corners
    patterns = ((nx, ny), (ny, nx)) if nx != ny else ((nx, ny),)
    longest = max(gray.shape)
    classic = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
    for attempt, side in enumerate(STILL_SEARCH_SIDES_PX):
        scale = min(1.0, side / longest)
        small = (
            gray
            if scale == 1.0
            else cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        )
        for pattern in patterns:
            corners = None
            if attempt == 0:
                ok, found = cv2.findChessboardCorners(small, pattern, flags=classic)
                if ok:
                    corners = cv2.cornerSubPix(small, found, (5, 5), (-1, -1), criteria)
            if corners is None:
                ok, found = cv2.findChessboardCornersSB(small, pattern, flags=SB_FLAGS_DEFAULT)
                corners = found if ok else None
            if corners is not None:
                return (corners.reshape(-1, 2).astype(np.float64) + 0.5) / scale - 0.5
        if scale == 1.0:
            break
    return None


def extract_calibration(
    path: str | os.PathLike,
    topics: Topics,
    out: str | os.PathLike,
    board_path: str | os.PathLike,
    still: StillSettings = StillSettings(),
    pairing: PairingSettings = PairingSettings(),
    progress: bool = False,
    lidar_settings=None,
    T_cam_lidar_guess: np.ndarray | None = None,
) -> dict:
    """Write one capture per still period of the recording at ``path`` into ``out``.

    ``lidar_settings``: the LiDAR board detector's (``LidarBoardSettings``; None: its
    defaults). ``T_cam_lidar_guess``: a starting extrinsic guiding the LiDAR board check;
    None: the recording's ``/tf_static`` when it links the image's and the cloud's frames
    (the report's ``starting_extrinsic``), else the check runs unguided.
    Returns the report (also ``out/extract_report.json``).
    Raises:
        DataError: missing topics (those there are listed), wrong types, no still period,
            a CameraInfo whose size disagrees with the images.
    """
    from lidarcam.io import write_json, write_yaml

    board = Board.from_file(board_path)
    out = Path(out)
    with open_recording(path) as rec:
        check_topics(rec, topics)
        camera, images, sweeps, problems, frame_ids = None, [], [], [], {}
        prev_grid = None
        wanted = [t for t in (topics.image, topics.cloud, topics.camera_info) if t]
        for item in rec.messages(wanted, progress=progress, what="still periods"):
            try:
                if item.topic == topics.camera_info:
                    camera = camera or decode_camera(rec, item)
                elif item.topic == topics.image:
                    image = decode_image(rec, item)
                    _check_size(camera, image, rec, topics)
                    corners = still_corners(image, board)
                    images.append((item.stamp_ns, item.index, corners))
                    if "camera" not in frame_ids and hasattr(item, "raw"):
                        frame_ids["camera"] = str(item.message().header.frame_id)
                else:
                    sweep = decode_sweep(rec, item)
                    grid = range_grid(
                        sweep.cloud.xyz, sweep.cloud.fields.get("ring"), still.azimuth_bins
                    )
                    change = (
                        np.nan
                        if prev_grid is None
                        else grid_change_fraction(prev_grid, grid, still.lidar_change_m)
                    )
                    prev_grid = grid
                    sweeps.append((sweep.stamp_ns, item.index, change))
                    frame_ids.setdefault("lidar", sweep.frame_id)
            except CameraInfoMismatch:
                raise
            except DataError as exc:
                problems.append(str(exc))
            except Exception as exc:  # one message's failure is a problem noted, not fatal
                log.debug("%s message %d: unexpected", item.topic, item.index, exc_info=exc)
                first = (str(exc).strip().splitlines() or [""])[0]
                problems.append(
                    f"{rec.path}:{item.topic}[{item.index}]: {type(exc).__name__}: {first}"
                )
        problems += check_monotonic([s for s, _, _ in images], f"{rec.path}:{topics.image}")
        problems += check_monotonic([s for s, _, _ in sweeps], f"{rec.path}:{topics.cloud}")
        report = _select(rec, topics, images, sweeps, still, pairing, problems)
        captures = report["captures"]
        if not captures:
            raise DataError(
                f"{rec.path}: no still period with a LiDAR sweep found "
                f"({len(images)} images, {len(sweeps)} sweeps; "
                f"{len(report['skipped'])} skipped runs: "
                + "; ".join(sorted({s["reason"] for s in report["skipped"]})[:3])
                + ")"
            )
        start = _starting_extrinsic(rec, frame_ids, T_cam_lidar_guess)
        T_guess = None if start is None else np.asarray(start["T_cam_lidar"])
        checks = _board_checks(captures, still, board, camera, lidar_settings, T_guess)
        _write_candidates(rec, topics, out, captures, checks, still, progress)
        _keep_still_boards(out, report, checks, still, rec.path)
        if start is not None:
            report["starting_extrinsic"] = start
        if camera is not None:
            write_yaml(out / "camera.yaml", camera.to_dict())
        if Path(board_path).resolve() != (out / "board.yaml").resolve():
            shutil.copyfile(board_path, out / "board.yaml")
        report.update(
            recording=str(rec.path),
            topics=asdict(topics),
            still_settings=asdict(still),
            pairing_settings=asdict(pairing),
            broken=rec.broken.describe(str(rec.path)) if rec.broken else None,
            recovered_without_index=rec.recovered or None,
        )
    write_json(out / "extract_report.json", report)
    return report


def _starting_extrinsic(rec, frame_ids, T_cam_lidar_guess) -> dict | None:
    if T_cam_lidar_guess is not None:
        from lidarcam.geometry import check_transform

        T = check_transform(T_cam_lidar_guess, "T_cam_lidar_guess", tol=1e-4)
        return {"T_cam_lidar": T.tolist(), "source": "given"}
    from lidarcam.datasets.recordings import tf_static_extrinsic

    T, source, note = tf_static_extrinsic(rec, frame_ids)
    if note:
        log.info("%s", note)
    if T is None:
        return None
    log.info("starting extrinsic from %s", source)
    return {"T_cam_lidar": T.tolist(), "source": source}


def _board_checks(captures, still, board, camera, lidar_settings, T_guess) -> dict:
    """One :class:`BoardCheck` per candidate (by position), {} without the LiDAR check."""
    inside = [c.pop("_inside") for c in captures]
    corners = [c.pop("_corners") for c in captures]
    if not still.lidar_board:
        return {}
    from .lidar_settings import LidarBoardSettings
    from .recordings_board import BoardCheck, lidar_board_guide

    cfg = lidar_settings if lidar_settings is not None else LidarBoardSettings()
    return {
        n: BoardCheck.for_sweeps(
            inside[n],
            board=board,
            settings=cfg,
            T_cam_lidar=T_guess,
            guide_centre_lidar=lidar_board_guide(corners[n], camera, board, T_guess),
        )
        for n in range(len(captures))
    }


def _write_candidates(rec, topics, out, captures, checks, still, progress) -> None:
    """Pass 2: each candidate's image and sweep (as ``_<id>``), the board check's sweeps."""
    from lidarcam.clouds import write_pcd
    from lidarcam.io import write_image

    (out / "images").mkdir(parents=True, exist_ok=True)
    (out / "clouds").mkdir(parents=True, exist_ok=True)
    by_img = {c["image_index"]: c for c in captures}
    by_cld = {c["sweep_index"]: c for c in captures}
    by_check = {i: n for n, chk in checks.items() for i in chk.sweeps}
    for item in rec.messages([topics.image, topics.cloud], progress, "captures"):
        if item.topic == topics.image and item.index in by_img:
            c = by_img[item.index]
            write_image(out / "images" / f"_{c['id']}.png", decode_image(rec, item))
        elif item.topic == topics.cloud and (item.index in by_cld or item.index in by_check):
            cloud = decode_sweep(rec, item).cloud
            if item.index in by_cld:
                write_pcd(out / "clouds" / f"_{by_cld[item.index]['id']}.pcd", cloud)
            n = by_check.get(item.index)
            if n is not None and checks[n].add(item.index, cloud):
                checks[n].decide(still.max_board_angle_deg, still.max_board_offset_m)


def _keep_still_boards(out, report, checks, still, source) -> None:
    """Drop the candidates whose LiDAR board moved or was not found (their reason goes to
    ``skipped``); the others are renamed ``pose1`` ... in time order."""
    kept = []
    for n, c in enumerate(report["captures"]):
        chk = checks.get(n)
        if chk is not None and chk.result is None:  # a sweep of the check never came
            chk.decide(still.max_board_angle_deg, still.max_board_offset_m)
        reason, info = (None, {}) if chk is None else chk.result
        c.update(info)
        img, cld = out / "images" / f"_{c['id']}.png", out / "clouds" / f"_{c['id']}.pcd"
        if reason:
            img.unlink(missing_ok=True)
            cld.unlink(missing_ok=True)
            report["skipped"].append(
                {k: c[k] for k in ("start_s", "end_s", "images", "lidar_changed_fraction_max")}
                | info
                | {"reason": reason}
            )
            continue
        c["id"] = f"pose{len(kept) + 1}"
        if img.exists():
            img.replace(out / "images" / f"{c['id']}.png")
        if cld.exists():
            cld.replace(out / "clouds" / f"{c['id']}.pcd")
        kept.append(c)
    report["captures"] = kept
    report["skipped"].sort(key=lambda s: s["start_s"])
    if not kept:
        raise DataError(
            f"{source}: no still period left after the LiDAR board check: "
            + "; ".join(sorted({s["reason"] for s in report["skipped"]})[:3])
        )


def _check_size(camera, image, rec, topics) -> None:
    if camera is not None:
        from lidarcam.datasets.recordings import check_image_size

        check_image_size(camera, image, f"{rec.path}:{topics.camera_info}")


def _select(rec, topics, images, sweeps, still, pairing, problems) -> dict:
    images.sort(key=lambda x: x[0])
    sweeps.sort(key=lambda x: x[0])
    img_st = np.array([s for s, _, _ in images], dtype=np.int64)
    swp_st = np.array([s for s, _, _ in sweeps], dtype=np.int64)
    tol = pairing.tolerance_s
    if tol == 0:
        periods = [p for p in (median_period_s(img_st), median_period_s(swp_st)) if p]
        tol = 0.5 * max(periods) if periods else 0.05
    runs, reasons, motion = still_runs(img_st, [c for _, _, c in images], still)
    t_img = img_st * 1e-9 - pairing.camera_latency_s
    t_swp = swp_st * 1e-9 - pairing.lidar_latency_s
    captures, skipped = [], []
    for run in runs:
        # the sweeps stamped inside the run (a sweep just outside may be a moving one)
        inside = np.flatnonzero((t_swp >= t_img[run.first]) & (t_swp <= t_img[run.last]))
        base = {
            "start_s": run.start_ns * 1e-9,
            "end_s": run.end_ns * 1e-9,
            "images": run.last - run.first + 1,
        }
        if inside.size == 0:
            skipped.append({**base, "reason": "no LiDAR sweep within the still period"})
            continue
        changes = [sweeps[k][2] for k in inside[1:]]
        worst = max((c for c in changes if np.isfinite(c)), default=0.0)
        if worst > still.max_lidar_changed_fraction:
            skipped.append(
                {
                    **base,
                    "reason": f"LiDAR not stable: {worst * 100:.2f} % of the range cells "
                    f"changed between sweeps (max_lidar_changed_fraction "
                    f"{still.max_lidar_changed_fraction:g})",
                }
            )
            continue
        # the (image, sweep) pair of the run with the smallest stamp difference
        imgs = np.arange(run.first, run.last + 1)
        diff = np.abs(t_img[imgs][:, None] - t_swp[inside][None, :])
        a, b = np.unravel_index(int(np.argmin(diff)), diff.shape)
        mid, k = int(imgs[a]), int(inside[b])
        resid = float(t_img[mid] - t_swp[k])
        if abs(resid) > tol:
            skipped.append(
                {**base, "reason": f"no LiDAR sweep within {tol * 1e3:.1f} ms of the image"}
            )
            continue
        captures.append(
            {
                **base,
                "id": f"pose{len(captures) + 1}",
                "image_index": images[mid][1],
                "sweep_index": sweeps[k][1],
                "image_stamp_s": img_st[mid] * 1e-9,
                "sweep_stamp_s": swp_st[k] * 1e-9,
                "residual_s": resid,
                "lidar_changed_fraction_max": worst,
                "_inside": [sweeps[j][1] for j in inside],
                "_corners": images[mid][2],
            }
        )
    # images outside the runs, grouped into consecutive stretches of one reason each
    stretch: list[int] = []
    for i in [*sorted(reasons), None]:
        if stretch and (i is None or i != stretch[-1] + 1 or reasons[i] != reasons[stretch[0]]):
            skipped.append(_stretch(stretch, reasons[stretch[0]], img_st, motion, still))
            stretch = []
        if i is not None:
            stretch.append(i)
    skipped.sort(key=lambda s: s["start_s"])
    return {
        "images": len(images),
        "sweeps": len(sweeps),
        "tolerance_s": tol,
        "captures": captures,
        "skipped": skipped,
        "problems": problems,
    }


def _stretch(idx: list[int], kind: str, img_st, motion, still) -> dict:
    a, b = idx[0], idx[-1]
    dur = (img_st[b] - img_st[a]) * 1e-9
    if kind == "moving":
        m = motion[a : b + 2] if b + 2 <= motion.size else motion[a:]
        m = m[np.isfinite(m)]
        why = "moving" + (
            f": the board corners moved {m.min():.1f}-{m.max():.1f} px between images "
            f"(max_corner_motion_px {still.max_corner_motion_px:g})"
            if m.size
            else ""
        )
    elif kind == "still too short":
        why = (
            f"still for only {b - a + 1} images / {dur:.2f} s (min_frames {still.min_frames}, "
            f"min_still_s {still.min_still_s:g})"
        )
    else:
        why = kind
    return {
        "start_s": img_st[a] * 1e-9,
        "end_s": img_st[b] * 1e-9,
        "images": b - a + 1,
        "reason": why,
    }


def calibrate_recording(
    path,
    topics: Topics,
    board_path,
    out,
    settings=None,
    workdir=None,
    camera=None,
    still: StillSettings = StillSettings(),
    pairing: PairingSettings = PairingSettings(),
    progress: bool = False,
):
    """Extract the still captures into ``workdir`` (default ``out/captures``), then
    :func:`~lidarcam.calibration.pipeline.calibrate` them into ``out``; returns (result,
    extract report). The one copy of extract + calibrate (``lidarcam calibrate --bag``).

    ``camera``: a camera file to use instead of the recording's CameraInfo (needed when
    ``topics`` has none). A ``/tf_static`` linking the image's and the cloud's frames is the
    solve's starting extrinsic (``initial_T_cam_lidar``) unless ``settings`` has one; the
    report's ``starting_extrinsic`` then holds how far the result is from it
    (``result_difference_m``, ``result_difference_deg``). ``still``, ``pairing``,
    ``progress``: as in :func:`extract_calibration`."""
    from dataclasses import replace

    from .pipeline import calibrate
    from .settings import CalibrationSettings

    out = Path(out)
    settings = settings or CalibrationSettings()
    workdir = Path(workdir) if workdir else out / "captures"
    guess = settings.initial_T_cam_lidar
    if camera is not None and not Path(camera).is_file():  # before any work
        raise DataError(f"{camera}: camera file not found")
    if camera is None and not topics.camera_info:
        raise DataError(f"{path}: no camera model: give the CameraInfo topic or a camera file")
    report = extract_calibration(
        path,
        topics,
        workdir,
        board_path,
        still,
        pairing,
        progress,
        lidar_settings=settings.lidar,
        T_cam_lidar_guess=guess,
    )
    camera = Path(camera) if camera is not None else workdir / "camera.yaml"
    if not camera.is_file():
        raise DataError(f"{path}: no CameraInfo message on {topics.camera_info}")
    start = report.get("starting_extrinsic")
    if start is not None and guess is None:
        settings = replace(settings, initial_T_cam_lidar=start["T_cam_lidar"])
    result = calibrate(
        workdir / "images", workdir / "clouds", camera, workdir / "board.yaml", out, settings
    )
    if start is not None:
        start.update(starting_extrinsic_difference(start["T_cam_lidar"], result.T_cam_lidar))
        log.info(
            "started from %s: the result is %.1f cm / %.2f deg from it",
            start["source"],
            start["result_difference_m"] * 100,
            start["result_difference_deg"],
        )
    return result, report


def starting_extrinsic_difference(T_start, T_cam_lidar) -> dict:
    """``{"result_difference_m", "result_difference_deg"}`` of a result from its start."""
    from lidarcam.geometry import transform_difference

    dt, dr = transform_difference(np.asarray(T_start, dtype=np.float64), T_cam_lidar)
    return {"result_difference_m": dt, "result_difference_deg": dr}
