"""YAML reading with limits: plain YAML, OpenCV ``%YAML:1.0`` FileStorage files and ROS
``camera_info`` echoes (``rostopic echo`` / ``ros2 topic echo``, trailing ``---`` included).

Every file goes through :func:`lidarcam.text_io.read_text` (size, UTF-8, lines), then one
composer that refuses, with a one-line :class:`DataError` naming the file and the position:

- nesting deeper than ``limits().max_yaml_depth`` (no RecursionError);
- more than ``limits().max_yaml_nodes`` nodes once aliases are expanded ("billion laughs"),
  and aliases that refer to themselves;
- a key repeated in one mapping (YAML would keep the last one silently);
- more than one non-empty document;
- any parser error, condensed to ``FILE: not valid YAML at line L, column C: what``.

OpenCV matrices (``!!opencv-matrix``) read as mappings ``{rows, cols, dt, data}``, as ROS
``camera_calibration`` writes them in plain YAML.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

from lidarcam.errors import DataError
from lidarcam.limits import limits
from lidarcam.text_io import read_text

PathLike = str | os.PathLike
_OPENCV_HEADER = re.compile(r"\A\s*%YAML[: ]1\.0[^\n]*\n")
_OPENCV_TAGS = ("tag:yaml.org,2002:opencv-matrix", "tag:yaml.org,2002:opencv-nd-matrix")


def _mark(mark) -> str:
    return f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else "?"


def _loader_class():
    import yaml

    class LimitedLoader(yaml.SafeLoader):
        """SafeLoader composing under the depth / node limits (see the module docstring)."""

        source = "YAML"
        max_depth = 100
        max_nodes = 1_000_000

        def __init__(self, stream):
            super().__init__(stream)
            self.depth = 0
            self.expanded = 0

        def compose_node(self, parent, index):
            self.depth += 1
            try:
                if self.depth > self.max_depth:
                    mark = self.peek_event().start_mark
                    raise DataError(
                        f"{self.source}: {_mark(mark)}: YAML nested deeper than "
                        f"{self.max_depth} levels (limit max_yaml_depth)"
                    )
                return super().compose_node(parent, index)
            finally:
                self.depth -= 1

        def compose_document(self):
            node = super().compose_document()
            self.expanded += count_expanded_nodes(node, self.max_nodes - self.expanded, self.source)
            return node

    for tag in _OPENCV_TAGS:
        LimitedLoader.add_constructor(tag, LimitedLoader.construct_yaml_map)
    return LimitedLoader


def count_expanded_nodes(root, budget: int, source: str) -> int:
    """Nodes of a composed YAML graph with aliases expanded (iterative, memoised).

    Raises DataError when the count exceeds ``budget``, for a self-referring alias and for a
    key repeated in one mapping.
    """
    import yaml

    memo: dict[int, int] = {}
    open_nodes: set[int] = set()
    stack: list[tuple[Any, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        key = id(node)
        if isinstance(node, yaml.SequenceNode):
            children = node.value
        elif isinstance(node, yaml.MappingNode):
            children = [x for pair in node.value for x in pair]
        else:
            children = []
        if done:
            open_nodes.discard(key)
            memo[key] = 1 + sum(memo[id(c)] for c in children)
            if memo[key] > budget:
                raise DataError(
                    f"{source}: {_mark(node.start_mark)}: more than {budget} YAML nodes once "
                    "aliases are expanded (limit max_yaml_nodes)"
                )
            continue
        if key in memo:
            continue
        if key in open_nodes:
            raise DataError(f"{source}: {_mark(node.start_mark)}: a YAML alias refers to itself")
        open_nodes.add(key)
        if isinstance(node, yaml.MappingNode):
            _check_unique_keys(node, source)
        stack.append((node, True))
        stack.extend((c, False) for c in children)
    return memo[id(root)]


def _check_unique_keys(node, source: str) -> None:
    import yaml

    seen: dict[str, Any] = {}
    for k, _ in node.value:
        if not isinstance(k, yaml.ScalarNode) or k.value == "<<":
            continue
        if k.value in seen:
            raise DataError(
                f"{source}: {_mark(k.start_mark)}: key {k.value[:40]!r} repeats the one at "
                f"{_mark(seen[k.value].start_mark)}"
            )
        seen[k.value] = k


def parse_yaml(text: str, source: str = "YAML") -> Any:
    """Parse YAML text under the limits; ``source`` names it in errors. None when empty."""
    import yaml

    lim = limits()
    if _OPENCV_HEADER.match(text):  # OpenCV FileStorage: not a YAML 1.1 directive
        text = re.sub(r"\A(\s*)%", r"\1#%", text, count=1)  # a comment: lines stay
    loader_class = _loader_class()
    loader_class.source = source
    loader_class.max_depth = lim.max_yaml_depth
    loader_class.max_nodes = lim.max_yaml_nodes
    documents = []
    loader = None
    try:
        loader = loader_class(text)
        while loader.check_data():
            documents.append(loader.get_data())
    except yaml.reader.ReaderError as exc:
        line = text.count("\n", 0, exc.position) + 1
        raise DataError(
            f"{source}: not valid YAML at line {line}: character "
            f"U+{int(exc.character) if isinstance(exc.character, int) else ord(exc.character):04X}"
            f" ({exc.reason})"
        ) from None
    except yaml.MarkedYAMLError as exc:
        raise DataError(f"{source}: {condense_yaml_error(exc)}") from None
    except yaml.YAMLError as exc:
        raise DataError(f"{source}: not valid YAML: {' '.join(str(exc).split())}") from None
    except RecursionError:
        raise DataError(
            f"{source}: YAML nested too deeply to read (limit max_yaml_depth = "
            f"{lim.max_yaml_depth})"
        ) from None
    finally:
        if loader is not None:
            loader.dispose()
    documents = [d for d in documents if d is not None]
    if len(documents) > 1:
        raise DataError(
            f"{source}: {len(documents)} YAML documents (separated by '---'), expected one "
            "(an echo of several messages? keep one)"
        )
    return documents[0] if documents else None


def condense_yaml_error(exc) -> str:
    """A PyYAML error as one line: ``not valid YAML at line L, column C: context, problem``."""
    mark = exc.problem_mark or exc.context_mark
    words = ", ".join(
        " ".join(str(part).split()) for part in (exc.context, exc.problem) if part
    ) or " ".join(str(exc).split())
    return f"not valid YAML at {_mark(mark)}: {words}"


def read_yaml(path: PathLike) -> Any:
    """Read a YAML file: plain YAML, OpenCV ``%YAML:1.0`` FileStorage (matrices as
    ``{rows, cols, dt, data}`` mappings) or a ROS message echo (trailing ``---``).

    Raises:
        DataError: missing, too large, not UTF-8, invalid YAML, over the YAML limits; one
            line naming the file (and the line and column where there is one).
    """
    path = Path(path)
    return parse_yaml(read_text(path, "file"), str(path))
