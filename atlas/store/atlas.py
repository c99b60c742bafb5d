"""Atlas operations on the store: write enumerated records, counts, filtered queries, export,
verification. Everything here talks to the core through GRMRecord and the model."""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from datetime import datetime, timezone
from fractions import Fraction
from functools import lru_cache
from operator import itemgetter
from typing import TYPE_CHECKING, Iterable, Iterator

from sqlalchemy import Integer, bindparam, func, insert, select, update
from sqlalchemy.orm import selectinload

from ..lazy import lazy_attr, lazy_module
from ..model import GRM, GRMError
from ..runtime import fewer_collections
from .db import Store, dumps, versions
from .models import DecompositionRow, EntryRow, GRMRow, GRMUnitRow, JumpOverRow, Run, UnitRow

if TYPE_CHECKING:
    from ..enumerate import PackedRecord

# imported at first use: `grm-atlas counts` needs none of these (the store and SQLAlchemy only)
sympy = lazy_module("sympy")
catalogue = lazy_module("atlas.units")
analyse, canonicalize = lazy_attr("atlas.canonical", "analyse"), lazy_attr("atlas.canonical", "canonicalize")
GRMRecord = lazy_attr("atlas.enumerate", "GRMRecord")
enumerate_mod = lazy_module("atlas.enumerate")  # (PackedRecord, for isinstance)
pack_record = lazy_attr("atlas.enumerate", "pack_record")
parse, ratio_name = lazy_attr("atlas.exprs", "parse"), lazy_attr("atlas.exprs", "ratio_name")
sample_value = lazy_attr("atlas.exprs", "sample_value")
tsai_numeric = lazy_attr("atlas.kinematics", "tsai_numeric")

BATCH = 500


def _now():
    return datetime.now(timezone.utc).replace(tzinfo=None)


def entry_class(text: str) -> str:
    if text == "0":
        return "zero"
    e = parse(text)
    num, _ = sympy.fraction(sympy.cancel(e))
    return "monomial" if len(sympy.Add.make_args(sympy.expand(num))) == 1 else "can_vanish"


# ------------------------------------------------------------------ runs


def start_run(store: Store, command: str, params: dict) -> int:
    with store.session(write=True) as s:
        # a run left 'running' by a killed process is marked as such
        for r in s.scalars(select(Run).where(Run.status == "running")):
            r.status = "interrupted"
        r = Run(command=command, params=dumps(params), versions=dumps(versions()), started_at=_now(), status="running")
        s.add(r)
        s.flush()
        return r.id


def finish_run(store: Store, run_id: int, status: str, stats: dict | None, timeout: float | None = None) -> None:
    """Record how a run ended; ``timeout``: how long to wait for another writer's lock."""
    with store.session(write=True, timeout=timeout) as s:
        r = s.get(Run, run_id)
        r.status = status
        r.finished_at = _now()
        r.stats = dumps(stats) if stats is not None else None


def _covers(a: dict, b: dict) -> bool:
    """Run parameters a produce every GRM and decomposition that b does."""
    return (
        a.get("units") == b.get("units") and a.get("jointed") == b.get("jointed")
        and set(b.get("dofs", [])) <= set(a.get("dofs", [])) and a.get("max_links", 0) >= b.get("max_links", 0)
    )


def run_written(store: Store, run_id: int, keys: Iterable[str]) -> dict:
    """What an interrupted run left in the atlas: ``distinct``, how many of the GRMs it found
    (``keys``) are stored, ``new``, how many it stored first, and ``already_present`` the rest."""
    keys = list(keys)
    with store.session() as s:
        new = s.scalar(select(func.count()).select_from(GRMRow).where(GRMRow.run_id == run_id))
        distinct = sum(s.scalar(select(func.count()).select_from(GRMRow).where(GRMRow.key.in_(part)))
                       for part in _chunks(keys, 500))
    return {"distinct": distinct, "new": new, "already_present": distinct - new}


