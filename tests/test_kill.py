"""An enumeration killed midway (SIGKILL, SIGTERM, Ctrl-C) leaves a database that opens, passes
verify, and is completed by the next run of the same command, with the counts (and the export
bytes) of an uninterrupted run. The killed enumeration runs as `python -m atlas.cli ...`."""
from __future__ import annotations

import json
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from atlas.store.db import open_store

from atlas_helpers import built_db, counts_of, ok, sql, _isolated

ARGS = ["enumerate", "--dof", "3", "--max-links", "11"]

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The same enumeration, uninterrupted: its counts and its export."""
    db = built_db(tmp_path_factory, 3, 11)
    return {
        "counts": counts_of(db),
        "total": sum(c["total"] for c in counts_of(db)),
        "export": ok("export", "--db", db, "--format", "json").stdout_bytes,
    }


def _env():
    env = dict(os.environ)
    env.pop("ATLAS_DB", None)
    return env


def start(db, *extra, cwd):
    return subprocess.Popen(
        [sys.executable, "-m", "atlas.cli", *ARGS, "--db", str(db), *extra],
        cwd=cwd, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )


def committed(db) -> int:
    """GRMs committed so far, read without creating or changing the file."""
    if not db.exists():
        return 0
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5)
        try:
            return con.execute("SELECT COUNT(*) FROM grms").fetchone()[0]
        finally:
            con.close()
    except sqlite3.Error:  # not created yet
        return 0


def wait_for_commits(proc, db, timeout=90.0) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"the enumeration ended (status {proc.returncode}) before it could be interrupted: {err[-2000:]}")
        n = committed(db)
        if n > 0:
            return n
        time.sleep(0.01)
    proc.kill()
    proc.communicate()
    pytest.fail("no GRM committed within the timeout")


def grm_count(db) -> int:
    return sql(db, "SELECT COUNT(*) FROM grms")[0][0]


def assert_opens_and_verifies(db) -> int:
    """The interrupted database opens, is intact, holds whole GRMs only, and passes verify."""
    store = open_store(str(db))  # a read open at the current schema version: nothing to migrate
    store.close()
    assert sql(db, "PRAGMA integrity_check") == [("ok",)]
    n = grm_count(db)
    assert n > 0
    # every committed GRM is whole: n*n entries, at least one decomposition
    assert sql(db, "SELECT COUNT(*) FROM grms g WHERE (SELECT COUNT(*) FROM matrix_entries e WHERE e.grm_id = g.id) != g.dof * g.dof") == [(0,)]
    assert sql(db, "SELECT COUNT(*) FROM grms g WHERE NOT EXISTS (SELECT 1 FROM decompositions d WHERE d.grm_id = g.id)") == [(0,)]
    r = ok("verify", "--db", db)
    assert r.stdout.strip() == f"verified {n} GRMs: everything stored re-derives"
    return n


def complete_and_compare(db, partial, reference, *extra):
    r = ok(*ARGS, "--db", db, "--quiet", "--format", "json", *extra)
    summary = json.loads(r.stdout)
    assert summary["distinct"] == reference["total"]
    assert (summary["new"], summary["already_present"]) == (reference["total"] - partial, partial)
    assert counts_of(db) == reference["counts"]
    assert sql(db, "SELECT COUNT(*), COUNT(DISTINCT key) FROM grms") == [(reference["total"], reference["total"])]
    assert ok("export", "--db", db, "--format", "json").stdout_bytes == reference["export"]


def test_sigkill_midway_then_complete(tmp_path, reference):
    db = tmp_path / "killed.sqlite"
    p = start(db, "--quiet", cwd=tmp_path)
    wait_for_commits(p, db)
    p.send_signal(signal.SIGKILL)
    p.communicate(timeout=30)
    assert p.returncode == -signal.SIGKILL
    partial = assert_opens_and_verifies(db)
    assert 0 < partial < reference["total"]
    assert sql(db, "SELECT status FROM runs") == [("running",)]  # killed outright: never marked
    complete_and_compare(db, partial, reference)
    # the next run marked the killed one interrupted
    assert sql(db, "SELECT status FROM runs ORDER BY id") == [("interrupted",), ("done",)]


def test_sigterm_marks_the_run_interrupted_exit_130(tmp_path, reference):
    db = tmp_path / "term.sqlite"
    p = start(db, "--jobs", "2", cwd=tmp_path)  # with worker processes, and the progress bar on
    wait_for_commits(p, db)
    p.send_signal(signal.SIGTERM)
    out, err = p.communicate(timeout=60)  # a hang here is a bug: workers must die with the run
    assert p.returncode == 130, err
    assert "interrupted" in err and "run the same command again" in err
    assert "Traceback" not in err
    assert out == ""  # no summary: the run did not finish
    rows = sql(db, "SELECT status, finished_at IS NOT NULL, stats FROM runs")
    assert len(rows) == 1 and rows[0][:2] == ("interrupted", 1) and json.loads(rows[0][2])["candidates"] > 0
    partial = assert_opens_and_verifies(db)
    assert partial < reference["total"]
    complete_and_compare(db, partial, reference, "--jobs", "2")
    assert sql(db, "SELECT status FROM runs ORDER BY id") == [("interrupted",), ("done",)]


def test_ctrl_c_marks_the_run_interrupted_exit_130(tmp_path, reference):
    db = tmp_path / "int.sqlite"
    p = start(db, "--quiet", cwd=tmp_path)
    wait_for_commits(p, db)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert sql(db, "SELECT status FROM runs") == [("interrupted",)]
    assert assert_opens_and_verifies(db) < reference["total"]


def test_module_and_console_script_entry_points(tmp_path):
    r = subprocess.run([sys.executable, "-m", "atlas.cli", "counts", "--db", str(tmp_path / "none.sqlite")],
                       cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.startswith("grm-atlas: error: no atlas database at") and r.stderr.count("\n") == 1
    r = subprocess.run([sys.executable, "-m", "atlas", "--help"], cwd=tmp_path, env=_env(),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "enumerate" in r.stdout
    exe = shutil.which("grm-atlas")
    if exe is None:
        pytest.skip("the grm-atlas console script is not on PATH")
    r = subprocess.run([exe, "show", "zz", "--db", str(tmp_path / "none.sqlite")], cwd=tmp_path, env=_env(),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert not any(tmp_path.iterdir())
