"""Enumeration of GRMs from units (docs/THEORY.md sections 4 and 6), as small stages:

``mtl_items`` (every admissible MTL or jointed pair within the link budget)
-> ``candidates`` (multisets of items of total width n, pruned by the budget while generated)
-> ``evaluate_candidate`` (compose, validate, check unit-by-unit against Tsai at an exact random
point, canonical key)
-> ``merge`` (one record per key, every composition kept as a decomposition).

``enumerate_grms(dof, max_links, ...)`` runs the pipeline and yields :class:`GRMRecord` objects in a
deterministic order; no database is involved.
"""
from __future__ import annotations

import json
import multiprocessing as mp
import os
from collections import Counter
from dataclasses import dataclass, field
from typing import Callable, Iterable, Iterator, Sequence


from . import units as catalogue
from .canonical import Canonical, analyse, canonicalize
from .compose import Composed, Disjointed, Item, Jointed, compose, describe, item_to_json
from .exprs import ratio_name, sample_value
from .kinematics import det_mod, to_mod, tsai_mod, tsai_numeric
from .model import GRMError
from .unitwise import unitwise_factored, unitwise_mod, unitwise_numeric

UNIT_SETS = ("published", "extended")
JOINTED_CHOICES = ("any", "none", "only")


class MismatchError(AssertionError):
    """Unit-by-unit and Tsai disagree: a bug, never data."""


@dataclass(frozen=True)
class Params:
    dofs: tuple[int, ...]
    max_links: int
    units: str = "published"
    jointed: str = "any"

    def __post_init__(self):
        if not self.dofs or min(self.dofs) < 1:
            raise GRMError("--dof must be 1 or more")
        if self.max_links < 2:
            raise GRMError("--max-links must be at least 2")
        if self.units not in UNIT_SETS and not self.units.startswith("derived"):
            raise GRMError(f"--units must be one of {', '.join(UNIT_SETS)}, got {self.units!r}")
        if self.jointed not in JOINTED_CHOICES:
            raise GRMError(f"--jointed must be one of {', '.join(JOINTED_CHOICES)}, got {self.jointed!r}")

    def to_json(self) -> dict:
        return {"dofs": list(self.dofs), "max_links": self.max_links, "units": self.units, "jointed": self.jointed}


MAX_DOF = 12


def parse_dof(text: str) -> tuple[int, ...]:
    """'3' or '1-3'."""
    if len(text) > 12:  # int() of a 5000-digit text fails with a traceback, and echoing it is no help
        raise GRMError(f"--dof must be N or N-M (at most {MAX_DOF}), got {len(text)} characters")
    try:
        if "-" in text:
            a, b = text.split("-", 1)
            lo, hi = int(a), int(b)
        else:
            lo = hi = int(text)
    except ValueError:
        raise GRMError(f"--dof must be N or N-M, got {text!r}") from None
    if lo < 1 or hi < lo:
        raise GRMError(f"--dof range {text!r} is empty or starts below 1")
    if hi > MAX_DOF:
        raise GRMError(f"--dof {hi} is beyond what this tool enumerates ({MAX_DOF})")
    return tuple(range(lo, hi + 1))


def unit_names(unit_set: str, kind: str) -> list[str]:
    if unit_set.startswith("derived"):
        from .derive import derived_catalogue  # optional stage (issue 9)

        us = [u for u in derived_catalogue(extended=unit_set.endswith("extended")) if u.kind == kind]
        catalogue.register(us)
        return [u.name for u in us]
    return [u.name for u in catalogue.units(extended=unit_set == "extended", kind=kind)]


# ------------------------------------------------------------------ stage 1: items


def _chains(first_kind: list[str], tus: list[str], length: int, budget: int, cost) -> Iterator[tuple[tuple[str, ...], int]]:
    """Unit chains of a given length (first unit from first_kind, the rest TUs) within budget."""
    if length == 0:
        yield (), 0
        return

    def rec(prefix, c):
        if len(prefix) == length:
            yield tuple(prefix), c
            return
        pool = first_kind if not prefix else tus
        for nm in pool:
            cc = c + cost[nm]
            if cc <= budget:
                prefix.append(nm)
                yield from rec(prefix, cc)
                prefix.pop()

    yield from rec([], 0)


@dataclass(frozen=True)
class ItemInfo:
    item: Item
    cost: int
    supports: tuple[int, ...]  # per column: last joint its column can reach


