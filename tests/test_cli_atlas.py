"""The atlas commands through click's CliRunner: enumerate, counts, list, show, export, verify,
every option and every error (one line on stderr, exit 2, nothing written). Databases are always
under tmp_path (the cwd of every test is tmp_path, so not even the default db/ is the repo's)."""
from __future__ import annotations

import csv
import io
import itertools
import json
from fractions import Fraction

import pytest
import sympy

from atlas import units as catalogue
from atlas.canonical import analyse, canonicalize
from atlas.enumerate import enumerate_grms
from atlas.exprs import parse, ratio_name, sample_value
from atlas.kinematics import tsai_numeric
from atlas.model import GRM

from atlas_helpers import (
    assert_one_line_error, built_db, copy_db, counts_of, example_json_keys, example_key, export_json, invoke, ok, sql, _isolated, db310,
)

GRAPH_KEYS = example_json_keys()


@pytest.fixture(scope="module")
def db27(tmp_path_factory):
    return built_db(tmp_path_factory, 2, 7)


@pytest.fixture(scope="module")
def all310(db310):
    return export_json(db310)


@pytest.fixture(scope="module")
def n27():
    return len(enumerate_grms(2, 7))


# ------------------------------------------------------------------ enumerate


def test_enumerate_summary_new_and_already_present(tmp_path, n27):
    db = tmp_path / "a.sqlite"
    r = ok("enumerate", "--dof", "2", "--max-links", "7", "--db", db, "--quiet")
    out = r.stdout.strip()
    assert len(out.splitlines()) == 1
    assert f"{n27} distinct GRMs ({n27} new, 0 already present)" in out and str(db) in out
    r = ok("enumerate", "--dof", "2", "--max-links", "7", "--db", db, "--quiet", "--format", "json")
    summary = json.loads(r.stdout)
    assert summary["distinct"] == summary["already_present"] == n27 and summary["new"] == 0
    assert summary["params"] == {"dofs": [2], "max_links": 7, "units": "published", "jointed": "any"}
    for k in ("candidates", "invalid_singular", "invalid_repeated_input", "duplicates_removed", "seconds", "database"):
        assert k in summary
    assert summary["candidates"] == (summary["invalid_singular"] + summary["invalid_repeated_input"]
                                     + summary["duplicates_removed"] + summary["distinct"])
    assert sql(db, "SELECT COUNT(*), COUNT(DISTINCT key) FROM grms") == [(n27, n27)]
    assert sql(db, "SELECT status FROM runs ORDER BY id") == [("done",), ("done",)]
    stats = json.loads(sql(db, "SELECT stats FROM runs ORDER BY id")[1][0])
    assert stats["new"] == 0 and stats["already_present"] == n27


def test_enumerate_progress_bar_on_stderr_and_quiet(tmp_path):
    r = ok("enumerate", "--dof", "2", "--max-links", "6", "--db", tmp_path / "p.sqlite")
    assert "enumerating 2 DOF, <= 6 links" in r.stderr
    assert "distinct GRMs" in r.stdout and "enumerating" not in r.stdout
    r = ok("enumerate", "--dof", "2", "--max-links", "6", "--db", tmp_path / "p.sqlite", "-q")
    assert r.stderr == ""
    assert "distinct GRMs" in r.stdout


def test_enumerate_overlapping_runs_add_only_what_is_new(tmp_path, db27, n27):
    db = tmp_path / "o.sqlite"
    n26 = json.loads(ok("enumerate", "--dof", "2", "--max-links", "6", "--db", db, "-q", "--format", "json").stdout)["new"]
    s = json.loads(ok("enumerate", "--dof", "2", "--max-links", "7", "--db", db, "-q", "--format", "json").stdout)
    assert 0 < n26 < n27 and (s["new"], s["already_present"]) == (n27 - n26, n26)
    # a DOF range overlapping what is there
    s = json.loads(ok("enumerate", "--dof", "1-2", "--max-links", "7", "--db", db, "-q", "--format", "json").stdout)
    assert s["params"]["dofs"] == [1, 2]
    assert s["already_present"] == n27 and s["new"] == s["distinct"] - n27
    rows = sql(db, "SELECT COUNT(*), COUNT(DISTINCT key) FROM grms")
    assert rows[0][0] == rows[0][1] == n27 + s["new"]
    assert sql(db, "SELECT COUNT(*) FROM decompositions") == sql(db, "SELECT COUNT(DISTINCT grm_id || digest) FROM decompositions")
    assert export_json(db, "--dof", "2") == export_json(db27)


