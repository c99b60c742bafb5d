"""Regenerate the README's counts table: 1 DOF up to 6 links, 2 DOF up to 9, 3 DOF up to 11.

    python scripts/counts_table.py [--jobs 2]
    python scripts/counts_table.py --db A.sqlite [--db B.sqlite ...]   # tabulate existing atlases
    python scripts/counts_table.py --enumerate 3:16 [--jobs 2]          # counts only, no database

Without --db it enumerates into a temporary SQLite atlas with the library (the same code as
`grm-atlas enumerate`). It prints a Markdown table of GRMs per (dof, links): total, disjointed,
jointed, multi-jointed (every composition has two or more jointed units, i.e. jointed MTL pairs),
jump-over capable. With several --db the rows of all of them are printed (sizes present in more
than one atlas must agree).
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections import Counter
from pathlib import Path

from sqlalchemy import text

from atlas.enumerate import enumerate_grms
from atlas.store import atlas as A
from atlas.store.db import open_store

SIZES = [(1, 6), (2, 9), (3, 11)]
COLS = ("total", "disjointed", "jointed", "multi_jointed", "jump_over_capable")


def multi_jointed(store) -> Counter:
    """(dof, links) -> GRMs all of whose compositions have at least two jointed units."""
    q = text("SELECT g.id, g.dof, g.links, d.data FROM grms g JOIN decompositions d ON d.grm_id = g.id ORDER BY g.id")
    every: dict[int, list] = {}
    with store.engine.connect() as con:
        for gid, dof, links, data in con.execute(q):
            k = sum(1 for m in json.loads(data)["mtls"] if m["kind"] == "jointed")
            e = every.setdefault(gid, [dof, links, True])
            e[2] = e[2] and k >= 2
    out = Counter()
    for dof, links, ok in every.values():
        out[(dof, links)] += ok
    return out


def rows_of(store) -> list[dict]:
    mj = multi_jointed(store)
    rows = A.counts(store)
    for r in rows:
        r["multi_jointed"] = mj[(r["dof"], r["links"])]
    return rows


def counts_only(dof: int, links: int, jobs: int) -> list[dict]:
    """The table's rows from the enumerator's shard results, folded as they arrive (a few flags per
    key, no records kept and no database): for sizes whose atlas would not fit the time at hand."""
    from atlas.enumerate import Params, iter_parts, tasks_for

    flags: dict[str, list] = {}  # key -> [dof, links, has an all-disjointed composition, every one 2+ jointed, jump-over]
    for recs, _st in iter_parts(tasks_for(Params((dof,), links), jobs, 16 * jobs), jobs):
        for r in recs.values():
            disj = any(d["all_disjointed"] for d in r.decompositions)
            multi = all(sum(1 for m in d["mtls"] if m["kind"] == "jointed") >= 2 for d in r.decompositions)
            f = flags.get(r.key)
            if f is None:
                flags[r.key] = [r.dof, r.links, disj, multi, bool(r.jump_over)]
            else:
                f[2], f[3] = f[2] or disj, f[3] and multi
    rows: dict[tuple, dict] = {}
    for d, l, disj, multi, jump in flags.values():
        r = rows.setdefault((d, l), {"dof": d, "links": l, **{c: 0 for c in COLS}})
        r["total"] += 1
        r["disjointed"] += disj
        r["jointed"] += not disj
        r["multi_jointed"] += multi
        r["jump_over_capable"] += jump
    return [rows[k] for k in sorted(rows)]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--db", action="append", help="tabulate this existing atlas instead of enumerating (repeatable)")
    ap.add_argument("--enumerate", dest="size", metavar="DOF:LINKS", help="count this size without a database")
    args = ap.parse_args()
    t0 = time.perf_counter()
    rows: dict[tuple, dict] = {}
    if args.size:
        d, l = map(int, args.size.split(":"))
        rows = {(r["dof"], r["links"]): r for r in counts_only(d, l, args.jobs)}
    elif args.db:
        for db in args.db:
            for r in rows_of(open_store(db)):
                key = (r["dof"], r["links"])
                if key in rows and any(rows[key][c] != r[c] for c in COLS):
                    raise SystemExit(f"counts_table: {db} disagrees with an earlier atlas at {key}: {r} vs {rows[key]}")
                rows[key] = r
    else:
        with tempfile.TemporaryDirectory() as tmp:
            store = open_store(str(Path(tmp) / "atlas.sqlite"), create=True)
            for dof, links in SIZES:
                A.add_records(store, enumerate_grms(dof, links, jobs=args.jobs))
            rows = {(r["dof"], r["links"]): r for r in rows_of(store)}
            store.engine.dispose()
    dt = time.perf_counter() - t0
    print("| DOF | links | total | disjointed | jointed | every composition 2+ jointed units | jump-over capable |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for key in sorted(rows):
        r = rows[key]
        print(f"| {r['dof']} | {r['links']} | " + " | ".join(str(r[c]) for c in COLS) + " |")
    tot = {c: sum(r[c] for r in rows.values()) for c in COLS}
    print("| all | | " + " | ".join(str(tot[c]) for c in COLS) + " |")
    print(f"\n({dt:.1f} s)")


if __name__ == "__main__":
    main()
