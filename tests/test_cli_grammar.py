"""One output grammar: every record command prints the same columns
in table, json, jsonl, csv and tsv, booleans true/false, --fields chooses columns, a list cut by a
limit says "N of M", messages number joints and inputs from 1, and the group loads commands
lazily (--help imports neither sympy nor networkx nor SQLAlchemy)."""
from __future__ import annotations

import csv
import importlib
import io
import json
import subprocess
import sys
from pathlib import Path

import click
import pytest


from atlas_helpers import assert_one_line_error, built_db, copy_db, export_json, invoke, ok, sql, _isolated, db310

ROOT = Path(__file__).resolve().parent.parent
MAIN = importlib.import_module("atlas.cli.main")  # the module (atlas.cli.main is also the entry function)
FIG = ROOT / "atlas" / "data" / "examples"
PATTERN = "x x x / 0 0 x / 0 x 0"  # fig1's and fig3's pattern
FORMATS = ("table", "json", "jsonl", "csv", "tsv")


@pytest.fixture(scope="module")
def all310(db310):
    return export_json(db310)


def record_commands(db):
    """Each record command with arguments that print several records."""
    return {
        "units": ["units", "--extended"],
        "counts": ["counts", "--db", db],
        "list": ["list", "--db", db, "--links", "9"],
        "design": ["design", "--pattern", PATTERN, "--db", db],
        "export": ["export", "--db", db, "--links", "9"],
    }


def parse_all(args, fields=()):
    """The records of every format, as (header, rows of text cells) and the JSON objects."""
    out = {fmt: ok(*args, "--format", fmt, *fields).stdout for fmt in FORMATS}
    js = json.loads(out["json"])
    jl = [json.loads(ln) for ln in out["jsonl"].splitlines()]
    flat = {f: list(csv.reader(io.StringIO(out[f]), delimiter="," if f == "csv" else "\t")) for f in ("csv", "tsv")}
    return out, js, jl, flat


def _text(v):
    return "true" if v is True else "false" if v is False else str(v)


@pytest.mark.parametrize("name", ["units", "counts", "list", "design", "export"])
def test_every_format_has_the_same_columns_and_true_false(db310, name):
    args = record_commands(db310)[name]
    out, js, jl, flat = parse_all(args)
    assert js and js == jl
    cols = list(js[0])
    assert all(list(o) == cols for o in js)
    for f in ("csv", "tsv"):
        head, *rows = flat[f]
        assert sorted(head) == sorted(cols) and len(rows) == len(js)
        for row, obj in zip(rows, js):
            cell = dict(zip(head, row))
            for k, v in obj.items():
                if isinstance(v, (bool, int, str)):
                    assert cell[k] == _text(v), (name, k, cell[k], v)  # booleans true/false, never 0/1
                elif isinstance(v, list) and v and all(isinstance(x, str) for x in v) and k in ("units",):
                    assert cell[k].split() == v
    assert flat["csv"][1:] == flat["tsv"][1:] and flat["csv"][0] == flat["tsv"][0]
    lines = out["table"].splitlines()
    assert lines[0].split() == flat["csv"][0]
    assert set(lines[1]) <= {"-", " "}
    body = lines[2:] if name != "counts" else lines[2:-1]  # counts' table ends with the 'all' row
    assert len(body) == len(js)
    for ln, row in zip(body, flat["csv"][1:]):
        assert ln.split() == " ".join(row).split()  # the same cells, padded
    if name != "export":  # export sorts its JSON keys (its byte-identical format); the others keep column order
        assert cols == flat["csv"][0]