def test_export_byte_identical_across_fresh_databases_and_jobs(tmp_path_factory, db310):
    """export --format json of a fresh `enumerate --dof 3 --max-links 10`: the same bytes from two
    databases built from scratch, and with --jobs 1 vs --jobs 2."""
    again = built_db(tmp_path_factory, 3, 10, "--jointed", "any")  # another database from scratch
    jobs2 = built_db(tmp_path_factory, 3, 10, jobs=2)
    assert len({str(db310), str(again), str(jobs2)}) == 3
    a = ok("export", "--db", db310, "--format", "json").stdout_bytes
    b = ok("export", "--db", again, "--format", "json").stdout_bytes
    c = ok("export", "--db", jobs2, "--format", "json").stdout_bytes
    assert a == b == c
    assert len(json.loads(a)) > 100


def test_enumerate_jointed_none(tmp_path, all310):
    db = tmp_path / "none.sqlite"
    ok("enumerate", "--dof", "3", "--max-links", "10", "--jointed", "none", "--db", db, "-q")
    got = export_json(db)
    assert got and not any(g["jointed"] for g in got)
    assert all(all(d["all_disjointed"] for d in g["decompositions"]) for g in got)
    assert {g["key"] for g in got} == {g["key"] for g in all310 if not g["jointed"]}


def test_enumerate_jointed_only_stores_jointed_decompositions(tmp_path):
    db = tmp_path / "only.sqlite"
    ok("enumerate", "--dof", "3", "--max-links", "10", "--jointed", "only", "--db", db, "-q")
    got = export_json(db)
    assert got
    assert all(any(not d["all_disjointed"] for d in g["decompositions"]) for g in got)


def test_enumerate_jointed_only_is_the_jointed_part_of_the_atlas(tmp_path, all310):
    db = tmp_path / "only.sqlite"
    ok("enumerate", "--dof", "3", "--max-links", "10", "--jointed", "only", "--db", db, "-q")
    got = export_json(db)
    assert {g["key"] for g in got} == {g["key"] for g in all310 if g["jointed"]}


def test_enumerate_units_extended(tmp_path, db27):
    db = tmp_path / "ext.sqlite"
    ok("enumerate", "--dof", "2", "--max-links", "7", "--units", "extended", "--db", db, "-q")
    ext = {g["key"]: g for g in export_json(db)}
    pub = {g["key"] for g in export_json(db27)}
    assert pub < set(ext)
    extended_units = {u.name for u in catalogue.units(extended=True)} - {u.name for u in catalogue.units()}
    assert extended_units
    assert all(set(ext[k]["units"]) & extended_units for k in set(ext) - pub)
    some = sorted(extended_units & {u for g in ext.values() for u in g["units"]})[0]
    listed = json.loads(ok("list", "--db", db, "--unit", some, "--format", "json").stdout)
    assert listed and all(some in g["units"] for g in listed)
    assert json.loads(ok("list", "--db", db27, "--unit", some, "--format", "json").stdout) == []
    assert {r[0] for r in sql(db, "SELECT name FROM units")} >= extended_units


@pytest.mark.parametrize("args, needle", [
    (["--dof", "x", "--max-links", "7"], "--dof must be N or N-M"),
    (["--dof", "0", "--max-links", "7"], "--dof"),
    (["--dof", "3-2", "--max-links", "7"], "--dof range"),
    (["--dof", "2", "--max-links", "1"], "--max-links"),
    (["--dof", "2", "--max-links", "seven"], "--max-links"),
    (["--dof", "2", "--max-links", "7", "--units", "bogus"], "--units"),
    (["--dof", "2", "--max-links", "7", "--jointed", "sometimes"], "--jointed"),
    (["--dof", "2", "--max-links", "7", "--jobs", "0"], "--jobs"),
    (["--dof", "2", "--max-links", "7", "--format", "xml"], "--format"),
    (["--max-links", "7"], "--dof"),
    (["--dof", "2"], "--max-links"),
    (["--dof", "2", "--max-links", "7", "--bogus"], "--bogus"),
])
def test_enumerate_option_errors_write_nothing(tmp_path, args, needle):
    r = invoke("enumerate", *args, "--db", tmp_path / "e.sqlite")
    assert_one_line_error(r, needle)
    assert not any(tmp_path.iterdir())


