"""The atlas store (atlas/store): records round-trip, expression texts round-trip, re-adding and
overlapping runs add nothing twice, entry classes, schema version and migrations, and the one-line
errors for a newer schema, a read-only database and an unreachable one (nothing written)."""
from __future__ import annotations

import itertools
import json
import os
import sqlite3
import sys
from pathlib import Path

import pytest
import sympy
from sqlalchemy import func, inspect, select, text

from atlas.enumerate import GRMRecord, enumerate_grms
from atlas.exprs import canonical, parse
from atlas.model import GRMError
from atlas.store import atlas as A
from atlas.store import migrations, models
from atlas.store.db import open_store, resolve_url
from atlas.store.models import DecompositionRow, EntryRow, GRMRow, GRMUnitRow, JumpOverRow, Meta, Run

from atlas_helpers import (_isolated, assert_one_line_error, built_db, copy_db, example_key, invoke, needs_postgres, ok,
                           pg_database, sql)

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def recs_3_10():
    return enumerate_grms(3, 10)


@pytest.fixture(scope="module")
def recs_2_7():
    return enumerate_grms(2, 7)


def new_store(tmp_path, name="a.sqlite"):
    return open_store(str(tmp_path / name), create=True)


def table_sizes(store) -> dict:
    with store.session() as s:
        return {m.__tablename__: s.scalar(select(func.count()).select_from(m))
                for m in (GRMRow, EntryRow, DecompositionRow, JumpOverRow, GRMUnitRow)}


def all_records(store) -> dict[str, GRMRecord]:
    return {r.key: A.row_to_record(r) for r in A.query(store, A.Filters())}


# ------------------------------------------------------------------ round trips


def test_records_round_trip(tmp_path, recs_3_10, recs_2_7):
    store = new_store(tmp_path)
    rep = A.add_records(store, recs_2_7 + recs_3_10)
    assert rep.new == len(recs_2_7) + len(recs_3_10) and rep.present == 0
    back = all_records(store)
    assert set(back) == {r.key for r in recs_2_7 + recs_3_10}
    for r in recs_2_7 + recs_3_10:
        assert back[r.key].to_json() == r.to_json(), r.key
        assert A.find_key(store, r.key).to_json() == r.to_json()
    # query order: dof, links, key
    order = [(r.dof, r.links, r.key) for r in back.values()]
    assert order == sorted(order)
    # the scalar columns agree with the record
    with store.session() as s:
        for row in s.scalars(select(GRMRow)):
            rec = back[row.key]
            assert (row.dof, row.links, row.gear_pairs, row.jointed, row.jump_over_capable, row.pattern) == (
                rec.dof, rec.links, rec.gear_pairs, rec.jointed, rec.jump_over_capable, rec.pattern)
            assert json.loads(row.graph) == rec.graph
            assert {u.unit for u in row.units} == set(rec.unit_names)


def _normal_forms():
    """The project's printed normal forms of an expression (text -> parse -> text)."""
    forms = {"sympy": lambda t: str(canonical(parse(t)))}
    try:
        from atlas.ratfun import FR
    except ImportError:  # pragma: no cover
        pass
    else:
        forms["factored"] = lambda t: FR.from_sympy(parse(t)).text()
    return forms


def test_expression_texts_round_trip_exactly(tmp_path, recs_3_10):
    store = new_store(tmp_path)
    A.add_records(store, recs_3_10)
    by_key = {r.key: r for r in recs_3_10}
    texts = []
    with store.session() as s:
        for row in s.scalars(select(GRMRow)):
            rec = by_key[row.key]
            assert len(row.entries) == row.dof ** 2
            for e in row.entries:
                assert e.expr == rec.structure_matrix[e.row - 1][e.col]  # byte for byte
                texts.append(e.expr)
    assert len(texts) == sum(r.dof ** 2 for r in recs_3_10)
    # every stored text is a fixed point of one and the same normal form: parsing it and printing
    # it again gives the very same text
    distinct = sorted(set(texts))
    fixed = [name for name, f in _normal_forms().items() if all(f(t) == t for t in distinct)]
    assert fixed, "stored expression texts do not round-trip through atlas.exprs.parse"


def _independent_class(t: str) -> str:
    e = sympy.together(parse(t))
    if e == 0:
        return "zero"
    num = sympy.numer(e)
    _, factors = sympy.factor_list(num)
    # a product of ratio symbols (times a constant) never vanishes; any other factor can
    return "monomial" if all(f.is_Symbol for f, _ in factors) else "can_vanish"


