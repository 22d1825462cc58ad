"""Command-level mutation campaign: every command, one input file mutated at a time.

The contract of DESIGN.md, checked through ``lidarcam.cli.main``: a run on a broken input
ends with exit 0/1 (a batch lists the bad item with its reason), or exit 2 with a single
``error:`` line on stderr naming the file; never a traceback, never exit 3 (an internal
error), always in bounded time. Inputs are small and seeded so the whole file takes a few
seconds.
"""

from __future__ import annotations

import json
import re
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from lidarcam.cli import main

SAMPLES = Path(__file__).resolve().parents[1] / "datasets" / "samples" / "kitti"
NUMBER = re.compile(rb"(?<![\w.])[-+]?\d+\.?\d*(?:[eE][-+]?\d+)?")
TIME_LIMIT_S = 30.0


def _truncated(data: bytes) -> bytes:
    return data[: len(data) // 2]


def _non_utf8(data: bytes) -> bytes:
    k = len(data) // 3
    return data[:k] + b"\xff\xfe\xc3" + data[k:]


def _nan(data: bytes) -> bytes:
    """The middle number of a text file replaced by ``nan``; a binary file's float32 values
    from the middle on NaN."""
    if b"\x00" in data[:512] or data[:4] == b"\x89PNG":
        arr = bytearray(data)
        nan = np.float32("nan").tobytes()
        for k in range(len(arr) // 2 // 4 * 4, len(arr) - 3, 4):
            arr[k : k + 4] = nan
        return bytes(arr)
    numbers = list(NUMBER.finditer(data))
    if not numbers:
        return data + b"nan\n"
    m = numbers[len(numbers) // 2]
    return data[: m.start()] + b"nan" + data[m.end() :]


def _empty(data: bytes) -> bytes:
    return b""


MUTATIONS = {"truncated": _truncated, "non-utf8": _non_utf8, "nan": _nan, "empty": _empty}


def _run(argv: list[str], capsys) -> tuple[int, str, str, float]:
    capsys.readouterr()
    t0 = time.perf_counter()
    code = main(["-q", *argv])
    elapsed = time.perf_counter() - t0
    captured = capsys.readouterr()
    return code, captured.err, captured.out, elapsed


def _listed(mutated: Path, err: str, out: Path) -> bool:
    """The mutated file named in the run's messages or in a JSON report (its item's reason)."""
    reports = [p.read_text(errors="replace") for p in out.glob("**/*.json")] if out.is_dir() else []
    return any(mutated.name in text for text in [err, *reports])


def _check(argv: list[str], mutated: Path, what: str, capsys, out: Path | None = None):
    """Exit code of one run and whether the mutated file is listed (see :func:`_listed`)."""
    code, err, printed, elapsed = _run(argv, capsys)
    case = f"{' '.join(argv[:2])} with {mutated.name} {what}"
    assert "Traceback" not in err, f"{case}: a traceback\n{err}"
    assert code != 3, f"{case}: internal error: {err.strip()}"
    assert code in (0, 1, 2), f"{case}: exit {code}: {err.strip()}"
    assert elapsed < TIME_LIMIT_S, f"{case}: took {elapsed:.1f} s"
    if code == 2:
        errors = [line for line in err.splitlines() if "error:" in line]
        assert len(errors) == 1, f"{case}: expected one error line, got\n{err}"
        # the file, or for a capture of a batch its id (the file's stem) and its reason
        named = mutated.name in errors[0] or f"{mutated.stem}:" in errors[0]
        assert named, f"{case}: the error does not name the file: {err}"
    return code, code == 2 or out is None or _listed(mutated, err + printed, out)


def _campaign(files: list[Path], make_argv, capsys, mutations=MUTATIONS, accepted=()) -> dict:
    """Run ``make_argv(out)`` once per (file, mutation), the file restored after each, each
    run's output in a folder of its own beside the inputs' folder. A run that exits 0/1
    must list the file with its item's reason (stderr or a JSON report) unless its
    (folder/file name, mutation) is in ``accepted`` (a mutation that leaves a valid file,
    e.g. an empty label file: no objects). Returns {(folder/file name, mutation): exit code}.
    """
    codes = {}
    out_root = files[0].parent.parent / "campaign_out"
    for path in files:
        original = path.read_bytes()
        try:
            for what, mutate in mutations.items():
                path.write_bytes(mutate(original))
                out = out_root / f"{path.parent.name}_{path.stem}_{what}"
                key = f"{path.parent.name}/{path.name}", what
                codes[key], listed = _check(make_argv(out), path, what, capsys, out)
                assert listed or key in accepted, f"{key}: exit {codes[key]}, not listed"
        finally:
            path.write_bytes(original)
    return codes


@pytest.fixture
def kitti(tmp_path) -> Path:
    folder = tmp_path / "kitti"
    shutil.copytree(SAMPLES, folder)
    return folder


def _kitti_files(kitti: Path, frame: str, kinds=("calib", "label_2", "velodyne")) -> list[Path]:
    ext = {"calib": ".txt", "label_2": ".txt", "velodyne": ".bin", "image_2": ".png"}
    return [kitti / "training" / k / f"{frame}{ext[k]}" for k in kinds]


def test_fuse_kitti_campaign(kitti, capsys):
    files = _kitti_files(kitti, "000134")
    codes = _campaign(
        files,
        lambda out: [
            "fuse", "--kitti", str(kitti), "--frames", "000134", "000114",
            "--boxes", "labels", "--jobs", "1", "--out", str(out),
        ],
        capsys,
        accepted={("label_2/000134.txt", "empty")},  # no objects in the frame: valid
    )  # fmt: skip
    # a bad frame of two is a batch item: listed, the other fused (exit 1), never fatal
    assert all(code == 1 for (name, _), code in codes.items() if name.startswith("calib/")), codes


def test_project_kitti_campaign(kitti, capsys):
    _campaign(
        _kitti_files(kitti, "000134", ("calib", "velodyne")),
        lambda out: ["project", "--kitti", str(kitti), "--frames", "000134", "--out", str(out)],
        capsys,
    )


def test_bench_kitti_campaign(kitti, capsys):
    codes = _campaign(
        _kitti_files(kitti, "000134", ("label_2",)),
        lambda out: [
            "bench", "kitti", "--kitti", str(kitti), "--frames", "000134", "000114",
            "--boxes", "labels", "--jobs", "1", "--out", str(out),
        ],
        capsys,
        accepted={("label_2/000134.txt", "empty")},  # no objects in the frame: valid
    )  # fmt: skip
    # bench kitti lists a bad frame in summary.json's bad_frames, scores the other, exits 1
    assert codes["label_2/000134.txt", "truncated"] == 1


def test_bench_cones_campaign(tmp_path, capsys):
    rng = np.random.default_rng(5)
    lines = ["Cones,True x,True y,True Distance,Cam x,Cam y,Cam Distance,Cam Error"]
    for i in range(6):
        tx, ty = 2.0 + 2.0 * i, rng.uniform(-2, 2)
        td, md = np.hypot(tx, ty), 1.05 * np.hypot(tx, ty)
        lines.append(f"C{i},{tx:.2f},{ty:.2f},{td:.2f},{tx * 1.05:.2f},{ty * 1.05:.2f},"
                     f"{md:.2f},{md - td:.2f}")  # fmt: skip
    table = tmp_path / "cones.csv"
    table.write_text("\n".join(lines) + "\n")
    _campaign(
        [table],
        lambda out: ["bench", "cones", str(table), "--no-figures", "--out", str(out)],
        capsys,
    )


def test_detect_campaign(tmp_path, capsys):
    image = tmp_path / "images" / "small.png"
    image.parent.mkdir()
    import cv2

    rng = np.random.default_rng(2)
    cv2.imwrite(str(image), rng.integers(0, 255, (64, 96, 3), dtype=np.uint8))
    codes = _campaign([image], lambda out: ["detect", str(image), "--out", str(out)], capsys)
    # the only image is bad: a failed run (exit 2, one line naming the file), its listing
    # kept in OUT.failed/detections.json (with more images, exit 1 and the entry's error)
    assert set(codes.values()) <= {2}, codes
    for what in ("truncated", "empty"):
        report = tmp_path / "campaign_out" / f"images_small_{what}.failed" / "detections.json"
        entry = json.loads(report.read_text())["images"][0]
        assert entry["error"] and "small.png" in entry["error"], (what, entry)


@pytest.fixture(scope="module")
def sim_folder(tmp_path_factory) -> Path:
    """3 simulated VLP-16 + pinhole captures (seed 4)."""
    from lidarcam.datasets.sim.simulator import SimSettings, simulate_captures

    out = tmp_path_factory.mktemp("campaign_sim") / "captures"
    simulate_captures(SimSettings(n_poses=3, seed=4, distance_m=(1.5, 3.0)), out, progress=False)
    return out


def test_calibrate_folder_campaign(sim_folder, tmp_path, capsys):
    folder = tmp_path / "caps"
    shutil.copytree(sim_folder, folder)
    _campaign(
        [folder / "camera.yaml", folder / "board.yaml"],
        lambda out: [
            "calibrate", "--folder", str(folder), "--no-figures", "--no-overlays",
            "--no-loo", "--out", str(out),
        ],
        capsys,
        {k: MUTATIONS[k] for k in ("truncated", "non-utf8", "empty")},
    )  # fmt: skip
    # one capture's cloud cut short: that capture's reason (here 2 of 3 left: exit 2, the
    # one line naming the capture and why)
    _campaign(
        sorted((folder / "clouds").iterdir())[:1],
        lambda out: [
            "calibrate", "--folder", str(folder), "--no-figures", "--no-overlays",
            "--no-loo", "--out", str(out),
        ],
        capsys,
        {"truncated": MUTATIONS["truncated"]},
    )  # fmt: skip


def test_intrinsics_campaign(sim_folder, tmp_path, capsys):
    board = tmp_path / "board.yaml"
    shutil.copyfile(sim_folder / "board.yaml", board)
    _campaign(
        [board],
        lambda out: [
            "intrinsics", "--images", str(sim_folder / "images"), "--board", str(board),
            "--no-progress", "--out", str(out),
        ],
        capsys,
    )  # fmt: skip


@pytest.fixture
def tiny_bag(tmp_path) -> Path:
    from lidarcam.camera import CameraModel
    from lidarcam.clouds import PointCloud
    from lidarcam.datasets.recordings import RecordingWriter

    rng = np.random.default_rng(1)
    camera = CameraModel.pinhole(np.array([[80.0, 0, 40], [0, 80.0, 30], [0, 0, 1]]), 80, 60)
    path = tmp_path / "tiny.bag"
    t0 = 1_700_000_000_000_000_000
    with RecordingWriter(path) as w:
        for i in range(3):
            stamp = t0 + i * 100_000_000
            w.camera_info("/cam/info", stamp, camera)
            w.image("/cam/image", stamp, np.full((60, 80, 3), 30 * i, np.uint8))
            cloud = PointCloud(rng.normal(0, 5, (50, 3)), {"ring": np.arange(50) % 16})
            w.cloud("/lidar", stamp + 5_000_000, cloud)
    return path


def test_info_and_extract_campaign(tiny_bag, capsys):
    mutations = {k: MUTATIONS[k] for k in ("truncated", "non-utf8", "empty")}
    _campaign([tiny_bag], lambda out: ["info", str(tiny_bag)], capsys, mutations)
    _campaign(
        [tiny_bag],
        lambda out: [
            "extract", str(tiny_bag), "--image-topic", "/cam/image", "--cloud-topic",
            "/lidar", "--mode", "frames", "--no-deskew", "--out", str(out),
        ],
        capsys,
        mutations,
    )  # fmt: skip


def test_extract_an_undecodable_message_is_its_frames_reason(tiny_bag, tmp_path, monkeypatch):
    """Not only a DataError: any exception decoding one message is that frame's reason."""
    import lidarcam.datasets.recordings.extract as extract

    real = extract.decode_sweep

    def flaky(rec, item):
        if item.index == 1:
            raise ValueError("cannot reshape array of size 7 into shape (3,)")
        return real(rec, item)

    monkeypatch.setattr(extract, "decode_sweep", flaky)
    argv = ["extract", str(tiny_bag), "--image-topic", "/cam/image", "--cloud-topic", "/lidar"]
    assert main([*argv, "--mode", "frames", "--no-deskew", "--out", str(tmp_path / "o")]) == 0
    frames = json.loads((tmp_path / "o" / "frames.json").read_text())["frames"]
    reasons = [f.get("reason") for f in frames]
    assert [f["written"] for f in frames].count(True) == len(frames) - 1
    assert any(r and r.endswith("ValueError: cannot reshape array of size 7 into shape (3,)")
               for r in reasons)  # fmt: skip
