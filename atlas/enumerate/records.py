"""Records: a new key's record (``symbolic_record``: canonical graph, factored structure matrix,
decompositions, jump-over), ``GRMRecord`` and its JSON, and their transport between processes
(``GRMRecord`` pickles as one orjson text; ``PackedRecord``/``PackedRecords``, the store's form, as
one marshal text per shard)."""
from __future__ import annotations

import marshal
import operator
from collections import Counter
from dataclasses import dataclass, field, fields
from functools import lru_cache

import orjson

from .. import units as catalogue
from ..canonical import Canonical
from ..compose import Composed, Disjointed, Item, describe, item_to_json
from ..exprs import ratio_name
from ..jsontext import record_dumps
from ..unitwise import unitwise_cells_cached
from .evaluate import Candidate
from .params import _clock


@lru_cache(maxsize=4096)
def _item_json(it: Item) -> dict:
    return item_to_json(it)


def decomposition_json(comp: Composed, canon: Canonical) -> dict:
    lm = canon.link_map
    mtls = []
    col = 0
    for it, pls in zip(comp.items, comp.placements):
        ins = [lm[comp.columns[col + w].input] for w in range(it.width)]
        ends = [comp.columns[col + w].end for w in range(it.width)]
        col += it.width
        d = dict(_item_json(it))  # (its lists are shared, never changed)
        d["inputs"] = ins
        d["ends"] = ends
        d["placements"] = [
            {"unit": pl.unit, "link": pl.link, "links": {loc: lm[g] for loc, g in pl.links}} for pl in pls
        ]
        mtls.append(d)
    ins_all = [lm[c.input] for c in comp.columns]
    text = describe(comp.items, ins_all)
    return {"text": text, "all_disjointed": all(isinstance(it, Disjointed) for it in comp.items), "mtls": mtls}


@dataclass
class GRMRecord:
    key: str
    dof: int
    links: int
    graph: dict  # canonical GRM JSON (primary, inputs, turning_pairs, gear_pairs)
    structure_matrix: list[list[str]]
    decompositions: list[dict] = field(default_factory=list)
    jump_over: list[dict] = field(default_factory=list)
    entry_classes: list[list[str]] | None = field(default=None, compare=False)

    def __reduce__(self):
        # A worker's records reach the main process pickled. pickle memoises every dict, list and
        # string of them: at 3 DOF up to 14 links that was 0.9 CPU s to dump and 0.5 to load,
        # much of --jobs 2's overhead. As one orjson text they dump ~3x faster. orjson refuses
        # non-string keys and integers beyond 64 bits (then plain pickling); the records hold no
        # tuples (orjson would make lists of them: tests compare records and their types).
        values = [self.key, self.dof, self.links, self.graph, self.structure_matrix, self.decompositions, self.jump_over, self.entry_classes]
        try:
            return (_record_from_json, (orjson.dumps(values),))
        except TypeError:
            return (GRMRecord, tuple(values))

    @property
    def gear_pairs(self) -> int:
        return len(self.graph["gear_pairs"])

    @property
    def jointed(self) -> bool:
        return not any(d["all_disjointed"] for d in self.decompositions)

    @property
    def pattern(self) -> str:
        return " / ".join(" ".join("0" if x == "0" else "x" for x in row) for row in self.structure_matrix)

    @property
    def unit_names(self) -> list[str]:
        s = set()
        for d in self.decompositions:
            for m in d["mtls"]:
                for p in m["placements"]:
                    s.add(p["unit"])
        return sorted(s, key=lambda nm: catalogue._order(catalogue.get(nm)))

    @property
    def jump_over_capable(self) -> bool:
        return bool(self.jump_over)

    def to_json(self) -> dict:
        return {
            "key": self.key,
            "dof": self.dof,
            "links": self.links,
            "gear_pairs": self.gear_pairs,
            "jointed": self.jointed,
            "jump_over_capable": self.jump_over_capable,
            "pattern": self.pattern,
            "units": self.unit_names,
            "graph": self.graph,
            "structure_matrix": self.structure_matrix,
            "decompositions": self.decompositions,
            "jump_over": self.jump_over,
        }

    @classmethod
    def from_json(cls, d: dict) -> "GRMRecord":
        return cls(d["key"], d["dof"], d["links"], d["graph"], d["structure_matrix"], d["decompositions"], d.get("jump_over", []))


def _record_from_json(blob: bytes) -> GRMRecord:
    return GRMRecord(*orjson.loads(blob))


