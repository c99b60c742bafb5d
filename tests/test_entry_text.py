"""One text per structure-matrix entry: the enumerator's stored text (atlas.ratfun FR.text, no
sympy) is what analyze, show (text, JSON and LaTeX), list, export, and design print; a
lone sum carries no outer parentheses; a version-2 atlas is migrated to that text."""
from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import pytest
import sympy

from atlas.exprs import parse
from atlas.ratfun import FR, entry_text, matrix_latex
from atlas.store.migrations import lone_sum_text
from atlas_helpers import built_db, copy_db, ok

REPO = Path(__file__).resolve().parent.parent

# 3 DOF, 9 links: the example entry (a negated sum) and an entry that is a lone sum
NEGATED = "8084ba1d8135d4d9fabc6c17"
NEGATED_TEXT = "-(e_2_4*e_6_5*e_7_6 - e_6_5*e_7_6*e_8_7 - e_2_4)"
LONE = "2d378060ff9c0ba11bd63ce3"
LONE_TEXT = "e_2_8*e_6_5*e_8_6 - e_6_5*e_7_4*e_8_6 + e_7_4"


@pytest.fixture(scope="module")
def atlas9(tmp_path_factory):
    return built_db(tmp_path_factory, 3, 9)


def _show(db, key):
    return json.loads(ok("show", key, "--db", db, "--format", "json").stdout)


def test_lone_sum_has_no_outer_parentheses():
    x, y = sympy.symbols("e_1_2 e_3_4")
    assert FR.from_sympy(x * y - 1).text() == "e_1_2*e_3_4 - 1"
    assert FR.from_sympy(1 - x * y).text() == "-(e_1_2*e_3_4 - 1)"
    assert FR.from_sympy((x * y - 1) / x).text() == "(e_1_2*e_3_4 - 1)/e_1_2"
    assert FR.from_sympy((x * y - 1) ** 2).text() == "(e_1_2*e_3_4 - 1)**2"
    assert FR.from_sympy(2 * (x * y - 1)).text() == "2*(e_1_2*e_3_4 - 1)"
    assert entry_text(sympy.Integer(0)) == "0" and entry_text(sympy.Rational(-3, 2)) == "-3/2"


def test_latex_is_the_same_factored_form():
    assert FR.from_sympy(parse(NEGATED_TEXT)).latex() == (
        r"-\left(e_{2,4} e_{6,5} e_{7,6} - e_{6,5} e_{7,6} e_{8,7} - e_{2,4}\right)")
    assert FR.from_sympy(parse(LONE_TEXT)).latex() == r"e_{2,8} e_{6,5} e_{8,6} - e_{6,5} e_{7,4} e_{8,6} + e_{7,4}"
    assert FR.from_sympy(parse("-2*(e_1_2*e_3_4 - 1)**2*e_5_6/(3*e_1_2**2)")).latex() == (
        r"-\frac{2 \left(e_{1,2} e_{3,4} - 1\right)^{2} e_{5,6}}{3 e_{1,2}^{2}}")
    assert matrix_latex([["1", "0"], ["e_1_2", "-1/2"]]) == (
        r"\left[\begin{matrix}1 & 0 \\ e_{1,2} & -\frac{1}{2}\end{matrix}\right]")


@pytest.mark.parametrize("key", [NEGATED, LONE])
def test_every_command_prints_the_stored_text(atlas9, tmp_path, key):
    rec = _show(atlas9, key)
    A = rec["structure_matrix"]
    flat = [t for row in A for t in row]
    assert (NEGATED_TEXT if key == NEGATED else LONE_TEXT) in flat
    assert rec["latex"] == matrix_latex(A)
    assert rec["latex"].count(r"\left(") == sum(t.count("(") for t in flat)  # factored, not expanded
    text_out = ok("show", key, "--db", atlas9).stdout
    assert all(t in text_out for t in flat)
    listed = json.loads(ok("list", "--db", atlas9, "--fields", "key,structure_matrix", "--format", "json").stdout)
    assert {r["key"]: r["structure_matrix"] for r in listed}[key] == A
    exported = json.loads(ok("export", "--db", atlas9, "--format", "json").stdout)
    assert {r["key"]: r["structure_matrix"] for r in exported}[key] == A
    # analyze (sympy: Tsai's solve and the unit-by-unit evaluation) on the canonical graph
    f = tmp_path / "g.json"
    f.write_text(json.dumps(rec["graph"]))
    rep = json.loads(ok("analyze", f, "--format", "json").stdout)
    assert rep["structure_matrix"] == A and rep["tsai_structure_matrix"] == A
    assert [j["entry"] for j in rep["jump_over"]] == [j["entry"] for j in rec["jump_over"]]
    analyzed = ok("analyze", f).stdout
    assert all(t in analyzed for t in flat)
    inputs = rec["graph"]["inputs"]
    torque = [ln for ln in rep["torque_relation"] if ln.startswith("tau_")]
    assert all(f"({A[r][c]})*xi_{inputs[c]}" in torque[r] for r in range(3) for c in range(3) if A[r][c] not in ("0", "1"))