def test_booleans_are_true_false_in_every_format(db310, all310):
    nine = [g for g in all310 if g["links"] == 9]
    assert {g["jointed"] for g in nine} == {True, False}
    out, js, _, flat = parse_all(["list", "--db", db310, "--links", "9"], ("--fields", "key,jointed,jump_over_capable"))
    assert [o["jointed"] for o in js] == [g["jointed"] for g in nine]
    for f in ("csv", "tsv"):
        assert {r[1] for r in flat[f][1:]} == {"true", "false"} and {r[2] for r in flat[f][1:]} <= {"true", "false"}
    for ln in out["table"].splitlines()[2:]:
        assert ln.split()[1] in ("true", "false") and ln.split()[2] in ("true", "false")
    for word in ("yes", " - ", ",0,", ",1,"):
        assert word not in out["table"] + out["csv"]


def test_fields_choose_and_order_the_columns(db310, all310):
    fields = ("--fields", "jump_over_capable,key,units,decompositions")
    out, js, jl, flat = parse_all(["list", "--db", db310, "--links", "9"], fields)
    nine = [g for g in all310 if g["links"] == 9]
    assert js == jl == [{"jump_over_capable": bool(g["jump_over"]), "key": g["key"], "units": g["units"],
                         "decompositions": [d["text"] for d in g["decompositions"]]} for g in nine]
    assert flat["csv"][0] == ["jump_over_capable", "key", "units", "decompositions"]
    assert [r[3] for r in flat["csv"][1:]] == [" | ".join(d["text"] for d in g["decompositions"]) for g in nine]
    assert out["table"].splitlines()[0].split() == ["jump_over_capable", "key", "units", "decompositions"]
    # export: the chosen columns only (its default is every field, byte-identical json)
    got = json.loads(ok("export", "--db", db310, "--links", "9", "--fields", "key,graph").stdout)
    assert got == [{"key": g["key"], "graph": g["graph"]} for g in nine]
    # a repeated field is printed once
    assert list(json.loads(ok("counts", "--db", db310, "--format", "json", "--fields", "dof,total,dof").stdout)[0]) == ["dof", "total"]


@pytest.mark.parametrize("cmd", ["units", "counts", "list", "design", "export"])
def test_unknown_field_names_it_and_lists_the_valid_ones(db310, cmd):
    args = record_commands(db310)[cmd]
    extra = ["--format", "table"] if cmd == "design" else []
    err = assert_one_line_error(invoke(*args, *extra, "--fields", "links,nosuch"), "unknown field nosuch", "valid: ")
    valid = err.split("valid: ")[1].rstrip(")\n").split(", ")
    assert "nosuch" not in valid and len(valid) >= 5
    assert_one_line_error(invoke(*args, *extra, "--fields", "a,,b"), "--fields")


def test_design_text_refuses_fields_and_derive_refuses_record_formats(db310):
    assert_one_line_error(invoke("design", "--pattern", PATTERN, "--db", db310, "--fields", "key"), "--fields")
    assert_one_line_error(invoke("units", "--derive", "--format", "csv"), "--derive")


# ------------------------------------------------------------------ N of M


def test_list_and_export_say_n_of_m(db310, all310):
    n = len(all310)
    r = ok("list", "--db", db310, "--limit", "5", "--format", "json")
    assert len(json.loads(r.stdout)) == 5 and r.stderr == f"5 of {n} GRMs\n"
    assert ok("list", "--db", db310, "--limit", str(n)).stderr == f"{n} GRMs\n"  # nothing cut
    assert ok("list", "--db", db310, "--limit", str(n + 1)).stderr == f"{n} GRMs\n"
    pat = ["--pattern", "x x x / 0 x x / 0 x 0"]
    m = len(json.loads(ok("list", "--db", db310, *pat, "--format", "json").stdout))
    assert m > 3
    err = ok("list", "--db", db310, *pat, "--limit", "3").stderr.splitlines()
    assert err[-1] == f"3 of {m} GRMs" and "structural zeros only" in err[0] and len(err) == 2
    r = ok("export", "--db", db310, "--limit", "3", "--jointed")
    assert len(json.loads(r.stdout)) == 3 and r.stderr == f"exported 3 of {sum(g['jointed'] for g in all310)} GRMs\n"
    assert ok("export", "--db", db310, "--links", "9").stderr == ""


