"""3D models of saved gear-train designs for the browser: the report's cards and the served GRM
pages show each design's glTF (GLB) in the vendored ``<model-viewer>`` (atlas/data/model-viewer/,
its UMD build, which bundles three.js and needs no network; scripts/vendor_viewer.sh re-fetches it).

A design is named ``SAVED.json`` (every design of a saved ``grm-atlas gears --format json``) or
``SAVED.json#N`` (its design of rank N). The GLB comes from a ``make_glb(saved, rank) -> bytes``
callable, by default :func:`atlas.cad.glb_bytes` (the optional extra ``[cad]``, imported only
when a model is built)."""
from __future__ import annotations

import base64
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable

from .model import GRM, GRMError

VIEWER_DIR = Path(__file__).resolve().parent / "data" / "model-viewer"
VIEWER_JS = "model-viewer-umd.min.js"
VIEWER_FILES = (VIEWER_JS, "LICENSE")
GLB_TYPE = "model/gltf-binary"
CAD_HINT = "pip install 'grm-atlas[cad]'"

MakeGLB = Callable[[dict, int], bytes]


@dataclass(frozen=True)
class DesignModel:
    """One design's 3D model: the canonical key of its GRM, its rank in the saved file, a caption
    (rank and teeth) and the GLB bytes."""
    key: str
    rank: int
    caption: str
    glb: bytes
    source: str  # the --design argument it came from, for messages

    @property
    def name(self) -> str:
        """The file stem: ``<KEY>-<rank>`` (``3d/<KEY>-<rank>.glb`` in a report)."""
        return f"{self.key}-{self.rank}"


def default_glb(saved: dict, rank: int) -> bytes:
    """:func:`atlas.cad.glb_bytes`, imported here so that nothing else needs the CAD extra."""
    try:
        from .cad import glb_bytes
    except ImportError:
        raise GRMError(f"3D models need the CAD extra: {CAD_HINT}") from None
    return glb_bytes(saved, rank)


def parse_spec(spec: str) -> tuple[Path, int | None]:
    """``FILE`` -> (FILE, None), ``FILE#N`` -> (FILE, N). A file whose own name has a '#' is
    taken whole when it exists."""
    path = Path(spec)
    if "#" not in spec or path.is_file():
        return path, None
    head, _, tail = spec.rpartition("#")
    if not tail.isdigit() or int(tail) < 1:
        raise GRMError(f"--design {spec}: after '#' comes a design rank (1, 2, ...), not '{tail}'")
    return Path(head), int(tail)


def read_saved(spec: str) -> tuple[dict, list[int]]:
    """The saved gears JSON named by ``spec`` and the ranks of the designs it asks for."""
    path, rank = parse_spec(spec)
    from .gears.schematic import read_json

    try:
        obj = read_json(path)
    except GRMError as exc:
        raise GRMError(f"--design {spec}: {exc}") from None
    if not isinstance(obj, dict) or not isinstance(obj.get("designs"), list) or not isinstance(obj.get("grm"), dict):
        raise GRMError(f"--design {spec}: not a saved `grm-atlas gears --format json` (it needs 'grm' and 'designs' keys)")
    ranks = [d.get("rank") for d in obj["designs"] if isinstance(d, dict)]
    if rank is not None:
        if rank not in ranks:
            span = f"{min(ranks)}..{max(ranks)}" if ranks else "none"
            raise GRMError(f"--design {spec}: {path} has no design of rank {rank} (ranks {span})")
        return obj, [rank]
    if not ranks:
        raise GRMError(f"--design {spec}: {path} holds no design")
    return obj, ranks


def saved_key(saved: dict, spec: str) -> str:
    """The canonical key of the saved design's GRM (the atlas's key for the same mechanism)."""
    from .canonical import analyse, canonicalize

    try:
        grm = GRM.from_json(saved["grm"])
    except GRMError as exc:
        raise GRMError(f"--design {spec}: its 'grm': {exc}") from None
    return canonicalize(analyse(grm)).key


def caption(design: dict) -> str:
    """'design 1: 180 teeth; 7-8 36/18, 7-6 18/18 bevel, ...': rank, total teeth, each pair's
    teeth (idlers in brackets) with its kind when not an external spur pair."""
    parts = []
    for p in design.get("pairs") or []:
        a, b = p["pair"]
        teeth = "/".join(str(t) for t in p["teeth"])
        idlers = p.get("idler_teeth") or []
        if idlers:
            teeth += " (idlers " + "/".join(str(t) for t in idlers) + ")"
        kind = p.get("kind")
        parts.append(f"{a}-{b} {teeth}" + (f" {kind}" if kind and kind != "external" else ""))
    total = design.get("total_teeth")
    head = f"design {design.get('rank')}" + (f": {total} teeth" if total is not None else "")
    return head + ("; " + ", ".join(parts) if parts else "")


@dataclass(frozen=True)
class DesignRef:
    """A design that a ``--design`` argument names, before its model is built."""
    source: str
    saved: dict
    key: str
    rank: int
    design: dict


def read_designs(specs: Iterable[str]) -> list[DesignRef]:
    """The designs the ``--design`` arguments name, in their order (a design named twice once):
    files read and checked, GRM keys computed, nothing built yet. Two files with a design of the
    same rank for the same GRM are an error: its model would have one name for two designs."""
    refs, seen = [], {}
    for spec in specs:
        saved, ranks = read_saved(spec)
        key = saved_key(saved, spec)
        path = parse_spec(spec)[0].resolve()
        by_rank = {d.get("rank"): d for d in saved["designs"] if isinstance(d, dict)}
        for r in ranks:
            if (key, r) in seen:
                if seen[key, r] != path:  # the model's name and route, <KEY>-<N>, would be taken twice
                    raise GRMError(f"--design {spec}: design {r} of GRM {key} is named by {seen[key, r]} too; "
                                   f"name one design of each file with FILE#N")
                continue
            seen[key, r] = path
            refs.append(DesignRef(spec, saved, key, r, by_rank[r]))
    return refs


def build_models(refs: Iterable[DesignRef], make_glb: MakeGLB | None = None,
                 progress: Callable[[DesignRef], None] | None = None) -> list[DesignModel]:
    """The GLB of each design (``make_glb``, by default :func:`default_glb`)."""
    make_glb = make_glb or default_glb
    models = []
    for ref in refs:
        glb = make_glb(ref.saved, ref.rank)
        if not isinstance(glb, (bytes, bytearray)) or glb[:4] != b"glTF":
            raise GRMError(f"--design {ref.source}: the model of design {ref.rank} is not a binary glTF (GLB)")
        models.append(DesignModel(ref.key, ref.rank, caption(ref.design), bytes(glb), ref.source))
        if progress:
            progress(ref)
    return models


def by_key(models: Iterable[DesignModel]) -> dict[str, list[DesignModel]]:
    out: dict[str, list[DesignModel]] = {}
    for m in models:
        out.setdefault(m.key, []).append(m)
    return out


def glb_script(model: DesignModel) -> str:
    """The GLB as a classic script (``3d/<name>.glb.js``): a page opened from file:// may not
    fetch the .glb beside it (Chromium blocks fetch there), but may load a script."""
    b64 = base64.b64encode(model.glb).decode("ascii")
    return f'(window.ATLAS_GLB = window.ATLAS_GLB || {{}})["{model.name}"] = "{b64}";\n'


def viewer_bytes() -> bytes:
    return (VIEWER_DIR / VIEWER_JS).read_bytes()
