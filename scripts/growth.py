#!/usr/bin/env python
"""Growth of the enumeration with the number of links, for the 5- and 6-DOF estimates.

    python scripts/growth.py [--dof 5,6] [--from 16] [--to 21] [--budget 600]

For each DOF and each link bound L (ascending) it measures, in this process: the MTL items built
(pruned: only those some candidate can hold) and those there are (counted), every
multiset of total width n within the link budget (counted, not walked: atlas.enumerate.Completions),
what generation cuts, the candidates composed and checked, the distinct GRMs, and the CPU seconds of
``enumerate_grms(dof, L)`` (no database) split into item lists and the rest. It stops a DOF when
the last run took more than --budget CPU seconds, then fits log(CPU seconds) and log(candidates)
linear in L over the last three runs and extrapolates to --estimate (default 24 links): the CPU
seconds of that run and its wall time on N Dask workers (CPU / N, plus the item lists once per
worker). One JSON line per run on stdout, then one with the estimates.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time


def measure(dof: int, links: int) -> dict:
    from atlas.enumerate import Completions, Stats, _items, enumerate_grms, item_levels

    budget = links - (dof + 1)
    clock = time.process_time
    t0 = clock()
    items = _items(dof, budget, "published", "any")
    t_items = clock() - t0
    levels = item_levels(dof, budget)  # every item, counted, not built (only `items` are built)
    every = Completions.total(levels, dof, budget, dof)
    st = Stats()
    t1 = clock()
    recs = enumerate_grms(dof, links, stats_out=st, shards=1)
    t_run = clock() - t1
    per_links: dict[int, int] = {}
    for r in recs:
        per_links[r.links] = per_links.get(r.links, 0) + 1
    return {
        "dof": dof, "links": links, "items": len(items), "items_unpruned": sum(map(sum, levels.values())), "multisets": every, "cut_repeated_input": st.cut_repeated_input,
        "cut_singular": st.cut_singular, "candidates": st.candidates, "distinct": len(recs),
        "by_links": {str(k): v for k, v in sorted(per_links.items())},
        "items_cpu_s": round(t_items, 2), "cpu_s": round(t_items + t_run, 2),
        "stages_cpu_s": {k: round(v, 2) for k, v in st.seconds.items()},
    }


def fit(xs, ys):
    """Least squares log(y) = a + b x; (a, b)."""
    ly = [math.log(max(y, 1e-9)) for y in ys]
    n = len(xs)
    mx, my = sum(xs) / n, sum(ly) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    b = sum((x - mx) * (y - my) for x, y in zip(xs, ly)) / sxx if sxx else 0.0
    return my - b * mx, b


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dof", default="5,6")
    ap.add_argument("--from", dest="lo", type=int, default=16)
    ap.add_argument("--to", dest="hi", type=int, default=21)
    ap.add_argument("--budget", type=float, default=600.0, help="stop a DOF after a run longer than this (CPU s)")
    ap.add_argument("--estimate", type=int, default=24)
    ap.add_argument("--workers", default="2,8,32,128")
    args = ap.parse_args(argv)
    estimates = []
    for dof in (int(x) for x in args.dof.split(",")):
        runs = []
        for links in range(args.lo, args.hi + 1):
            r = measure(dof, links)
            runs.append(r)
            print(json.dumps(r, sort_keys=True), flush=True)
            if r["cpu_s"] > args.budget:
                break
        use = [r for r in runs if r["candidates"] > 0][-3:]
        if len(use) >= 2:
            xs = [r["links"] for r in use]
            a, b = fit(xs, [r["cpu_s"] for r in use])
            ac, bc = fit(xs, [r["candidates"] for r in use])
            ai, bi = fit(xs, [r["items_cpu_s"] for r in use])
            L = args.estimate
            cpu, items_s = math.exp(a + b * L), math.exp(ai + bi * L)
            est = {"dof": dof, "estimate_links": L, "fit_links": xs, "cpu_growth_per_link": round(math.exp(b), 2),
                   "candidate_growth_per_link": round(math.exp(bc), 2), "candidates": round(math.exp(ac + bc * L)),
                   "cpu_s": round(cpu), "item_lists_cpu_s_per_worker": round(items_s),
                   "wall_s_on_workers": {w: round(cpu / int(w) + items_s) for w in args.workers.split(",")}}
            estimates.append(est)
            print(json.dumps(est, sort_keys=True), flush=True)
    print(json.dumps({"estimates": estimates}, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
