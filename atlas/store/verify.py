"""`verify`: every stored fact re-derived from the stored graph and decompositions, and compared.

Per GRM (one problem line per GRM, naming each thing that differs, joints and inputs 1-based,
an input named by its input link as the paper does):

* columns: dof, links, gear pairs and the pattern agree with the graph and the matrix;
* key: the canonical key recomputed from the stored graph;
* matrix: all n*n entries present and readable; equal to Tsai's simultaneous solution at two exact
  random points; each entry's class (zero / monomial / can_vanish) recomputed;
* decompositions: each one's digest and columns agree with its data; its items composed again
  give this GRM (same key) and exactly the stored data (link mapping, inputs, text); its
  unit-by-unit matrix equals the stored one at an exact random point; the jointed flag and the
  units (grm_units) follow from them; and none is missing: for every finished enumerate run that
  covers the GRM's size, each composition that run stores (every multiset of its units giving
  this graph, found by atlas.decompose, within its --units and --jointed) is there;
* jump-over: the records recomputed from the matrix are the stored ones, and the flag says so.

For the whole atlas (no filter): each finished run's counts, the GRMs it reported new (rows
that name it) and the distinct GRMs it reported (those of the atlas in its scope).
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from fractions import Fraction
from functools import lru_cache

from .. import units as catalogue
from ..canonical import analyse, canonicalize
from ..compose import Disjointed, compose, item_from_json, item_to_json
from ..exprs import parse, ratio_name, sample_value
from ..kinematics import tsai_numeric
from ..model import GRM, GRMError
from ..words import counted
from .db import dumps
from .models import GRMRow, Run

SEEDS = (11, 12)
UNIT_SEED = 13
RUN_UNIT_SETS = ("published", "extended")  # runs whose compositions atlas.decompose can list


@dataclass
class Report:
    checked: int = 0
    problems: list[str] = field(default_factory=list)


def _where(graph: dict, r: int, c: int) -> str:
    return f"joint {r + 1}, input {graph['inputs'][c]}"


@lru_cache(maxsize=65536)
def _factored(text: str):
    from ..ratfun import FR

    return FR.from_sympy(parse(text))


def _eval_fr(fr, point: dict) -> Fraction:
    """An FR at a point of exact Fractions (ZeroDivisionError if a denominator vanishes there)."""
    out = fr.c
    for poly, e in fr.f.items():
        v = Fraction(0)
        for mono, c in poly:
            t = Fraction(c)
            for name, x in mono:
                t *= point[name] ** x
            v += t
        out *= v ** e
    return out


def _dec_items_key(d: dict) -> tuple:
    """A composition as the enumerator stores it once: the multiset of its items."""
    return tuple(sorted(json.dumps(item_to_json(item_from_json(m)), sort_keys=True) for m in d["mtls"]))


def _scope_runs(runs: list[Run]) -> list[dict]:
    out = []
    for r in runs:
        if r.command == "enumerate" and r.status == "done":
            p = json.loads(r.params)
            if p.get("units") in RUN_UNIT_SETS:
                out.append(p)
    return out


def _expected_compositions(grm: GRM, dof: int, links: int, runs: list[dict]) -> tuple[set | None, list]:
    """The item multisets the finished runs covering this size store for the graph, with one
    atlas.decompose result for each (to name a missing one); None when no such run covers it."""
    from ..decompose import decompose

    covering = [p for p in runs if dof in p.get("dofs", []) and links <= p.get("max_links", 0)]
    if not covering:
        return None, []
    found = {}
    by_set = {}
    for ext in sorted({p["units"] == "extended" for p in covering}):
        by_set[ext] = decompose(grm, extended=ext)
    expected: set = set()
    for p in covering:
        decs = by_set[p["units"] == "extended"]
        if p["jointed"] == "none":
            decs = [d for d in decs if d.all_disjointed]
        elif p["jointed"] == "only" and any(d.all_disjointed for d in decs):
            decs = []  # a run of jointed GRMs only does not store this one
        for d in decs:
            k = tuple(sorted(json.dumps(item_to_json(it), sort_keys=True) for it in d.items))
            expected.add(k)
            found.setdefault(k, d)
    return expected, found


def _show_order(d) -> str:
    """The order of row_to_record (and so of `show` and `export`): decomposition i is the same there."""
    try:
        return json.dumps(json.loads(d.data), sort_keys=True)
    except ValueError:
        return d.data


def verify_row(row: GRMRow, runs: list[dict]) -> list[str]:
    """What differs between a stored GRM and its re-derivation (empty when all agree)."""
    from ..enumerate import canonical_rename, decomposition_json
    from ..jumpover import find_jump_overs_factored
    from ..unitwise import unitwise_numeric

    out: list[str] = []
    n = row.dof
    try:
        graph = json.loads(row.graph)
        g = GRM.from_json(graph)
        st = analyse(g)
    except (GRMError, ValueError) as exc:
        return [f"the stored graph is invalid: {exc}"]
    canon = canonicalize(st)
    if canon.key != row.key:
        out.append(f"its graph gives key {canon.key}")
    for what, stored, actual in (
        ("dof", row.dof, g.dof), ("links", row.links, len(st.links)), ("gear_pairs", row.gear_pairs, len(g.gear_pairs)),
    ):
        if stored != actual:
            out.append(f"column {what} is {stored}, the graph has {actual}")
    if g.dof != n:
        return out

    # ---- the matrix
    cells = {(e.row - 1, e.col): e for e in row.entries}
    missing = [(r, c) for r in range(n) for c in range(n) if (r, c) not in cells]
    if missing or len(cells) != n * n:
        out.append("matrix entries missing at " + ", ".join(_where(graph, r, c) for r, c in missing) if missing
                   else f"{len(cells)} matrix entries stored, not {n * n}")
        return out
    texts = [[cells[(r, c)].expr for c in range(n)] for r in range(n)]
    names = [ratio_name(j, k) for j, k in g.gear_pairs]
    try:
        # each entry re-factored (sympy): its canonical text and class follow from the factors
        F = [[_factored(t) for t in rw] for rw in texts]
    except GRMError as exc:
        return out + [f"stored matrix unreadable: {exc}"]
    for r in range(n):
        for c in range(n):
            stray = {nm for poly in F[r][c].f for mono, _ in poly for nm, _ in mono} - set(names)
            if stray:
                out.append(f"the entry of {_where(graph, r, c)} names ratios that are no gear pair of the graph: {', '.join(sorted(stray))}")
    if any("names ratios" in p for p in out):
        return out
    pattern = " / ".join(" ".join("0" if t == "0" else "x" for t in rw) for rw in texts)
    if row.pattern != pattern:
        out.append(f"column pattern is '{row.pattern}', the matrix gives '{pattern}'")
    for r in range(n):
        for c in range(n):
            if F[r][c].text() != texts[r][c]:
                out.append(f"the entry of {_where(graph, r, c)} is not in the canonical factored form ({F[r][c].text()})")
            cls = F[r][c].klass()
            if cells[(r, c)].cls != cls:
                out.append(f"the entry of {_where(graph, r, c)} has class {cells[(r, c)].cls}, recomputed {cls}")

    def at(point):
        try:
            return [[_eval_fr(F[r][c], point) for c in range(n)] for r in range(n)]
        except ZeroDivisionError:
            return None

    tsai_bad = set()
    for sd in SEEDS:
        point = {nm: sample_value(nm, sd) for nm in names}
        T = tsai_numeric(st, point)
        if T is None:
            out.append("Tsai's system is singular at a sample point")
            break
        A_sd = at(point)
        for r in range(n):
            for c in range(n):
                if (r, c) not in tsai_bad and (A_sd is None or A_sd[r][c] != T[r][c]):
                    tsai_bad.add((r, c))
    for r, c in sorted(tsai_bad):
        out.append(f"the entry of {_where(graph, r, c)} differs from Tsai's solution")

    # ---- decompositions
    decs = list(row.decompositions)
    if not decs:
        out.append("no decomposition stored")
    point = {nm: sample_value(nm, UNIT_SEED) for nm in names}
    A_point = at(point)
    stored_keys = set()
    units: set[str] = set()
    for i, d in enumerate(sorted(decs, key=_show_order), 1):
        label = f"decomposition {i} ({d.text})"
        try:
            data = json.loads(d.data)
            items = [item_from_json(m) for m in data["mtls"]]
        except (ValueError, KeyError, TypeError, GRMError) as exc:
            out.append(f"{label}: stored data unreadable: {exc}")
            continue
        if d.digest != hashlib.sha256(dumps(data).encode()).hexdigest()[:32]:
            out.append(f"{label}: digest does not match its data")
        if d.text != data.get("text") or bool(d.all_disjointed) != bool(data.get("all_disjointed")):
            out.append(f"{label}: columns text / all_disjointed differ from its data")
        if bool(data.get("all_disjointed")) != all(isinstance(it, Disjointed) for it in items):
            out.append(f"{label}: all_disjointed does not follow from its items")
        stored_keys.add(_dec_items_key(data))
        for m in data["mtls"]:
            for p in m.get("placements", []):
                units.add(p["unit"])
        try:
            comp = compose(n, items)
            cst = analyse(comp.grm)
        except GRMError as exc:
            out.append(f"{label}: its items do not compose: {exc}")
            continue
        ccan = canonicalize(cst)
        if ccan.key != row.key:
            out.append(f"{label}: its items compose to key {ccan.key}, not this GRM")
            continue
        if decomposition_json(comp, ccan) != data:
            out.append(f"{label}: the stored link mapping, inputs or text differ from its recomposition")
        # unit-by-unit in the composition's numbering, at the point renamed from the canonical one
        cpoint = {}
        for old, (new, flipped) in canonical_rename(comp, ccan).items():
            cpoint[old] = 1 / point[new] if flipped else point[new]
        try:
            U = unitwise_numeric(comp, cpoint)
        except ZeroDivisionError:
            U = None
        if U is not None and A_point is not None:
            bad = [(r, c) for r in range(n) for c in range(n) if U[r][ccan.column_order[c]] != A_point[r][c]]
            if bad:
                out.append(f"{label}: the entry of {_where(graph, *bad[0])}"
                           f"{f' (and {len(bad) - 1} more)' if len(bad) > 1 else ''} differs from its unit-by-unit evaluation")
    jointed = not any(bool(d.all_disjointed) for d in decs)
    if decs and bool(row.jointed) != jointed:
        out.append(f"jointed flag is {str(bool(row.jointed)).lower()}, its decompositions say {str(jointed).lower()}")
    listed = {u.unit for u in row.units}
    if decs and listed != units:
        out.append(f"units listed ({', '.join(sorted(listed))}) are not those of its decompositions ({', '.join(sorted(units))})")
    expected, found = _expected_compositions(g, n, len(st.links), runs)
    if expected is not None:
        for k in sorted(expected - stored_keys):
            out.append(f"decomposition missing: {found[k].describe()}")

    # ---- jump-over
    stored_jo = [json.loads(j.data) for j in sorted(row.jump_overs, key=lambda j: j.ordinal)]
    for j, jr in zip(stored_jo, sorted(row.jump_overs, key=lambda j: j.ordinal)):
        if (j.get("joint"), j.get("input")) != (jr.joint, jr.input):
            out.append(f"jump-over record {jr.ordinal + 1}: columns joint/input differ from its data")
    # the enumerator's exact form (its stored entry texts are these factored ones)
    recomputed = [jo.to_json() for jo in find_jump_overs_factored(F, graph["inputs"])]
    if recomputed != stored_jo:
        have = {(j["joint"], j["input"], j.get("condition")) for j in stored_jo}
        want = {(j["joint"], j["input"], j["condition"]) for j in recomputed}
        diff = [f"stored joint {a}, input {b}: {cnd}" for a, b, cnd in sorted(have - want, key=str)]
        diff += [f"missing joint {a}, input {b}: {cnd}" for a, b, cnd in sorted(want - have, key=str)]
        out.append("jump-over records differ from the recomputed ones" + (f" ({'; '.join(diff)})" if diff else " (order or details)"))
    if bool(row.jump_over_capable) != bool(recomputed):
        out.append(f"jump-over flag is {str(bool(row.jump_over_capable)).lower()}, recomputed {str(bool(recomputed)).lower()}")
    return out


def verify_runs(session, runs: list[Run]) -> list[str]:
    """Each finished enumerate run's recorded counts against the atlas."""
    from sqlalchemy import func, select

    out = []
    per_run = dict(session.execute(select(GRMRow.run_id, func.count()).group_by(GRMRow.run_id)).all())
    scoped = [r for r in runs if r.command == "enumerate" and r.status == "done" and r.stats]
    if not scoped:
        return out
    # per GRM: its size and, per decomposition, (units, all_disjointed)
    grms: dict[int, tuple[int, int, list]] = {}
    for gid, dof, links in session.execute(select(GRMRow.id, GRMRow.dof, GRMRow.links)):
        grms[gid] = (dof, links, [])
    from .models import DecompositionRow

    for gid, data in session.execute(select(DecompositionRow.grm_id, DecompositionRow.data)):
        try:
            d = json.loads(data)
            us = {p["unit"] for m in d["mtls"] for p in m["placements"]}
            grms[gid][2].append((us, bool(d["all_disjointed"])))
        except (ValueError, KeyError, TypeError):
            continue  # reported by the GRM's own check
    for r in scoped:
        from .atlas import run_command_line

        s, p = json.loads(r.stats), json.loads(r.params)
        label = f"run {r.id} ({run_command_line(r)})"
        if "new" in s and per_run.get(r.id, 0) != s["new"]:
            out.append(f"{label}: recorded {counted(s['new'], 'new GRM')}, {counted(per_run.get(r.id, 0), 'GRM')} name it as their first run")
        if "distinct" not in s or p.get("units") not in RUN_UNIT_SETS:
            continue
        allowed = {u.name for u in catalogue.units(extended=p["units"] == "extended")}
        n = 0
        for dof, links, decs in grms.values():
            if dof not in p["dofs"] or links > p["max_links"]:
                continue
            mine = [ad for us, ad in decs if us <= allowed]
            if p["jointed"] == "none":
                n += any(mine)
            elif p["jointed"] == "only":
                n += bool(mine) and not any(mine)
            else:
                n += bool(mine)
        if n != s["distinct"]:
            out.append(f"{label}: recorded {s['distinct']} distinct GRMs, the atlas holds {n} in its scope")
    return out


def verify_atlas(store, filters, progress=None) -> Report:
    """verify_row on every GRM that passes the filters (problem lines start with the key), and
    verify_runs when no filter narrows the atlas."""
    from sqlalchemy import select

    from .atlas import Filters, query

    rep = Report()
    with store.session() as s:
        runs = list(s.scalars(select(Run).order_by(Run.id)))
    scope = _scope_runs(runs)
    for row in query(store, filters):
        found = verify_row(row, scope)
        if found:
            rep.problems.append(f"{row.key}: " + "; ".join(found))
        rep.checked += 1
        if progress:
            progress(1)
    if filters == Filters():
        with store.session() as s:
            rep.problems += verify_runs(s, runs)
    return rep
