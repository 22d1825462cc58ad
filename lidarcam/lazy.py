"""Package faces whose public names load on first use (:pep:`562`).

A face lists ``{public name: module of the package that defines it}`` and gets a module
``__getattr__`` and ``__dir__``: importing the package stays cheap (building the ``lidarcam``
parser imports several faces), and a name's module is imported the first time it is used.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping


def lazy_exports(
    package: str, where: Mapping[str, str]
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for the face of ``package`` (its ``__name__``).

    Args:
        package: the package's dotted name.
        where: public name -> the module of ``package`` (relative name) that defines it.
    """

    def __getattr__(name: str):
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        setattr(sys.modules[package], name, value)  # the next lookup is a plain attribute
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(where))

    return __getattr__, __dir__