def incomplete_runs(session) -> list[Run]:
    """Enumerate runs marked `interrupted` or `running` that no later finished run covers (same
    unit set and jointed choice, every DOF, at least as many links): the atlas may lack part of
    what they were to write. A run that ended by SIGKILL stays `running`, and so does one that
    is writing right now."""
    runs = list(session.scalars(select(Run).where(Run.command == "enumerate").order_by(Run.id)))
    out = []
    for r in runs:
        if r.status not in ("interrupted", "running"):
            continue
        p = json.loads(r.params)
        if not any(x.id > r.id and x.status == "done" and _covers(json.loads(x.params), p) for x in runs):
            out.append(r)
    return out


def run_command_line(r: Run) -> str:
    """The enumerate command line a run was started with (what completes it when re-run)."""
    p = json.loads(r.params)
    d = p.get("dofs") or []
    dof = str(d[0]) if len(d) == 1 else f"{d[0]}-{d[-1]}" if d else "?"
    extra = "".join(f" --{k} {p[k]}" for k, dflt in (("units", "published"), ("jointed", "any")) if p.get(k, dflt) != dflt)
    return f"grm-atlas enumerate --dof {dof} --max-links {p.get('max_links')}{extra}"


def incomplete_warning(store: Store) -> str | None:
    """One line for stderr when the atlas holds an interrupted or running run, else None."""
    with store.session() as s:
        runs = incomplete_runs(s)
    if not runs:
        return None
    desc = "; ".join(f"run {r.id} ({run_command_line(r)}) is {r.status}" for r in runs[:3])
    more = f"; and {len(runs) - 3} more" if len(runs) > 3 else ""
    return (f"grm-atlas: warning: the atlas may be incomplete: {desc}{more} "
            "(run the same command again to complete it)")


def sync_units(store: Store, names: Iterable[str]) -> None:
    with store.session(write=True) as s:
        have = set(s.scalars(select(UnitRow.name)))
        for nm in names:
            if nm in have:
                continue
            u = catalogue.get(nm)
            d = u.to_json()
            s.add(UnitRow(name=nm, kind=u.kind, provenance=u.provenance, links=u.n_links,
                          graph=dumps({"thin": d["thin"], "gears": d["gears"]}), gain=dumps(d["gain"])))


@lru_cache(maxsize=1)
def _catalogue_names() -> frozenset:
    """The names of atlas.units.catalogue(), read from the same package file."""
    from importlib import resources

    return frozenset(json.loads((resources.files("atlas.data") / "units.json").read_text()))


def register_stored_units(store: Store) -> None:
    """Make the units an atlas was built with resolvable by name (atlas.units.get): a derived unit
    set's new units (JU-d1, ...) are not in the catalogue, and every command reading the atlas's
    decompositions needs them. Catalogue units are left to the catalogue."""
    cat = _catalogue_names()
    with store.session() as s:
        rows = [r for r in s.scalars(select(UnitRow)) if r.name not in cat]
    if not rows:
        return  # (without importing atlas.units, which loads pynauty: `counts` needs neither)
    extra = []
    for r in rows:
        g = json.loads(r.graph)
        source = "extended (derived)" if r.provenance == "extended" else "derived"
        extra.append(catalogue.Unit(r.name, r.kind, source, tuple(tuple(map(str, e)) for e in g["thin"]),
                                    tuple(tuple(map(str, e)) for e in g["gears"]), (), None))
    try:
        catalogue.register(extra)
    except ValueError as exc:
        raise GRMError(f"the atlas's {exc}") from None


# ------------------------------------------------------------------ writing


def _digest(d: dict) -> str:
    return hashlib.sha256(dumps(d).encode()).hexdigest()[:32]


def _new_row(rec: PackedRecord, run_id: int | None) -> dict:
    """The grms row of a record not yet stored (its id comes from the database)."""
    return {
        "key": rec.key, "dof": rec.dof, "links": rec.links, "gear_pairs": rec.gear_pairs, "jointed": rec.jointed,
        "jump_over_capable": rec.jump_over_capable, "pattern": rec.pattern, "graph": rec.graph, "run_id": run_id,
    }


