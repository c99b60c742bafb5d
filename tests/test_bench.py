"""Smoke test of scripts/bench.py at tiny sizes: it runs, and its last line is the JSON report
with every section (no timing is asserted: the figures depend on the machine)."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "scripts" / "bench.py"


@pytest.fixture
def bench():
    """scripts/bench.py as a module (its functions are replaced by fakes in the tests that use it)."""
    sys.path.insert(0, str(BENCH.parent))
    try:
        import bench as module
    finally:
        sys.path.remove(str(BENCH.parent))
    return module


def test_bench_tiny_run_reports_every_field():
    p = subprocess.run(
        [sys.executable, str(BENCH), "--quick", "--throughput", "3:8,2:7,3:9", "--dedup-source", "3:9", "--dedup-sizes", "10,20",
         "--struct-sample", "3", "--jobs-case", "3:8", "--memory-shards", "2", "--repeat", "1", "--split-case", "3:8", "--baseline-cases", ""],
        capture_output=True, text=True, timeout=600,
    )
    assert p.returncode == 0, p.stderr
    lines = p.stdout.strip().splitlines()
    res = json.loads(lines[-1])
    assert "targets" in "\n".join(lines[:-1])  # the table came first
    assert res["mode"] == "quick"
    assert {"nproc", "cpu", "python"} <= set(res["machine"])
    assert [(r["dof"], r["links"]) for r in res["throughput"]] == [(3, 8), (2, 7), (3, 9)]
    assert all(r["runs"] == 1 and r["cpu_s_runs"] == [r["cpu_s"]] for r in res["throughput"])
    for r in res["throughput"]:
        assert r["distinct"] == r["new"] > 0 and r["candidates"] >= r["distinct"]
        assert r["wall_s"] > 0 and r["cpu_s"] > 0 and r["peak_rss_mb"] > 0 and r["grms_per_s"] > 0
    assert {"baseline_rss_mb", "more_shards_rss_mb", "fit_kib_per_key", "fit_kib_per_candidate"} <= set(res["memory"])
    assert res["compute_only"]["distinct"] == res["throughput"][-1]["distinct"]
    assert [r["candidates"] for r in res["dedup"]] == [10, 20]
    for r in res["dedup"]:
        assert 0 < r["distinct"] <= r["candidates"] and r["key_s"] > 0 and r["vf2_s"] > 0 and r["ratio"] > 0
    s = res["structure"]
    assert s["sample"] == 3 and s["agree"] is True
    assert s["tsai_ms"] > 0 and s["unitwise_factored_ms"] > 0 and s["ratio_factored"] > 0
    j = res["jobs"]
    assert j["identical_export"] is True and j["speedup"] > 0
    assert len(j["pair_walls_s"]) == 1 and j["ceiling"] > 0 and abs(j["of_ceiling"] - j["speedup"] / j["ceiling"]) < 0.01
    # one round: its own ratio is the best-of ratio
    assert len(j["speedup_rounds"]) == 1 and abs(j["speedup_median_round"] - j["speedup"]) < 0.01
    assert res["targets"]["jobs2_speedup"]["median_round"] == j["speedup_median_round"]
    assert set(res["targets"]) == {"unitwise_vs_tsai", "key_vs_vf2", "grms_per_s_per_core_3dof", "jobs2_speedup",
                                   "help_vs_old_help", "writes_share"}
    su = res["startup"]
    assert {"python_pass", "help", "counts_empty", "eager_help", "old_help"} <= set(su["seconds"])
    assert all(v > 0 for v in su["seconds"].values())
    wr = res["writes"]
    assert wr["grms"] > 0 and 0 < wr["write_share_cpu"] < 1 and wr["rows"]["grms"] == wr["grms"]
    assert all(isinstance(t["met"], bool) for t in res["targets"].values())


def test_bench_jobs_alternates_the_order_of_a_rounds_runs(bench, monkeypatch, tmp_path):
    """Round 0 runs --jobs 1, --jobs 2, the pair; round 1 the other way round (the host's speed
    drifts within minutes); the median of the per-round ratios is reported beside the best-of."""
    calls, walls = [], iter([10.0, 5.0, 6.0, 9.0])  # in call order: round 0 j1, j2; round 1 j2, j1

    def case(dof, links, tmp, *extra, code_dir=None):
        db = tmp / f"{len(calls)}.sqlite"
        db.write_text("")
        calls.append(f"j{extra[-1]}")
        return {"wall_s": next(walls), "run_s": 1.0, "cpu_s": 1.0, "distinct": 1, "db": str(db)}

    monkeypatch.setattr(bench, "enumerate_case", case)
    monkeypatch.setattr(bench, "run_pair", lambda a, b: calls.append("pair") or 12.0)
    monkeypatch.setattr(bench, "export", lambda db: "same")
    res = bench.bench_jobs(3, 8, tmp_path, 2)
    assert calls == ["j1", "j2", "pair", "pair", "j2", "j1"]
    assert res["all_walls_s"] == {"1": [10.0, 9.0], "2": [5.0, 6.0]}
    assert res["speedup_rounds"] == [2.0, 1.5] and res["speedup"] == 1.8  # 9 / 5
    assert res["speedup_median_round"] == 2.0 and res["identical_export"] is True
    assert res["of_ceiling_median_round"] == 1.2  # pair / (2 x --jobs 2): 12 / 10 and 12 / 12


def test_best_case_takes_the_run_of_least_cpu_and_the_largest_rss(bench, monkeypatch, tmp_path):
    runs = iter([(3.0, 100.0), (2.0, 90.0), (2.5, 120.0)])  # (CPU s, peak RSS MiB)

    def case(dof, links, tmp, *extra, code_dir=None):
        cpu, rss = next(runs)
        db = tmp / f"{cpu}.sqlite"
        db.write_text("")
        return {"cpu_s": cpu, "peak_rss_mb": rss, "db": str(db), "distinct": 7}

    monkeypatch.setattr(bench, "enumerate_case", case)
    r = bench.best_case(3, 8, tmp_path, 3)
    assert (r["cpu_s"], r["peak_rss_mb"], r["runs"], r["cpu_s_runs"]) == (2.0, 120.0, 3, [3.0, 2.0, 2.5])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["2.0.sqlite"]  # the others' databases removed


def test_bench_reference_alternates_and_normalises_by_the_issue_baseline(bench, monkeypatch, tmp_path):
    """The reference section runs this code's case and the baseline's 3:12 in alternation, best
    of each by CPU s; their ratio against the issue's 6x (250 -> 1,500 GRMs per CPU s), and how
    much slower the host is than the issue's 11.3 CPU s for the baseline."""
    calls = []
    cpu = {"new": iter([6.5, 6.0]), "old": iter([22.6, 24.0])}

    def case(dof, links, tmp, *extra, code_dir=None):
        who = "old" if code_dir is not None else "new"
        calls.append(who)
        db = tmp / f"{len(calls)}.sqlite"
        db.write_text("")
        c = next(cpu[who])
        n = 9205 if who == "new" else 2830
        return {"cpu_s": c, "distinct": n, "grms_per_cpu_s": round(n / c, 1), "db": str(db)}

    monkeypatch.setattr(bench, "enumerate_case", case)
    monkeypatch.setattr(bench, "old_code", lambda commit, tmp: tmp)
    r = bench.bench_reference((3, 13), (3, 12), "3481a76", tmp_path, 2)
    assert calls == ["new", "old", "old", "new"]
    assert r["new_cpu_s_runs"] == [6.5, 6.0] and r["old_cpu_s_runs"] == [22.6, 24.0]
    assert r["new_grms_per_cpu_s"] == 1534.2 and r["old_grms_per_cpu_s"] == 125.2
    assert r["ratio"] == 12.25 and r["host_factor"] == 2.0 and r["at_issue_host_grms_per_cpu_s"] == 3068.4
    t = bench.targets({"reference": r})["grms_per_cpu_s_vs_issue_baseline"]
    assert t["target"] == 5.99 and t["measured"] == 12.25 and t["met"] is True  # 1,500 / (2,830 / 11.3)
    assert not list(tmp_path.glob("*.sqlite"))  # every run's database removed
    # another case or commit: the ratio only, no host factor
    cpu = {"new": iter([1.0]), "old": iter([2.0])}
    r = bench.bench_reference((3, 10), (3, 9), "3481a76", tmp_path, 1)
    assert "host_factor" not in r and r["ratio"] > 0