def test_design_says_n_of_m(db310):
    full = json.loads(ok("design", "--pattern", PATTERN, "--db", db310, "--format", "json").stdout)
    assert len(full) >= 2
    # --limit stops the search after the size that gave the limit's matches: at least those are known
    first = sum(m["links"] == full[0]["links"] for m in full)
    said = f"1 of at least {first} GRMs realise {PATTERN}" if first > 1 else f"1 GRM realises {PATTERN} (--limit 1 stopped"
    r = ok("design", "--pattern", PATTERN, "--db", db310, "--limit", "1")
    assert r.stdout.splitlines()[0].startswith(said)
    r = ok("design", "--pattern", PATTERN, "--db", db310, "--limit", "1", "--format", "json")
    assert json.loads(r.stdout) == full[:1] and r.stderr.startswith(said)
    r = ok("design", "--pattern", PATTERN, "--db", db310, "--limit", str(len(full) + 1), "--format", "json")
    assert json.loads(r.stdout) == full and r.stderr.startswith(f"{len(full)} GRMs realise")
    r = ok("design", "--pattern", PATTERN, "--db", db310)
    assert r.stdout.splitlines()[0].startswith(f"{len(full)} GRMs realise")


def test_design_text_says_how_many_decompositions_it_shows(db310, monkeypatch):
    from atlas.cli import design_cmd

    full = json.loads(ok("design", "--pattern", PATTERN, "--db", db310, "--format", "json", "--fields", "key,decompositions").stdout)
    monkeypatch.setattr(design_cmd, "DECOMPOSITIONS_SHOWN", 0)
    out = ok("design", "--pattern", PATTERN, "--db", db310).stdout
    for m in full:
        assert f"(0 of {len(m['decompositions'])} decompositions shown;" in out


def test_analyze_says_n_of_m_same_pattern(db310, monkeypatch):
    from atlas.cli import analyze_cmd

    fig1 = str(FIG / "fig1.json")
    rep = json.loads(ok("analyze", fig1, "--db", db310, "--format", "json").stdout)
    total = len(json.loads(ok("list", "--db", db310, "--pattern", rep["pattern"], "--format", "json").stdout))
    assert total > 2 and rep["atlas"]["same_pattern_total"] == total == len(rep["atlas"]["same_pattern"])
    monkeypatch.setattr(analyze_cmd, "SAME_PATTERN_LIMIT", 2)
    rep = json.loads(ok("analyze", fig1, "--db", db310, "--format", "json").stdout)
    assert len(rep["atlas"]["same_pattern"]) == 2 and rep["atlas"]["same_pattern_total"] == total
    text = ok("analyze", fig1, "--db", db310).stdout
    assert f"{total} atlas GRMs share its pattern {rep['pattern']} (2 of {total} listed by --format json)" in text


def test_report_says_n_of_m(db310, all310, tmp_path):
    r = ok("report", "--db", db310, "--out", tmp_path / "rep", "--limit", "2", "--quiet")
    assert r.stdout.startswith(f"wrote 2 of {len(all310)} GRMs to ")


def test_ambiguous_prefix_says_how_many_match(db310, all310):
    keys = [g["key"] for g in all310]
    first = {}
    for k in keys:
        first.setdefault(k[0], []).append(k)
    c, ks = max(first.items(), key=lambda kv: len(kv[1]))
    assert len(ks) > 5
    assert_one_line_error(invoke("show", c, "--db", db310), f"{len(ks)} GRMs match (5 of {len(ks)} shown)")


# ------------------------------------------------------------------ 1-based numbering


def test_messages_name_joint_and_input_link():
    args = ["evaluate", str(FIG / "fig3.json")]
    for k, v in {"e_3_9": "2", "e_4_8": "3", "e_8_7": "5", "e_9_6": "1/2", "e_6_7": "2"}.items():  # e_6_7*e_9_6 = 1
        args += ["--ratio", f"{k}={v}"]
    # fig3: inputs [2, 5, 9]; the entry of joint 2 in input 5's column has denominator 1 - e_6_7 e_9_6
    assert_one_line_error(invoke(*args), "denominator vanish in the entry of joint 2, input 5:")


