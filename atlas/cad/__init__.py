"""A designed gear train as a 3D model: STEP for CAD, binary glTF for the browser, STL.

The layout (:mod:`atlas.cad.layout`) needs no CAD library; the solids (:mod:`atlas.cad.solids`)
and the clash check (:mod:`atlas.cad.clash`) need the optional extra
``pip install 'grm-atlas[cad]'`` (build123d on OCP, py_gearworks), imported only when a model is
built. docs/CAD.md describes the model and its assumptions."""
from __future__ import annotations

from ..model import GRMError
from .layout import CadLayoutError

INSTALL = "pip install 'grm-atlas[cad]'"


class CadUnavailable(GRMError):
    """The CAD extra is not installed."""


def _require():
    try:
        import build123d  # noqa: F401
        import py_gearworks  # noqa: F401
    except ImportError as exc:
        raise CadUnavailable(f"the 3D model needs the CAD extra ({exc.name} is missing): {INSTALL}") from None


def build_model(saved: dict, design: int = 1, *, face_width: float | None = None):
    """The solids of design ``design`` (its rank) of a saved ``grm-atlas gears --format json``:
    an :class:`atlas.cad.solids.Model` (``parts``, ``meshes``, ``write(path)``)."""
    _require()
    from .solids import build

    return build(saved, design, face_width=face_width)


def check_clashes(model, progress=None) -> list:
    """The clashes of a model by the CAD kernel (:func:`atlas.cad.clash.clashes`)."""
    _require()
    from .clash import clashes

    return clashes(model.parts, model.meshes, progress=progress)


def glb_bytes(saved: dict, design: int = 1, *, face_width: float | None = None) -> bytes:
    """The binary glTF of one design, for a viewer."""
    import os
    import tempfile

    model = build_model(saved, design, face_width=face_width)
    fd, path = tempfile.mkstemp(suffix=".glb")
    os.close(fd)
    try:
        model.write(path)
        with open(path, "rb") as f:
            return f.read()
    finally:
        os.unlink(path)





REQUEST_KEYS = ("pattern", "jump_over", "share", "bevel", "spur", "modules", "length", "teeth", "max_idlers")


def example_request(name: str) -> dict:
    """The gear search a shipped example names for its model (its ``gear_request``), as keyword
    arguments of :func:`atlas.gears.run.run`; empty when it names none."""
    import json
    from importlib import resources

    raw = json.loads((resources.files("atlas.data.examples") / f"{name}.json").read_text())
    req = raw.get("gear_request") or {}
    out = {}
    for k in REQUEST_KEYS:
        if k in req:
            v = req[k]
            out[k] = tuple(v) if isinstance(v, list) else v
    return out
__all__ = ["build_model", "check_clashes", "glb_bytes", "example_request", "CadUnavailable", "CadLayoutError", "INSTALL"]
