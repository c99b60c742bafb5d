"""Stand-ins for imports that are done at first use, so that a light command (``grm-atlas
counts``) does not pay for sympy, pynauty and the enumerator it never calls."""
from __future__ import annotations

import importlib


class lazy_module:
    """``lazy_module("sympy")`` behaves as the module ``sympy`` once an attribute is read."""

    def __init__(self, name: str):
        self._name = name
        self._module = None

    def __getattr__(self, attr):
        mod = self._module
        if mod is None:
            mod = self._module = importlib.import_module(self._name)
        return getattr(mod, attr)


def lazy_attr(module: str, name: str):
    """A callable standing for ``from module import name`` (a function or a class to call)."""

    def call(*args, **kwargs):
        return getattr(importlib.import_module(module), name)(*args, **kwargs)

    call.__name__ = call.__qualname__ = name
    return call
