"""``lidarcam simulate``'s output folder: refused when it holds a simulation, replaced whole
with --overwrite (the earlier run kept as OUT.prev), untouched by a failed run."""

from __future__ import annotations

from lidarcam.cli import main


def test_simulate_overwrite_moves_the_earlier_run_to_prev(tmp_path, capsys):
    out = tmp_path / "sim"
    argv = ["-q", "simulate", "--poses", "1", "--no-images", "--out", str(out)]
    assert main([*argv, "--seed", "1"]) == 0
    first = (out / "ground_truth.yaml").read_bytes()
    assert main([*argv, "--seed", "2"]) == 2  # no --overwrite
    assert "already holds captures" in capsys.readouterr().err
    assert main([*argv, "--seed", "2", "--noise", "3", "--overwrite"]) == 2  # bad setting
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sim"]
    assert (out / "ground_truth.yaml").read_bytes() == first
    assert main([*argv, "--seed", "2", "--overwrite"]) == 0
    assert (tmp_path / "sim.prev" / "ground_truth.yaml").read_bytes() == first
    assert (out / "ground_truth.yaml").read_bytes() != first
    assert b"tmp-" not in (out / "simulation.yaml").read_bytes()
