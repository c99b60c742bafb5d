"""SIGINT and SIGTERM at random moments of `enumerate`: every interrupted run exits 130
within 2 s, is marked `interrupted`, leaves only whole GRMs, and the atlas then verifies and a
resumed run gives the export of an uninterrupted one.

The moments are seeded. Each moment is a delay after the run has started (its row is in `runs`:
from there on the command's handlers are installed), uniform over the run's measured length, so
they fall everywhere in it: start-up of the pool, inside a shard's computation, inside a write
transaction, between shards, while the workers are stopped, in the final bookkeeping. The cases
form chains on one database: each case resumes where the previous interrupted run stopped, and
every CHECK_EVERY-th case (and the last) verifies the atlas and completes it."""
from __future__ import annotations

import os
import random
import signal
import sqlite3
import subprocess
import sys
import threading
import time

import pytest

from atlas_helpers import built_db, ok

ARGS = ["enumerate", "--dof", "3", "--max-links", "9"]
CASES = int(os.environ.get("ATLAS_INTERRUPT_CASES", 204))  # interrupts that land (signals sent after a run ended on its own do not count)
CHECK_EVERY = 54
PARALLEL = 2
LIMIT = 2.0  # seconds from the signal to the exit

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")


def _env():
    env = dict(os.environ)
    env.pop("ATLAS_DB", None)
    return env


def _runs(db) -> list[tuple]:
    if not db.exists():
        return []
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5)
        try:
            return con.execute("SELECT id, status FROM runs ORDER BY id").fetchall()
        finally:
            con.close()
    except sqlite3.Error:  # schema not there yet
        return []


def _q(db, query):
    con = sqlite3.connect(db, timeout=10)
    try:
        return con.execute(query).fetchall()
    finally:
        con.close()


class Case:
    """One `enumerate` process, to be interrupted `delay` seconds after its run row appears."""

    def __init__(self, db, jobs, sig, delay, cwd, watch_done=False):
        self.db, self.jobs, self.sig, self.delay = db, jobs, sig, delay
        self.watch_done = watch_done
        self.done_at = None  # with watch_done: when the run was marked done
        self.before = len(_runs(db))
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "atlas.cli", *ARGS, "--jobs", str(jobs), "--db", str(db)],
            cwd=cwd, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        self.started = None  # when the run row appeared
        self.sent = None
        self.ended = None
        # the exit time, taken by a thread that waits for it (the polling loop can be slow)
        self._waiter = threading.Thread(target=self._wait, daemon=True)
        self._waiter.start()

    def _wait(self):
        self.proc.wait()
        self.ended = time.monotonic()

    def step(self, now) -> bool:
        """Advance; True when the process has ended."""
        if self.proc.poll() is not None:
            self._waiter.join()
            return True
        if self.started is None:
            if len(_runs(self.db)) > self.before:
                self.started = now
            return False
        if self.watch_done and self.done_at is None and _runs(self.db)[self.before][1] == "done":
            self.done_at = now
        if self.sent is None and now - self.started >= self.delay:
            self.proc.send_signal(self.sig)
            self.sent = time.monotonic()
        elif self.sent is not None and now - self.sent > 30:
            self.proc.kill()  # a hang: fail below, but do not block the suite
        return False


def _run_cases(specs, cwd, watch_done=False):
    """Run (db, jobs, sig, delay) cases, PARALLEL at a time, cases on one db in their order."""
    pending = list(specs)
    active: list[Case] = []
    done: list[Case] = []
    while pending or active:
        busy = {c.db for c in active}
        while len(active) < PARALLEL:
            nxt = next((s for s in pending if s[0] not in busy), None)
            if nxt is None:
                break
            pending.remove(nxt)
            active.append(Case(*nxt, cwd=cwd, watch_done=watch_done))
            busy.add(nxt[0])
        time.sleep(0.005)
        now = time.monotonic()
        for c in list(active):
            if c.step(now):
                try:
                    c.out, c.err = c.proc.communicate(timeout=20)
                except subprocess.TimeoutExpired:
                    pytest.fail(f"a process outlived `enumerate --jobs {c.jobs}` (it holds its output open): "
                                f"{signal.Signals(c.sig).name} {c.delay:.3f} s into the run")
                # before the next case on this database starts (and marks a `running` run)
                runs = _runs(c.db)
                c.status = runs[c.before][1] if len(runs) > c.before else None
                c.whole = _whole(c.db) if c.status else None
                active.remove(c)
                done.append(c)
    return done


