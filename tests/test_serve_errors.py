"""`grm-atlas serve`'s errors: a bad pattern in the canned query answers with the CLI's one-line
message (page and JSON, nothing logged per request); a busy port is one line and exit 2 before
the command claims to serve."""
from __future__ import annotations

import html
import json
import socket
import subprocess
import sys
import urllib.error
import urllib.parse
import urllib.request

import pytest

from atlas_helpers import PREFIX, built_db, invoke, serving

pytest.importorskip("datasette")
BAD = "x x / 0 q"


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    return str(built_db(tmp_path_factory, "2", 6))


def _get(url):
    try:
        with urllib.request.urlopen(url, timeout=30) as r:
            return r.status, r.read().decode()
    except urllib.error.HTTPError as e:
        return e.code, e.read().decode(errors="replace")


def test_a_bad_pattern_answers_with_the_cli_message(db):
    r = invoke("list", "--db", db, "--pattern", BAD)
    assert r.exit_code == 2
    want = r.stderr.strip().removeprefix(PREFIX).replace("--pattern", "pattern")
    assert "q" in want
    with serving(db) as (base, proc):
        q = urllib.parse.urlencode({"pattern": BAD})
        for _ in range(3):
            status, body = _get(f"{base}/atlas/pattern.json?{q}")
            assert status == 400
            assert json.loads(body)["error"] == want and json.loads(body)["ok"] is False
            status, body = _get(f"{base}/atlas/pattern?{q}")
            assert status == 400
            assert f"<p class=\"message-error\">{want}</p>" in html.unescape(body) and "user-defined function" not in body
        # a good pattern still answers
        status, body = _get(f"{base}/atlas/pattern.json?" + urllib.parse.urlencode({"pattern": "x x / 0 x", "_shape": "array"}))
        assert status == 200 and len(json.loads(body)) > 0
        proc.terminate()
        out, err = proc.communicate(timeout=30)
    assert "Traceback" not in err and "user-defined function" not in err, err


def test_a_busy_port_is_one_line_before_serving(db):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        r = subprocess.run([sys.executable, "-m", "atlas.cli", "serve", "--db", db, "--port", str(port)],
                           capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert r.stderr == f"grm-atlas: error: --port {port} on 127.0.0.1 is in use\n" and r.stdout == ""