@dataclass
class PackedRecord:
    """A record as the store writes it: its JSON values already as text (atlas.jsontext), and
    what the store derives from them. A worker sends these to the main process: strings pickle
    at the speed of a copy, where a record's dicts and lists cost more to pickle and unpickle
    than to compute (with --jobs 2)."""

    key: str
    dof: int
    links: int
    gear_pairs: int
    jump_over_capable: bool
    pattern: str
    graph: str  # JSON text
    structure_matrix: list[list[str]]
    entry_classes: list[list[str]] | None
    decompositions: list[tuple[str, bool, str]]  # (text, all_disjointed, JSON text), in order
    units: list[str]  # of its decompositions, in order of first use
    jump_over: list[tuple[int, int, str]]  # (joint, input, JSON text), in order

    @property
    def jointed(self) -> bool:
        return not any(ad for _t, ad, _d in self.decompositions)


_PACKED_FIELDS = operator.attrgetter(*(f.name for f in fields(PackedRecord)))


class PackedRecords(dict):
    """A shard's {key: PackedRecord}, which crosses to another process as one marshal text of
    the records' fields (str, int, bool, None, lists and tuples of them) and arrives as a plain
    dict of equal PackedRecords. Measured on a 3 DOF / 14 links shard of 1,802 records: 15 ms
    to send and 11 ms to receive, against 17 and 23 ms pickled record by record; the main process
    receives every shard of a --jobs run."""

    def __reduce__(self):
        return (_unpack_records, (marshal.dumps([_PACKED_FIELDS(r) for r in self.values()]),))


def _unpack_records(blob: bytes) -> dict:
    return {t[0]: PackedRecord(*t) for t in marshal.loads(blob)}


def pack_record(rec: GRMRecord) -> PackedRecord:
    units: dict = {}
    for d in rec.decompositions:
        for m in d["mtls"]:
            for p in m["placements"]:
                units.setdefault(p["unit"], None)
    return PackedRecord(
        rec.key, rec.dof, rec.links, rec.gear_pairs, rec.jump_over_capable, rec.pattern, record_dumps(rec.graph),
        rec.structure_matrix, rec.entry_classes, [(d["text"], d["all_disjointed"], record_dumps(d)) for d in rec.decompositions],
        list(units), [(j["joint"], j["input"], record_dumps(j)) for j in rec.jump_over],
    )


def canonical_rename(comp: Composed, canon: Canonical) -> dict:
    """Composition ratio name -> (canonical ratio name, flipped)."""
    lm = canon.link_map
    out = {}
    for j, k in comp.grm.gear_pairs:
        a, b = lm[j], lm[k]
        if (b, a) in canon.flipped:
            out[ratio_name(j, k)] = (ratio_name(b, a), True)
        else:
            out[ratio_name(j, k)] = (ratio_name(a, b), False)
    return out


def symbolic_record(cand: Candidate, with_jump_over: bool = True, times: Counter | None = None) -> GRMRecord:
    """The record of a new key: canonical graph, A by unit-by-unit evaluation in the canonical
    numbering (factored exact form), decomposition, jump-over analysis. ``times`` (optional)
    collects CPU seconds under 'symbolic' and 'jump_over'."""
    t0 = _clock() if times is not None else 0.0
    comp, canon = cand.comp, cand.canon
    F, T, K = unitwise_cells_cached(comp, canonical_rename(comp, canon))
    n = comp.dof
    order = canon.column_order
    cells = [[row[o] for o in order] for row in F]
    rows = [[row[o] for o in order] for row in T]
    classes = [[row[o] for o in order] for row in K]
    g = canon.grm.to_json()
    rec = GRMRecord(cand.key, n, cand.links, g, rows, [decomposition_json(comp, canon)], entry_classes=classes)
    if times is not None:
        t1 = _clock()
        times["symbolic"] += t1 - t0
    if with_jump_over and _may_jump(cells, classes):
        from ..jumpover import find_jump_overs_fast

        rec.jump_over = find_jump_overs_fast(cells, g["inputs"])
    if times is not None:
        times["jump_over"] += _clock() - t1
    return rec


def _may_jump(cells, classes) -> bool:
    """Cheap exact pre-filter: an entry can give a jump-over only if one of its vanishing
    numerator factors does not divide every later non-zero entry of its column (a shared factor
    set to zero silences the rest of the column too)."""
    n = len(cells)
    for c in range(n):
        for r in range(n - 1):
            if classes[r][c] != "can_vanish":
                continue
            x = cells[r][c]
            later = [cells[rr][c] for rr in range(r + 1, n) if not cells[rr][c].is_zero()]
            for poly, e in x.f.items():
                if e > 0 and len(poly) > 1 and any(y.f.get(poly, 0) <= 0 for y in later):
                    return True
    return False