@dataclass
class _Prepared:
    """A record turned into row values before its write transaction opens, so that the
    transaction (and the time it holds the write lock) is only the database work."""

    rec: PackedRecord
    decs: list[tuple[str, dict]]  # (digest, row values) in the record's order, one per digest
    units: list[str]  # units of its decompositions, in order of first use
    row: dict | None = None  # grms values, for a record that turns out to be new
    entries: list[tuple] | None = None  # (row, col, expr, cls): _ENTRY_COLS after grm_id
    jump_overs: list[dict] | None = None


def _prepare(rec: GRMRecord | PackedRecord) -> _Prepared:
    if not isinstance(rec, enumerate_mod.PackedRecord):
        rec = pack_record(rec)
    decs, seen = [], set()
    for text, all_disjointed, data in rec.decompositions:
        dg = hashlib.sha256(data.encode()).hexdigest()[:32]  # _digest, without dumping twice
        if dg not in seen:
            seen.add(dg)
            decs.append((dg, {"digest": dg, "text": text, "all_disjointed": all_disjointed, "data": data}))
    return _Prepared(rec, decs, rec.units)


def _fill_new(p: _Prepared, run_id: int | None) -> None:
    rec = p.rec
    p.row = _new_row(rec, run_id)
    # (row, col, expr, cls), as _ENTRY_COLS without grm_id: the enumerator knows the classes; a
    # record read from elsewhere gets them recomputed
    classes = rec.entry_classes or [[entry_class(t) for t in rowtxt] for rowtxt in rec.structure_matrix]
    p.entries = [
        (r, c, t, k)
        for r, (rowtxt, rowcls) in enumerate(zip(rec.structure_matrix, classes), 1)
        for c, (t, k) in enumerate(zip(rowtxt, rowcls))
    ]
    p.jump_overs = [{"ordinal": i, "joint": joint, "input": inp, "data": data} for i, (joint, inp, data) in enumerate(rec.jump_over)]


def _chunks(seq: list, n: int = 400):
    # bounded IN lists: SQLite allows at most 999 parameters per statement before 3.32
    for i in range(0, len(seq), n):
        yield seq[i : i + n]


def _compiled_insert(dialect, table, cols: tuple):
    c = insert(table).compile(dialect=dialect, column_keys=list(cols))
    names = list(c.positiontup) if c.positional else None
    procs = {col: table.c[col].type.bind_processor(dialect) for col in cols}
    return str(c), names, {k: f for k, f in procs.items() if f is not None}


_COMPILED: dict = {}


def _insert_many(conn, table, rows: list[dict]) -> None:
    """``conn.execute(insert(table), rows)`` without SQLAlchemy's per-row parameter handling (half
    the write time at 10^5 rows): the INSERT compiled once per dialect, table and columns, each
    value put through its column type's bind processor, and the rows handed to the driver's
    executemany in the dialect's parameter style."""
    cols = tuple(rows[0])
    get = itemgetter(*cols)
    _insert_tuples(conn, table, cols, [get(r) for r in rows] if len(cols) > 1 else [(get(r),) for r in rows])


def _insert_tuples(conn, table, cols: tuple, rows: list[tuple]) -> None:
    """_insert_many for rows given as tuples of the values of ``cols``, in that order."""
    k = (conn.dialect.name, conn.dialect.paramstyle, table.name, cols)
    if k not in _COMPILED:
        _COMPILED[k] = _compiled_insert(conn.dialect, table, cols)
    sql, names, procs = _COMPILED[k]
    if names is None:  # a named parameter style
        params = [{c: (procs[c](v) if c in procs else v) for c, v in zip(cols, r)} for r in rows]
    else:
        if list(names) != list(cols):
            get = itemgetter(*(cols.index(nm) for nm in names))
            rows = [get(r) for r in rows] if len(names) > 1 else [(get(r),) for r in rows]
        params = rows
        if procs:
            fs = [procs.get(nm) for nm in names]
            params = [tuple(v if f is None else f(v) for f, v in zip(fs, t)) for t in rows]
    conn.exec_driver_sql(sql, params)


_ENTRY_COLS = ("grm_id", "row", "col", "expr", "cls")