def _whole(db) -> list:
    """Whatever is not whole among the committed GRMs (empty when each has n*n entries, a
    decomposition, its units, and a jump-over flag that agrees with its records)."""
    checks = {
        "integrity": "SELECT 'ok' != (SELECT integrity_check FROM pragma_integrity_check)",
        "entries": "SELECT COUNT(*) FROM grms g WHERE (SELECT COUNT(*) FROM matrix_entries e WHERE e.grm_id = g.id) != g.dof * g.dof",
        "decompositions": "SELECT COUNT(*) FROM grms g WHERE NOT EXISTS (SELECT 1 FROM decompositions d WHERE d.grm_id = g.id)",
        "units": "SELECT COUNT(*) FROM grms g WHERE NOT EXISTS (SELECT 1 FROM grm_units u WHERE u.grm_id = g.id)",
        "jump_over": "SELECT COUNT(*) FROM grms g WHERE g.jump_over_capable != EXISTS (SELECT 1 FROM jump_overs j WHERE j.grm_id = g.id)",
    }
    return [name for name, q in checks.items() if _q(db, q)[0][0]]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    db = built_db(tmp_path_factory, *ARGS[2:5:2])
    return ok("export", "--db", db, "--format", "json").stdout_bytes


@pytest.fixture(scope="module")
def run_length(tmp_path_factory):
    """Seconds from the run's row to its mark `done` in an uninterrupted run (the span the moments
    cover; what comes after is the interpreter's exit)."""
    d = tmp_path_factory.mktemp("length")
    lengths = []
    for jobs in (1, 2):
        c = _run_cases([(d / f"l{jobs}.sqlite", jobs, signal.SIGINT, 1e9)], d, watch_done=True)[0]
        assert c.proc.returncode == 0, c.err
        lengths.append((c.done_at or c.ended) - c.started)
    return max(lengths)


def test_random_interrupts(tmp_path, reference, run_length):
    rng = random.Random(20261215)
    span = run_length * 1.05
    outcomes = {"interrupted": 0, "forcibly": 0, "late": 0, "finished": 0}
    by_kind = {}
    chain, k, checked = 0, 0, 0
    total = 0
    worst = 0.0
    while total < CASES:
        # one batch of chains: PARALLEL chains side by side, CHECK_EVERY cases in all
        specs = []
        dbs = []
        for _ in range(PARALLEL):
            db = tmp_path / f"chain{chain}.sqlite"
            chain += 1
            dbs.append(db)
        for i in range(CHECK_EVERY):
            jobs = rng.choice((1, 2))
            sig = rng.choice((signal.SIGINT, signal.SIGTERM))
            specs.append((dbs[i % PARALLEL], jobs, sig, rng.uniform(0, span)))
        for c in _run_cases(specs, tmp_path):
            k += 1
            rc, err, status = c.proc.returncode, c.err, c.status
            if c.sent is None:  # it ended before its moment: nothing interrupted
                assert rc == 0 and status == "done", (rc, err)
                outcomes["finished"] += 1
                continue
            case = f"case {k}: --jobs {c.jobs}, {signal.Signals(c.sig).name} {c.delay:.3f} s into the run"
            assert "Traceback" not in err, (case, err)
            if status == "done":
                # the signal came once the run was marked done (its work complete): the command
                # says so and exits 130, or it was already in the interpreter's exit (0, or the
                # signal's default action there)
                assert rc in (0, 130, -c.sig), (case, rc, err[-3000:])
                assert rc != 130 or "interrupted after the run had finished" in err, (case, err)
                outcomes["late"] += 1
                assert c.whole == [], (case, c.whole)
                continue
            total += 1
            kind = (c.jobs, signal.Signals(c.sig).name)
            by_kind[kind] = by_kind.get(kind, 0) + 1
            took = c.ended - c.sent
            assert rc == 130, (case, rc, err[-3000:])
            assert took <= LIMIT, (case, f"exit {took:.2f} s after the signal", err[-2000:])
            assert c.out == "", (case, c.out)  # no summary: the command did not report success
            # the watchdog's path (the orderly stop took longer than STOP_DEADLINE, e.g. while a
            # loaded machine forks the pool) keeps the same guarantees, checked above and below,
            # but may end before the run is marked: it stays `running` (the documented fallback;
            # the next enumerate on the database completes it, checked below). It must stay rare.
            forcibly = "stopped forcibly" in err
            assert status == "interrupted" or (forcibly and status == "running"), (case, status, err)
            assert "run the same command again" in err, (case, err)
            outcomes["forcibly" if forcibly else "interrupted"] += 1
            worst = max(worst, took)
            assert c.whole == [], (case, c.whole)
        for db in dbs:
            if not db.exists() or not _runs(db):
                continue
            # the atlas verifies (and warns that it is incomplete), then a resumed run completes it
            r = subprocess.run([sys.executable, "-m", "atlas.cli", "verify", "--db", str(db), "--quiet"],
                               env=_env(), capture_output=True, text=True, timeout=600)
            assert r.returncode == 0, (db, r.stdout[-3000:], r.stderr[-2000:])
            if _runs(db)[-1][1] != "done":
                assert "may be incomplete" in r.stderr, r.stderr
            ok(*ARGS, "--db", db, "--quiet")
            assert ok("export", "--db", db, "--format", "json").stdout_bytes == reference
            assert "may be incomplete" not in ok("counts", "--db", db).stderr
            checked += 1
    assert total >= 200 and checked >= 2
    assert outcomes["forcibly"] <= total // 10, outcomes  # the orderly stop is the rule
    assert set(by_kind) == {(j, s) for j in (1, 2) for s in ("SIGINT", "SIGTERM")}, by_kind
    print(f"\n{total} interrupts {by_kind}, outcomes {outcomes}, slowest exit {worst:.2f} s, {checked} atlases verified and completed")


