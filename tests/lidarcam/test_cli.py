"""The ``lidarcam`` dispatcher: every subcommand loads, a broken one is an error, help is
light (no heavy library imported to build the parser)."""

from __future__ import annotations

import subprocess
import sys

import pytest

import lidarcam
from lidarcam import cli


def test_every_subcommand_is_in_the_help(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for name in ("calibrate", "intrinsics", "simulate", "fuse", "project", "detect", "bench"):
        assert name in out


def test_no_command_prints_help_and_returns_1(capsys):
    assert cli.main([]) == 1
    assert "usage: lidarcam" in capsys.readouterr().out


def test_version(capsys):
    with pytest.raises(SystemExit):
        cli.main(["--version"])
    assert capsys.readouterr().out.strip() == f"lidarcam {lidarcam.__version__}"


def test_a_subcommand_that_cannot_load_is_an_error(monkeypatch, capsys):
    broken = [*cli.SUBCOMMANDS, ("", "lidarcam.no_such_module", "add_nothing")]
    monkeypatch.setattr(cli, "SUBCOMMANDS", broken)
    assert cli.main(["--help"]) == 2
    err = capsys.readouterr().err
    assert "lidarcam: error: subcommand module lidarcam.no_such_module cannot be imported" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_a_missing_add_function_is_an_error(monkeypatch):
    monkeypatch.setattr(cli, "SUBCOMMANDS", [("", "lidarcam.fusion.cli", "add_nothing")])
    with pytest.raises(lidarcam.LidarcamError, match="lidarcam.fusion.cli has no function"):
        cli.build_parser()


def test_building_the_parser_imports_nothing_heavy():
    code = (
        "import sys, lidarcam.cli; lidarcam.cli.build_parser(); "
        "print(sorted(m for m in ('matplotlib', 'onnxruntime', 'open3d', 'cv2', 'rosbags') "
        "if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_the_faces_import_nothing_heavy():
    """``import lidarcam`` and ``import lidarcam.fusion`` (the public faces) load neither
    OpenCV nor matplotlib; the core not even scipy."""
    code = (
        "import sys, lidarcam; core = sorted(m for m in ('cv2', 'matplotlib', 'scipy') "
        "if m in sys.modules); import lidarcam.fusion; "
        "fusion = sorted(m for m in ('cv2', 'matplotlib', 'onnxruntime', 'open3d') "
        "if m in sys.modules); print(core, fusion)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[] []"


def test_an_unexpected_exception_is_one_line_with_a_pointer_to_verbose(monkeypatch, capsys):
    from lidarcam.fusion import cli as fusion_cli

    def boom(_args):
        raise ZeroDivisionError("division by zero\nsecond line")

    monkeypatch.setattr(fusion_cli, "run_project", boom)
    argv = ["project", "--kitti", "x", "--frame", "1", "--out", "o"]
    assert cli.main(argv) == 3
    err = capsys.readouterr().err.strip()
    assert err == (
        "lidarcam project: internal error: ZeroDivisionError: division by zero "
        "(a bug; run with -v for the traceback and report it)"
    )
    assert cli.main(["-v", *argv]) == 3
    assert "Traceback" in capsys.readouterr().err
