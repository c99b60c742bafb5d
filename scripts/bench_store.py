"""What the atlas writes cost in an `enumerate` run: compute-only time against the time of writing
the same records into a fresh SQLite file, in one process and one run (a ratio, not a timing test).

    python scripts/bench_store.py                 # 3 DOF up to 12 links
    python scripts/bench_store.py --dof 3 --max-links 11 --repeat 3 --json

``writes_share(dof, max_links)`` runs the shard tasks exactly as `enumerate --jobs 1` does
(atlas.enumerate.run_shard over tasks_for), keeping each shard's records, then writes them shard by
shard, each sorted by key, with atlas.store.atlas.add_records into a new SQLite file, between
start_run/sync_units and finish_run as the command does. It reports both times (wall and CPU) and
the writes' share of the whole, ``write / (compute + write)``; the target is at most 20%.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def _clock():
    return time.perf_counter(), time.process_time()


def writes_share(dof: int = 3, max_links: int = 12, db_dir: str | None = None) -> dict:
    """Compute-only and write times of one enumeration (see the module docstring)."""
    from atlas.enumerate import Params, run_shard, tasks_for, unit_names
    from atlas.store import atlas as A
    from atlas.store.db import open_store

    params = Params((dof,), max_links)
    tasks = tasks_for(params)
    w0, c0 = _clock()
    parts = [run_shard(*t) for t in tasks]
    w1, c1 = _clock()
    with tempfile.TemporaryDirectory(dir=db_dir) as d:
        store = open_store(os.path.join(d, "bench.sqlite"), create=True)
        w2, c2 = _clock()
        run_id = A.start_run(store, "enumerate", params.to_json())
        A.sync_units(store, [nm for k in ("IU", "TU", "JU") for nm in unit_names("published", k)])
        rep = A.WriteReport()
        for recs, _ in parts:
            A.add_records(store, sorted(recs.values(), key=lambda r: r.key), run_id, rep)
        A.finish_run(store, run_id, "done", {"new": rep.new})
        w3, c3 = _clock()
        with store.session() as s:
            from sqlalchemy import func, select

            from atlas.store.models import DecompositionRow, EntryRow, GRMRow

            rows = {m.__tablename__: s.scalar(select(func.count()).select_from(m)) for m in (GRMRow, EntryRow, DecompositionRow)}
        store.close()
    compute, write = w1 - w0, w3 - w2
    return {
        "dof": dof, "max_links": max_links, "grms": rep.new, "rows": rows,
        "compute_s": round(compute, 3), "write_s": round(write, 3),
        "compute_cpu_s": round(c1 - c0, 3), "write_cpu_s": round(c3 - c2, 3),
        "write_share": round(write / (compute + write), 4),
        "write_share_cpu": round((c3 - c2) / ((c1 - c0) + (c3 - c2)), 4),
        "grms_written_per_s": round(rep.new / write, 1) if write else None,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dof", type=int, default=3)
    ap.add_argument("--max-links", type=int, default=12)
    ap.add_argument("--repeat", type=int, default=1, help="runs; the one with the smallest write share is kept")
    ap.add_argument("--json", action="store_true", help="one JSON line instead of the text")
    a = ap.parse_args(argv)
    runs = [writes_share(a.dof, a.max_links) for _ in range(a.repeat)]
    best = min(runs, key=lambda r: r["write_share"])
    if a.json:
        print(json.dumps(best))
        return
    print(f"enumerate {a.dof} DOF up to {a.max_links} links: {best['grms']} GRMs, rows {best['rows']}")
    print(f"  compute only   {best['compute_s']:8.3f} s wall  {best['compute_cpu_s']:8.3f} s CPU")
    print(f"  SQLite writes  {best['write_s']:8.3f} s wall  {best['write_cpu_s']:8.3f} s CPU  "
          f"({best['grms_written_per_s']} GRMs/s)")
    print(f"  writes' share of the run: {100 * best['write_share']:.1f}% wall, {100 * best['write_share_cpu']:.1f}% CPU (target: at most 20%)")
    if a.repeat > 1:
        print("  all runs' shares: " + ", ".join(f"{100 * r['write_share']:.1f}%" for r in runs))


if __name__ == "__main__":
    main()