def test_entry_classes(tmp_path, recs_3_10):
    store = new_store(tmp_path)
    A.add_records(store, recs_3_10)
    seen = set()
    with store.session() as s:
        for e in s.scalars(select(EntryRow)):
            assert e.cls == _independent_class(e.expr), e.expr
            seen.add(e.cls)
    assert seen == {"zero", "monomial", "can_vanish"}
    # the paper's Fig. 1a: row 1 all 1; row 2 zero, a multi-term entry, a product; row 3 zero twice
    key = example_key("fig1")
    with store.session() as s:
        row = s.scalars(select(GRMRow).where(GRMRow.key == key)).one()
        rows = [sorted(e.cls for e in row.entries if e.row == r) for r in (1, 2, 3)]
    assert rows == [["monomial"] * 3, ["can_vanish", "monomial", "zero"], ["monomial", "zero", "zero"]]
    # a jump-over entry can vanish, and a later row of its column is not zero
    n = 0
    with store.session() as s:
        for row in s.scalars(select(GRMRow).where(GRMRow.jump_over_capable.is_(True))):
            cls = {(e.row, e.col): e.cls for e in row.entries}
            inputs = json.loads(row.graph)["inputs"]
            for jo in row.jump_overs:
                c = inputs.index(jo.input)
                assert cls[(jo.joint, c)] == "can_vanish", (row.key, jo.joint)
                assert any(cls[(r, c)] != "zero" for r in range(jo.joint + 1, row.dof + 1))
                n += 1
    assert n > 0


def test_readding_adds_nothing(tmp_path, recs_3_10):
    store = new_store(tmp_path)
    A.add_records(store, recs_3_10)
    before = table_sizes(store)
    rep = A.add_records(store, recs_3_10)
    assert (rep.new, rep.present, rep.decompositions_added) == (0, len(recs_3_10), 0)
    assert table_sizes(store) == before
    assert before["grms"] == len(recs_3_10)
    assert before["decompositions"] == sum(len(r.decompositions) for r in recs_3_10)


def test_overlapping_runs(tmp_path, recs_2_7):
    small = enumerate_grms(2, 6)
    assert 0 < len(small) < len(recs_2_7)
    s1 = new_store(tmp_path, "overlap.sqlite")
    r1 = A.add_records(s1, small)
    r2 = A.add_records(s1, recs_2_7)
    assert r1.new == len(small)
    assert (r2.new, r2.present) == (len(recs_2_7) - len(small), len(small))
    s2 = new_store(tmp_path, "fresh.sqlite")
    A.add_records(s2, recs_2_7)
    assert table_sizes(s1) == table_sizes(s2)
    a, b = all_records(s1), all_records(s2)
    assert {k: v.to_json() for k, v in a.items()} == {k: v.to_json() for k, v in b.items()}


def test_decompositions_from_several_batches_merge(tmp_path, recs_3_10):
    """One mechanism found by a jointed and an all-disjointed composition in different shards:
    stored once, both decompositions kept, jointed only while no all-disjointed one is known."""
    mixed = [r for r in recs_3_10 if len({d["all_disjointed"] for d in r.decompositions}) == 2]
    assert mixed
    store = new_store(tmp_path)
    for r in mixed:
        j = [d for d in r.decompositions if not d["all_disjointed"]]
        dj = [d for d in r.decompositions if d["all_disjointed"]]
        A.add_records(store, [GRMRecord(r.key, r.dof, r.links, r.graph, r.structure_matrix, j, r.jump_over)])
        assert A.find_key(store, r.key).jointed is True
        with store.session() as s:
            assert s.scalars(select(GRMRow.jointed).where(GRMRow.key == r.key)).one() is True
        rep = A.add_records(store, [GRMRecord(r.key, r.dof, r.links, r.graph, r.structure_matrix, dj + j, r.jump_over)])
        assert (rep.new, rep.present, rep.decompositions_added) == (0, 1, len(dj))
        got = A.find_key(store, r.key)
        assert got.to_json() == r.to_json() and got.jointed is False
        with store.session() as s:
            assert s.scalars(select(GRMRow.jointed).where(GRMRow.key == r.key)).one() is False
    assert table_sizes(store)["decompositions"] == sum(len(r.decompositions) for r in mixed)


