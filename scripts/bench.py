#!/usr/bin/env python
"""The enumerator's benchmarks, measured in one run on this machine; prints tables and, as the last
line of stdout, one JSON object with every figure.

    python scripts/bench.py            # the full run (about half an hour on 2 cores)
    python scripts/bench.py --quick    # a reduced run (under a minute), e.g. as a smoke test
    python scripts/bench.py --reach    # only section 11, the 6-DOF cases against 1563d9e (a few minutes)

What is measured:

1. throughput: ``grm-atlas enumerate`` as a child process into a fresh SQLite file (generation,
   checks, symbolic records, jump-over and the SQLite writes all included), per case DOF:LINKS:
   distinct GRMs stored per second of wall time (process start to exit) and per CPU second (user +
   system of the process and its workers: the per-core figure, which other load on the machine
   does not inflate), and the peak RSS of the process (ru_maxrss from wait4); best of --repeat
   runs each (by CPU s: on this shared VM a single run's CPU time varies by 10-20%), with the peak
   RSS the largest of them.
2. memory: peak RSS above a trivial run's (the interpreter and imports), against candidates and
   distinct keys, and the largest case again with 8x the shards (memory held per shard).
3. dedup: canonical keys (atlas.canonical.canonicalize + a dict) against pairwise networkx VF2 (each
   candidate compared with every kept representative, nx.is_isomorphic on the coloured graph, no
   bucketing) on the same candidates: the first N valid (composable, non-singular) candidates of a
   seeded shuffle of all candidates of DOF:LINKS, before de-duplication.
4. structure matrix: unit-by-unit evaluation (unitwise_factored, exact factored rational
   functions; and unitwise_matrix, plain sympy) against Tsai's simultaneous solve
   (kinematics.tsai_matrix, exact over the fraction field) per GRM, on a seeded sample of the
   distinct GRMs of the dedup set; every sampled matrix is checked equal (untimed).
5. jobs: ``enumerate --jobs 1`` against ``--jobs 2`` on one case (best of --repeat runs each), the
   two exports compared byte for byte; and in the same rounds two independent ``--jobs 1`` runs at
   once, the machine's ceiling for two processes (2 x alone / at once; both vCPUs busy slow each
   other down here), with the share of it that ``--jobs 2`` reaches.
6. split: the library path in a child process (``enumerate_grms`` then
   ``store.add_records`` into SQLite) on one case, CPU seconds per stage: generation (the candidate
   walk, item lists, shard partition), checks (compose, validate, unit-by-unit against Tsai
   modulo a prime), key (pynauty), symbolic (A renamed from the cached item columns, text,
   decompositions), jump-over, merge, writes; and the interpreter's imports.
8. start-up (``scripts/bench_startup.py``): median seconds of ``grm-atlas --help`` and
   ``counts`` on an empty atlas against ``python -c pass`` and the old eager imports, and the
   ``--help`` of the baseline commit's tree.
9. writes (``scripts/bench_store.py``): the SQLite writes' share of an in-process ``enumerate``
   (compute, then ``add_records``), CPU seconds.
7. before/after: the same ``enumerate`` cases with the code of --baseline-commit
   (default 3481a76, extracted with ``git archive`` into a temporary folder and put first on
   PYTHONPATH), in the same run: GRMs per CPU second of both, and whether the exports are
   byte-identical.
10. reference (the target's two figures against one host): the baseline commit was measured
   at "about 250 GRMs per CPU second" (3 DOF up to 12 links, 2,830 GRMs in about 11.3 CPU s) and
   the target is 1,500 at 3 DOF up to 13 links: 6x. The largest 3-DOF throughput case of this code and
   the baseline commit's 3:12 run in alternation, --repeat rounds, best of each by CPU s; the
   ratio of their GRMs per CPU s is what this host's speed cancels from, and ``host_factor`` (the
   baseline's CPU s over that 11.3) says how much slower this host is than when the baseline
   was rated. The throughput line is given both ways: as measured, and as this ratio
   against 6x (the same as the measured rate times the host factor against 1,500).
11. reach (``--reach``, alone): ``enumerate`` into SQLite with this code and with
   --baseline-commit (default 1563d9e in this mode) on --cases (default 6:24,6:25,3:13), the two
   alternated (the order flips each round), --repeat rounds, best of each by CPU s, and the old
   over the new CPU s; the exports compared byte for byte, and where they differ, without the
   entry text (``--fields`` of every column but the graph, the structure matrix and the
   jump-over: keys, counts, patterns, units and decompositions); and the split (6) on
   --split-case (default 6:24) for the walk's share of the CPU (the generation stage).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import random
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TARGETS = {
    "unitwise_vs_tsai": 100.0,  # x faster per GRM
    "key_vs_vf2_at_5000": 20.0,  # x faster, and growing with the candidates
    "grms_per_s_per_core_3dof": 1500.0,  # end to end into SQLite, 3 DOF up to 13 links
    "jobs2_speedup": 1.8,  # on 3 DOF up to 14 links
}
REACH_TARGETS = {
    "6:25": 2.8,  # old CPU s / new CPU s, at least
    "3:13": 1.0,  # no slower
    "walk_share": 0.10,  # the generation stage's share of the split case's CPU, at most
}
REACH = dict(cases="6:24,6:25,3:13", baseline_commit="1563d9e", repeat=3, split_case="6:24")
# every record field but those holding entry text (graph, structure matrix, jump-over conditions)
NO_TEXT_FIELDS = "key,dof,links,jointed,jump_over_capable,pattern,units,decompositions"

# the baseline as the target was set against it: 3481a76, 3 DOF up to 12 links, 2,830 GRMs in ~11.3 CPU s
ISSUE_REFERENCE = {"commit": "3481a76", "case": "3:12", "grms": 2830, "cpu_s": 11.3}

FULL = dict(
    throughput="3:11,3:12,3:13,4:13,4:14",
    dedup_source="3:13",
    dedup_sizes="1000,2000,5000",
    struct_sample=100,
    jobs_case="3:14",
    # best of 5 per --jobs setting, interleaved: on this shared 2-vCPU host the same run varies by
    # 10-50% from one minute to the next, and the best is the least disturbed one
    repeat=5,
    memory_shards=64,
    split_case="3:13",
    baseline_cases="3:12,3:13",
    baseline_commit="3481a76",
    reference_case="3:12",  # the issue's own baseline case (ISSUE_REFERENCE)
)
QUICK = dict(
    throughput="3:9,3:10,4:12",
    dedup_source="3:11",
    dedup_sizes="200,400,800",
    struct_sample=12,
    jobs_case="3:10",
    repeat=1,
    memory_shards=32,
    split_case="3:10",
    baseline_cases="3:10",
    baseline_commit="3481a76",
    reference_case="3:9",
)


# ------------------------------------------------------------------ machine


def machine() -> dict:
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        usable = os.cpu_count()
    return {
        "nproc": usable,
        "cpu_count": os.cpu_count(),
        "cpu": cpu,
        "python": platform.python_version(),
        "platform": platform.platform(),
    }


def loadavg() -> list[float]:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:  # pragma: no cover
        return []


# ------------------------------------------------------------------ child processes


def cli_argv(args) -> list[str]:
    return [sys.executable, "-m", "atlas.cli", *map(str, args)]


def cli_failed(args, code: int, stderr: str) -> SystemExit:
    return SystemExit(f"bench: grm-atlas {' '.join(map(str, args))} failed ({code}):\n{stderr}")


def run_cli(args: list[str], code_dir: Path | None = None) -> dict:
    """Run `grm-atlas ARGS` as a child; wall seconds, CPU seconds (with its reaped workers), peak
    RSS (MiB, the largest of the process and its workers) and stdout. ``code_dir``: run the atlas
    package found there (an older commit) instead of the installed one."""
    env = None
    if code_dir is not None:
        env = {**os.environ, "PYTHONPATH": str(code_dir) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        t0 = time.perf_counter()
        # cwd: `-m` puts the working directory first on sys.path, ahead of PYTHONPATH
        p = subprocess.Popen(cli_argv(args), stdout=out, stderr=err, env=env,
                             cwd=str(code_dir) if code_dir is not None else None)
        _, status, ru = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read(), err.read()
    if p.returncode != 0:
        raise cli_failed(args, p.returncode, stderr)
    return {"wall": wall, "cpu": ru.ru_utime + ru.ru_stime, "rss_mb": ru.ru_maxrss / 1024, "stdout": stdout}


def enumerate_case(dof: int, links: int, tmp: Path, *extra, code_dir: Path | None = None) -> dict:
    db = tmp / f"e_{dof}_{links}_{'_'.join(map(str, extra)) or 'default'}_{time.monotonic_ns()}.sqlite"
    r = run_cli(["enumerate", "--dof", dof, "--max-links", links, "--db", db, "-q", "--format", "json", *extra], code_dir)
    s = json.loads(r["stdout"])
    return {
        "dof": dof, "links": links, "args": list(map(str, extra)), "candidates": s["candidates"], "distinct": s["distinct"],
        "new": s["new"], "wall_s": round(r["wall"], 3), "run_s": s["seconds"], "cpu_s": round(r["cpu"], 3),
        "grms_per_s": round(s["distinct"] / r["wall"], 1), "grms_per_s_run": round(s["distinct"] / s["seconds"], 1) if s["seconds"] else None,
        "grms_per_cpu_s": round(s["distinct"] / r["cpu"], 1), "peak_rss_mb": round(r["rss_mb"], 1), "db": str(db),
    }


def export(db: str, code_dir: Path | None = None) -> str:
    return run_cli(["export", "--db", db], code_dir)["stdout"]


# ------------------------------------------------------------------ 6, 7: split, before/after


def bench_split(dof: int, links: int, tmp: Path) -> dict:
    """CPU seconds per stage of the library path, in a fresh child process (see the docstring)."""
    db = tmp / f"split_{dof}_{links}.sqlite"
    code = (
        "import json,time;c=time.process_time;t0=c();"
        "from atlas.enumerate import enumerate_grms,Stats;from atlas.store import atlas as A;from atlas.store.db import open_store;"
        f"t1=c();st=Stats();r=enumerate_grms({dof},{links},stats_out=st);t2=c();"
        f"s=open_store({str(db)!r},create=True);A.add_records(s,r);t3=c();"
        "print(json.dumps({'imports':t1-t0,'compute':t2-t1,'writes':t3-t2,'distinct':len(r),'stages':dict(st.seconds),'stats':st.to_json()}))"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"bench: split run failed:\n{p.stderr}")
    d = json.loads(p.stdout)
    db.unlink(missing_ok=True)
    stages = {k: round(d["stages"].get(k, 0.0), 3) for k in ("generation", "checks", "key", "symbolic", "jump_over")}
    stages["merge"] = round(max(0.0, d["compute"] - sum(d["stages"].values())), 3)
    stages["writes"] = round(d["writes"], 3)
    total = d["compute"] + d["writes"]
    st = d["stats"]
    return {
        "case": f"{dof}:{links}", "distinct": d["distinct"], "candidates": st["candidates"],
        "cut_repeated_input": st["cut_repeated_input"], "cut_singular": st["cut_singular"],
        "imports_s": round(d["imports"], 3), "stages_s": stages, "total_s": round(total, 3),
        "shares": {k: round(v / total, 3) for k, v in stages.items()} if total else {},
        "grms_per_cpu_s": round(d["distinct"] / total, 1) if total else None,
    }


def old_code(commit: str, tmp: Path) -> Path:
    """The atlas package of ``commit`` extracted into tmp (git archive: no worktree is created)."""
    out = tmp / f"code_{commit}"
    if out.exists():  # extracted already in this run
        return out
    out.mkdir()
    root = Path(__file__).resolve().parent.parent
    arc = subprocess.run(["git", "-C", str(root), "archive", commit, "atlas"], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(out)], input=arc, check=True)
    return out


def bench_before_after(cases, commit: str, tmp: Path) -> list[dict]:
    code = old_code(commit, tmp)
    rows = []
    for dof, links in cases:
        new = enumerate_case(dof, links, tmp)
        old = enumerate_case(dof, links, tmp, code_dir=code)
        same = export(new["db"]) == export(old["db"], code)
        for r in (new, old):
            Path(r["db"]).unlink(missing_ok=True)
        rows.append({
            "case": f"{dof}:{links}", "distinct": new["distinct"], "identical_export": same,
            "old_candidates": old["candidates"], "new_candidates": new["candidates"],
            "old_cpu_s": old["cpu_s"], "new_cpu_s": new["cpu_s"], "old_grms_per_cpu_s": old["grms_per_cpu_s"],
            "new_grms_per_cpu_s": new["grms_per_cpu_s"], "cpu_ratio": round(old["cpu_s"] / new["cpu_s"], 2),
        })
    return rows


def bench_reference(new_case: tuple[int, int], old_case: tuple[int, int], commit: str, tmp: Path, repeat: int) -> dict:
    """This code's new_case and the baseline commit's old_case, alternated (the order flips each
    round), ``repeat`` rounds, best of each by CPU s; see the docstring (10)."""
    code = old_code(commit, tmp)
    runs: dict[str, list[dict]] = {"new": [], "old": []}
    for i in range(max(1, repeat)):
        for who in (("new", "old") if i % 2 == 0 else ("old", "new")):
            r = enumerate_case(*new_case, tmp) if who == "new" else enumerate_case(*old_case, tmp, code_dir=code)
            Path(r.pop("db")).unlink(missing_ok=True)
            runs[who].append(r)
    new, old = (min(runs[k], key=lambda r: r["cpu_s"]) for k in ("new", "old"))
    out = {
        "new_case": f"{new_case[0]}:{new_case[1]}", "old_case": f"{old_case[0]}:{old_case[1]}", "commit": commit, "rounds": max(1, repeat),
        "new_distinct": new["distinct"], "old_distinct": old["distinct"],
        "new_cpu_s_runs": [r["cpu_s"] for r in runs["new"]], "old_cpu_s_runs": [r["cpu_s"] for r in runs["old"]],
        "new_grms_per_cpu_s": new["grms_per_cpu_s"], "old_grms_per_cpu_s": old["grms_per_cpu_s"],
        "ratio": round(new["grms_per_cpu_s"] / old["grms_per_cpu_s"], 2),
    }
    ref = ISSUE_REFERENCE
    if commit == ref["commit"] and out["old_case"] == ref["case"] and old["distinct"] == ref["grms"]:
        out["host_factor"] = round(old["cpu_s"] / ref["cpu_s"], 3)
        out["at_issue_host_grms_per_cpu_s"] = round(new["grms_per_cpu_s"] * out["host_factor"], 1)
    return out


def bench_reach(cases, commit: str, tmp: Path, repeat: int) -> list[dict]:
    """Section 11: each case with this code and the baseline commit's, alternated, best of
    ``repeat`` each by CPU s; the exports of the first round compared (see the docstring)."""
    code = old_code(commit, tmp)
    rows = []
    for dof, links in cases:
        runs: dict[str, list[dict]] = {"new": [], "old": []}
        export_state = None
        for i in range(max(1, repeat)):
            for who in (("new", "old") if i % 2 == 0 else ("old", "new")):
                runs[who].append(enumerate_case(dof, links, tmp, code_dir=code if who == "old" else None))
            new_db, old_db = runs["new"][-1]["db"], runs["old"][-1]["db"]
            if export_state is None:
                export_state = compare_exports(new_db, old_db, code)
            for db in (new_db, old_db):
                Path(db).unlink(missing_ok=True)
        new, old = (min(runs[k], key=lambda r: r["cpu_s"]) for k in ("new", "old"))
        rows.append({
            "case": f"{dof}:{links}", "commit": commit, "rounds": max(1, repeat),
            "new_candidates": new["candidates"], "old_candidates": old["candidates"],
            "new_distinct": new["distinct"], "old_distinct": old["distinct"],
            "new_cpu_s": new["cpu_s"], "old_cpu_s": old["cpu_s"],
            "new_cpu_s_runs": [r["cpu_s"] for r in runs["new"]], "old_cpu_s_runs": [r["cpu_s"] for r in runs["old"]],
            "cpu_ratio": round(old["cpu_s"] / new["cpu_s"], 2), "export": export_state,
        })
    return rows


def compare_exports(new_db: str, old_db: str, old_dir: Path) -> str:
    """'identical'; 'differs (entry text)' when only the fields holding entry text differ; else
    'differs'."""
    if export(new_db) == export(old_db, old_dir):
        return "identical"
    fields = ["--fields", NO_TEXT_FIELDS, "--format", "jsonl"]
    new = run_cli(["export", "--db", new_db, *fields])["stdout"]
    old = run_cli(["export", "--db", old_db, *fields], old_dir)["stdout"]
    return "differs (entry text)" if new == old else "differs"


def reach_targets(rows: list[dict], split: dict) -> dict:
    out = {}
    by_case = {r["case"]: r for r in rows}
    for case in ("6:25", "3:13"):
        r = by_case.get(case)
        if r:
            want = REACH_TARGETS[case]
            same = r["new_distinct"] == r["old_distinct"] and r["new_candidates"] == r["old_candidates"]
            out[f"cpu_vs_{r['commit']}_{case}"] = {"target": want, "measured": r["cpu_ratio"],
                                                   "met": r["cpu_ratio"] >= want and same and r["export"] != "differs"}
    if split:
        share = split["shares"].get("generation", 0.0)
        out[f"walk_share_{split['case']}"] = {"target": REACH_TARGETS["walk_share"], "measured": share,
                                              "met": share <= REACH_TARGETS["walk_share"]}
    return out


def reach_report(res: dict) -> str:
    m = res["machine"]
    rows = res["reach"]
    parts = [f"machine: {m['nproc']} CPUs usable ({m['cpu']}), Python {m['python']}; load average "
             f"{res['loadavg_start']} at start, {res['loadavg_end']} at end; total {res['total_s']} s"]
    parts.append(f"\nreach: enumerate -> SQLite, this code (new) and {res['config']['baseline_commit']} (old), alternated, best of "
                 f"{rows[0]['rounds'] if rows else 0} by CPU s\n" + table(
                     ["case", "candidates", "distinct", "old CPU s", "new CPU s", "old/new CPU", "export"],
                     [[r["case"], r["new_candidates"], r["new_distinct"], r["old_cpu_s"], r["new_cpu_s"], f"{r['cpu_ratio']}x",
                       r["export"]] for r in rows]))
    sp = res["split"]
    parts.append(f"\nsplit of the library path on {sp['case']} ({sp['distinct']} GRMs from {sp['candidates']} candidates), CPU s\n" + table(
        ["stage", "CPU s", "share"], [[k, v, f"{100 * sp['shares'].get(k, 0):.1f}%"] for k, v in sp["stages_s"].items()]
        + [["total", sp["total_s"], ""]]))
    trows = [[name, t["target"], t["measured"], "met" if t["met"] else "MISSED"] for name, t in res["targets"].items()]
    parts.append("\ntargets\n" + table(["target", "wanted", "measured", ""], trows))
    return "\n".join(parts)


def main_reach(args, log) -> int:
    cfg = dict(REACH)
    for k in ("cases", "baseline_commit", "repeat", "split_case"):
        v = getattr(args, k)
        if v is not None:
            cfg[k] = v
    t0 = time.perf_counter()
    res: dict = {"mode": "reach", "config": cfg, "machine": machine(), "loadavg_start": loadavg()}
    with tempfile.TemporaryDirectory(prefix="grm-bench-") as d:
        tmp = Path(d)
        log(f"bench: reach, {cfg['cases']} against {cfg['baseline_commit']}")
        res["reach"] = bench_reach(parse_cases(cfg["cases"]), cfg["baseline_commit"], tmp, cfg["repeat"])
        log(f"bench: per-stage split of the library path on {cfg['split_case']}")
        (sd, sl), = parse_cases(cfg["split_case"])
        res["split"] = bench_split(sd, sl, tmp)
    res["loadavg_end"] = loadavg()
    res["total_s"] = round(time.perf_counter() - t0, 1)
    res["targets"] = reach_targets(res["reach"], res["split"])
    print(reach_report(res))
    print(json.dumps(res, sort_keys=True))
    return 0


# ------------------------------------------------------------------ 1, 2: throughput and memory


def best_case(dof: int, links: int, tmp: Path, repeat: int) -> dict:
    """enumerate_case ``repeat`` times: the run of least CPU time, with every run's CPU s and the
    largest peak RSS of them."""
    runs = [enumerate_case(dof, links, tmp) for _ in range(max(1, repeat))]
    best = min(runs, key=lambda r: r["cpu_s"])
    for r in runs:
        if r is not best:
            Path(r["db"]).unlink(missing_ok=True)
    return dict(best, runs=len(runs), cpu_s_runs=[r["cpu_s"] for r in runs], peak_rss_mb=max(r["peak_rss_mb"] for r in runs))


def bench_throughput(cases, tmp: Path, memory_shards: int, repeat: int = 1) -> tuple[list[dict], dict]:
    base = run_cli(["enumerate", "--dof", 1, "--max-links", 2, "--db", tmp / "baseline.sqlite", "-q", "--format", "json"])
    rows = [best_case(d, l, tmp, repeat) for d, l in cases]
    baseline = base["rss_mb"]
    for r in rows:
        r["rss_above_baseline_mb"] = round(r["peak_rss_mb"] - baseline, 1)
    big = max(rows, key=lambda r: r["distinct"])
    more = enumerate_case(big["dof"], big["links"], tmp, "--shards", memory_shards)
    mem = {
        "baseline_rss_mb": round(baseline, 1),
        "largest_case": f"{big['dof']}:{big['links']}",
        "default_shards_rss_mb": big["peak_rss_mb"],
        "more_shards": memory_shards,
        "more_shards_rss_mb": more["peak_rss_mb"],
        "rows": [{k: r[k] for k in ("dof", "links", "candidates", "distinct", "peak_rss_mb", "rss_above_baseline_mb")} for r in rows],
    }
    # peak RSS above the baseline ~ a * candidates + b * keys, least squares over the cases:
    # streaming means a ~ 0 (a candidate is dropped once evaluated), b > 0 (records and keys)
    fit = fit_memory([(r["candidates"], r["distinct"], r["rss_above_baseline_mb"] * 1024) for r in rows])
    if fit:
        mem["fit_kib_per_candidate"], mem["fit_kib_per_key"] = fit
    for r in rows + [more]:
        Path(r.pop("db")).unlink(missing_ok=True)
    return rows, mem


def fit_memory(points) -> tuple[float, float] | None:
    """Least squares m = a * c + b * k through the origin; None if the cases cannot separate
    candidates from keys."""
    scc = sum(c * c for c, k, m in points)
    skk = sum(k * k for c, k, m in points)
    sck = sum(c * k for c, k, m in points)
    scm = sum(c * m for c, k, m in points)
    skm = sum(k * m for c, k, m in points)
    det = scc * skk - sck * sck
    if len(points) < 3 or det <= 1e-9 * scc * skk:
        return None
    return round((scm * skk - skm * sck) / det, 3), round((skm * scc - scm * sck) / det, 3)


def compute_only(dof: int, links: int) -> dict:
    """The same enumeration in a child process without any database: what the writes cost."""
    code = (
        "import json,sys,time;t=time.perf_counter();from atlas.enumerate import enumerate_grms;t1=time.perf_counter();"
        f"r=enumerate_grms({dof},{links});t2=time.perf_counter();print(json.dumps([len(r),t2-t1]))"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    n, secs = json.loads(p.stdout)
    return {"dof": dof, "links": links, "distinct": n, "seconds": round(secs, 3), "grms_per_s": round(n / secs, 1)}


# ------------------------------------------------------------------ 3: dedup


def candidate_set(dof: int, links: int, limit: int, seed: int = 8):
    """The first `limit` valid candidates (composition, structure) of a seeded shuffle of every
    candidate of the size."""
    from atlas.canonical import analyse
    from atlas.enumerate import candidates, evaluate_candidate, mtl_items

    budget = links - (dof + 1)
    items = mtl_items(dof, budget)
    allc = list(candidates(dof, items, budget))
    random.Random(seed).shuffle(allc)
    out = []
    for idx in allc:
        c = evaluate_candidate(dof, [items[i].item for i in idx], [s for i in idx for s in items[i].supports])
        if c.status == "ok":
            out.append((c.comp, analyse(c.comp.grm), c.key))
            if len(out) >= limit:
                break
    return out, len(allc)


def nx_encoding(st):
    """The coloured graph the VF2 baseline compares (atlas.canonical.networkx_encoding)."""
    from atlas.canonical import networkx_encoding

    return networkx_encoding(st)


def key_dedup(sts) -> tuple[int, float]:
    from atlas.canonical import canonicalize

    t0 = time.perf_counter()
    seen = {}
    for st in sts:
        seen.setdefault(canonicalize(st).key, st)
    return len(seen), time.perf_counter() - t0


def vf2_dedup(sts) -> tuple[int, float, int]:
    import networkx as nx

    match = lambda a, b: a["c"] == b["c"]
    t0 = time.perf_counter()
    kept = []
    calls = 0
    for st in sts:
        G = nx_encoding(st)
        for R in kept:
            calls += 1
            if nx.is_isomorphic(G, R, node_match=match):
                break
        else:
            kept.append(G)
    return len(kept), time.perf_counter() - t0, calls


def bench_dedup(dof, links, sizes, log) -> tuple[list[dict], list, dict]:
    t0 = time.perf_counter()
    cands, total = candidate_set(dof, links, max(sizes))
    info = {"source": f"{dof}:{links}", "all_candidates": total, "valid_available": len(cands),
            "generation_s": round(time.perf_counter() - t0, 2)}
    if len(cands) < max(sizes):
        log(f"  note: only {len(cands)} valid candidates of {dof}:{links}; sizes above are cut to that")
    rows = []
    for n in sizes:
        n = min(n, len(cands))
        sts = [st for _, st, _ in cands[:n]]
        kd, kt = key_dedup(sts)
        vd, vt, calls = vf2_dedup(sts)
        if kd != vd:
            raise SystemExit(f"bench: key dedup kept {kd} GRMs, VF2 kept {vd} of the same {n} candidates")
        rows.append({"candidates": n, "distinct": kd, "key_s": round(kt, 4), "vf2_s": round(vt, 3), "vf2_calls": calls,
                     "key_us_per_candidate": round(kt / n * 1e6, 1), "ratio": round(vt / kt, 1)})
        log(f"  dedup {n}: key {kt:.3f} s, VF2 {vt:.1f} s ({calls} is_isomorphic calls): {vt / kt:.0f}x")
    return rows, cands, info


# ------------------------------------------------------------------ 4: structure matrix


def bench_structure(cands, sample: int, seed: int = 4) -> dict:
    import sympy

    from atlas.kinematics import tsai_matrix
    from atlas.unitwise import unitwise_factored, unitwise_matrix

    distinct = {}
    for comp, st, key in cands:
        distinct.setdefault(key, (comp, st))
    pool = list(distinct.values())
    rng = random.Random(seed)
    rng.shuffle(pool)
    picked = pool[: min(sample, len(pool))]
    warm = pool[len(picked) : len(picked) + 20] or picked[:3]
    # once per process, as in the enumerator: every unit's gains compiled; then both methods run
    # on other GRMs first (sympy's caches), so the sample measures the per-GRM work only
    from atlas import units as catalogue

    for u in catalogue.units(extended=True):
        u.gain_factored
    for comp, st in warm:
        unitwise_factored(comp, {})
        unitwise_matrix(comp)
        tsai_matrix(st)

    def timed(fn):
        t0 = time.perf_counter()
        out = [fn(comp, st) for comp, st in picked]
        return out, time.perf_counter() - t0

    F, tf = timed(lambda comp, st: unitwise_factored(comp, {}))
    U, tu = timed(lambda comp, st: unitwise_matrix(comp))
    T, tt = timed(lambda comp, st: tsai_matrix(st))
    agree = True
    for f, u, t in zip(F, U, T):
        n = t.shape[0]
        for r in range(n):
            for c in range(n):
                if sympy.cancel(f[r][c].to_sympy() - t[r, c]) != 0 or sympy.cancel(u[r, c] - t[r, c]) != 0:
                    agree = False
    k = len(picked)
    links = sorted(len(st.links) for _, st in picked)
    return {
        "sample": k, "links_min": links[0], "links_max": links[-1], "agree": agree,
        "unitwise_factored_ms": round(tf / k * 1e3, 3), "unitwise_sympy_ms": round(tu / k * 1e3, 3),
        "tsai_ms": round(tt / k * 1e3, 3),
        "ratio_factored": round(tt / tf, 1), "ratio_sympy": round(tt / tu, 1),
    }


# ------------------------------------------------------------------ 5: jobs


def run_pair(args_a: list[str], args_b: list[str]) -> float:
    """Wall seconds of two `grm-atlas` children started together, until both have exited."""
    t0 = time.perf_counter()
    ps = [(a, subprocess.Popen(cli_argv(a), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)) for a in (args_a, args_b)]
    for a, p in ps:
        _, err = p.communicate()
        if p.returncode != 0:
            raise cli_failed(a, p.returncode, err.decode())
    return time.perf_counter() - t0


def bench_jobs(dof, links, tmp: Path, repeat: int) -> dict:
    """--jobs 1 against --jobs 2, and the machine's own ceiling for two processes in the same
    rounds: two independent --jobs 1 runs at once (nothing shared, nothing sent). On this 2-vCPU
    VM both vCPUs busy slow each other down by 0-25% from one minute to the next (a plain Python
    loop, alone and two at once), which no scheduling of the work can win back; 2 x (one run
    alone) / (two at once) is the best any --jobs 2 could do then.

    The host's speed drifts within minutes, so a round's runs alternate their order (--jobs 1,
    --jobs 2, the pair; then the other way round), and besides the best of each (speedup) the
    median over the rounds of --jobs 1 / --jobs 2 within a round is given (speedup_median_round)."""
    runs = {1: [], 2: []}
    pairs = []
    dbs = {}

    def pair(i):
        pair_dbs = [tmp / f"pair_{i}_{k}.sqlite" for k in (0, 1)]
        pairs.append(round(run_pair(*(["enumerate", "--dof", dof, "--max-links", links, "--db", d, "-q", "--jobs", 1] for d in pair_dbs)), 3))
        for d in pair_dbs:
            d.unlink(missing_ok=True)

    for i in range(repeat):
        if i % 2:
            pair(i)
        for j in ((1, 2) if i % 2 == 0 else (2, 1)):
            r = enumerate_case(dof, links, tmp, "--jobs", j)
            runs[j].append(r)
            dbs.setdefault(j, r["db"])
        if i % 2 == 0:
            pair(i)
    identical = export(dbs[1]) == export(dbs[2])
    for rs in runs.values():
        for r in rs:
            Path(r["db"]).unlink(missing_ok=True)
    best = {j: min(rs, key=lambda r: r["wall_s"]) for j, rs in runs.items()}
    speedup = best[1]["wall_s"] / best[2]["wall_s"]
    ceiling = 2 * best[1]["wall_s"] / min(pairs)
    # per round (the runs of one round are minutes apart at most); a round's share of its ceiling,
    # (j1 / j2) / (2 j1 / pair), is pair / (2 j2)
    per_round = [round(a["wall_s"] / b["wall_s"], 3) for a, b in zip(runs[1], runs[2])]
    of_ceiling_rounds = [round(p / (2 * b["wall_s"]), 3) for b, p in zip(runs[2], pairs)]
    return {
        "case": f"{dof}:{links}", "repeat": repeat, "distinct": best[1]["distinct"], "identical_export": identical,
        "loadavg_after": loadavg(),
        "jobs1_wall_s": best[1]["wall_s"], "jobs2_wall_s": best[2]["wall_s"],
        "jobs1_run_s": best[1]["run_s"], "jobs2_run_s": best[2]["run_s"],
        "jobs1_cpu_s": best[1]["cpu_s"], "jobs2_cpu_s": best[2]["cpu_s"],
        "all_walls_s": {str(j): [r["wall_s"] for r in rs] for j, rs in runs.items()},
        "pair_walls_s": pairs,
        "speedup": round(speedup, 2),
        "speedup_rounds": per_round,
        "speedup_median_round": statistics.median_high(per_round),
        "speedup_run": round(best[1]["run_s"] / best[2]["run_s"], 2) if best[2]["run_s"] else None,
        "ceiling": round(ceiling, 2),
        "of_ceiling": round(speedup / ceiling, 3),
        "of_ceiling_median_round": statistics.median_high(of_ceiling_rounds),
    }


# ------------------------------------------------------------------ report


def table(head: list[str], rows: list[list]) -> str:
    cells = [[str(x) for x in head]] + [[str(x) for x in r] for r in rows]
    w = [max(len(r[i]) for r in cells) for i in range(len(head))]
    lines = ["  ".join(c.rjust(w[i]) for i, c in enumerate(r)) for r in cells]
    lines.insert(1, "  ".join("-" * x for x in w))
    return "\n".join(lines)


def targets(res: dict) -> dict:
    out = {}
    st = res.get("structure")
    if st:
        out["unitwise_vs_tsai"] = {"target": TARGETS["unitwise_vs_tsai"], "measured": st["ratio_factored"],
                                   "met": st["ratio_factored"] >= TARGETS["unitwise_vs_tsai"]}
    dd = res.get("dedup")
    if dd:
        last = dd[-1]
        ratios = [r["ratio"] for r in dd]
        growing = all(b > a for a, b in zip(ratios, ratios[1:]))
        out["key_vs_vf2"] = {"target": TARGETS["key_vs_vf2_at_5000"], "at_candidates": last["candidates"], "measured": last["ratio"],
                             "growing": growing, "met": last["ratio"] >= TARGETS["key_vs_vf2_at_5000"] and growing and last["candidates"] >= 5000}
    tp = [r for r in res.get("throughput", []) if r["dof"] == 3 and not r["args"]]
    if tp:
        big = max(tp, key=lambda r: r["distinct"])
        out["grms_per_s_per_core_3dof"] = {"target": TARGETS["grms_per_s_per_core_3dof"], "case": f"3:{big['links']}",
                                           "measured_per_cpu_s": big["grms_per_cpu_s"], "measured_per_wall_s": big["grms_per_s"],
                                           "met": big["grms_per_cpu_s"] >= TARGETS["grms_per_s_per_core_3dof"]}
    rf = res.get("reference")
    if rf:
        want = TARGETS["grms_per_s_per_core_3dof"] * ISSUE_REFERENCE["cpu_s"] / ISSUE_REFERENCE["grms"]  # 1,500 / 250: ~6x
        out["grms_per_cpu_s_vs_issue_baseline"] = {
            "target": round(want, 2), "measured": rf["ratio"], "case": rf["new_case"], "against": f"{rf['commit']} at {rf['old_case']}",
            "host_factor": rf.get("host_factor"), "at_issue_host": rf.get("at_issue_host_grms_per_cpu_s"), "met": rf["ratio"] >= want}
    jb = res.get("jobs")
    if jb:
        out["jobs2_speedup"] = {"target": TARGETS["jobs2_speedup"], "measured": jb["speedup"], "median_round": jb["speedup_median_round"],
                                "identical_export": jb["identical_export"],
                                "met": jb["speedup"] >= TARGETS["jobs2_speedup"] and jb["identical_export"]}
    su = res.get("startup")
    if su:
        out["help_vs_old_help"] = {"target": 1 / 3, "measured": su.get("help_vs_old", su["help_vs_eager"]),
                                   "met": su.get("help_vs_old", su["help_vs_eager"]) <= 1 / 3}
    wr = res.get("writes")
    if wr:
        out["writes_share"] = {"target": 0.2, "measured": wr["write_share_cpu"], "met": wr["write_share_cpu"] <= 0.2}
    return out


def report(res: dict) -> str:
    m = res["machine"]
    parts = [f"machine: {m['nproc']} CPUs usable ({m['cpu']}), Python {m['python']}; load average "
             f"{res['loadavg_start']} at start, {res['loadavg_end']} at end; total {res['total_s']} s"]
    tp = res["throughput"]
    parts.append(f"\nenumerate -> SQLite (child process, --jobs 1; best of {tp[0].get('runs', 1)} by CPU s)\n" + table(
        ["dof", "links", "candidates", "distinct", "wall s", "GRMs/s", "CPU s", "GRMs/CPU s", "peak RSS MiB", "above base"],
        [[r["dof"], r["links"], r["candidates"], r["distinct"], r["wall_s"], r["grms_per_s"], r["cpu_s"], r["grms_per_cpu_s"],
          r["peak_rss_mb"], r["rss_above_baseline_mb"]] for r in tp]))
    co = res.get("compute_only")
    if co:
        big = next((r for r in tp if r["dof"] == co["dof"] and r["links"] == co["links"]), None)
        share = f"; with SQLite the run took {big['run_s']} s, so the writes are ~{100 * (1 - co['seconds'] / big['run_s']):.0f}% of it" if big and big["run_s"] else ""
        parts.append(f"compute only (enumerate_grms, no database) {co['dof']}:{co['links']}: {co['seconds']} s, {co['grms_per_s']} GRMs/s{share}")
    mem = res["memory"]
    extra = ""
    if "fit_kib_per_key" in mem:
        extra = (f"; fit over the cases: {mem['fit_kib_per_candidate']} KiB per candidate + {mem['fit_kib_per_key']} KiB per "
                 f"distinct GRM above the baseline")
    parts.append(f"memory: baseline (trivial run) {mem['baseline_rss_mb']} MiB; {mem['largest_case']} peak {mem['default_shards_rss_mb']} MiB "
                 f"with the default shards, {mem['more_shards_rss_mb']} MiB with --shards {mem['more_shards']}{extra}")
    di = res["dedup_info"]
    parts.append(f"\ndedup: first N valid candidates of a shuffle of the {di['all_candidates']} candidates of {di['source']} (DOF:links)\n" + table(
        ["candidates", "distinct", "key s", "VF2 s", "VF2 calls", "VF2 / key"],
        [[r["candidates"], r["distinct"], r["key_s"], r["vf2_s"], r["vf2_calls"], f"{r['ratio']}x"] for r in res["dedup"]]))
    s = res["structure"]
    parts.append(f"\nstructure matrix per GRM ({s['sample']} distinct GRMs, {s['links_min']}-{s['links_max']} links, all equal: {s['agree']})\n" + table(
        ["method", "ms / GRM", "Tsai / method"],
        [["unit-by-unit, factored (unitwise_factored)", s["unitwise_factored_ms"], f"{s['ratio_factored']}x"],
         ["unit-by-unit, sympy (unitwise_matrix)", s["unitwise_sympy_ms"], f"{s['ratio_sympy']}x"],
         ["Tsai, simultaneous solve (tsai_matrix)", s["tsai_ms"], "1x"]]))
    j = res["jobs"]
    parts.append(f"\n--jobs 1 vs --jobs 2 on {j['case']} (best of {j['repeat']}; exports identical: {j['identical_export']})\n" + table(
        ["jobs", "wall s", "run s (no start-up)", "CPU s"],
        [[1, j["jobs1_wall_s"], j["jobs1_run_s"], j["jobs1_cpu_s"]], [2, j["jobs2_wall_s"], j["jobs2_run_s"], j["jobs2_cpu_s"]]])
        + f"\nspeed-up {j['speedup']}x (wall), {j['speedup_run']}x (run); per round {j['speedup_rounds']}, median {j['speedup_median_round']}x"
        + f"\nthe machine's ceiling in the same rounds, two independent --jobs 1 runs at once: best {min(j['pair_walls_s'])} s, "
          f"{j['ceiling']}x; --jobs 2 reaches {j['of_ceiling']} of it (median of the rounds {j['of_ceiling_median_round']})")
    sp = res.get("split")
    if sp:
        parts.append(f"\nsplit of the library path on {sp['case']} ({sp['distinct']} GRMs from {sp['candidates']} candidates; cut while "
                     f"generated: {sp['cut_repeated_input']} repeated direct drive, {sp['cut_singular']} structurally singular); "
                     f"CPU s, imports {sp['imports_s']} s apart\n" + table(
                         ["stage", "CPU s", "share"],
                         [[k, v, f"{100 * sp['shares'].get(k, 0):.1f}%"] for k, v in sp["stages_s"].items()]
                         + [["total", sp["total_s"], f"{sp['grms_per_cpu_s']} GRMs/CPU s"]]))
    ba = res.get("before_after")
    if ba:
        parts.append(f"\nbefore/after: enumerate -> SQLite with the code of {res['config']['baseline_commit']} (old) and this code (new)\n" + table(
            ["case", "distinct", "old cand.", "new cand.", "old CPU s", "new CPU s", "old GRMs/CPU s", "new GRMs/CPU s", "old/new CPU", "same export"],
            [[r["case"], r["distinct"], r["old_candidates"], r["new_candidates"], r["old_cpu_s"], r["new_cpu_s"], r["old_grms_per_cpu_s"],
              r["new_grms_per_cpu_s"], f"{r['cpu_ratio']}x", r["identical_export"]] for r in ba]))
    rf = res.get("reference")
    if rf:
        host = (f"; the baseline took {min(rf['old_cpu_s_runs'])} CPU s where the issue measured {ISSUE_REFERENCE['cpu_s']}: this host "
                f"is {rf['host_factor']}x slower, so this code's {rf['new_grms_per_cpu_s']} GRMs/CPU s are "
                f"{rf['at_issue_host_grms_per_cpu_s']} at the issue's host speed") if "host_factor" in rf else ""
        parts.append(f"\nreference: {rf['new_case']} with this code against {rf['old_case']} with {rf['commit']}, alternated, best of "
                     f"{rf['rounds']} each by CPU s\n" + table(
                         ["code", "case", "CPU s (runs)", "GRMs/CPU s"],
                         [["this", rf["new_case"], " ".join(map(str, rf["new_cpu_s_runs"])), rf["new_grms_per_cpu_s"]],
                          [rf["commit"], rf["old_case"], " ".join(map(str, rf["old_cpu_s_runs"])), rf["old_grms_per_cpu_s"]]])
                     + f"\nratio {rf['ratio']}x (the issue's 250 -> 1,500 is 6x){host}")
    su = res.get("startup")
    if su:
        parts.append("\nstart-up (scripts/bench_startup.py)\n" + bench_startup.table(su))
    wr = res.get("writes")
    if wr:
        parts.append(f"\nwrites (scripts/bench_store.py) on {wr['dof']}:{wr['max_links']}: {wr['grms']} GRMs, compute "
                     f"{wr['compute_cpu_s']} CPU s, writes {wr['write_cpu_s']} CPU s: {100 * wr['write_share_cpu']:.1f}% of the run")
    rows = []
    for name, t in res["targets"].items():
        meas = t.get("measured", t.get("measured_per_cpu_s"))
        rows.append([name, t["target"], meas, "met" if t["met"] else "MISSED"])
    parts.append("\ntargets\n" + table(["target", "wanted", "measured", ""], rows))
    return "\n".join(parts)


def parse_cases(text: str) -> list[tuple[int, int]]:
    out = []
    for part in text.split(","):
        d, l = part.split(":")
        out.append((int(d), int(l)))
    return out


sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_startup  # noqa: E402  (scripts/ beside this file)
import bench_store  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="a reduced run (under a minute)")
    ap.add_argument("--throughput", help="enumerate cases DOF:LINKS,... (full: %s)" % FULL["throughput"])
    ap.add_argument("--dedup-source", help="DOF:LINKS whose candidates feed the dedup and matrix benchmarks (full: %s)" % FULL["dedup_source"])
    ap.add_argument("--dedup-sizes", help="candidate counts N,... (full: %s)" % FULL["dedup_sizes"])
    ap.add_argument("--struct-sample", type=int, help="GRMs in the structure-matrix sample (full: %d)" % FULL["struct_sample"])
    ap.add_argument("--jobs-case", help="DOF:LINKS of the --jobs comparison (full: %s)" % FULL["jobs_case"])
    ap.add_argument("--repeat", type=int, help="runs per --jobs setting and per throughput case, best taken (full: %d)" % FULL["repeat"])
    ap.add_argument("--memory-shards", type=int, help="shards of the memory re-run of the largest case (full: %d)" % FULL["memory_shards"])
    ap.add_argument("--split-case", help="DOF:LINKS of the per-stage split (full: %s)" % FULL["split_case"])
    ap.add_argument("--baseline-cases", help="DOF:LINKS,... run with the old code too; empty: skip (full: %s)" % FULL["baseline_cases"])
    ap.add_argument("--baseline-commit", help="the old code's commit (default %s)" % FULL["baseline_commit"])
    ap.add_argument("--reference-case", help="DOF:LINKS of the old code against the largest 3-DOF throughput case (full: %s)" % FULL["reference_case"])
    ap.add_argument("--reach", action="store_true",
                    help="only the 6-DOF cases against a baseline commit (section 11; default %s against %s)" % (REACH["cases"], REACH["baseline_commit"]))
    ap.add_argument("--cases", help="DOF:LINKS,... of --reach (default %s)" % REACH["cases"])
    args = ap.parse_args(argv)

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    if args.reach:
        return main_reach(args, log)
    if args.cases is not None:
        ap.error("--cases goes with --reach")
    cfg = dict(QUICK if args.quick else FULL)
    for k in cfg:
        v = getattr(args, k)
        if v is not None:
            cfg[k] = v

    t0 = time.perf_counter()
    res: dict = {"mode": "quick" if args.quick else "full", "config": cfg, "machine": machine(), "loadavg_start": loadavg()}
    with tempfile.TemporaryDirectory(prefix="grm-bench-") as d:
        tmp = Path(d)
        log("bench: enumerate throughput and memory")
        res["throughput"], res["memory"] = bench_throughput(parse_cases(cfg["throughput"]), tmp, cfg["memory_shards"], cfg["repeat"])
        three = [r for r in res["throughput"] if r["dof"] == 3] or res["throughput"]
        big = max(three, key=lambda r: r["distinct"])
        res["compute_only"] = compute_only(big["dof"], big["links"])
        log("bench: dedup, canonical keys against pairwise VF2")
        (dd, dl), = parse_cases(cfg["dedup_source"])
        sizes = [int(x) for x in str(cfg["dedup_sizes"]).split(",")]
        res["dedup"], cands, res["dedup_info"] = bench_dedup(dd, dl, sizes, log)
        log("bench: structure matrix, unit-by-unit against Tsai")
        res["structure"] = bench_structure(cands, cfg["struct_sample"])
        log("bench: --jobs 1 against --jobs 2")
        (jd, jl), = parse_cases(cfg["jobs_case"])
        res["jobs"] = bench_jobs(jd, jl, tmp, cfg["repeat"])
        log("bench: per-stage split of the library path")
        (sd, sl), = parse_cases(cfg["split_case"])
        res["split"] = bench_split(sd, sl, tmp)
        if cfg["baseline_cases"]:
            log(f"bench: before/after against {cfg['baseline_commit']}")
            res["before_after"] = bench_before_after(parse_cases(cfg["baseline_cases"]), cfg["baseline_commit"], tmp)
            log(f"bench: reference, {big['dof']}:{big['links']} against {cfg['baseline_commit']} at {cfg['reference_case']}")
            res["reference"] = bench_reference((big["dof"], big["links"]), parse_cases(cfg["reference_case"])[0], cfg["baseline_commit"],
                                               tmp, cfg["repeat"])
        log("bench: start-up of the CLI")
        res["startup"] = bench_startup.measure(5 if args.quick else 15, old_code(cfg["baseline_commit"], tmp))
        log("bench: the writes' share")
        (wd, wl), = parse_cases(cfg["split_case"])
        res["writes"] = bench_store.writes_share(wd, wl, str(tmp))
    res["loadavg_end"] = loadavg()
    res["total_s"] = round(time.perf_counter() - t0, 1)
    res["targets"] = targets(res)
    print(report(res))
    print(json.dumps(res, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
