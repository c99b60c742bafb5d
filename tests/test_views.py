"""Schema version 2: the SQL views atlas_grms (one row per GRM, its matrix as JSON) and
atlas_jump_overs (one row per jump-over condition, with joint, input and input column), the
migration from version 1 (a read-only atlas older than version 3 is refused, untouched).
On PostgreSQL too when ATLAS_TEST_PG_URL names a server (see .ci/postgres.sh)."""
from __future__ import annotations

import json
import sqlite3
from pathlib import Path

import pytest
from click.testing import CliRunner
from sqlalchemy import inspect, text

from atlas.cli import cli
from atlas.store import atlas as A
from atlas.store.db import open_store
from atlas_helpers import needs_postgres, pg_database

REPO = Path(__file__).resolve().parent.parent


def _records(db):
    store = open_store(db)
    try:
        return [A.row_to_record(r) for r in A.query(store, A.Filters())]
    finally:
        store.close()


@pytest.fixture(scope="module")
def atlas9(tmp_path_factory):
    db = str(tmp_path_factory.mktemp("views") / "a.sqlite")
    r = CliRunner().invoke(cli, ["enumerate", "--dof", "3", "--max-links", "9", "--db", db, "--quiet"])
    assert r.exit_code == 0, r.output
    return db


def check_views(conn, recs):
    """The views agree with the records read through the ORM, GRM by GRM."""
    by_key = {r.key: r for r in recs}
    rows = conn.execute(text("SELECT key, dof, links, gear_pairs, jointed, jump_over_capable, pattern, matrix_json, units_json,"
                             " decompositions, jump_over_conditions, inputs_json, graph_json FROM atlas_grms")).all()
    assert sorted(r[0] for r in rows) == sorted(by_key)
    for key, dof, links, gears, jointed, jump, pattern, mat, units, ndec, njo, inputs, graph in rows:
        rec = by_key[key]
        assert (dof, links, gears, bool(jointed), bool(jump), pattern) == \
            (rec.dof, rec.links, rec.gear_pairs, rec.jointed, rec.jump_over_capable, rec.pattern)
        assert json.loads(mat) == rec.structure_matrix
        assert json.loads(units) == sorted(rec.unit_names)
        assert (ndec, njo) == (len(rec.decompositions), len(rec.jump_over))
        assert json.loads(inputs) == rec.graph["inputs"] and json.loads(graph) == rec.graph
    jo = conn.execute(text("SELECT key, ordinal, joint, input, input_column, ratio, condition, side_conditions_json,"
                           " later_joints_json FROM atlas_jump_overs")).all()
    want = [(r.key, i, j) for r in recs for i, j in enumerate(r.jump_over)]
    assert len(jo) == len(want) > 0
    got = {(k, o): rest for k, o, *rest in jo}
    for key, i, j in want:
        joint, inp, col, ratio, cond, side, later = got[(key, i)]
        assert (joint, inp, ratio, cond) == (j["joint"], j["input"], j["ratio"], j["condition"])
        assert col == by_key[key].graph["inputs"].index(inp)
        assert json.loads(side) == j.get("side_conditions", []) and json.loads(later) == j["later_joints"]


def test_views_on_a_new_atlas(atlas9):
    recs = _records(atlas9)
    store = open_store(atlas9)
    with store.engine.connect() as conn:
        assert set(inspect(conn).get_view_names()) == {"atlas_grms", "atlas_jump_overs"}
        check_views(conn, recs)
        # the views answer the common questions in plain SQL
        n = conn.execute(text("SELECT count(*) FROM atlas_grms WHERE jump_over_capable AND links = 9")).scalar()
        assert n == 4
        n = conn.execute(text("SELECT count(*) FROM atlas_grms g, json_each(g.units_json) u WHERE u.value = 'JU-3'")).scalar()
        assert n == sum("JU-3" in r.unit_names for r in recs) > 0


def _as_version_1(src: str, dst: Path) -> Path:
    """A copy of an atlas as version 1 wrote it: the same tables, no views, stamped 1."""
    con = sqlite3.connect(src)
    out = sqlite3.connect(dst)
    con.backup(out)
    con.close()
    out.executescript("DROP VIEW atlas_grms; DROP VIEW atlas_jump_overs;"
                      "ALTER TABLE grms RENAME COLUMN jump_over_capable TO jump_over;"
                      "UPDATE meta SET value = '1' WHERE name = 'schema_version'; VACUUM;")
    ref = sqlite3.connect(":memory:")
    ref.executescript((REPO / "db" / "schema-v1.sql").read_text())
    schema = lambda c: sorted(r for r in c.execute("SELECT type, name, tbl_name FROM sqlite_master"))  # noqa: E731
    assert schema(out) == schema(ref)  # exactly the version-1 schema
    out.close()
    return dst


def test_migration_from_version_1(atlas9, tmp_path):
    recs = _records(atlas9)
    v1 = _as_version_1(atlas9, tmp_path / "v1.sqlite")
    before = v1.read_bytes()
    # version 3 rewrites entry texts, which every command reads: a read-only open cannot migrate
    # and says so in one line, the file untouched
    ro = f"sqlite:///file:{v1}?mode=ro&uri=true"
    r = CliRunner().invoke(cli, ["export", "--db", ro, "--format", "jsonl"])
    assert r.exit_code == 2 and "read-only" in r.stderr and len(r.stderr.splitlines()) == 1
    assert v1.read_bytes() == before
    # a read command migrates: views created, version 3, the rows untouched
    r = CliRunner().invoke(cli, ["counts", "--db", str(v1), "--format", "json"])
    assert r.exit_code == 0 and sum(x["total"] for x in json.loads(r.stdout)) == 49
    store = open_store(str(v1))
    with store.engine.connect() as conn:
        assert conn.execute(text("SELECT value FROM meta WHERE name = 'schema_version'")).scalar() == "3"
        check_views(conn, recs)
    store.close()
    assert [r.to_json() for r in _records(str(v1))] == [r.to_json() for r in recs]


@needs_postgres
def test_views_on_postgresql(atlas9):
    with pg_database("atlas_views") as url:
        recs = _records(atlas9)
        store = open_store(url, create=True)
        A.add_records(store, recs)
        with store.engine.connect() as conn:
            check_views(conn, recs)
        store.close()


def test_example_sql_of_browse_md_runs(atlas9):
    """Every ```sql block of docs/BROWSE.md runs on an atlas and returns rows."""
    import re

    from atlas.serve.plugin import prepare_connection

    blocks = re.findall(r"```sql\n(.*?)```", (REPO / "docs" / "BROWSE.md").read_text(), re.S)
    assert len(blocks) >= 6
    store = open_store(atlas9)
    store.close()
    con = sqlite3.connect(f"file:{atlas9}?mode=ro", uri=True)
    prepare_connection(con)
    from atlas.canonical import analyse, canonicalize
    from atlas.model import load_example

    assert canonicalize(analyse(load_example("fig3"))).key == "e94d14ddb22100e3da463e03"  # the key the page names
    for sql in blocks:
        assert con.execute(sql).fetchall(), sql
    con.close()