# `grm-atlas ...` that sends itself SIGINT as the worker pool starts (its workers forked, its
# threads not yet started), and says on stderr when the pool is terminated
CTRL_C_AS_THE_POOL_STARTS = """
import os, signal, sys
import multiprocessing.pool as P
from atlas.cli.main import main

repopulate, terminate = P.Pool._repopulate_pool, P.Pool.terminate

def _repopulate_pool(self):
    out = repopulate(self)
    os.kill(os.getpid(), signal.SIGINT)
    return out

def _terminate(self):
    sys.stderr.write("pool terminated\\n")
    return terminate(self)

P.Pool._repopulate_pool, P.Pool.terminate = _repopulate_pool, _terminate
sys.argv[:] = ["grm-atlas", *sys.argv[1:]]
main()
"""


def test_ctrl_c_as_the_pool_starts_terminates_the_pool(tmp_path):
    """The handler's exception must not come out of Pool.__init__ (where it waits for the
    threads it starts) nor on the line after it, outside the try that terminates the pool: a pool
    nobody terminates forks new workers, from its own thread, for the ones killed at the end."""
    db = tmp_path / "a.sqlite"
    r = subprocess.run([sys.executable, "-c", CTRL_C_AS_THE_POOL_STARTS, *ARGS, "--jobs", "2", "--db", str(db), "--quiet"],
                       cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=120)
    assert "pool terminated" in r.stderr, r.stderr
    # the workers start before the store is opened: no run recorded yet, nothing written
    assert r.returncode == 130 and r.stdout == "" and "Traceback" not in r.stderr, r.stderr[-3000:]
    assert "interrupted before the run was recorded; no GRM was written" in r.stderr, r.stderr
    assert _runs(db) == []