def test_a_failed_batch_leaves_earlier_batches_whole(tmp_path, recs_2_7, monkeypatch):
    """Writes are batched transactions: an error inside a batch rolls that batch back entirely."""
    monkeypatch.setattr(A, "BATCH", 5)
    real = A._new_row
    calls = {"n": 0}

    def failing(rec, run_id):
        calls["n"] += 1
        if calls["n"] == 8:  # the third record of the second batch
            raise RuntimeError("boom")
        return real(rec, run_id)

    monkeypatch.setattr(A, "_new_row", failing)
    store = new_store(tmp_path)
    with pytest.raises(RuntimeError):
        A.add_records(store, recs_2_7)
    sizes = table_sizes(store)
    assert sizes["grms"] == 5 and sizes["matrix_entries"] == 20
    monkeypatch.setattr(A, "_new_row", real)
    rep = A.add_records(store, recs_2_7)
    assert (rep.new, rep.present) == (len(recs_2_7) - 5, 5)
    assert {k: v.to_json() for k, v in all_records(store).items()} == {r.key: r.to_json() for r in recs_2_7}


def test_by_prefix(tmp_path, recs_2_7):
    store = new_store(tmp_path)
    A.add_records(store, recs_2_7)
    r = recs_2_7[0]
    assert A.by_prefix(store, r.key).key == r.key
    assert A.by_prefix(store, r.key[:10].upper()).key == r.key
    firsts = sorted(x.key[0] for x in recs_2_7)
    amb = next(c for c, n in itertools.groupby(firsts) if len(list(n)) > 1)
    with pytest.raises(GRMError, match="ambiguous"):
        A.by_prefix(store, amb)
    missing = next(p for p in (f"{i:x}" * 3 for i in range(16)) if not any(x.key.startswith(p) for x in recs_2_7))
    with pytest.raises(GRMError, match="no GRM"):
        A.by_prefix(store, missing)
    for bad in ("", "xyz", "12-3"):
        with pytest.raises(GRMError, match="not a key prefix"):
            A.by_prefix(store, bad)


# ------------------------------------------------------------------ schema, versions, migrations


def test_schema_version_recorded_and_tables(tmp_path):
    store = new_store(tmp_path)
    with store.session() as s:
        assert s.get(Meta, "schema_version").value == str(models.SCHEMA_VERSION) == "3"
    insp = inspect(store.engine)
    assert set(insp.get_table_names()) == {"meta", "runs", "units", "grms", "matrix_entries", "decompositions",
                                           "grm_units", "jump_overs"}
    idx = {i["name"] for i in insp.get_indexes("grms")}
    assert {"ix_grms_size", "ix_grms_jointed", "ix_grms_jump", "ix_grms_pattern"} <= idx
    assert "ix_grm_units_unit" in {i["name"] for i in insp.get_indexes("grm_units")}
    assert any(u["column_names"] == ["key"] for u in insp.get_unique_constraints("grms"))
    assert set(insp.get_view_names()) == {"atlas_grms", "atlas_jump_overs"}
    # opening again neither re-creates nor re-stamps
    store.close()
    store = open_store(str(tmp_path / "a.sqlite"), create=True)
    with store.session() as s:
        assert s.scalar(select(func.count()).select_from(Meta)) == 1


def test_key_is_unique_in_the_database(tmp_path, recs_2_7):
    store = new_store(tmp_path)
    A.add_records(store, recs_2_7[:1])
    r = recs_2_7[0]
    with pytest.raises(GRMError):
        with store.session() as s:
            s.add(GRMRow(key=r.key, dof=r.dof, links=r.links, gear_pairs=r.gear_pairs, jointed=False,
                         jump_over_capable=False, pattern=r.pattern, graph="{}"))
    assert table_sizes(store)["grms"] == 1


def test_committed_schema_files_equal_ddl():
    assert (REPO / "db" / "schema.sql").read_text() == migrations.ddl("sqlite")
    assert (REPO / "db" / "schema.postgresql.sql").read_text() == migrations.ddl("postgresql")
    assert f"version {models.SCHEMA_VERSION}" in (REPO / "db" / "README.md").read_text()


