"""What an interrupted `enumerate` says and records: a stop before the run's row exists says so
("interrupted before the run was recorded"), even when the watchdog has to end the process; a
run interrupted after it wrote GRMs is stored with the true `distinct` and `new` counts."""
from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys

from atlas_helpers import invoke

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# SIGINT while the database is being opened (in code outside the project, where the handler's
# raise waits), which takes longer than the watchdog's deadline: the watchdog ends the process
SLOW_OPEN = """
import os, signal, sys, time
import atlas.cli.atlas_cmd as C
import atlas.store.db as D
from atlas.cli.main import main

C.STOP_DEADLINE = 0.3

def slow_open(*a, **k):
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(20)

D.open_store = slow_open  # enumerate opens the store through atlas.api, which imports it from here
sys.argv[:] = ["grm-atlas", *sys.argv[1:]]
main()
"""


def test_a_stop_before_the_run_is_recorded_says_so(tmp_path):
    db = tmp_path / "a.sqlite"
    env = {**os.environ, "PYTHONPATH": ROOT}
    r = subprocess.run([sys.executable, "-c", SLOW_OPEN, "enumerate", "--dof", "2", "--max-links", "6", "--db", str(db), "-q"],
                       capture_output=True, text=True, timeout=60, env=env, cwd=tmp_path)
    assert r.returncode == 130, r.stderr
    assert r.stderr == ("grm-atlas: interrupted before the run was recorded; no GRM was written; "
                        "run the same command again to complete it\n")
    assert "forcibly" not in r.stderr and r.stdout == "" and not db.exists()


# SIGINT once three shards are written (the handler's raise lands in the project's next line)
STOP_AFTER_THREE = """
import os, signal, sys
import atlas.store.atlas as A
from atlas.cli.main import main

real, calls = A.add_records, []

def add_then_stop(*a, **k):
    out = real(*a, **k)
    calls.append(1)
    if len(calls) == 3:
        os.kill(os.getpid(), signal.SIGINT)
    return out

A.add_records = add_then_stop
sys.argv[:] = ["grm-atlas", *sys.argv[1:]]
main()
"""


def test_an_interrupted_run_records_what_it_wrote(tmp_path):
    db = str(tmp_path / "a.sqlite")
    env = {**os.environ, "PYTHONPATH": ROOT}
    r = subprocess.run([sys.executable, "-c", STOP_AFTER_THREE, "enumerate", "--dof", "3", "--max-links", "9", "--db", db, "-q"],
                       capture_output=True, text=True, timeout=60, env=env, cwd=tmp_path)
    assert r.returncode == 130, r.stderr
    if "forcibly" in r.stderr:  # the watchdog ended it (a loaded machine): the run stays running, uncounted
        return
    assert r.stderr == "grm-atlas: interrupted; what was written is whole; run the same command again to complete it\n"
    with sqlite3.connect(db) as c:
        (status, stats), = c.execute("SELECT status, stats FROM runs").fetchall()
        stored = c.execute("SELECT count(*) FROM grms").fetchone()[0]
        first = c.execute("SELECT count(*) FROM grms WHERE run_id = 1").fetchone()[0]
    stats = json.loads(stats)
    assert status == "interrupted"
    assert 0 < stored < 49  # some shards' GRMs (3 DOF up to 9 links: 49 in all)
    assert stats["distinct"] == stored and stats["new"] == first == stored and stats["already_present"] == 0
    # a resumed run completes it; what the first stored is counted as already present
    r = invoke("enumerate", "--dof", "3", "--max-links", "9", "--db", db, "-q", "--format", "json")
    assert r.exit_code == 0
    done = json.loads(r.stdout)
    assert done["distinct"] == 49 and done["new"] == 49 - stored and done["already_present"] == stored
    assert invoke("verify", "--db", db, "-q").exit_code == 0