# `grm-atlas ...` whose shards after the first two never end (the workers wait in them), that
# sends itself SIGTERM as it writes the first shard, and in which, while the run is marked
# interrupted (the command ignores SIGTERM and SIGINT meanwhile), a worker dies: the pool's own
# thread forks another
CRASH_AS_THE_RUN_IS_MARKED = """
import multiprocessing, os, signal, sys, time
import atlas.enumerate.shards as E  # (where the pool looks run_shard up)
from atlas.cli.main import main
from atlas.store import atlas as A

shard, add, finish = E.run_shard, A.add_records, A.finish_run

def run_shard(params, dof, s, *a):
    if s >= 2:
        open(f"in-a-shard.{os.getpid()}", "w").close()  # (in the current directory)
        time.sleep(600)
    return shard(params, dof, s, *a)

def add_records(*a, **k):
    os.kill(os.getpid(), signal.SIGTERM)  # the pool is running, its results not all in
    return add(*a, **k)

def finish_run(store, run_id, status, *a, **k):
    if status == "interrupted":
        old = {p.pid for p in multiprocessing.active_children()}
        t = time.monotonic()
        # a worker in a shard (the one waiting for a task holds the task queue's lock)
        while not (waiting := [p for p in sorted(old) if os.path.exists(f"in-a-shard.{p}")]) and time.monotonic() - t < 10:
            time.sleep(0.001)
        os.kill(waiting[0], signal.SIGKILL)
        # its replacement, once it has taken a task (its at-fork hooks have run)
        while not (new := [p.pid for p in multiprocessing.active_children() if p.pid not in old and os.path.exists(f"in-a-shard.{p.pid}")]) \\
                and time.monotonic() - t < 10:
            time.sleep(0.001)
        with open(f"/proc/{new[0]}/status") as f:
            ignored = int(next(ln for ln in f if ln.startswith("SigIgn:")).split()[1], 16)
        sys.stderr.write(f"the replacement ignores SIGTERM: {bool(ignored >> (signal.SIGTERM - 1) & 1)}\\n")
    return finish(store, run_id, status, *a, **k)

E.run_shard, A.add_records, A.finish_run = run_shard, add_records, finish_run
sys.argv[:] = ["grm-atlas", *sys.argv[1:]]
main()
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_worker_forked_while_the_run_is_marked_obeys_the_pools_sigterm(tmp_path):
    """Forked while the main process ignores SIGTERM, the worker must not inherit that: the
    pool's terminate() would wait for it for ever (the watchdog then ends the process forcibly)."""
    db = tmp_path / "a.sqlite"
    r = subprocess.run([sys.executable, "-c", CRASH_AS_THE_RUN_IS_MARKED, *ARGS, "--jobs", "2", "--db", str(db), "--quiet"],
                       cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=120)
    assert "the replacement ignores SIGTERM: False" in r.stderr, r.stderr[-3000:]
    _assert_interrupted(r, db)


def _assert_interrupted(r, db):
    """Exit 130 and the run marked interrupted (or, stopped forcibly by the watchdog on a loaded
    machine, left `running` for the next run to mark)."""
    assert r.returncode == 130, r.stderr[-3000:]
    assert "run the same command again" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert r.stdout == "" and _runs(db) == [(1, "running" if "forcibly" in r.stderr else "interrupted")], r.stderr


def test_a_deferred_stop_after_enumerate_returned_exits_130_without_a_traceback(capsys):
    """A stop signal's raise can wait for a line of the project's own code (the handler defers
    it out of library code) and land in the CLI group once enumerate has returned: exit 130 with
    a one-line message, as any stop, never a traceback."""
    import click

    from atlas.cli import atlas_cmd
    from atlas.cli.main import AtlasGroup

    group = AtlasGroup("grm-atlas")

    @group.command("late")
    @click.option("--done", is_flag=True)
    def late(done):
        if done:
            atlas_cmd._DONE.append(1)
        raise atlas_cmd._Terminated()

    try:
        for done, msg in ((True, atlas_cmd.AFTER_DONE), (False, "grm-atlas: interrupted; run the same command again to complete it")):
            with pytest.raises(SystemExit) as e:
                group.main(["late", *(["--done"] if done else [])], prog_name="grm-atlas")
            err = capsys.readouterr().err
            assert e.value.code == 130 and err == msg + "\n", err
            atlas_cmd._DONE.clear()
    finally:
        atlas_cmd._DONE.clear()
    with pytest.raises(ValueError):  # other errors are not swallowed
        bad = AtlasGroup("grm-atlas")
        bad.command("bad")(lambda: (_ for _ in ()).throw(ValueError("x")))
        bad.main(["bad"], prog_name="grm-atlas")
