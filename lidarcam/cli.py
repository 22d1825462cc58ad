"""The ``lidarcam`` command: one thin dispatcher.

Each subcommand lives beside the library code it calls, in a ``cli`` module of its package
that defines ``add_<name>(subparsers)``; the handler parses, calls one library function and
writes its result. Packages are imported only to build the parser (they import nothing
heavy at module level), so ``lidarcam --help`` stays fast. A subcommand whose module cannot
be imported is an error (a one-line message, exit code 2), never silently left out.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import sys
import traceback

from lidarcam import __version__
from lidarcam.errors import LidarcamError

log = logging.getLogger("lidarcam")

# (group, module, function): each function adds its subcommand to the subparsers of the
# group ("" = top level, "bench" = `lidarcam bench ...`).
SUBCOMMANDS = [
    ("", "lidarcam.calibration.cli", "add_calibrate"),
    ("", "lidarcam.calibration.plan_cli", "add_plan"),
    ("", "lidarcam.calibration.intrinsics_cli", "add_intrinsics"),
    ("", "lidarcam.datasets.sim.cli", "add_simulate"),
    ("", "lidarcam.fusion.cli", "add_fuse"),
    ("", "lidarcam.fusion.cli", "add_project"),
    ("", "lidarcam.detectors.cli", "add_detect"),
    ("", "lidarcam.datasets.recordings.cli", "add_info"),
    ("", "lidarcam.calibration.recordings_cli", "add_extract"),
    ("bench", "lidarcam.bench.cli", "add_bench_kitti"),
    ("bench", "lidarcam.bench.cli", "add_bench_cones"),
]
GROUPS = {"bench": "benchmarks: range error against labels or tape-measured tables"}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lidarcam",
        description="Camera-LiDAR calibration, fusion and range benchmarks from plain files.",
    )
    parser.add_argument("--version", action="version", version=f"lidarcam {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    parser.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    groups = {"": subparsers}
    for name, help_text in GROUPS.items():
        group = subparsers.add_parser(name, help=help_text, description=help_text)
        groups[name] = group.add_subparsers(dest="bench_command", metavar="BENCHMARK")
    for group_name, module_name, function in SUBCOMMANDS:
        add_subcommand(groups[group_name], module_name, function)
    return parser


def add_subcommand(subparsers, module_name: str, function: str) -> None:
    """Call ``module_name.function(subparsers)``; a subcommand that cannot load is an error.

    Raises:
        LidarcamError: the module fails to import or has no such function (a broken
            install or a bad ``SUBCOMMANDS`` entry), naming both.
    """
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise LidarcamError(f"subcommand module {module_name} cannot be imported ({exc})") from exc
    add = getattr(module, function, None)
    if add is None:
        raise LidarcamError(f"subcommand module {module_name} has no function {function}")
    add(subparsers)


def expanded_glob_hint(argv: list[str], extras: list[str]) -> str | None:
    """The message for an unquoted glob that the shell expanded, or None.

    ``--clouds pcd/*.pcd`` without quotes reaches the program as ``--clouds pcd/a.pcd
    pcd/b.pcd ...``: the option keeps the first path and the others are left over
    (``extras``, the arguments argparse could not place). When the words that follow an
    option are existing paths and all but the first are left over, the message names the
    option, how many paths it got, and the quoted pattern to give instead (their common
    start and end around a ``*``). Every subcommand gets it: :func:`main` runs it on the
    words argparse leaves.

    Args:
        argv: the command-line words (without the program name).
        extras: the words argparse could not place (``parse_known_args``).
    """
    left = set(extras)
    for k, word in enumerate(argv):
        if not word.startswith("--"):
            continue
        option, _, inline = word.partition("=")
        values = [inline] if inline else []
        for following in argv[k + 1 :]:
            if following.startswith("-"):
                break
            values.append(following)
        if len(values) < 2 or not set(values[1:]) <= left:
            continue
        if not all(os.path.exists(v) for v in values):  # a shell expands to existing paths
            continue
        start = os.path.commonprefix(values).rstrip("0123456789")  # pose1, pose10 -> pose
        end = os.path.commonprefix([v[len(start) :][::-1] for v in values])[::-1]
        end = end.lstrip("0123456789")
        return (
            f"{option} got {len(values)} paths ({values[0]}, {values[1]}, ...): the shell "
            f"expanded an unquoted glob; quote it: {option} '{start}*{end}'"
        )
    return None


def main(argv: list[str] | None = None) -> int:
    try:
        parser = build_parser()
    except LidarcamError as exc:
        print(f"lidarcam: error: {exc}", file=sys.stderr)
        return 2
    argv = sys.argv[1:] if argv is None else list(argv)
    args, extras = parser.parse_known_args(argv)
    if extras:
        hint = expanded_glob_hint(argv, extras)
        if hint:
            name = " ".join(filter(None, (args.command, getattr(args, "bench_command", None))))
            print(f"lidarcam {name}: error: {hint}", file=sys.stderr)
            return 2
        args = parser.parse_args(argv)  # argparse's own message and exit code 2
    level = logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    name = " ".join(filter(None, (args.command, getattr(args, "bench_command", None))))
    try:
        return int(args.func(args) or 0)
    except LidarcamError as exc:
        print(f"lidarcam {name}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"lidarcam {name}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug, not bad input: one line, the traceback with -v
        if args.verbose:
            traceback.print_exc()
        first = (str(exc).strip().splitlines() or [""])[0]
        print(
            f"lidarcam {name}: internal error: {type(exc).__name__}: {first} "
            "(a bug; run with -v for the traceback and report it)",
            file=sys.stderr,
        )
        return 3


if __name__ == "__main__":
    sys.exit(main())