def _write_batch(conn, batch: list[_Prepared], run_id: int | None, rep: "WriteReport") -> None:
    """One transaction's worth of records, with Core executemany: one INSERT per table.

    Rows are inserted in the order of the batch (ids follow it, as they did with the ORM): a new
    key gets its grms row, entries, decompositions, units and jump-overs; a key already stored
    gains only the decompositions (and units) it lacks, and its jointed flag is recomputed."""
    G, E, D, U, J = (m.__table__ for m in (GRMRow, EntryRow, DecompositionRow, GRMUnitRow, JumpOverRow))
    keys = list(dict.fromkeys(p.rec.key for p in batch))
    ids: dict[str, int] = {}
    flag: dict[int, bool] = {}  # grm id -> jointed as stored
    for part in _chunks(keys):
        for k, gid, jointed in conn.execute(select(G.c.key, G.c.id, G.c.jointed).where(G.c.key.in_(part))):
            ids[k] = gid
            flag[gid] = bool(jointed)
    have_decs: dict[int, dict[str, bool]] = {}  # grm id -> digest -> all_disjointed
    have_units: dict[int, set[str]] = {}
    for part in _chunks(list(ids.values())):
        for gid, dg, ad in conn.execute(select(D.c.grm_id, D.c.digest, D.c.all_disjointed).where(D.c.grm_id.in_(part))):
            have_decs.setdefault(gid, {})[dg] = bool(ad)
        for gid, u in conn.execute(select(U.c.grm_id, U.c.unit).where(U.c.grm_id.in_(part))):
            have_units.setdefault(gid, set()).add(u)

    new: dict[str, _Prepared] = {}  # the first record of each key not stored yet
    for p in batch:
        if p.rec.key not in ids and p.rec.key not in new:
            if p.row is None:
                _fill_new(p, run_id)
            new[p.rec.key] = p
    if new:
        _insert_many(conn, G, [p.row for p in new.values()])
        for part in _chunks(list(new)):
            for k, gid in conn.execute(select(G.c.key, G.c.id).where(G.c.key.in_(part))):
                ids[k] = gid
                flag[gid] = new[k].row["jointed"]
    entries, jumps, decs, units = [], [], [], []
    for p in batch:
        gid = ids[p.rec.key]
        if new.get(p.rec.key) is p:
            rep.new += 1
            entries += [(gid, *e) for e in p.entries]
            jumps += [dict(j, grm_id=gid) for j in p.jump_overs]
        else:
            rep.present += 1
        hd = have_decs.setdefault(gid, {})
        for dg, row in p.decs:
            if dg not in hd:
                hd[dg] = row["all_disjointed"]
                decs.append(dict(row, grm_id=gid))
                rep.decompositions_added += 1
        hu = have_units.setdefault(gid, set())
        for u in p.units:
            if u not in hu:
                hu.add(u)
                units.append({"grm_id": gid, "unit": u})
    if entries:
        _insert_tuples(conn, E, _ENTRY_COLS, entries)
    for table, rows in ((D, decs), (U, units), (J, jumps)):
        if rows:
            _insert_many(conn, table, rows)
    # jointed: none of its decompositions, stored or new, is all-disjointed
    fix = [{"b_id": gid, "b_jointed": not any(hd.values())} for gid, hd in have_decs.items() if flag[gid] != (not any(hd.values()))]
    if fix:
        conn.execute(update(G).where(G.c.id == bindparam("b_id")).values(jointed=bindparam("b_jointed")), fix)


@dataclass
class WriteReport:
    new: int = 0
    present: int = 0
    decompositions_added: int = 0


def add_records(store: Store, records: Iterable[GRMRecord | PackedRecord], run_id: int | None = None, report: WriteReport | None = None) -> WriteReport:
    """Insert records (GRMRecords, or PackedRecords as the enumerator's workers send them) in batched transactions (at most BATCH records each); a key already stored
    only gains missing decompositions. A kill between batches leaves every committed batch whole,
    and SIGINT / SIGTERM wait for the transaction in progress to end (Store.session)."""
    rep = report or WriteReport()
    batch: list[_Prepared] = []

    def flush():
        if not batch:
            return
        for p in batch:
            _fill_new(p, run_id)  # before the transaction: most records of a batch are new
        part = WriteReport()
        with store.session(write=True) as s:
            _write_batch(s.connection(), batch, run_id, part)
        # counted once committed: a rolled-back batch adds nothing to the report
        rep.new += part.new
        rep.present += part.present
        rep.decompositions_added += part.decompositions_added
        batch.clear()

    with fewer_collections():
        for rec in records:
            batch.append(_prepare(rec))
            if len(batch) >= BATCH:
                flush()
        flush()
    return rep