def test_design_prints_the_stored_entry(atlas9):
    rec = _show(atlas9, NEGATED)
    jo = {(j["joint"], j["input"]): j["entry"] for j in rec["jump_over"]}
    assert NEGATED_TEXT in jo.values()
    pattern = " / ".join(" ".join("0" if t == "0" or t == NEGATED_TEXT else "x" for t in row) for row in rec["structure_matrix"])
    out = json.loads(ok("design", "--pattern", pattern, "--db", atlas9, "--format", "json", "--fields", "key,jump_over").stdout)
    entries = [j["entry"] for m in out for j in m["jump_over"]]
    assert NEGATED_TEXT in entries
    stored = {t for r in json.loads(ok("export", "--db", atlas9, "--format", "json").stdout) for j in r["jump_over"] for t in [j["entry"]]}
    assert set(entries) <= stored


def test_lone_sum_text_of_version_2():
    assert lone_sum_text("(a - b)") == "a - b"
    for t in ("-(a - b)", "(a - b)*c", "(a - b)/(c - d)", "(a - b)**2", "a - b", "0"):
        assert lone_sum_text(t) == t


def _as_version_2(con) -> None:
    """The schema of version 2 (db/schema-v2.sql): the flag grms.jump_over, its views."""
    con.executescript("DROP VIEW atlas_grms; DROP VIEW atlas_jump_overs;"
                      "ALTER TABLE grms RENAME COLUMN jump_over_capable TO jump_over;")
    ref = sqlite3.connect(":memory:")
    ref.executescript((REPO / "db" / "schema-v2.sql").read_text())
    for (sql,) in ref.execute("SELECT sql FROM sqlite_master WHERE type = 'view'"):
        con.execute(sql)
    def schema(c):
        objs = sorted(c.execute("SELECT type, name, tbl_name FROM sqlite_master"))
        return objs, {t: [r[1] for r in c.execute(f"PRAGMA table_info({t})")] for ty, t, _ in objs if ty in ("table", "view")}

    assert schema(con) == schema(ref)  # the version-2 tables, views and their columns
    ref.close()


def test_version_2_atlas_is_migrated_to_the_same_export(atlas9, tmp_path):
    before = ok("export", "--db", atlas9, "--format", "json").stdout_bytes
    counts = ok("counts", "--db", atlas9, "--format", "json").stdout
    db = copy_db(atlas9, tmp_path, "v2.sqlite")
    con = sqlite3.connect(db)
    _as_version_2(con)
    n = con.execute("UPDATE matrix_entries SET expr = '(' || expr || ')' WHERE expr NOT LIKE '%(%' AND expr LIKE '% %'").rowcount
    assert n > 0  # the version-2 text of every lone sum
    rows = con.execute("SELECT grm_id, ordinal, data FROM jump_overs").fetchall()
    wrapped = 0
    for gid, o, data in rows:
        d = json.loads(data)
        if "(" not in d["entry"] and " " in d["entry"]:
            d["entry"] = f"({d['entry']})"
            wrapped += 1
            con.execute("UPDATE jump_overs SET data = ? WHERE grm_id = ? AND ordinal = ?",
                        (json.dumps(d, sort_keys=True, separators=(",", ":")), gid, o))
    assert wrapped > 0
    con.execute("UPDATE meta SET value = '2' WHERE name = 'schema_version'")
    con.commit()
    con.close()
    after = ok("export", "--db", db, "--format", "json").stdout_bytes
    assert after == before
    assert ok("counts", "--db", db, "--format", "json").stdout == counts
    con = sqlite3.connect(db)
    assert con.execute("SELECT value FROM meta WHERE name = 'schema_version'").fetchone() == ("3",)
    con.close()
    ok("verify", "--db", db, "-q")



def test_show_json_gives_gear_pairs_as_list_does(atlas9):
    rec = _show(atlas9, NEGATED)
    listed = {r["key"]: r for r in json.loads(ok("list", "--db", atlas9, "--format", "json").stdout)}
    assert rec["gear_pairs"] == listed[NEGATED]["gear_pairs"] == len(rec["graph"]["gear_pairs"]) == 5


def test_report_mathml_is_the_same_factored_form(atlas9):
    from atlas.report import entry_mathml

    m = entry_mathml(NEGATED_TEXT)
    assert m.startswith("<mrow><mo>&#8722;</mo><mrow><mo>(</mo>") and m.count("<mo>(</mo>") == 1  # not expanded
    assert entry_mathml(LONE_TEXT).count("<mo>(</mo>") == 0
    assert "<mfrac>" in entry_mathml("(e_1_6*e_6_4 - 1)*e_2_8/e_8_7")
    # every stored entry read back without factoring again gives the factored reading
    texts = {t for r in json.loads(ok("export", "--db", atlas9, "--format", "json").stdout) for row in r["structure_matrix"] for t in row}
    for t in texts:
        fast, full = FR.from_factored(parse(t)), FR.from_sympy(parse(t))
        assert fast.key() == full.key() and fast.text() == t and fast.mathml() == full.mathml()