def test_default_database_and_atlas_db(tmp_path, monkeypatch):
    ok("enumerate", "--dof", "2", "--max-links", "5", "-q")  # cwd is tmp_path
    assert (tmp_path / "db" / "atlas.sqlite").is_file()
    n = sum(c["total"] for c in counts_of_default())
    assert n > 0
    other = tmp_path / "other.sqlite"
    monkeypatch.setenv("ATLAS_DB", str(other))
    ok("enumerate", "--dof", "2", "--max-links", "6", "-q")
    assert other.is_file()
    assert sum(c["total"] for c in json.loads(ok("counts", "--format", "json").stdout)) > n
    # --db wins over ATLAS_DB; a URL works as well as a path
    assert sum(c["total"] for c in counts_of(f"sqlite:///{tmp_path / 'db' / 'atlas.sqlite'}")) == n
    monkeypatch.setenv("ATLAS_DB", f"sqlite:///{other}")
    assert json.loads(ok("counts", "--format", "json").stdout) == counts_of(other)


def counts_of_default():
    return json.loads(ok("counts", "--format", "json").stdout)


# ------------------------------------------------------------------ counts


def test_counts_formats(db310, all310):
    rows = counts_of(db310)
    want = {}
    for g in all310:
        c = want.setdefault((g["dof"], g["links"]), {"total": 0, "jointed": 0, "jump_over_capable": 0})
        c["total"] += 1
        c["jointed"] += g["jointed"]
        c["jump_over_capable"] += bool(g["jump_over"])
    assert [(r["dof"], r["links"]) for r in rows] == sorted(want)
    for r in rows:
        w = want[(r["dof"], r["links"])]
        assert (r["total"], r["jointed"], r["jump_over_capable"], r["disjointed"]) == (
            w["total"], w["jointed"], w["jump_over_capable"], w["total"] - w["jointed"])
    table = ok("counts", "--db", db310).stdout.splitlines()
    assert table[0].split() == ["dof", "links", "total", "disjointed", "jointed", "jump_over_capable"]
    assert set(table[1]) == {"-", " "}
    assert [[int(x) for x in ln.split()] for ln in table[2:-1]] == [list(r.values()) for r in rows]
    assert table[-1].split() == ["all", str(len(all310)), str(sum(not g["jointed"] for g in all310)),
                                 str(sum(g["jointed"] for g in all310)), str(sum(bool(g["jump_over"]) for g in all310))]
    assert len(table) == len(rows) + 3
    for fmt, sep in (("csv", ","), ("tsv", "\t")):
        got = list(csv.DictReader(io.StringIO(ok("counts", "--db", db310, "--format", fmt).stdout), delimiter=sep))
        assert [{k: int(v) for k, v in r.items()} for r in got] == rows
    assert [json.loads(ln) for ln in ok("counts", "--db", db310, "--format", "jsonl").stdout.splitlines()] == rows


def test_counts_of_an_empty_atlas(tmp_path):
    db = tmp_path / "e.sqlite"
    ok("enumerate", "--dof", "1", "--max-links", "2", "--jointed", "only", "--db", db, "-q")  # no 1-DOF jointed GRM
    assert counts_of(db) == []
    assert ok("counts", "--db", db).stdout.split() == ["dof", "links", "total", "disjointed", "jointed", "jump_over_capable",
                                                        "---", "-----", "-----", "----------", "-------", "-----------------"]


# ------------------------------------------------------------------ list


def _matches(pattern: str, rows: list[list[str]]) -> bool:
    """Independent pattern matcher: some permutation of the matrix columns fits the pattern."""
    prow = [r.split() for r in pattern.split("/")]
    n = len(prow)
    if len(rows) != n:
        return False
    for perm in itertools.permutations(range(n)):
        if all(p == "*" or (p == "0") == (rows[r][perm[c]] == "0")
               for r in range(n) for c, p in enumerate(prow[r])):
            return True
    return False