def test_schema_sql_creates_a_usable_atlas(tmp_path, recs_2_7):
    p = tmp_path / "by_hand.sqlite"
    con = sqlite3.connect(p)
    con.executescript((REPO / "db" / "schema.sql").read_text())
    con.close()
    store = open_store(str(p))  # a read open: accepted at the current version, nothing to migrate
    store.close()
    store = open_store(str(p), create=True)
    A.add_records(store, recs_2_7)
    assert {k: v.to_json() for k, v in all_records(store).items()} == {r.key: r.to_json() for r in recs_2_7}


def test_migration_path_to_a_next_version(tmp_path, monkeypatch, recs_2_7):
    p = tmp_path / "v3.sqlite"
    store = open_store(str(p), create=True)
    A.add_records(store, recs_2_7)
    store.close()
    ran = []

    def _to_4(conn):
        ran.append(True)
        conn.execute(text("ALTER TABLE grms ADD COLUMN note TEXT"))

    monkeypatch.setattr(models, "SCHEMA_VERSION", 4)
    monkeypatch.setitem(migrations.STEPS, 4, _to_4)
    store = open_store(str(p), create=True)
    assert ran == [True]
    with store.session() as s:
        assert s.get(Meta, "schema_version").value == "4"
    assert "note" in {c["name"] for c in inspect(store.engine).get_columns("grms")}
    assert len(all_records(store)) == len(recs_2_7)
    store.close()
    open_store(str(p), create=True).close()
    assert ran == [True]  # once only
    # a fresh database is created at the current version directly, without running the steps
    fresh = open_store(str(tmp_path / "fresh.sqlite"), create=True)
    with fresh.session() as s:
        assert s.get(Meta, "schema_version").value == "4"
    assert ran == [True]


def test_missing_migration_step_is_an_error(tmp_path, monkeypatch):
    p = tmp_path / "v3.sqlite"
    open_store(str(p), create=True).close()
    monkeypatch.setattr(models, "SCHEMA_VERSION", 4)
    with pytest.raises(RuntimeError, match="no migration to schema version 4"):
        open_store(str(p), create=True)


# ------------------------------------------------------------------ URL resolution


def test_resolve_url(monkeypatch):
    monkeypatch.delenv("ATLAS_DB", raising=False)
    assert resolve_url(None) == "sqlite:///" + str(Path("db") / "atlas.sqlite")
    assert resolve_url("x/y.sqlite") == "sqlite:///x/y.sqlite"
    monkeypatch.setenv("ATLAS_DB", "postgresql+psycopg://u@h/db")
    assert resolve_url(None) == "postgresql+psycopg://u@h/db"
    assert resolve_url("sqlite:////abs/a.sqlite") == "sqlite:////abs/a.sqlite"  # --db wins


# ------------------------------------------------------------------ refused databases: nothing written

COMMANDS = [
    ["enumerate", "--dof", "2", "--max-links", "5", "--quiet"],
    ["counts"],
    ["list"],
    ["show", "ab"],
    ["export"],
    ["verify"],
]


def _snapshot(p: Path):
    st = p.stat()
    return p.read_bytes(), st.st_mtime_ns, sorted(x.name for x in p.parent.iterdir())


@pytest.mark.parametrize("cmd", COMMANDS, ids=lambda c: c[0])
def test_newer_schema_is_refused_and_untouched(tmp_path_factory, tmp_path, cmd):
    db = copy_db(built_db(tmp_path_factory, 2, 6), tmp_path, "newer.sqlite")
    sql(db, "UPDATE meta SET value = '99' WHERE name = 'schema_version'")
    before = _snapshot(db)
    r = invoke(*cmd, "--db", db)
    assert_one_line_error(r, "schema version 99", "newer", "upgrade grm-atlas")
    assert _snapshot(db) == before


def test_newer_schema_refused_by_open_store(tmp_path_factory, tmp_path):
    db = copy_db(built_db(tmp_path_factory, 2, 6), tmp_path, "newer.sqlite")
    sql(db, "UPDATE meta SET value = '4' WHERE name = 'schema_version'")
    with pytest.raises(GRMError, match="schema version 4, newer than this grm-atlas understands \\(3\\)"):
        open_store(str(db), create=True)


def _ro_url(p: Path) -> str:
    return f"sqlite:///file:{p}?mode=ro&uri=true"


