"""lidarcam.outputs: a run's folder put in place whole (OUT.prev keeps the previous one), a
failed run leaves OUT as it was (its partial outputs in OUT.failed), an interrupt leaves
nothing, files get the umask's permissions, an --out that is a file is refused first."""

from __future__ import annotations

import os
import stat

import pytest

from lidarcam.errors import ConfigError, DataError
from lidarcam.io import write_image, write_json, write_text_atomic
from lidarcam.outputs import check_out_path, output_folder


def names(folder):
    return sorted(p.name for p in folder.iterdir())


def run(out, text, fail=None):
    """A run writing two files; ``fail`` raised between them (a half-written set)."""
    with output_folder(out) as tmp:
        assert tmp.parent == out.parent and tmp.name == f"{out.name}.tmp-{os.getpid()}"
        write_text_atomic(tmp / "a.txt", text)
        if fail is not None:
            raise fail
        write_text_atomic(tmp / "b.txt", text)


def test_success_puts_the_folder_in_place_and_keeps_the_previous_as_prev(tmp_path):
    out = tmp_path / "deep" / "out"
    run(out, "1")
    assert names(out.parent) == ["out"] and names(out) == ["a.txt", "b.txt"]
    run(out, "2")
    assert names(out.parent) == ["out", "out.prev"]
    assert (out / "a.txt").read_text() == "2" and (out / "b.txt").read_text() == "2"
    assert (out.parent / "out.prev" / "b.txt").read_text() == "1"
    run(out, "3")  # an older OUT.prev is replaced
    assert (out.parent / "out.prev" / "a.txt").read_text() == "2"
    assert names(out.parent) == ["out", "out.prev"]


def test_empty_existing_out_is_replaced_without_a_prev(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    run(out, "1")
    assert names(tmp_path) == ["out"]


def test_failure_leaves_out_untouched_and_keeps_the_partial_set_as_failed(tmp_path):
    out = tmp_path / "out"
    run(out, "1")
    with pytest.raises(DataError, match=r"^bad input \(the failed run's partial outputs are in "):
        run(out, "2", fail=DataError("bad input"))
    assert names(tmp_path) == ["out", "out.failed"]  # no temporary folder left
    assert names(out) == ["a.txt", "b.txt"] and (out / "a.txt").read_text() == "1"
    assert names(tmp_path / "out.failed") == ["a.txt"]
    assert (tmp_path / "out.failed" / "a.txt").read_text() == "2"
    run(out, "3")  # a later success removes the stale OUT.failed
    assert names(tmp_path) == ["out", "out.prev"]


def test_failure_before_anything_was_written_leaves_nothing(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(ConfigError, match="no input"), output_folder(out):
        raise ConfigError("no input")
    assert names(tmp_path) == []


def test_interrupt_removes_the_temporary_folder_and_keeps_out(tmp_path):
    out = tmp_path / "out"
    run(out, "1")
    with pytest.raises(KeyboardInterrupt):
        run(out, "2", fail=KeyboardInterrupt())
    assert names(tmp_path) == ["out"] and (out / "a.txt").read_text() == "1"


def test_files_get_the_umask_permissions(tmp_path):
    old = os.umask(0o027)
    try:
        with output_folder(tmp_path / "out") as tmp:
            write_json(tmp / "r.json", {"a": 1})
            write_image(tmp / "i.png", __import__("numpy").zeros((2, 2, 3), "uint8"))
    finally:
        os.umask(old)
    out = tmp_path / "out"
    assert stat.S_IMODE((out / "r.json").stat().st_mode) == 0o640
    assert stat.S_IMODE((out / "i.png").stat().st_mode) == 0o640
    assert stat.S_IMODE(out.stat().st_mode) == 0o750
    old = os.umask(0o002)
    try:
        assert stat.S_IMODE(write_json(tmp_path / "s.json", {}).stat().st_mode) == 0o664
    finally:
        os.umask(old)


def test_out_that_is_a_file_is_an_error_before_any_work(tmp_path):
    path = tmp_path / "results"
    path.write_text("x")
    with pytest.raises(ConfigError, match="results: exists and is a file, expected an output"):
        check_out_path(path)
    with pytest.raises(ConfigError, match="is a file"), output_folder(path):
        pytest.fail("the block must not run")
    (tmp_path / "o.prev").write_text("x")
    with pytest.raises(ConfigError, match=r"o\.prev: exists and is a file"):
        check_out_path(tmp_path / "o")
    with pytest.raises(ConfigError, match="results: is a file, cannot create the output"):
        check_out_path(path / "sub")
    assert path.read_text() == "x"


def test_out_that_is_or_holds_the_current_folder_is_refused(tmp_path, monkeypatch):
    (tmp_path / "here").mkdir()
    monkeypatch.chdir(tmp_path / "here")
    with pytest.raises(ConfigError, match="is the current folder or holds it"):
        check_out_path(".")
    with pytest.raises(ConfigError, match="is the current folder or holds it"):
        check_out_path(tmp_path)
    with pytest.raises(ConfigError, match="empty path"):
        check_out_path("")
    assert check_out_path("sub").name == "sub"


def test_unwritable_parent_is_refused(tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root writes anywhere")
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        with pytest.raises(ConfigError, match="locked: not writable"):
            check_out_path(locked / "out")
    finally:
        locked.chmod(0o700)


def test_a_bug_in_the_run_is_logged_with_where_its_outputs_went(tmp_path, caplog):
    out = tmp_path / "out"
    with pytest.raises(ZeroDivisionError):
        run(out, "1", fail=ZeroDivisionError("x"))
    assert "partial outputs are in" in caplog.text and str(out) + ".failed" in caplog.text
    assert names(tmp_path) == ["out.failed"]
