"""One output folder per run, put in place whole or not at all.

A command writes into a temporary folder ``OUT.tmp-<pid>`` beside ``OUT``
(:func:`output_folder`); only when the run succeeds is the set renamed into place:

- an existing ``OUT`` is moved to ``OUT.prev`` (an older ``OUT.prev`` is deleted), then
  the temporary folder becomes ``OUT``; a stale ``OUT.failed`` is removed;
- a run that fails with an exception leaves ``OUT`` untouched; what it wrote before
  failing (e.g. calibrate's ``report.json`` naming the rejected captures) is kept as
  ``OUT.failed`` (replacing an older one), or nothing at all when it wrote nothing;
- an interrupt (``KeyboardInterrupt``, ``SystemExit``) removes the temporary folder.

So ``OUT`` always holds the files of one complete run, never a mix of two.
:func:`check_out_path` is the early check, done before any work: ``OUT`` (and the
names beside it) must not be an existing file, nor the current folder or one holding it.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

from lidarcam.errors import ConfigError, LidarcamError

log = logging.getLogger(__name__)

__all__ = ["check_out_path", "output_folder"]


def _siblings(out: Path) -> dict[str, Path]:
    return {s: out.with_name(f"{out.name}.{s}") for s in ("prev", "failed")}


def check_out_path(out: str | os.PathLike) -> Path:
    """Check that ``out`` can become an output folder; returns it as a Path.

    A path ending in ``..`` is returned resolved (its siblings need a name).
    Raises ConfigError (one line naming the path) when ``out``, ``out.prev`` or
    ``out.failed`` is an existing file, when ``out`` is the current folder or holds it,
    or when its parent is a file or not writable.
    """
    if str(out).strip() == "":
        raise ConfigError("output folder: empty path")
    out = Path(out)
    resolved = out.resolve()
    cwd = Path.cwd().resolve()
    if resolved == cwd or resolved in cwd.parents:
        raise ConfigError(
            f"{out}: is the current folder or holds it; give a new folder for the outputs "
            "(the previous outputs are moved to OUT.prev)"
        )
    if out.name in ("", ".", ".."):
        out = resolved
    for path in (out, *_siblings(out).values()):
        if path.exists() and not path.is_dir():
            raise ConfigError(f"{path}: exists and is a file, expected an output folder")
    parent = next((p for p in resolved.parents if p.exists()), None)
    if parent is not None and not parent.is_dir():
        raise ConfigError(f"{parent}: is a file, cannot create the output folder {out} in it")
    if parent is not None and not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"{parent}: not writable, cannot create the output folder {out}")
    return out


def _remove(path: Path) -> None:
    if path.is_symlink() or path.is_file():
        path.unlink()
    elif path.exists():
        shutil.rmtree(path)


def _keep_failed(out: Path, tmp: Path, exc: Exception) -> None:
    """A failed run: keep what it wrote as ``OUT.failed`` (or nothing); OUT untouched. A
    LidarcamError's one-line message gets where the partial outputs went."""
    if not tmp.exists():
        return
    if not any(tmp.iterdir()):
        tmp.rmdir()
        return
    failed = _siblings(out)["failed"]
    _remove(failed)
    os.rename(tmp, failed)
    note = f"the failed run's partial outputs are in {failed}; {out} is unchanged"
    if isinstance(exc, LidarcamError) and len(exc.args) == 1 and isinstance(exc.args[0], str):
        exc.args = (f"{exc.args[0]} ({note})",)
    else:
        log.warning("%s", note)


def _commit(out: Path, tmp: Path) -> None:
    """Success: OUT -> OUT.prev (older OUT.prev deleted), tmp -> OUT."""
    sib = _siblings(out)
    moved = False
    if out.exists():
        if out.is_dir() and not out.is_symlink() and not any(out.iterdir()):
            out.rmdir()
        else:
            _remove(sib["prev"])
            os.rename(out, sib["prev"])
            moved = True
    try:
        os.rename(tmp, out)
    except OSError:
        if moved and not out.exists():
            os.rename(sib["prev"], out)  # put the previous results back
        raise
    _remove(sib["failed"])
    if moved:
        log.info("%s: previous outputs moved to %s", out, sib["prev"])


@contextlib.contextmanager
def output_folder(out: str | os.PathLike) -> Iterator[Path]:
    """Yield a fresh temporary folder ``OUT.tmp-<pid>`` beside ``out``; rename it to
    ``out`` when the block succeeds (the previous ``out`` becomes ``out.prev``).

    On an exception ``out`` is left as it was: the partial outputs, if any, are kept as
    ``out.failed`` and the exception propagates; on an interrupt they are removed. Paths
    written into reports should name ``out``, not the temporary folder::

        with output_folder(args.out) as tmp:
            write_json(tmp / "report.json", report)
    """
    out = check_out_path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f"{out.name}.tmp-{os.getpid()}")
    _remove(tmp)  # left by a killed run that had the same pid
    tmp.mkdir()
    try:
        yield tmp
    except Exception as exc:
        _keep_failed(out, tmp, exc)
        raise
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _commit(out, tmp)