FILTERS = [
    (["--dof", "3"], lambda g: g["dof"] == 3),
    (["--dof", "1-2"], lambda g: g["dof"] in (1, 2)),
    (["--links", "9"], lambda g: g["links"] == 9),
    (["--max-links", "9"], lambda g: g["links"] <= 9),
    (["--unit", "JU-1"], lambda g: "JU-1" in g["units"]),
    (["--unit", "TU-2"], lambda g: "TU-2" in g["units"]),
    (["--jointed"], lambda g: g["jointed"]),
    (["--disjointed"], lambda g: not g["jointed"]),
    (["--jump-over"], lambda g: bool(g["jump_over"])),
    (["--no-jump-over"], lambda g: not g["jump_over"]),
    (["--pattern", "x x x / 0 x x / 0 x 0"], lambda g: _matches("x x x / 0 x x / 0 x 0", g["structure_matrix"])),
    (["--pattern", "x x x / x 0 x / 0 0 x"], lambda g: _matches("x x x / x 0 x / 0 0 x", g["structure_matrix"])),
    (["--pattern", "x x x / 0 0 x / 0 x 0"], lambda g: _matches("x x x / 0 0 x / 0 x 0", g["structure_matrix"])),
    (["--pattern", "* * * / 0 x * / 0 0 x"], lambda g: _matches("* * * / 0 x * / 0 0 x", g["structure_matrix"])),
    (["--pattern", "X x x/0 x x/0 x x"], lambda g: _matches("x x x / 0 x x / 0 x x", g["structure_matrix"])),
    (["--jointed", "--links", "10", "--unit", "JU-3"], lambda g: g["jointed"] and g["links"] == 10 and "JU-3" in g["units"]),
    (["--jump-over", "--pattern", "x x x / 0 x x / 0 x 0", "--max-links", "9"],
     lambda g: g["jump_over"] and g["links"] <= 9 and _matches("x x x / 0 x x / 0 x 0", g["structure_matrix"])),
]


@pytest.mark.parametrize("args, pred", FILTERS, ids=[" ".join(a) for a, _ in FILTERS])
def test_list_filters(db310, all310, args, pred):
    want = [g["key"] for g in all310 if pred(g)]
    r = ok("list", "--db", db310, *args, "--format", "json")
    got = json.loads(r.stdout)
    assert [g["key"] for g in got] == want
    for g in got:
        assert list(g) == ["key", "dof", "links", "gear_pairs", "jointed", "jump_over_capable", "pattern", "units"]
    by_key = {g["key"]: g for g in all310}
    for g in json.loads(ok("list", "--db", db310, *args, "--format", "json", "--fields", "key,decompositions,jump_over_capable").stdout):
        full = by_key[g["key"]]
        assert g == {"key": full["key"], "decompositions": [d["text"] for d in full["decompositions"]],
                     "jump_over_capable": bool(full["jump_over"])}


def test_list_filters_are_not_vacuous(all310):
    for args, pred in FILTERS:
        n = sum(bool(pred(g)) for g in all310)
        assert 0 < n or args in (["--dof", "1-2"], ["--pattern", "x x x / 0 0 x / 0 x 0"]), args  # (11 links)
        assert n < len(all310) or args == ["--dof", "3"], args


def test_list_limit_and_formats(db310, all310):
    keys = [g["key"] for g in all310]
    assert [g["key"] for g in json.loads(ok("list", "--db", db310, "--limit", "5", "--format", "json").stdout)] == keys[:5]
    pat = ["--pattern", "x x x / 0 x x / 0 x 0"]
    want = [g["key"] for g in all310 if _matches("x x x / 0 x x / 0 x 0", g["structure_matrix"])][:3]
    assert [g["key"] for g in json.loads(ok("list", "--db", db310, *pat, "--limit", "3", "--format", "json").stdout)] == want
    r = ok("list", "--db", db310, "--links", "9")
    lines = r.stdout.splitlines()
    assert lines[0].split() == ["key", "dof", "links", "gear_pairs", "jointed", "jump_over_capable", "pattern", "units"]
    nine = [g for g in all310 if g["links"] == 9]
    assert [ln.split()[0] for ln in lines[2:]] == [g["key"] for g in nine]
    assert r.stderr == f"{len(nine)} GRMs\n"
    by_key = {g["key"]: g for g in nine}
    for ln in lines[2:]:
        k, dof, links, gears, jointed, jump = ln.split()[:6]
        assert jointed == str(by_key[k]["jointed"]).lower() and jump == str(bool(by_key[k]["jump_over"])).lower()
        assert links == "9" and dof == "3" and int(gears) == len(by_key[k]["graph"]["gear_pairs"])
    rows = list(csv.DictReader(io.StringIO(ok("list", "--db", db310, "--links", "9", "--format", "csv").stdout)))
    assert [x["key"] for x in rows] == [g["key"] for g in nine]
    tf = {True: "true", False: "false"}
    for x in rows:
        g = by_key[x["key"]]
        assert (x["jointed"], x["jump_over_capable"], x["pattern"]) == (tf[g["jointed"]], tf[bool(g["jump_over"])], g["pattern"])
        assert x["units"].split() == g["units"]
    # nothing matches: empty output, not an error
    r = ok("list", "--db", db310, "--links", "4", "--format", "json")
    assert json.loads(r.stdout) == []