# ------------------------------------------------------------------ reading


def row_to_record(row: GRMRow) -> GRMRecord:
    n = row.dof
    mat = [["0"] * n for _ in range(n)]
    for e in row.entries:
        mat[e.row - 1][e.col] = e.expr
    # the order of enumerate.merge, so a stored record reads back equal to the enumerated one
    decs = sorted((json.loads(d.data) for d in row.decompositions), key=lambda d: json.dumps(d, sort_keys=True))
    jos = [json.loads(j.data) for j in sorted(row.jump_overs, key=lambda j: j.ordinal)]
    return GRMRecord(row.key, row.dof, row.links, json.loads(row.graph), mat, decs, jos)


@dataclass
class Filters:
    dof: tuple[int, ...] | None = None
    links: int | None = None
    max_links: int | None = None
    unit: str | None = None
    jointed: bool | None = None
    jump_over: bool | None = None
    pattern: object | None = None  # atlas.pattern.Pattern
    limit: int | None = None


def query(store: Store, f: Filters, session=None) -> Iterator[GRMRow]:
    stmt = select(GRMRow).options(
        selectinload(GRMRow.entries), selectinload(GRMRow.decompositions), selectinload(GRMRow.jump_overs), selectinload(GRMRow.units)
    )
    stmt = _where(stmt, f).order_by(GRMRow.dof, GRMRow.links, GRMRow.key)
    if f.limit is not None and f.pattern is None:
        stmt = stmt.limit(f.limit)  # the pattern is matched in Python, so only then is the cut in SQL
    n = 0
    with store.session() as s:
        for row in s.scalars(stmt).yield_per(500) if f.pattern is None and f.limit is None else s.scalars(stmt):
            if f.pattern is not None and not f.pattern.matches_rows(_pattern_rows(row)):
                continue
            yield row
            n += 1
            if f.limit is not None and n >= f.limit:
                return


def count(store: Store, f: Filters) -> int:
    """How many GRMs pass the filters, ignoring f.limit (the M of 'N of M')."""
    with store.session() as s:
        if f.pattern is None:
            return s.scalar(_where(select(func.count()).select_from(GRMRow), f))
        return sum(f.pattern.matches_rows(_pattern_rows(p)) for p in s.scalars(_where(select(GRMRow.pattern), f)))


def _where(stmt, f: Filters):
    if f.dof:
        stmt = stmt.where(GRMRow.dof.in_(f.dof))
    if f.links is not None:
        stmt = stmt.where(GRMRow.links == f.links)
    if f.max_links is not None:
        stmt = stmt.where(GRMRow.links <= f.max_links)
    if f.unit:
        stmt = stmt.where(GRMRow.id.in_(select(GRMUnitRow.grm_id).where(GRMUnitRow.unit == f.unit)))
    if f.jointed is not None:
        stmt = stmt.where(GRMRow.jointed == f.jointed)
    if f.jump_over is not None:
        stmt = stmt.where(GRMRow.jump_over_capable == f.jump_over)
    if f.pattern is not None:
        stmt = stmt.where(GRMRow.dof == f.pattern.dof)
    return stmt


def _pattern_rows(row) -> list[list[str]]:
    """The pattern of a GRMRow, or a stored pattern text, as rows of '0'/'x'."""
    return [r.split() for r in (row if isinstance(row, str) else row.pattern).split(" / ")]


def counts(store: Store) -> list[dict]:
    with store.session() as s:
        q = (
            select(
                GRMRow.dof, GRMRow.links, func.count(),
                func.sum(func.cast(GRMRow.jointed, Integer)), func.sum(func.cast(GRMRow.jump_over_capable, Integer)),
            )
            .group_by(GRMRow.dof, GRMRow.links)
            .order_by(GRMRow.dof, GRMRow.links)
        )
        out = []
        for dof, links, total, jointed, jump in s.execute(q):
            jointed, jump = int(jointed or 0), int(jump or 0)
            out.append({"dof": dof, "links": links, "total": total, "disjointed": total - jointed, "jointed": jointed, "jump_over_capable": jump})
        return out


