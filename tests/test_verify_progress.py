"""`verify` shows a progress bar on stderr, as enumerate does; -q hides it. The result lines stay
on stdout."""
from __future__ import annotations

import os
import sys

import pytest

from atlas_helpers import built_db, invoke

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    return str(built_db(tmp_path_factory, "2", 7))


def test_verify_progress_bar_on_stderr_and_quiet(db):
    r = invoke("verify", "--db", db)
    assert r.exit_code == 0
    assert "verifying" in r.stderr and "verifying" not in r.stdout
    assert r.stdout == "verified 33 GRMs: everything stored re-derives\n"
    q = invoke("verify", "--db", db, "-q")
    assert q.exit_code == 0 and q.stderr == "" and q.stdout == r.stdout


def test_verify_bar_counts_every_grm_on_a_terminal(db):
    """On a terminal click redraws the bar: its last state shows all 33 GRMs checked."""
    import pty

    pid, fd = pty.fork()
    if pid == 0:  # the child: stderr is the terminal
        os.environ["PYTHONPATH"] = ROOT
        os.execv(sys.executable, [sys.executable, "-m", "atlas.cli", "verify", "--db", db])
    out = b""
    while True:
        try:
            chunk = os.read(fd, 4096)
        except OSError:
            break
        if not chunk:
            break
        out += chunk
    os.waitpid(pid, 0)
    text = out.decode(errors="replace")
    assert "verifying" in text and "33/33" in text, text