def test_read_only_database_refuses_enumerate(tmp_path_factory, tmp_path):
    db = copy_db(built_db(tmp_path_factory, 2, 6), tmp_path, "ro.sqlite")
    before = _snapshot(db)
    r = invoke("enumerate", "--dof", "2", "--max-links", "7", "--quiet", "--db", _ro_url(db))
    assert_one_line_error(r, "read-only", "ro.sqlite")
    assert _snapshot(db) == before
    # reading through the same read-only URL works
    ro = _ro_url(db)
    assert "all" in ok("counts", "--db", ro).stdout
    assert len(json.loads(ok("export", "--db", ro).stdout)) == 15
    assert ok("verify", "--db", ro, "--quiet").exit_code == 0
    key = json.loads(ok("list", "--db", ro, "--format", "json", "--limit", "1").stdout)[0]["key"]
    assert key in ok("show", key, "--db", ro).stdout
    assert _snapshot(db) == before


def test_read_only_uri_of_a_missing_file(tmp_path):
    r = invoke("enumerate", "--dof", "2", "--max-links", "5", "--quiet", "--db", _ro_url(tmp_path / "none.sqlite"))
    assert_one_line_error(r, "no atlas database", "none.sqlite")
    assert not (tmp_path / "none.sqlite").exists() and not any(tmp_path.iterdir())


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes to a chmod 444 file anyway (covered by the mode=ro URL test)")
def test_read_only_file_permissions(tmp_path_factory, tmp_path):
    db = copy_db(built_db(tmp_path_factory, 2, 6), tmp_path, "ro.sqlite")
    db.chmod(0o444)
    before = _snapshot(db)
    r = invoke("enumerate", "--dof", "2", "--max-links", "7", "--quiet", "--db", db)
    assert_one_line_error(r, "read-only")
    assert _snapshot(db) == before
    ok("counts", "--db", db)


def test_read_only_error_path_when_the_write_fails(tmp_path_factory, tmp_path, monkeypatch):
    """The message for a database that refuses writes, whatever the cause (permissions a root
    process ignores, a read-only mount, ...): here SQLite's query_only switch on every connection."""
    from sqlalchemy import event

    from atlas.store import db as dbmod

    db = copy_db(built_db(tmp_path_factory, 2, 6), tmp_path, "ro.sqlite")
    before = _snapshot(db)
    real = dbmod._engine

    def read_only_engine(url):
        eng = real(url)

        @event.listens_for(eng, "connect")
        def _ro(dbapi_conn, _):
            dbapi_conn.execute("PRAGMA query_only = ON")

        return eng

    monkeypatch.setattr(dbmod, "_engine", read_only_engine)
    r = invoke("enumerate", "--dof", "2", "--max-links", "7", "--quiet", "--db", db)
    assert_one_line_error(r, "read-only", "ro.sqlite")
    assert _snapshot(db) == before
    assert "all" in ok("counts", "--db", db).stdout


def _block(monkeypatch, *modules):
    for m in modules:
        monkeypatch.setitem(sys.modules, m, None)  # import m -> ModuleNotFoundError


@pytest.mark.parametrize("cmd", COMMANDS, ids=lambda c: c[0])
def test_postgresql_driver_missing(monkeypatch, cmd):
    _block(monkeypatch, "psycopg", "psycopg2")
    r = invoke(*cmd, "--db", "postgresql+psycopg://nobody@127.0.0.1:1/x")
    assert_one_line_error(r, "needs the Python driver 'psycopg'", "not installed", "pip install 'psycopg[binary]'")
    r = invoke(*cmd, "--db", "postgresql+psycopg2://nobody@127.0.0.1:1/x")
    assert_one_line_error(r, "needs the Python driver 'psycopg2'", "psycopg2-binary")


def test_unreachable_postgresql():
    """With the driver installed: the connection is refused; without it: the driver is missing."""
    r = invoke("counts", "--db", "postgresql+psycopg://nobody:secret@127.0.0.1:1/x")
    try:
        import psycopg  # noqa: F401
    except ImportError:
        err = assert_one_line_error(r, "driver 'psycopg'", "not installed")
    else:
        err = assert_one_line_error(r, "cannot reach database", "127.0.0.1")
    assert "secret" not in err  # the password is never printed
    r = invoke("enumerate", "--dof", "2", "--max-links", "5", "--quiet", "--db", "postgresql://nobody@127.0.0.1:1/x")
    assert r.exit_code == 2 and r.stderr.count("\n") == 1


