"""Ctrl-C (SIGINT) in any command: exit 130 and one line on stderr, 'grm-atlas: interrupted'
(enumerate's own interrupts: tests/test_interrupt.py). `serve` as a real process (the server
catches the signal itself and shuts down first); the other commands in-process, the interrupt
raised where their work runs, gears' included (its solver may turn a real SIGINT into a
KeyboardInterrupt raised from the command's code)."""
from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time

import pytest

import atlas.model as M
from atlas_helpers import invoke

EXAMPLES = M.__file__.rsplit("/", 1)[0] + "/data/examples"


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("cc") / "a.sqlite")
    r = invoke("enumerate", "--dof", "2", "--max-links", "7", "--db", path, "-q")
    assert r.exit_code == 0, r.output
    return path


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


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_ctrl_c_stops_serve_with_130(db):
    pytest.importorskip("datasette")
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "atlas.cli", "serve", "--db", db, "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stderr.readline()  # "serving ..." once the port is bound
        assert first.startswith("grm-atlas: serving "), first
        deadline = time.time() + 60
        while True:  # until it answers: the signal then reaches a running server
            try:
                import urllib.request

                with urllib.request.urlopen(f"http://127.0.0.1:{port}/-/versions.json", timeout=10) as r:
                    assert json.loads(r.read())
                break
            except OSError:
                assert time.time() < deadline and proc.poll() is None
                time.sleep(0.3)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, (proc.returncode, err)
    assert err == "grm-atlas: interrupted\n" and out == ""
