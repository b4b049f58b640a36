"""Packages whose public names import their modules on first use, so importing one module of a package loads no other."""

from __future__ import annotations

import sys
from importlib import import_module
from types import ModuleType


class LazyPackage(ModuleType):
    """A package whose names in its ``_LAZY`` table (name -> module, relative to the package) load on first use.

    A submodule with a name's own name (``.align`` for ``align``) leaves the
    name as it is when it loads, rather than putting itself in its place.
    """

    def __getattr__(self, name: str) -> object:
        table = self.__dict__.get("_LAZY", {})
        if name in table:
            return getattr(import_module(table[name], self.__name__), name)
        raise AttributeError(f"module {self.__name__!r} has no attribute {name!r}")

    def __setattr__(self, name: str, value: object) -> None:
        if isinstance(value, ModuleType) and self.__dict__.get("_LAZY", {}).get(name) == f".{name}":
            value = getattr(value, name)
        super().__setattr__(name, value)


def load_on_first_use(package: str) -> None:
    """Make the package named ``package`` a :class:`LazyPackage` (call it at the end of the package's ``__init__``)."""
    sys.modules[package].__class__ = LazyPackage