def test_bad_urls(tmp_path):
    assert_one_line_error(invoke("counts", "--db", "nosuchdialect://x"), "cannot use database URL")
    # an SQLite path that cannot be created (its folder would be inside a regular file)
    f = tmp_path / "afile"
    f.write_text("this is not an SQLite database\n" * 100)
    r = invoke("enumerate", "--dof", "2", "--max-links", "5", "--quiet", "--db", f / "sub" / "a.sqlite")
    assert_one_line_error(r, "cannot create the database", f"the folder {f / 'sub'} does not exist")
    r = invoke("enumerate", "--dof", "2", "--max-links", "5", "--quiet", "--db", f / "a.sqlite")
    assert_one_line_error(r, f"the folder {f} is not a folder")
    # a missing folder is refused, not made: nothing is created
    missing = tmp_path / "nonexistent" / "dir" / "atlas.sqlite"
    for cmd in (["enumerate", "--dof", "2", "--max-links", "5", "-q"], ["counts"]):
        assert_one_line_error(invoke(*cmd, "--db", missing), str(missing))
    assert not (tmp_path / "nonexistent").exists()
    # a file that is not a database, a directory, an SQLite database that is not an atlas
    for cmd in (["counts"], ["enumerate", "--dof", "2", "--max-links", "5", "-q"]):
        assert_one_line_error(invoke(*cmd, "--db", f), "not an SQLite database")
    assert f.read_text() == "this is not an SQLite database\n" * 100
    assert_one_line_error(invoke("counts", "--db", tmp_path), "is a directory")
    other = tmp_path / "other.sqlite"
    con = sqlite3.connect(other)
    con.execute("CREATE TABLE t (x)")
    con.close()
    before = other.read_bytes()
    assert_one_line_error(invoke("enumerate", "--dof", "2", "--max-links", "5", "-q", "--db", other), "not a grm-atlas atlas")
    assert other.read_bytes() == before
    # an empty SQLite database: read commands refuse, enumerate creates the schema in it
    empty = tmp_path / "empty.sqlite"
    sqlite3.connect(empty).close()
    assert_one_line_error(invoke("counts", "--db", empty), "holds no atlas yet")


@pytest.mark.parametrize("cmd", COMMANDS[1:], ids=lambda c: c[0])
def test_read_commands_never_create_a_database(tmp_path, cmd):
    r = invoke(*cmd, "--db", tmp_path / "missing.sqlite")
    assert_one_line_error(r, "no atlas database at", "missing.sqlite", "grm-atlas enumerate")
    assert not any(tmp_path.iterdir())
    # the default location, db/atlas.sqlite under the cwd (= tmp_path here)
    r = invoke(*cmd)
    assert_one_line_error(r, "no atlas database at", str(Path("db") / "atlas.sqlite"))
    assert not any(tmp_path.iterdir())


# ------------------------------------------------------------------ PostgreSQL through the same code

@needs_postgres
def test_postgresql_same_code(tmp_path_factory):
    with pg_database("atlas_store") as url:
        ok("enumerate", "--dof", "2", "--max-links", "7", "--quiet", "--db", url)
        r = ok("enumerate", "--dof", "2", "--max-links", "7", "--db", url, "--format", "json")
        assert json.loads(r.stdout)["new"] == 0
        sl = built_db(tmp_path_factory, 2, 7)
        assert ok("export", "--db", url).stdout == ok("export", "--db", sl).stdout
        assert ok("counts", "--db", url).stdout == ok("counts", "--db", sl).stdout
        for args in (["--unit", "TU-2"], ["--pattern", "x x / 0 x"], ["--links", "6", "--limit", "3"]):
            assert ok("list", "--db", url, *args).stdout == ok("list", "--db", sl, *args).stdout
        ok("verify", "--db", url, "--quiet")
        store = open_store(url)
        with store.session() as s:
            assert s.get(Meta, "schema_version").value == str(models.SCHEMA_VERSION)
            assert [r.status for r in s.scalars(select(Run))] == ["done", "done"]
        store.close()


# ------------------------------------------------------------------ bulk writes, signals, lock waits


