"""CPU time of `grm-atlas gears` on a fixed sample of atlas GRMs and patterns, each request in its
own process (as a user runs it), against the bound of 30 CPU s per request.

    python scripts/bench_gears.py                      # builds 3 DOF up to 13 links in a temp dir
    python scripts/bench_gears.py --db atlas.sqlite --json
    python scripts/bench_gears.py --quick              # two cases, for the tests

The sample: the paper's Fig. 3 (free geometry, the paper's geometry, a fixed link length), the
three atlas GRMs and patterns the search once spent 500 CPU s and more on, and the first GRMs (by
key) that `grm-atlas design` lists for three patterns. CPU s = user + system of the child process
(resource.getrusage). A request that finds no design (exit 2, one line) is timed the same way.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FIG3 = "x x x / 0 0 x / 0 x 0"
PAPER = ["--share", "6:7,9", "--bevel", "5:a,d", "--spur", "2:a,b", "--spur", "3:b,c"]
# (target, pattern, extra options)
FIXED = [
    ("--example fig3", FIG3, []),
    ("--example fig3", FIG3, PAPER),
    ("--example fig3", FIG3, ["--bevel", "5:a,d", "--spur", "2:a,b", "--length", "2=40"]),
    ("1d27e27e", "x x x / x 0 x / x x x", []),
    ("8ed29a59", "x x x / x 0 x / x x x", []),
    ("bf12f070", "x x x / x x 0 / x 0 x", []),
]
DESIGN_PATTERNS = [FIG3, "x x x / x x 0 / x 0 x", "x x x / 0 x x / 0 0 x"]
PER_PATTERN = 3


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "atlas.cli", *args]


def timed(args: list[str]) -> dict:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(args, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    out = {"rc": p.returncode, "cpu_s": round(cpu, 2), "wall_s": round(wall, 2)}
    if p.returncode == 0:
        res = json.loads(p.stdout)
        out["designs"] = len(res["designs"])
        out["exact_count"] = res["count"]["exact"]
        out["cut"] = any("work bound" in n for n in res.get("notes", []))
    else:
        out["error"] = p.stderr.strip().splitlines()[-1] if p.stderr.strip() else ""
    return out


def sample(db: str, quick: bool) -> list[tuple[str, str, list[str]]]:
    cases = list(FIXED[:2] if quick else FIXED)
    if quick:
        return cases
    for pat in DESIGN_PATTERNS:
        p = subprocess.run(cli("design", "--pattern", pat, "--db", db, "--format", "json", "--limit", str(PER_PATTERN)),
                           capture_output=True, text=True, cwd=ROOT)
        if p.returncode != 0:
            continue
        for rec in json.loads(p.stdout)[:PER_PATTERN]:
            cases.append((rec["key"][:12], pat, []))
    return cases


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--db", help="an atlas with 3 DOF up to 13 links (built in a temp dir if absent)")
    ap.add_argument("--quick", action="store_true", help="the first two cases only (no atlas needed)")
    ap.add_argument("--bound", type=float, default=30.0, help="CPU s a request may take [30]")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        db = a.db
        if db is None and not a.quick:
            db = os.path.join(tmp, "atlas.sqlite")
            subprocess.run(cli("enumerate", "--dof", "3", "--max-links", "13", "--db", db, "--quiet"), check=True,
                           capture_output=True, cwd=ROOT)
        rows = []
        for target, pat, extra in sample(db, a.quick):
            args = target.split() + ["--pattern", pat, *extra, "--format", "json", "-q"]
            if not target.startswith("--"):
                args += ["--db", db]
            r = timed(cli("gears", *args))
            r.update(target=target, pattern=pat, options=" ".join(extra))
            rows.append(r)
            if not a.json:
                print(f"{r['cpu_s']:7.2f} CPU s {r['wall_s']:7.2f} s  rc {r['rc']}  {target} {pat!r} {' '.join(extra)}"
                      + (f"  {r.get('designs')} designs" + (" (work bound)" if r.get("cut") else "") if r["rc"] == 0 else f"  {r.get('error')}"),
                      file=sys.stderr, flush=True)
    worst = max(rows, key=lambda r: r["cpu_s"])
    summary = {"cases": rows, "slowest_cpu_s": worst["cpu_s"], "slowest": f"{worst['target']} {worst['pattern']}",
               "bound_cpu_s": a.bound, "within_bound": worst["cpu_s"] <= a.bound,
               "machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0]}}
    if a.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"slowest {worst['cpu_s']:.2f} CPU s ({summary['slowest']}); bound {a.bound:g}: "
              f"{'met' if summary['within_bound'] else 'missed'}")
    return 0 if summary["within_bound"] else 1


if __name__ == "__main__":
    sys.exit(main())