def test_verify_names_joint_and_input_link(db310, all310, tmp_path):
    db = copy_db(db310, tmp_path)
    g = next(x for x in all310 if x["jointed"])
    gid = sql(db, "SELECT id FROM grms WHERE key = ?", (g["key"],))[0][0]
    col = next(c for c in range(g["dof"]) if g["structure_matrix"][g["dof"] - 1][c] != "0")
    sql(db, "UPDATE matrix_entries SET expr = expr || '*2' WHERE grm_id = ? AND row = ? AND col = ?", (gid, g["dof"], col))
    r = invoke("verify", "--db", db)
    assert r.exit_code == 1
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith(f"{g['key']}: "))
    assert f"the entry of joint {g['dof']}, input {g['graph']['inputs'][col]} differs from Tsai's solution" in line


# ------------------------------------------------------------------ lazy loading


HEAVY = ("sympy", "networkx", "sqlalchemy", "pynauty", "matplotlib")


def _modules_after(argv: list[str]) -> set[str]:
    code = ("import sys\nfrom atlas.cli.main import cli\n"
            f"try:\n    cli({argv!r})\nexcept SystemExit:\n    pass\n"
            f"print(','.join(m for m in {HEAVY!r} if m in sys.modules), file=sys.stderr)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert "Commands:" in p.stdout or argv != ["--help"], p.stdout + p.stderr
    return set(filter(None, p.stderr.strip().splitlines()[-1].split(","))) if p.stderr.strip() else set()


def test_help_imports_no_heavy_module():
    assert _modules_after(["--help"]) == set()


def test_counts_imports_the_store_only(tmp_path):
    db = tmp_path / "empty.sqlite"
    ok("enumerate", "--dof", "1", "--max-links", "2", "--jointed", "only", "--db", db, "-q")
    assert _modules_after(["counts", "--db", str(db)]) == {"sqlalchemy"}


def test_lazy_table_matches_the_commands():
    cli = MAIN.cli
    for name, (target, short) in MAIN.LAZY.items():
        cmd = MAIN.load(name)
        assert isinstance(cmd, click.Command) and cmd.name == name, target
        # the help listing from the table is the command's own short help
        want = cmd.get_short_help_str(1000)
        assert click.Command(name, help=short).get_short_help_str(1000) == want, name
        assert cli.get_command(None, name) is cmd
    out = ok("--help").stdout
    for name in MAIN.LAZY:
        assert f"  {name} " in out
    assert ok("evaluate", "--help").stdout.startswith("Usage: ")


def test_db_option_exactly_where_the_readme_says():
    """README's command table marks which commands take --db; each command's --help agrees."""
    readme = (ROOT / "README.md").read_text()
    table = readme[readme.index("## Commands"):readme.index("`--db URL` is taken")]
    marked = {}
    for ln in table.splitlines():
        if ln.startswith("| `grm-atlas "):
            cells = [c.strip() for c in ln.strip("|").split(" | ")]
            marked[cells[0].split()[1].rstrip("`")] = cells[1] != "no"
    assert set(marked) == set(MAIN.cli.list_commands(None))  # every command has a row
    for name, has in marked.items():
        assert ("--db" in ok(name, "--help").stdout) == has, name


def test_bench_startup_script_runs():
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "bench_startup.py"), "--runs", "1"],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout.strip().splitlines()[-1])
    assert set(res["seconds"]) == {"python_pass", "help", "counts_empty", "eager_help"}
    assert all(v > 0 for v in res["seconds"].values()) and "help_vs_eager" in res and "| " not in p.stdout
    assert "x python -c pass" in p.stdout.splitlines()[0]