def by_prefix(store: Store, prefix: str) -> GRMRecord:
    prefix = prefix.strip().lower()
    if not prefix or any(c not in "0123456789abcdef" for c in prefix):
        raise GRMError(f"'{prefix}' is not a key prefix (keys are hexadecimal)")
    with store.session() as s:
        rows = list(
            s.scalars(
                select(GRMRow)
                .where(GRMRow.key.like(prefix + "%"))
                .limit(6)
                .options(selectinload(GRMRow.entries), selectinload(GRMRow.decompositions), selectinload(GRMRow.jump_overs))
            )
        )
        if not rows:
            raise GRMError(f"no GRM in the atlas has a key starting with '{prefix}'")
        if len(rows) > 1:
            shown = ", ".join(r.key for r in rows[:5])
            n = s.scalar(select(func.count()).select_from(GRMRow).where(GRMRow.key.like(prefix + "%")))
            raise GRMError(f"key prefix '{prefix}' is ambiguous: {n} GRMs match ({min(n, 5)} of {n} shown): {shown}")
        return row_to_record(rows[0])


def find_key(store: Store, key: str) -> GRMRecord | None:
    with store.session() as s:
        row = s.scalars(
            select(GRMRow).where(GRMRow.key == key).options(selectinload(GRMRow.entries), selectinload(GRMRow.decompositions), selectinload(GRMRow.jump_overs))
        ).first()
        return row_to_record(row) if row else None


def sizes_present(store: Store) -> set[tuple[int, int]]:
    with store.session() as s:
        return set(s.execute(select(GRMRow.dof, GRMRow.links).distinct()).all())


def max_links_by_dof(store: Store) -> dict[int, int]:
    """The largest --max-links of a finished enumerate run, per DOF (what the atlas is complete for)."""
    out: dict[int, int] = {}
    with store.session() as s:
        for r in s.scalars(select(Run).where(Run.command == "enumerate", Run.status == "done")):
            p = json.loads(r.params)
            for d in p.get("dofs", []):
                # the derived sets hold every published unit (and JU-d1 ...): complete as well
                if p.get("units") in ("published", "extended", "derived", "derived-extended") and p.get("jointed") == "any":
                    out[d] = max(out.get(d, 0), p["max_links"])
    return out


# ------------------------------------------------------------------ verification


def verify_record(rec: GRMRecord, seeds=(11, 12)) -> list[str]:
    """Problems found re-deriving a stored record: key, Tsai at random exact points, pattern."""
    from ..jumpover import entry_name

    problems = []
    try:
        g = GRM.from_json(rec.graph)
        st = analyse(g)
    except GRMError as exc:
        return [f"{rec.key}: stored graph is invalid: {exc}"]
    key = canonicalize(st).key
    if key != rec.key:
        problems.append(f"{rec.key}: graph gives key {key}")
    names = [ratio_name(j, k) for j, k in g.gear_pairs]
    allowed = set(names)
    try:
        A = [[parse(t, allowed) for t in row] for row in rec.structure_matrix]
    except GRMError as exc:
        return problems + [f"{rec.key}: stored matrix unreadable: {exc}"]
    for sd in seeds:
        point = {nm: sample_value(nm, sd) for nm in names}
        T = tsai_numeric(st, point)
        if T is None:
            problems.append(f"{rec.key}: Tsai's system is singular at a sample point")
            break
        subs = {sympy.Symbol(k): sympy.Rational(v.numerator, v.denominator) for k, v in point.items()}
        for r in range(rec.dof):
            for c in range(rec.dof):
                val = A[r][c].xreplace(subs)
                if Fraction(int(sympy.numer(val)), int(sympy.denom(val))) != T[r][c]:
                    problems.append(f"{rec.key}: the entry of {entry_name(r, c, g.inputs)} differs from Tsai's solution")
                    return problems
    return problems