BAD_PATTERNS = [
    ("x x / 0", "must be square"),
    ("x x x / 0 x / 0 x 0", "must be square"),
    ("x x / 0 q", "bad token 'q'"),
    ("x 1 / 0 x", "bad token '1'"),
    ("x x / / 0 x", "row 2 is empty"),
    ("", "--pattern is empty"),
    ("   ", "--pattern is empty"),
]


@pytest.mark.parametrize("cmd", ["list", "export", "verify"])
@pytest.mark.parametrize("pattern, needle", BAD_PATTERNS, ids=[p or "empty" for p, _ in BAD_PATTERNS])
def test_malformed_pattern(db310, cmd, pattern, needle):
    before = db310.read_bytes()
    assert_one_line_error(invoke(cmd, "--db", db310, "--pattern", pattern), "--pattern", needle)
    assert db310.read_bytes() == before


@pytest.mark.parametrize("cmd", ["list", "export", "verify"])
def test_pattern_row_count_against_dof(db310, cmd):
    r = invoke(cmd, "--db", db310, "--dof", "3", "--pattern", "x x / 0 x")
    assert_one_line_error(r, "--pattern has 2 rows but --dof is 3")


@pytest.mark.parametrize("cmd", ["list", "export", "verify"])
@pytest.mark.parametrize("args, needle", [
    (["--unit", "XX-9"], "unknown unit 'XX-9'"),
    (["--dof", "two"], "--dof"),
    (["--dof", "0"], "--dof"),
    (["--limit", "0"], "--limit"),
    (["--links", "many"], "--links"),
    (["--format", "yaml"], "--format"),
    (["--dof", ""], "--dof"),
    (["--unit", ""], "unknown unit"),
])
def test_filter_option_errors(db310, cmd, args, needle):
    assert_one_line_error(invoke(cmd, "--db", db310, *args), needle)


# ------------------------------------------------------------------ show


def test_show_text(db310, all310):
    key = example_key("fig1")
    g = next(x for x in all310 if x["key"] == key)
    out = ok("show", key[:8], "--db", db310).stdout
    assert out.startswith(f"GRM {key}: 3 DOF, 9 links, 5 gear pairs, jointed")
    assert f"primary chain: {g['graph']['primary']}   inputs (columns): {g['graph']['inputs']}" in out
    assert "turning pairs: " in out and "gear pairs:    " in out
    for j, k in g["graph"]["gear_pairs"]:
        assert f"[{j}, {k}] e_{k}_{j}" in out
    assert "decompositions (1):" in out
    assert "JU-1 on link 1:" in out and "TU-1 on link 2:" in out and "IU-1 on link 0:" in out
    d = g["decompositions"][0]
    for m in d["mtls"]:
        for p in m["placements"]:
            assert f"{p['unit']} on link {p['link']}: " + ", ".join(f"{a}={b}" for a, b in sorted(p["links"].items())) in out
    assert "structure matrix A (rows joints, columns inputs):" in out
    latex = [ln for ln in out.splitlines() if ln.startswith("LaTeX: ")]
    assert len(latex) == 1 and latex[0].startswith(r"LaTeX: \left[\begin{matrix}") and "e_{" in latex[0]
    for row in g["structure_matrix"]:
        for t in row:
            if t not in ("0", "1"):
                assert str(parse(t)).split("*")[0].lstrip("-(") in out
    # jump-over conditions
    jo = next(x for x in all310 if x["key"] == example_key("fig3"))
    out3 = ok("show", jo["key"], "--db", db310).stdout
    assert "jump-over capable" in out3.splitlines()[0]
    lines = out3[out3.index("jump-over:"):].splitlines()
    assert len(lines) == 1 + len(jo["jump_over"])
    for ln, j in zip(lines[1:], jo["jump_over"]):
        assert ln.strip().startswith(f"joint {j['joint']}, input {j['input']}: {j['condition']}")
    plain = next(x for x in all310 if not x["jump_over"])
    assert "jump-over: none" in ok("show", plain["key"], "--db", db310).stdout