def mtl_items(n: int, budget: int, unit_set: str = "published", jointed: str = "any") -> list[ItemInfo]:
    ius, tus, jus = (unit_names(unit_set, k) for k in ("IU", "TU", "JU"))
    cost = {nm: catalogue.get(nm).cost for nm in ius + tus + jus}
    out: list[ItemInfo] = []
    if jointed != "only" or n >= 2:
        for k in range(1, n + 1):
            for ch, c in _chains(ius, tus, k, budget, cost):
                out.append(ItemInfo(Disjointed(ch), c, (k,)))
    if jointed != "none" and n >= 2:
        for m in range(0, n):
            for ju in jus:
                cj = cost[ju]
                if cj > budget:
                    continue
                pres = list(_chains(ius, tus, m, budget - cj, cost))
                for ku in range(m + 1, n + 1):
                    for kl in range(m + 1, n + 1):
                        if ku == m + 1 and kl == m + 1:
                            continue  # yU and yL would both be primary link m+1
                        for up, cu in pres:
                            for lp, cl in pres:
                                rem = budget - cj - cu - cl
                                if rem < 0:
                                    continue
                                for upost, cpu in _chains(tus, tus, ku - m - 1, rem, cost):
                                    for lpost, cpl in _chains(tus, tus, kl - m - 1, rem - cpu, cost):
                                        it = Jointed(m, ju, up, lp, upost, lpost)
                                        out.append(ItemInfo(it, cj + cu + cl + cpu + cpl, (max(ku, kl), kl)))
    out.sort(key=lambda i: (i.cost, _item_sort(i.item)))
    return out


def _item_sort(it: Item):
    return json.dumps(item_to_json(it), sort_keys=True)


# ------------------------------------------------------------------ stage 2: candidates


def candidates(n: int, items: Sequence[ItemInfo], budget: int, jointed: str = "any") -> Iterator[tuple[int, ...]]:
    """Multisets (non-decreasing index tuples) of items with total width n and cost <= budget."""
    widths = [it.item.width for it in items]
    costs = [it.cost for it in items]
    # items are sorted by cost, so a suffix can be cut as soon as the cost exceeds the budget
    chosen: list[int] = []

    def rec(start, width, cost):
        if width == n:
            if jointed == "only" and all(widths[i] == 1 for i in chosen):
                return
            yield tuple(chosen)
            return
        for i in range(start, len(items)):
            c = cost + costs[i]
            if c > budget:
                break
            w = width + widths[i]
            if w > n:
                continue
            chosen.append(i)
            yield from rec(i, w, c)
            chosen.pop()

    yield from rec(0, 0, 0)


def _hall_ok(supports: list[int], n: int) -> bool:
    """A column reaching joint s has its non-zeros within rows 1..s: A can be non-singular only if
    the sorted reaches satisfy s_(i) >= i."""
    return all(s >= i + 1 for i, s in enumerate(sorted(supports)))


# ------------------------------------------------------------------ stage 3: one candidate


@dataclass
class Candidate:
    status: str  # 'ok', 'singular', 'repeated_input'
    key: str = ""
    links: int = 0
    comp: Composed | None = None
    canon: Canonical | None = None


DIRECT_DRIVE = Disjointed(("IU-1",))


def evaluate_candidate(n: int, items: Sequence[Item], supports: Sequence[int], seed: int = 1) -> Candidate:
    if sum(1 for it in items if it == DIRECT_DRIVE) > 1:
        return Candidate("repeated_input")
    if not _hall_ok(list(supports), n):
        return Candidate("singular")
    comp = compose(n, items)
    st = analyse(comp.grm)
    names = [ratio_name(j, k) for j, k in comp.grm.gear_pairs]
    # Exact arithmetic modulo a 61-bit prime at a pseudo-random point: agreement there is
    # agreement of the rational functions except with probability ~1e-18 (tests check exactly).
    for s in (seed, seed + 1, seed + 2):
        point = {nm: to_mod(sample_value(nm, s)) for nm in names}
        A_t = tsai_mod(st, point)
        if A_t is not None and det_mod(A_t) != 0:
            break
    else:
        return Candidate("singular")
    try:
        A_u = unitwise_mod(comp, point)
    except ZeroDivisionError:  # a gain's denominator vanishes at this point: use exact rationals
        point = {nm: sample_value(nm, s) for nm in names}
        A_u, A_t = unitwise_numeric(comp, point), tsai_numeric(st, point)
    if A_u != A_t:
        raise MismatchError(f"unit-by-unit and Tsai disagree for {describe(items, comp.grm.inputs)}")
    canon = canonicalize(st)
    return Candidate("ok", canon.key, len(st.links), comp, canon)


