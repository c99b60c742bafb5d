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
from contextlib import contextmanager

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


# ------------------------------------------------------------------ no process outlives the main one
# A process that the main process of `enumerate` forked must end with it, however it ends and
# whichever of its threads forked it: an orphan holds the output pipes open (a caller waiting for
# them waits for ever) and, a pool worker, waits for a task for ever. Read from Linux's /proc.

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
GONE_WITHIN = 2.0  # seconds from the main process's death to the last of its processes'


def _stat(pid) -> tuple[str, str] | None:
    """(state, start time) of a process, None once it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
    except FileNotFoundError:
        return None
    return fields[0], fields[19]


def children(pid) -> dict[int, str]:
    """The live children of a process: pid -> start time (which tells a reused pid apart)."""
    out = {}
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except FileNotFoundError:
        return out
    for t in tasks:
        try:
            with open(f"/proc/{pid}/task/{t}/children") as f:
                pids = [int(x) for x in f.read().split()]
        except FileNotFoundError:
            continue
        for c in pids:
            st = _stat(c)
            if st is not None and st[0] != "Z":
                out[c] = st[1]
    return out


def alive(procs: dict[int, str]) -> list[int]:
    """Those of the processes that still run (a zombie has ended)."""
    out = []
    for pid, started in procs.items():
        st = _stat(pid)
        if st is not None and st[0] != "Z" and st[1] == started:
            out.append(pid)
    return out


def wait_until(cond, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = cond()
        if v:
            return v
        time.sleep(0.005)
    pytest.fail(f"not within {timeout} s: {what}")


@contextmanager
def main_process(args, tmp_path):
    """`python ARGS` (stdout discarded, stderr to tmp_path/err), SIGKILLed on the way out."""
    with open(tmp_path / "err", "w") as err:
        p = subprocess.Popen([sys.executable, *map(str, args)], cwd=tmp_path, env=_env(),
                             stdout=subprocess.DEVNULL, stderr=err)
        try:
            yield p
        finally:
            p.kill()
            p.wait(timeout=30)


def kill_main_and_assert_all_gone(p, procs: dict[int, str]) -> None:
    """SIGKILL the main process; each of `procs` must end within GONE_WITHIN seconds of it."""
    try:
        p.kill()
        p.wait(timeout=30)
        deadline = time.monotonic() + GONE_WITHIN
        while alive(procs) and time.monotonic() < deadline:
            time.sleep(0.01)
        left = alive(procs)
        assert not left, f"{len(left)} of {len(procs)} processes outlived the killed main process by {GONE_WITHIN} s"
    finally:
        for pid in alive(procs):  # never leave one behind, even when the test fails
            os.kill(pid, signal.SIGKILL)


ENUMERATE_JOBS2 = ["-m", "atlas.cli", *ARGS, "--jobs", "2", "--quiet"]


def wait_for_workers(p, n=2) -> dict[int, str]:
    def ready():
        if p.poll() is not None:
            pytest.fail(f"the enumeration ended (status {p.returncode}) before its workers were seen")
        ch = children(p.pid)
        return ch if len(ch) >= n else None

    return wait_until(ready, 90, f"{n} worker processes")


@linux_only
def test_sigkill_of_the_main_process_ends_its_workers(tmp_path):
    with main_process([*ENUMERATE_JOBS2, "--db", tmp_path / "a.sqlite"], tmp_path) as p:
        kill_main_and_assert_all_gone(p, wait_for_workers(p))


def _idle_worker(workers: dict[int, str], timeout=0.5) -> int:
    """A worker waiting for a task (it holds the task queue's lock meanwhile), if one is seen
    within the timeout, else any worker."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for pid in workers:
            try:
                with open(f"/proc/{pid}/wchan") as f:
                    if "pipe_read" in f.read():
                        return pid
            except OSError:
                pass
        time.sleep(0.002)
    return next(iter(workers))


@linux_only
def test_a_worker_that_the_pool_forks_from_its_own_thread_ends_with_the_main_process(tmp_path):
    """A worker killed mid-run is replaced by the pool's own thread (no death signal from the
    kernel: that follows the forking thread). Killed while it waited for a task, it leaves the
    task queue's lock held, and the replacement waits on it for ever unless it ends by itself."""
    with main_process([*ENUMERATE_JOBS2, "--db", tmp_path / "b.sqlite"], tmp_path) as p:
        first = wait_for_workers(p)
        os.kill(_idle_worker(first), signal.SIGKILL)
        new = wait_until(lambda: {c: s for c, s in children(p.pid).items() if c not in first}, 30, "a replacement worker")
        kill_main_and_assert_all_gone(p, {**first, **new})


# `grm-atlas ...` whose main process, after its first write, forks from a thread other than the
# main one a process that would sleep for 10 minutes, and writes the child's pid to argv[1]
FORK_FROM_A_THREAD = """
import os, sys, threading, time
from atlas.cli.main import main
from atlas.store import atlas as A

add, forked = A.add_records, []

def add_records(*a, **k):
    out = add(*a, **k)
    if not forked:
        def fork():
            pid = os.fork()
            if pid == 0:
                time.sleep(600)
                os._exit(0)
            forked.append(pid)
        t = threading.Thread(target=fork)
        t.start()
        t.join()
        with open(pid_file + ".part", "w") as f:
            f.write(str(forked[0]))
        os.replace(pid_file + ".part", pid_file)
    return out

A.add_records = add_records
pid_file = sys.argv[1]
sys.argv[:] = ["grm-atlas", *sys.argv[2:]]
main()
"""


@linux_only
def test_a_process_forked_by_another_thread_ends_with_the_main_process(tmp_path):
    pid_file = tmp_path / "child.pid"
    args = ["-c", FORK_FROM_A_THREAD, pid_file, *ENUMERATE_JOBS2[2:], "--db", tmp_path / "c.sqlite"]
    with main_process(args, tmp_path) as p:
        def forked():
            if p.poll() is not None:
                pytest.fail(f"the enumeration ended (status {p.returncode}) before it forked: "
                            f"{(tmp_path / 'err').read_text()[-2000:]}")
            return pid_file.exists()

        wait_until(forked, 90, "the fork from a thread")
        procs = children(p.pid)  # the pool's workers and the thread's child
        assert int(pid_file.read_text()) in procs, procs
        kill_main_and_assert_all_gone(p, procs)


def _processes_naming(text: str) -> list[int]:
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/cmdline", "rb") as f:
                    if text.encode() in f.read():
                        out.append(int(d))
            except OSError:
                pass
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
def test_a_store_that_cannot_be_opened_after_the_workers_started_leaves_none(tmp_path):
    """enumerate starts its workers before it opens the store: when the store then fails, the
    one-line error and exit 2 are as before, nothing is written, and no worker outlives it."""
    bad = tmp_path / "bad-store-for-workers.sqlite"
    bad.write_text("not a database\n" * 50)
    r = subprocess.run([sys.executable, "-m", "atlas.cli", "enumerate", "--dof", "3", "--max-links", "13", "--jobs", "2", "--db", str(bad)],
                       env=_env(), capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stdout == "", r.stderr
    assert r.stderr == f"grm-atlas: error: {bad} is not an SQLite database\n"
    assert bad.read_text() == "not a database\n" * 50
    time.sleep(0.2)
    assert _processes_naming(str(bad)) == []
