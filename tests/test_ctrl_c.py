"""Ctrl-C (SIGINT) in any command: exit 130 and one line on stderr, 'grm-atlas: interrupted'
(enumerate's own interrupts: tests/test_interrupt.py). `serve` as a real process (the server
catches the signal itself and shuts down first); the other commands in-process, the interrupt
raised where their work runs, gears' included (its solver may turn a real SIGINT into a
KeyboardInterrupt raised from the command's code)."""
from __future__ import annotations

import signal

import pytest

import atlas.model as M
from atlas_helpers import built_db, invoke, serving

EXAMPLES = M.__file__.rsplit("/", 1)[0] + "/data/examples"


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    return str(built_db(tmp_path_factory, "2", 7))


def _interrupting(*a, **k):
    raise KeyboardInterrupt


@pytest.mark.parametrize("args", [
    ["analyze", f"{EXAMPLES}/fig3.json"],
    ["draw", f"{EXAMPLES}/fig3.json", "-o", "x.svg"],
    ["gears", f"{EXAMPLES}/fig3.json", "--jump-over", "2,5"],
    ["evaluate", f"{EXAMPLES}/fig3.json", "--ratio", "e_3_9=2"],
])
def test_ctrl_c_in_a_command_is_130_and_one_line(args, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(M.GRM, "from_text", classmethod(_interrupting))  # inside the command's work
    r = invoke(*args)
    assert r.exit_code == 130, (r.exit_code, r.output)
    assert r.stderr == "grm-atlas: interrupted\n" and r.stdout == ""
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_while_listing_is_130_and_one_line(db, monkeypatch):
    import atlas.store.atlas as A
    import atlas.store.verify as V

    monkeypatch.setattr(A, "row_to_record", _interrupting)
    monkeypatch.setattr(V, "verify_row", _interrupting)
    for cmd in (["list"], ["export"], ["verify", "-q"], ["design", "--pattern", "x x / 0 x"]):
        r = invoke(*cmd, "--db", db)
        assert r.exit_code == 130, (cmd, r.output)
        assert r.stderr.splitlines()[-1:] == ["grm-atlas: interrupted"] and r.stderr.count("\n") == 1, (cmd, r.stderr)


def test_ctrl_c_stops_serve_with_130(db):
    pytest.importorskip("datasette")
    with serving(db) as (base, proc):  # it answers: the signal reaches a running server
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, (proc.returncode, err)
    lines = err.splitlines()
    assert lines[0].startswith("grm-atlas: serving ") and lines[1:] == ["grm-atlas: interrupted"] and out == ""


def test_ctrl_c_to_a_report_with_workers_is_130(tmp_path_factory, tmp_path):
    """A terminal's Ctrl-C reaches the whole process group, the report's drawing workers too:
    they ignore it and the main process stops them (the pool's close-and-join waited for ever)."""
    import os
    import subprocess
    import sys
    import time

    db = built_db(tmp_path_factory, 3, 10)
    out = tmp_path / "site"
    proc = subprocess.Popen([sys.executable, "-m", "atlas.cli", "report", "--out", str(out), "--db", str(db), "--jobs", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True, cwd=tmp_path)
    try:
        deadline = time.time() + 120
        while not any(tmp_path.glob(".site.*.part/svg/*.svg")):  # drawings are being written
            assert proc.poll() is None and time.time() < deadline
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGINT)
        out_text, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert err.endswith("grm-atlas: interrupted\n") and "Traceback" not in err and out_text == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no report, no half-written folder


def test_ctrl_c_midway_leaves_no_partial_result(db, monkeypatch):
    """Interrupted after some records were formatted: nothing of them reaches stdout (the output
    is held until the command has finished)."""
    import atlas.store.atlas as A

    real = A.row_to_record
    seen = []

    def some_then_stop(row):
        seen.append(1)
        if len(seen) > 3:
            raise KeyboardInterrupt
        return real(row)

    monkeypatch.setattr(A, "row_to_record", some_then_stop)
    for fmt in ("json", "jsonl", "csv"):
        seen.clear()
        for cmd in (["list", "--format", fmt], ["export", "--format", fmt]):
            r = invoke(*cmd, "--db", db)
            assert r.exit_code == 130 and len(seen) == 4, (cmd, r.output)
            assert r.stdout == "", (cmd, r.stdout[:200])
            seen.clear()


def test_held_output_passes_through_past_its_limit():
    import io

    from atlas.cli.output import HeldOutput

    out = io.StringIO()
    h = HeldOutput(out, limit=10)
    h.write("abc")
    h.write("def")
    assert out.getvalue() == ""  # held
    h.write("ghijk")  # 11 characters: past the limit, written and passed through from now on
    assert out.getvalue() == "abcdefghijk"
    h.write("l")
    assert out.getvalue() == "abcdefghijkl"
    h.release()
    assert out.getvalue() == "abcdefghijkl"