def test_ids_follow_the_records_order(tmp_path, recs_2_7):
    """Core executemany writes keep the ORM's order: grms ids in the order of the records,
    decompositions in the order of the records and of each record's list."""
    store = new_store(tmp_path)
    shuffled = recs_2_7[1::2] + recs_2_7[::2]
    A.add_records(store, shuffled)
    db = tmp_path / "a.sqlite"
    assert [k for (k,) in sql(db, "SELECT key FROM grms ORDER BY id")] == [r.key for r in shuffled]
    got = [(k, t) for k, t in sql(db, "SELECT g.key, d.text FROM decompositions d JOIN grms g ON g.id = d.grm_id ORDER BY d.id")]
    assert got == [(r.key, d["text"]) for r in shuffled for d in r.decompositions]
    entries = sql(db, "SELECT g.key, e.row, e.col, e.expr FROM matrix_entries e JOIN grms g ON g.id = e.grm_id ORDER BY e.rowid")
    assert entries == [(r.key, i + 1, j, t) for r in shuffled for i, row in enumerate(r.structure_matrix) for j, t in enumerate(row)]


def test_one_key_twice_in_one_batch(tmp_path, recs_3_10):
    """A key met twice in one batch: one row, both decompositions, jointed from all of them."""
    mixed = [r for r in recs_3_10 if len({d["all_disjointed"] for d in r.decompositions}) == 2]
    parts = []
    for r in mixed:
        j = [d for d in r.decompositions if not d["all_disjointed"]]
        parts.append(GRMRecord(r.key, r.dof, r.links, r.graph, r.structure_matrix, j, r.jump_over, r.entry_classes))
    for r in mixed:
        parts.append(GRMRecord(r.key, r.dof, r.links, r.graph, r.structure_matrix, r.decompositions, r.jump_over, r.entry_classes))
    store = new_store(tmp_path)
    rep = A.add_records(store, parts)
    assert (rep.new, rep.present) == (len(mixed), len(mixed))
    assert rep.decompositions_added == sum(len(r.decompositions) for r in mixed)
    assert {k: v.to_json() for k, v in all_records(store).items()} == {r.key: r.to_json() for r in mixed}
    with store.session() as s:
        assert set(s.scalars(select(GRMRow.jointed))) == {False}


def test_a_signal_inside_a_write_transaction_waits_for_its_end(tmp_path, recs_2_7, monkeypatch):
    """SIGINT arriving inside add_records' transaction: the batch commits whole, the
    KeyboardInterrupt comes after it, and the next write of the process does not wait for a lock."""
    import signal as sig
    import time

    store = new_store(tmp_path)
    real = A._write_batch
    seen = {}

    def write_then_signal(conn, batch, run_id, rep):
        real(conn, batch, run_id, rep)
        os.kill(os.getpid(), sig.SIGINT)  # delivered now, handled ... after the commit
        time.sleep(0.05)
        seen["inside"] = True

    monkeypatch.setattr(A, "_write_batch", write_then_signal)
    old = sig.signal(sig.SIGINT, sig.default_int_handler)  # a background shell may ignore SIGINT
    try:
        with pytest.raises(KeyboardInterrupt):
            A.add_records(store, recs_2_7)
        assert sig.getsignal(sig.SIGINT) is sig.default_int_handler  # put back
    finally:
        sig.signal(sig.SIGINT, old)
    assert seen == {"inside": True}
    assert table_sizes(store)["grms"] == len(recs_2_7)  # one batch (BATCH 500), committed whole
    monkeypatch.setattr(A, "_write_batch", real)
    run = A.start_run(store, "enumerate", {"dofs": [2], "max_links": 7, "units": "published", "jointed": "any"})
    t = time.monotonic()
    A.finish_run(store, run, "interrupted", None, timeout=1.0)
    assert time.monotonic() - t < 1.0


def test_finish_run_waits_only_its_timeout(tmp_path):
    """Another connection holds the write lock: the short final mark gives up after its timeout
    with one clear error, and the next transaction has the long wait again."""
    import time

    store = new_store(tmp_path)
    run = A.start_run(store, "enumerate", {"dofs": [2], "max_links": 7, "units": "published", "jointed": "any"})
    other = sqlite3.connect(tmp_path / "a.sqlite", isolation_level=None)
    other.execute("BEGIN IMMEDIATE")
    try:
        t = time.monotonic()
        with pytest.raises(GRMError, match="database is locked"):
            A.finish_run(store, run, "interrupted", None, timeout=0.3)
        assert 0.25 < time.monotonic() - t < 1.5
    finally:
        other.execute("ROLLBACK")
        other.close()
    with store.session() as s:  # a read transaction sets the default wait back
        assert s.connection().exec_driver_sql("PRAGMA busy_timeout").scalar() == 60000
    A.finish_run(store, run, "interrupted", None)
    assert sql(tmp_path / "a.sqlite", "SELECT status FROM runs") == [("interrupted",)]