def test_show_json(db310, all310):
    g = next(x for x in all310 if x["jump_over"] and x["jointed"])
    obj = json.loads(ok("show", g["key"][:12].upper(), "--db", db310, "--format", "json").stdout)
    latex = obj.pop("latex")
    assert obj.pop("gear_pairs") == len(g["graph"]["gear_pairs"])
    assert obj == g
    assert latex.startswith(r"\left[\begin{matrix}")


def _ambiguous_prefix(keys):
    for n in range(1, 6):
        c = {}
        for k in keys:
            c[k[:n]] = c.get(k[:n], 0) + 1
        amb = [p for p, m in c.items() if m > 1]
        if amb:
            return sorted(amb)[0]


def test_show_errors(db310, all310):
    keys = [g["key"] for g in all310]
    amb = _ambiguous_prefix(keys)
    err = assert_one_line_error(invoke("show", amb, "--db", db310), f"key prefix '{amb}' is ambiguous")
    assert sum(k in err for k in keys if k.startswith(amb)) >= 2
    missing = next(p for p in (f"{i:x}" * 4 for i in range(16)) if not any(k.startswith(p) for k in keys))
    assert_one_line_error(invoke("show", missing, "--db", db310), f"no GRM in the atlas has a key starting with '{missing}'")
    assert_one_line_error(invoke("show", "not-a-key", "--db", db310), "not a key prefix")
    assert_one_line_error(invoke("show", "--db", db310), "KEY")
    assert_one_line_error(invoke("show", keys[0], "--db", db310, "--format", "yaml"), "--format")


# ------------------------------------------------------------------ export


def test_export_json_schema(db310, all310):
    assert len(all310) == sum(c["total"] for c in counts_of(db310))
    assert [(g["dof"], g["links"], g["key"]) for g in all310] == sorted((g["dof"], g["links"], g["key"]) for g in all310)
    for g in all310:
        assert {"key", "dof", "links", "jointed", "graph", "structure_matrix", "decompositions", "jump_over"} <= set(g)
        assert isinstance(g["jointed"], bool)
        assert g["jointed"] == (not any(d["all_disjointed"] for d in g["decompositions"]))
        graph = g["graph"]
        assert set(graph) == GRAPH_KEYS
        grm = GRM.from_json(graph)
        st = analyse(grm)
        assert canonicalize(st).key == g["key"]  # canonical numbering: the graph gives its key back
        assert len(st.links) == g["links"] and grm.dof == g["dof"] and graph["primary"] == list(range(g["dof"] + 1))
        n = g["dof"]
        A = g["structure_matrix"]
        assert len(A) == n and all(len(r) == n and all(isinstance(t, str) for t in r) for r in A)
        names = [ratio_name(j, k) for j, k in graph["gear_pairs"]]
        mat = [[parse(t, set(names)) for t in r] for r in A]  # only e_k_j of this graph's gear pairs
        point = {nm: sample_value(nm, 5) for nm in names}
        T = tsai_numeric(st, point)  # rows joints, columns graph.inputs
        subs = {sympy.Symbol(k): sympy.Rational(v.numerator, v.denominator) for k, v in point.items()}
        for r in range(n):
            for c in range(n):
                v = mat[r][c].xreplace(subs)
                assert Fraction(int(sympy.numer(v)), int(sympy.denom(v))) == T[r][c], (g["key"], r, c)
        for d in g["decompositions"]:
            assert {"text", "all_disjointed", "mtls"} <= set(d)
        for j in g["jump_over"]:
            assert {"joint", "input", "condition"} <= set(j) and j["input"] in graph["inputs"]


