"""The atlas on PostgreSQL: the same commands, the same export as SQLite, and several
`enumerate` processes writing to one database at once.

Needs a server: skipped unless ATLAS_TEST_PG_URL is set (`. .ci/postgres.sh` starts a throwaway
one and sets it). Each test works in a database of its own, created and dropped here."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from atlas_helpers import needs_postgres, pg_database

pytestmark = needs_postgres

TABLES = ["grms", "matrix_entries", "decompositions", "grm_units", "jump_overs", "units"]


def _cli(*args, check=True):
    p = subprocess.run([sys.executable, "-m", "atlas.cli", *map(str, args)], capture_output=True, text=True, timeout=900)
    if check:
        assert p.returncode == 0, (args, p.returncode, p.stdout, p.stderr)
    return p


@pytest.fixture
def pg_db():
    """A fresh, empty database on the server of ATLAS_TEST_PG_URL; dropped afterwards."""
    with pg_database() as url:
        yield url


@pytest.fixture(scope="module")
def sqlite_reference(tmp_path_factory):
    """One run of 3 DOF up to 11 links into SQLite: the file, its export and table sizes."""
    db = tmp_path_factory.mktemp("pg_ref") / "one.sqlite"
    _cli("enumerate", "--dof", 3, "--max-links", 11, "--db", db, "-q")
    return db, _cli("export", "--db", db).stdout, _table_sizes(f"sqlite:///{db}")


def _table_sizes(url) -> dict:
    import sqlalchemy

    eng = sqlalchemy.create_engine(url)
    try:
        with eng.connect() as c:
            sizes = {t: c.exec_driver_sql(f"SELECT count(*) FROM {t}").scalar() for t in TABLES}
            sizes["distinct_keys"] = c.exec_driver_sql("SELECT count(DISTINCT key) FROM grms").scalar()
            sizes["runs_not_done"] = c.exec_driver_sql("SELECT count(*) FROM runs WHERE status <> 'done'").scalar()
        return sizes
    finally:
        eng.dispose()


def test_same_commands_and_export_as_sqlite(pg_db, sqlite_reference):
    ref, export, sizes = sqlite_reference
    s = json.loads(_cli("enumerate", "--dof", 3, "--max-links", 11, "--db", pg_db, "-q", "--format", "json").stdout)
    assert s["new"] == s["distinct"] == sizes["grms"]
    assert s["database"].startswith("postgresql+psycopg://")
    assert _cli("export", "--db", pg_db).stdout == export
    assert _table_sizes(pg_db) == sizes
    # again: nothing new, nothing changed
    s2 = json.loads(_cli("enumerate", "--dof", 3, "--max-links", 11, "--db", pg_db, "-q", "--format", "json").stdout)
    assert s2["new"] == 0 and s2["already_present"] == s["distinct"]
    assert _cli("export", "--db", pg_db).stdout == export
    # the read commands over the same filters give what they give on SQLite
    for args in (["counts", "--format", "json"], ["list", "--format", "json", "--jump-over"],
                 ["list", "--format", "csv", "--pattern", "x x x / 0 x x / 0 0 x"], ["list", "--format", "json", "--unit", "JU-3"],
                 ["export", "--format", "jsonl", "--jointed", "--links", 10], ["list", "--format", "json", "--limit", 5]):
        assert _cli(*args, "--db", pg_db).stdout == _cli(*args, "--db", ref).stdout, args
    key = json.loads(_cli("list", "--format", "json", "--limit", 1, "--db", pg_db).stdout)[0]["key"]
    assert _cli("show", key[:10], "--db", pg_db).stdout == _cli("show", key[:10], "--db", ref).stdout
    v = json.loads(_cli("verify", "--links", 9, "--format", "json", "--db", pg_db).stdout)
    assert v["ok"] and v["checked"] > 0


def test_concurrent_writers_end_like_one_run(pg_db, sqlite_reference):
    """Three `enumerate` processes with overlapping parameters, started at once on an empty
    database (they also race to create the schema): no error, no duplicate, the rows of one run."""
    _, export, sizes = sqlite_reference
    runs = [
        ["--dof", 3, "--max-links", 11],
        ["--dof", 3, "--max-links", 11, "--shards", 5],
        ["--dof", 3, "--max-links", 10, "--jobs", 2],
    ]
    procs = [
        subprocess.Popen([sys.executable, "-m", "atlas.cli", "enumerate", *map(str, r), "--db", pg_db, "-q", "--format", "json"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for r in runs
    ]
    outs = [p.communicate(timeout=900) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err
        assert not err.strip(), err
    summaries = [json.loads(out) for out, _ in outs]
    assert sum(s["new"] for s in summaries) == sizes["grms"]  # every GRM inserted exactly once
    assert _table_sizes(pg_db) == sizes
    assert _cli("export", "--db", pg_db).stdout == export


def test_add_records_from_threads(pg_db):
    """The library path: several threads of one process write overlapping batches."""
    from concurrent.futures import ThreadPoolExecutor

    from atlas.enumerate import enumerate_grms
    from atlas.store import atlas as A
    from atlas.store.db import open_store

    recs = enumerate_grms(3, 10)
    store = open_store(pg_db, create=True)
    try:
        def write(i):
            part = recs[i::2] + recs[: len(recs) // 2]  # overlapping halves
            return A.add_records(store, part).new

        with ThreadPoolExecutor(4) as ex:
            news = list(ex.map(write, range(4)))
        assert sum(news) == len(recs)
        got = [A.row_to_record(r) for r in A.query(store, A.Filters())]
        dump = lambda rs: json.dumps([r.to_json() for r in rs], sort_keys=True)
        assert dump(got) == dump(recs)
    finally:
        store.close()