# ------------------------------------------------------------------ record JSON (orjson)

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as hst  # noqa: E402

from atlas.jsontext import dumps, record_dumps  # noqa: E402

_json_values = hst.recursive(
    hst.none() | hst.booleans() | hst.integers(min_value=-(2**70), max_value=2**70) | hst.text(),
    lambda inner: hst.lists(inner, max_size=5) | hst.dictionaries(hst.text(), inner, max_size=5),
    max_leaves=30,
)


@settings(max_examples=400, deadline=None)
@given(_json_values)
def test_record_dumps_is_dumps_for_every_float_free_value(value):
    """Any text (control characters, quotes, non-ASCII, surrogates), key order, big integers:
    the same string as json.dumps(sort_keys=True, compact), by orjson or by the fallback."""
    assert record_dumps(value) == dumps(value)


def test_record_dumps_falls_back_where_orjson_differs():
    assert record_dumps({"b": "é", "a": 1}) == '{"a":1,"b":"\\u00e9"}'  # json escapes non-ASCII
    assert record_dumps(["\x7f"]) == '["\\u007f"]'  # and DEL, which is ASCII (hypothesis found it)
    assert record_dumps({"x": 2**64}) == '{"x":18446744073709551616}'  # beyond orjson's integers
    assert record_dumps({2: "a", 10: "b"}) == '{"2":"a","10":"b"}'  # int keys: json sorts them as ints


def test_record_dumps_on_enumerated_records():
    for rec in enumerate_grms(3, 10) + enumerate_grms(2, 8, units="extended"):
        for obj in [rec.graph, *rec.decompositions, *rec.jump_over]:
            assert record_dumps(obj) == dumps(obj)


def test_packed_records_from_workers_store_the_same_rows(tmp_path):
    """The shards' PackedRecords (JSON already as text, as workers send them) write exactly the
    rows that the GRMRecords write, table by table, and a packed record pickles back equal."""
    import pickle

    from atlas.enumerate import Params, PackedRecord, pack_record, run_shard, tasks_for

    params = Params((3,), 11)
    plain, packed = [], []
    for t in tasks_for(params, 1, 4):
        plain += sorted(run_shard(*t[:5], pack=False)[0].values(), key=lambda r: r.key)
        packed += sorted(run_shard(*t[:5], pack=True)[0].values(), key=lambda r: r.key)
    assert packed and all(isinstance(p, PackedRecord) for p in packed)
    assert [pack_record(r) for r in plain] == packed
    assert pickle.loads(pickle.dumps(packed)) == packed
    # a shard's records cross processes as one marshal text: back as equal records, every
    # field of the same type (tuples stay tuples, booleans booleans, None None)
    shard = run_shard(*tasks_for(params, 1, 1)[0][:5], pack=True)[0]
    back = pickle.loads(pickle.dumps(shard))
    assert type(back) is dict and back == dict(shard) and len(back) > 100

    def types(x):
        return (type(x).__name__, [types(y) for y in x]) if isinstance(x, (list, tuple)) else type(x).__name__

    for k, r in shard.items():
        assert all(types(getattr(back[k], f)) == types(getattr(r, f)) for f in vars(r)), k
    dbs = []
    for name, recs in (("plain.sqlite", plain), ("packed.sqlite", packed)):
        store = open_store(str(tmp_path / name), create=True)
        A.add_records(store, recs)
        store.close()
        dbs.append(tmp_path / name)
    for table, cols in (("grms", "key, dof, links, gear_pairs, jointed, jump_over_capable, pattern, graph"),
                        ("matrix_entries", "grm_id, row, col, expr, cls"), ("decompositions", "grm_id, digest, text, all_disjointed, data"),
                        ("grm_units", "grm_id, unit"), ("jump_overs", "grm_id, ordinal, joint, input, data")):
        rows = [sql(db, f"SELECT {cols} FROM {table} ORDER BY rowid") for db in dbs]
        assert rows[0] and rows[0] == rows[1], table