def test_export_holds_the_paper_examples(all310):
    assert GRAPH_KEYS == {"primary", "inputs", "turning_pairs", "gear_pairs"}
    for name in ("fig1", "fig3"):
        g = next(x for x in all310 if x["key"] == example_key(name))
        assert g["dof"] == 3 and g["links"] == 9 and g["jointed"] is True
    fig3 = next(x for x in all310 if x["key"] == example_key("fig3"))
    assert any(j["joint"] == 2 for j in fig3["jump_over"])


def test_export_jsonl_csv_and_filters(db310, all310):
    lines = ok("export", "--db", db310, "--format", "jsonl").stdout.splitlines()
    assert [json.loads(ln) for ln in lines] == all310
    rows = list(csv.DictReader(io.StringIO(ok("export", "--db", db310, "--format", "csv").stdout)))
    assert [r["key"] for r in rows] == [g["key"] for g in all310]
    for r, g in zip(rows, all310):
        assert json.loads(r["graph"]) == g["graph"] and json.loads(r["structure_matrix"]) == g["structure_matrix"]
        assert r["jointed"] == ("true" if g["jointed"] else "false") and int(r["links"]) == g["links"]
        assert r["jump_over_capable"] == ("true" if g["jump_over_capable"] else "false")
        assert r["jump_over"] == " | ".join(j["condition"] for j in g["jump_over"])
        assert r["decompositions"] == " | ".join(d["text"] for d in g["decompositions"])
    for args, pred in FILTERS[::3]:
        got = export_json(db310, *args)
        assert got == [g for g in all310 if pred(g)], args
    got = export_json(db310, "--jump-over", "--limit", "2")
    assert got == [g for g in all310 if g["jump_over"]][:2]
    assert ok("export", "--db", db310, "--links", "4").stdout == "[]\n"


# ------------------------------------------------------------------ verify


def test_verify_passes_and_filters(db310, all310):
    r = ok("verify", "--db", db310)
    assert r.stdout.strip() == f"verified {len(all310)} GRMs: everything stored re-derives"
    r = ok("verify", "--db", db310, "--links", "9", "--quiet", "--format", "json")
    assert json.loads(r.stdout) == {"checked": sum(g["links"] == 9 for g in all310), "problems": [], "ok": True}
    r = ok("verify", "--db", db310, "--jump-over", "--unit", "JU-3")
    assert f"verified {sum(bool(g['jump_over']) and 'JU-3' in g['units'] for g in all310)} GRMs" in r.stdout


def test_verify_detects_a_tampered_entry(tmp_path, db310, all310):
    db = copy_db(db310, tmp_path)
    g = next(x for x in all310 if x["jointed"])
    gid = sql(db, "SELECT id FROM grms WHERE key = ?", (g["key"],))[0][0]
    # swap two columns of row 1 where they differ, or change an entry outright
    sql(db, "UPDATE matrix_entries SET expr = expr || '*2' WHERE grm_id = ? AND row = ? AND expr != '0'", (gid, g["dof"]))
    r = invoke("verify", "--db", db)
    assert r.exit_code == 1
    assert g["key"] in r.stdout and "differs from Tsai" in r.stdout
    assert "1 with differences" in r.stdout.splitlines()[-1]
    r = invoke("verify", "--db", db, "--format", "json")
    assert r.exit_code == 1 and json.loads(r.stdout)["ok"] is False
    # an unreadable stored expression is a problem too, not a crash
    sql(db, "UPDATE matrix_entries SET expr = 'e_1_2 +' WHERE grm_id = ? AND row = 1 AND col = 0", (gid,))
    r = invoke("verify", "--db", db)
    assert r.exit_code == 1 and "unreadable" in r.stdout


# ------------------------------------------------------------------ the group


def test_help_lists_the_atlas_commands():
    out = ok("--help").stdout
    for c in ("enumerate", "counts", "list", "show", "export", "verify"):
        assert c in out
    for c in ("enumerate", "counts", "list", "show", "export", "verify"):
        assert "--db" in ok(c, "--help").stdout


def test_unknown_command():
    assert_one_line_error(invoke("enumerat"), "enumerat")