def decomposition_json(comp: Composed, canon: Canonical) -> dict:
    lm = canon.link_map
    mtls = []
    col = 0
    for it, pls in zip(comp.items, comp.placements):
        ins = [lm[comp.columns[col + w].input] for w in range(it.width)]
        ends = [comp.columns[col + w].end for w in range(it.width)]
        col += it.width
        d = item_to_json(it)
        d["inputs"] = ins
        d["ends"] = ends
        d["placements"] = [
            {"unit": pl.unit, "link": pl.link, "links": {loc: lm[g] for loc, g in pl.links}} for pl in pls
        ]
        mtls.append(d)
    ins_all = [lm[c.input] for c in comp.columns]
    text = describe(comp.items, ins_all)
    return {"text": text, "all_disjointed": all(isinstance(it, Disjointed) for it in comp.items), "mtls": mtls}


# ------------------------------------------------------------------ records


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


def symbolic_record(cand: Candidate, with_jump_over: bool = True) -> GRMRecord:
    """The record of a new key: canonical graph, A by unit-by-unit evaluation in the canonical
    numbering (factored exact form), decomposition, jump-over analysis."""
    comp, canon = cand.comp, cand.canon
    F = unitwise_factored(comp, canonical_rename(comp, canon))
    n = comp.dof
    order = canon.column_order
    cells = [[F[r][order[c]] for c in range(n)] for r in range(n)]
    rows = [[x.text() for x in row] for row in cells]
    classes = [[x.klass() for x in row] for row in cells]
    g = canon.grm.to_json()
    rec = GRMRecord(cand.key, n, cand.links, g, rows, [decomposition_json(comp, canon)], entry_classes=classes)
    if with_jump_over and _may_jump(cells):
        from .jumpover import find_jump_overs_factored

        rec.jump_over = [j.to_json() for j in find_jump_overs_factored(cells, g["inputs"])]
    return rec


def _may_jump(cells) -> bool:
    """Cheap exact pre-filter: an entry can give a jump-over only if one of its vanishing
    numerator factors does not divide every later non-zero entry of its column (a shared factor
    set to zero silences the rest of the column too)."""
    n = len(cells)
    for c in range(n):
        for r in range(n - 1):
            x = cells[r][c]
            if x.klass() != "can_vanish":
                continue
            later = [cells[rr][c] for rr in range(r + 1, n) if not cells[rr][c].is_zero()]
            for poly, e in x.f.items():
                if e > 0 and len(poly) > 1 and any(y.f.get(poly, 0) <= 0 for y in later):
                    return True
    return False


# ------------------------------------------------------------------ stage 4: run and merge


@dataclass
class Stats:
    candidates: int = 0
    invalid_singular: int = 0
    invalid_repeated_input: int = 0
    duplicates: int = 0
    stored: int = 0
    by_size: Counter = field(default_factory=Counter)  # (dof, links, 'jointed'|'disjointed') -> count
    # --jointed only: keys that also have an all-disjointed composition (they are not jointed)
    disjointed_keys: set = field(default_factory=set)

    def merge(self, other: "Stats") -> None:
        self.disjointed_keys |= other.disjointed_keys
        self.candidates += other.candidates
        self.invalid_singular += other.invalid_singular
        self.invalid_repeated_input += other.invalid_repeated_input
        self.duplicates += other.duplicates
        self.stored += other.stored
        self.by_size.update(other.by_size)

    def to_json(self) -> dict:
        return {
            "candidates": self.candidates,
            "invalid_singular": self.invalid_singular,
            "invalid_repeated_input": self.invalid_repeated_input,
            "duplicates_removed": self.duplicates,
            "distinct": self.stored,
            "by_size": [
                {"dof": d, "links": l, "kind": k, "count": c} for (d, l, k), c in sorted(self.by_size.items())
            ],
        }


@dataclass(frozen=True)
class Shard:
    dof: int
    index: int
    count: int


def plan(params: Params) -> list[tuple[int, list[ItemInfo]]]:
    out = []
    for n in params.dofs:
        budget = params.max_links - (n + 1)
        if budget < 0:
            continue
        out.append((n, mtl_items(n, budget, params.units, params.jointed)))
    return out


