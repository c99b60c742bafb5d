"""grm-atlas: topological and kinematic design of geared robot manipulators (Chen & Huang 2001).

The public Python API (docs/API.md)::

    import atlas
    with atlas.open("db/atlas.sqlite") as a:
        for grm in a.grms(dof=3, pattern="x x x / 0 0 x / 0 x 0"):
            print(grm.key, grm.A)

``atlas.open``, ``atlas.load_grm``, ``atlas.example``, ``atlas.analyze``, ``atlas.design``,
``atlas.gears``, ``atlas.enumerate``; the classes ``Atlas``, ``GRM`` and the one exception class
``AtlasError``. Importing the package loads none of sympy, SQLAlchemy, networkx or the enumerator:
each is imported on first use.

``atlas.enumerate``, ``atlas.design`` and ``atlas.gears`` are also the modules of those names
(``atlas.gears.run``, ``from atlas.enumerate import GRMRecord``): calling one calls the API
function (:func:`atlas.api.enumerate_atlas`, :func:`atlas.api.design`, :func:`atlas.api.gears`).
"""
from __future__ import annotations

import importlib
import sys
import types
from typing import TYPE_CHECKING

from .api import (GRM, Atlas, AtlasError, DesignMatch, Designs, Evaluation, GearTrains, Record, analyze, example, load_grm,
                  open_atlas)

if TYPE_CHECKING:
    from .api import design, enumerate_atlas as enumerate, gears  # noqa: F401

open = open_atlas

# a module of the package that is also an API function: module name -> the function's name in atlas.api
_CALLABLE = {"enumerate": "enumerate_atlas", "design": "design", "gears": "gears"}


class _CallableModule(types.ModuleType):
    """A submodule that the API also calls (``atlas.enumerate(3, 10)``): the module's own
    attributes as before, and calling it calls the API function."""

    def __call__(self, *args, **kwargs):
        from . import api

        return getattr(api, _CALLABLE[self.__name__.rpartition(".")[2]])(*args, **kwargs)


class _Package(types.ModuleType):
    def __setattr__(self, name, value):
        # the import system records a submodule on its package: those of _CALLABLE become callable
        if name in _CALLABLE and type(value) is types.ModuleType:
            value.__class__ = _CallableModule
        super().__setattr__(name, value)


def __getattr__(name: str):
    if name in _CALLABLE:  # imported on first use (the enumerator loads pynauty, the store SQLAlchemy)
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


sys.modules[__name__].__class__ = _Package
for _name in _CALLABLE:  # already imported (by a module imported above)
    if f"{__name__}.{_name}" in sys.modules:
        setattr(sys.modules[__name__], _name, sys.modules[f"{__name__}.{_name}"])

__all__ = ["open", "load_grm", "example", "analyze", "design", "gears", "enumerate", "Atlas", "GRM", "AtlasError",
           "Record", "Evaluation", "Designs", "DesignMatch", "GearTrains"]