def test_bench_reach_runs_both_codes_and_reports_the_targets():
    """--reach alone: each case with this code and the baseline commit's, alternated, the
    exports compared, the split's walk share; the last line is the JSON report."""
    p = subprocess.run(
        [sys.executable, str(BENCH), "--reach", "--cases", "2:7,3:8", "--split-case", "3:8", "--repeat", "2"],
        capture_output=True, text=True, timeout=600,
    )
    assert p.returncode == 0, p.stderr
    lines = p.stdout.strip().splitlines()
    res = json.loads(lines[-1])
    assert res["mode"] == "reach" and res["config"]["baseline_commit"] == "1563d9e"
    assert [r["case"] for r in res["reach"]] == ["2:7", "3:8"]
    for r in res["reach"]:
        # the same enumeration by both codes: the counts agree, the exports at most in entry text
        assert (r["new_candidates"], r["new_distinct"]) == (r["old_candidates"], r["old_distinct"])
        assert r["new_distinct"] > 0 and r["export"] in ("identical", "differs (entry text)")
        assert len(r["new_cpu_s_runs"]) == len(r["old_cpu_s_runs"]) == 2
        assert r["new_cpu_s"] == min(r["new_cpu_s_runs"]) and r["old_cpu_s"] == min(r["old_cpu_s_runs"])
        assert abs(r["cpu_ratio"] - r["old_cpu_s"] / r["new_cpu_s"]) < 0.01
    sp = res["split"]
    assert sp["case"] == "3:8" and 0 <= sp["shares"]["generation"] <= 1
    assert set(res["targets"]) == {"walk_share_3:8"}  # neither 6:25 nor 3:13 was run
    assert res["targets"]["walk_share_3:8"]["measured"] == sp["shares"]["generation"]
    assert "old/new CPU" in "\n".join(lines[:-1])