def run_shard(params: Params, n: int, shard_index: int, shard_count: int, with_jump_over: bool = True):
    """Process every candidate whose ordinal is = shard_index (mod shard_count).

    Returns (records by key, stats); records hold every decomposition seen in this shard."""
    budget = params.max_links - (n + 1)
    only = params.jointed == "only"
    # A mechanism is jointed only if none of its compositions is all-disjointed, so --jointed
    # only must still look at the all-disjointed candidates: their keys are collected, not stored.
    items = mtl_items(n, budget, params.units, "any" if only else params.jointed)
    recs: dict[str, GRMRecord] = {}
    st = Stats()
    for ordinal, idx in enumerate(candidates(n, items, budget, "any" if only else params.jointed)):
        if ordinal % shard_count != shard_index:
            continue
        its = [items[i].item for i in idx]
        sup = [s for i in idx for s in items[i].supports]
        if only and all(isinstance(it, Disjointed) for it in its):
            c = evaluate_candidate(n, its, sup)
            if c.status == "ok":
                st.disjointed_keys.add(c.key)
            continue
        st.candidates += 1
        c = evaluate_candidate(n, its, sup)
        if c.status == "singular":
            st.invalid_singular += 1
            continue
        if c.status == "repeated_input":
            st.invalid_repeated_input += 1
            continue
        r = recs.get(c.key)
        if r is None:
            recs[c.key] = symbolic_record(c, with_jump_over)
        else:
            r.decompositions.append(decomposition_json(c.comp, c.canon))
    return recs, st


def _run_shard_star(args):
    return run_shard(*args)


def merge(parts: Iterable[tuple[dict, Stats]]) -> tuple[list[GRMRecord], Stats]:
    total = Stats()
    merged: dict[str, GRMRecord] = {}
    for recs, st in parts:
        total.merge(st)
        for key, r in recs.items():
            if key in merged:
                merged[key].decompositions.extend(r.decompositions)
            else:
                merged[key] = r
    for key in total.disjointed_keys:  # --jointed only: not jointed after all
        merged.pop(key, None)
    out = sorted(merged.values(), key=lambda r: (r.dof, r.links, r.key))
    found = 0
    for r in out:
        r.decompositions.sort(key=lambda d: json.dumps(d, sort_keys=True))
        found += len(r.decompositions)
        total.by_size[(r.dof, r.links, "jointed" if r.jointed else "disjointed")] += 1
    total.stored = len(out)
    total.duplicates = found - len(out)
    return out, total


def tasks_for(params: Params, jobs: int = 1, shards: int | None = None, with_jump_over: bool = True) -> list[tuple]:
    """Independent shard tasks: (params, dof, shard index, shard count, with_jump_over)."""
    k = shards or max(8, 4 * jobs)
    out = []
    for n in params.dofs:
        if params.max_links - (n + 1) < 0:
            continue
        out += [(params, n, s, k, with_jump_over) for s in range(k)]
    return out


def iter_parts(tasks: list[tuple], jobs: int = 1, scheduler: str | None = None) -> Iterator[tuple[dict, Stats]]:
    """Run shard tasks on local processes (or a Dask scheduler) and yield their results as they
    finish; the merged result does not depend on the order."""
    if scheduler:
        from .distributed import run_on_dask

        yield from run_on_dask(tasks, scheduler)
        return
    if jobs <= 1 or len(tasks) <= 1:
        for t in tasks:
            yield run_shard(*t)
        return
    ctx = mp.get_context("fork" if hasattr(os, "fork") else "spawn")
    pool = ctx.Pool(jobs)
    try:
        yield from pool.imap_unordered(_run_shard_star, tasks)
        # all results are in: let the workers exit on their sentinels. Pool.terminate() (what
        # `with Pool()` does) can hang here for good: it races the sentinels against SIGTERM
        # (CPython issues #78178, #96995); seen about once in 12 `--jobs 2` runs on a loaded machine
        pool.close()
    except BaseException:
        pool.terminate()  # an error, Ctrl-C, SIGTERM or the consumer stopping early
        raise
    finally:
        pool.join()


def enumerate_grms(
    dof: int | Sequence[int],
    max_links: int,
    units: str = "published",
    jointed: str = "any",
    jobs: int = 1,
    shards: int | None = None,
    progress: Callable[[int], None] | None = None,
    with_jump_over: bool = True,
    stats_out: Stats | None = None,
    scheduler: str | None = None,
) -> list[GRMRecord]:
    """Every GRM up to ``max_links`` links for the given DOF(s), each once, in a deterministic
    order (dof, links, key). ``jobs`` worker processes share the shard tasks; the result does not
    depend on the number of jobs or shards."""
    dofs = (dof,) if isinstance(dof, int) else tuple(dof)
    params = Params(dofs, max_links, units, jointed)
    tasks = tasks_for(params, jobs, shards, with_jump_over)

    def parts():
        for p in iter_parts(tasks, jobs, scheduler):
            if progress:
                progress(1)
            yield p

    out, st = merge(parts())
    if stats_out is not None:
        stats_out.merge(st)
    return out
