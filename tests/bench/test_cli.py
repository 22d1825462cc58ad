"""The bench commands: ``lidarcam bench cones`` and ``lidarcam bench kitti``."""

from __future__ import annotations

import json

from conftest import SAMPLES

from lidarcam.cli import main
from lidarcam.datasets.cones import read_cone_table


def test_cones_command_writes_outputs_and_prints_table(cones, tmp_path, rng, capsys):
    path = tmp_path / "t.csv"
    path.write_text("\n".join([cones.HEADER, *cones.clean_rows(rng)]) + "\n")
    out = tmp_path / "out"
    assert main(["bench", "cones", str(path), "--out", str(out), "--bins", "0,8"]) == 0
    printed = capsys.readouterr().out
    assert printed.splitlines()[0].split()[:3] == ["sensor", "n", "mean|e|"]
    assert "findings: 0" in printed
    assert "0-8 m: Cam" in printed and ">= 8 m: Cam" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert [b["min_m"] for b in summary["sensors"]["Cam"]["by_distance"]] == [0, 8]
    assert json.loads((out / "settings.json").read_text())["bins_m"] == [0, 8]
    assert {p.name for p in out.iterdir()} >= {
        "summary.json", "settings.json", "cones_long.csv", "errors_by_distance.png",
        "top_view.png",
    }  # fmt: skip
    long = read_cone_table(out / "cones_long.csv")
    assert long.layout == "long" and len(long.records) == 8


def test_cones_command_bad_table_is_a_one_line_error(tmp_path, capsys):
    path = tmp_path / "bad.tsv"
    path.write_text("Cones\tTrue Distance\tZed Distance\nA\t2\tabc\n")
    assert main(["bench", "cones", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "bad.tsv: line 2, column 3 ('Zed Distance'): 'abc' is not a number" in err
    assert not (tmp_path / "o").exists()  # nothing half-written


def test_cones_command_bad_settings(cones, tmp_path, rng, capsys):
    path = tmp_path / "t.csv"
    path.write_text("\n".join([cones.HEADER, *cones.clean_rows(rng)]) + "\n")
    assert main(["bench", "cones", str(path), "--out", str(tmp_path / "o"), "--bins", "5,1"]) == 2
    assert "bins_m must be strictly increasing" in capsys.readouterr().err


def test_kitti_command_writes_summary_csv_and_figure(tmp_path, capsys):
    # --jobs defaults to the CPU count: frames in worker processes where there are 2+ CPUs
    assert main(["bench", "kitti", "--kitti", str(SAMPLES / "kitti"), "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary["lidar"]["by_distance"]) == {"0-10", "10-20", "20-40", "40+"}
    assert (tmp_path / "objects.csv").read_text().startswith("frame,class,")
    assert (tmp_path / "distance_error.png").exists()
    printed = capsys.readouterr().out
    assert printed.startswith(f"{summary['n_evaluated']} scored objects of")
    assert "LiDAR:" in printed and "40+ m" in printed


def test_kitti_command_rejects_a_box_file(tmp_path, capsys):
    args = ["bench", "kitti", "--kitti", str(SAMPLES / "kitti"), "--boxes", "b.txt"]
    assert main([*args, "--out", str(tmp_path)]) == 2
    assert "--boxes must be 'labels'" in capsys.readouterr().err


def test_kitti_command_in_worker_processes_equals_one_process(tmp_path):
    base = ["bench", "kitti", "--kitti", str(SAMPLES / "kitti")]
    for jobs in ("1", "2"):
        assert main([*base, "--jobs", jobs, "--out", str(tmp_path / jobs)]) == 0
    one, two = (json.loads((tmp_path / j / "summary.json").read_text()) for j in ("1", "2"))
    assert one == two and one["frames"] == ["000114", "000134"]
    assert (tmp_path / "1" / "objects.csv").read_text() == (
        tmp_path / "2" / "objects.csv"
    ).read_text()
    assert main([*base, "--jobs", "0", "--out", str(tmp_path / "0")]) == 2


def test_cones_failed_run_keeps_the_previous_outputs_whole(cones, tmp_path, rng, capsys):
    good = tmp_path / "t.csv"
    good.write_text("\n".join([cones.HEADER, *cones.clean_rows(rng)]) + "\n")
    bad = tmp_path / "bad.tsv"
    bad.write_text("Cones\tTrue Distance\tZed Distance\nA\t2\tabc\n")
    out = tmp_path / "out"
    assert main(["bench", "cones", str(good), "--out", str(out), "--no-figures"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert main(["bench", "cones", str(bad), "--out", str(out)]) == 2
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.tsv", "out", "t.csv"]
    assert main(["bench", "cones", str(good), "--out", str(out), "--no-figures"]) == 0
    assert {p.name: p.read_bytes() for p in (tmp_path / "out.prev").iterdir()} == before
    capsys.readouterr()
    assert main(["bench", "cones", str(good), "--out", str(good)]) == 2
    assert "t.csv: exists and is a file" in capsys.readouterr().err


def test_kitti_command_exit_status_says_whether_frames_were_skipped(tmp_path, capsys):
    """A frame that cannot be read: listed, the others scored, exit 1; none readable: 2."""
    import shutil

    root = tmp_path / "kitti"
    shutil.copytree(SAMPLES / "kitti", root)
    sweeps = sorted((root / "training" / "velodyne").glob("*.bin"))
    with open(sweeps[0], "ab") as f:
        f.write(b"\0" * 6)  # not a multiple of 16 bytes
    args = ["bench", "kitti", "--kitti", str(root), "--jobs", "1"]
    assert main([*args, "--out", str(tmp_path / "one")]) == 1
    summary = json.loads((tmp_path / "one" / "summary.json").read_text())
    assert [b["frame"] for b in summary["bad_frames"]] == [sweeps[0].stem]
    assert f"1 of {len(sweeps)} frames skipped: {sweeps[0].stem}" in capsys.readouterr().err
    for sweep in sweeps[1:]:
        with open(sweep, "ab") as f:
            f.write(b"\0" * 6)
    assert main([*args, "--out", str(tmp_path / "none")]) == 2
    assert "none of the" in capsys.readouterr().err