def test_bench_reach_names_what_differs_between_the_exports(bench, monkeypatch, tmp_path):
    """Exports that differ only in entry text say so; a difference elsewhere is 'differs'."""
    full = {"new": "A", "old": "B"}
    monkeypatch.setattr(bench, "export", lambda db, code_dir=None: full[db])
    for same_fields, want in ((True, "differs (entry text)"), (False, "differs")):
        seen = []

        def cli(args, code_dir=None, same=same_fields):
            assert args[:2] == ["export", "--db"] and bench.NO_TEXT_FIELDS in args
            seen.append(args[2])
            return {"stdout": "k" if same or args[2] == "new" else "other"}

        monkeypatch.setattr(bench, "run_cli", cli)
        assert bench.compare_exports("new", "old", tmp_path) == want
        assert seen == ["new", "old"]
    full["old"] = "A"
    assert bench.compare_exports("new", "old", tmp_path) == "identical"
    t = bench.reach_targets(
        [{"case": "6:25", "commit": "c", "cpu_ratio": 3.0, "new_distinct": 5, "old_distinct": 5, "new_candidates": 7,
          "old_candidates": 7, "export": "differs (entry text)"},
         {"case": "3:13", "commit": "c", "cpu_ratio": 0.9, "new_distinct": 5, "old_distinct": 5, "new_candidates": 7,
          "old_candidates": 7, "export": "identical"}],
        {"case": "6:24", "shares": {"generation": 0.05}})
    assert {k: v["met"] for k, v in t.items()} == {"cpu_vs_c_6:25": True, "cpu_vs_c_3:13": False, "walk_share_6:24": True}
