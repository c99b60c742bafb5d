"""Helpers shared by the atlas store / CLI / kill tests: invoking the CLI in-process, one-line
error checks, and atlas databases built once per test session (callers copy them before changing
anything). Every database lives under pytest's tmp_path_factory, never in the repo's db/."""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import sqlite3
from contextlib import contextmanager
from pathlib import Path

import pytest
from click.testing import CliRunner

from atlas.canonical import analyse, canonicalize
from atlas.cli import cli
from atlas.model import load_example

PREFIX = "grm-atlas: error: "


def runner() -> CliRunner:
    try:  # click 8.1 keeps stderr apart only with mix_stderr=False (removed in 8.2)
        return CliRunner(mix_stderr=False)
    except TypeError:
        return CliRunner()


def invoke(*args, env=None, input=None):
    """Run `grm-atlas ARGS` in-process; an exception other than a clean exit fails loudly."""
    r = runner().invoke(cli, [str(a) for a in args], env=env, input=input)
    if r.exception is not None and not isinstance(r.exception, SystemExit):
        import traceback

        raise AssertionError(
            f"grm-atlas {' '.join(map(str, args))} raised {r.exception!r}\n"
            + "".join(traceback.format_exception(*r.exc_info))
            + r.output
        )
    return r


def ok(*args, **kw):
    r = invoke(*args, **kw)
    assert r.exit_code == 0, (args, r.exit_code, r.output)
    return r


def assert_one_line_error(result, *needles):
    """Exit 2, exactly one stderr line 'grm-atlas: error: ...' naming every needle, no stdout."""
    assert result.exit_code == 2, (result.exit_code, result.output)
    assert isinstance(result.exception, SystemExit), repr(result.exception)
    assert result.stdout == "", result.stdout
    err = result.stderr
    assert err.endswith("\n") and err.count("\n") == 1, repr(err)
    assert err.startswith(PREFIX), err
    assert "Traceback" not in err
    for n in needles:
        assert n.lower() in err.lower(), (n, err)
    return err


_BUILT: dict[tuple, Path] = {}


def built_db(tmp_path_factory, dof: str | int, max_links: int, *extra: str, jobs: int = 1) -> Path:
    """An atlas built by `grm-atlas enumerate` once per session (treat it as read-only)."""
    key = (str(dof), max_links, jobs, extra)
    if key not in _BUILT:
        d = tmp_path_factory.mktemp("atlas")
        p = d / "atlas.sqlite"
        ok("enumerate", "--dof", dof, "--max-links", max_links, "--jobs", jobs, "--db", p, "--quiet", *extra)
        _BUILT[key] = p
    return _BUILT[key]


def copy_db(src: Path, dst_dir: Path, name: str = "copy.sqlite") -> Path:
    dst = Path(dst_dir) / name
    shutil.copyfile(src, dst)
    return dst


def export_json(db: Path, *filters: str) -> list[dict]:
    return json.loads(ok("export", "--db", db, "--format", "json", *filters).stdout)


def sql(db: Path, query: str, params=()):
    con = sqlite3.connect(db)
    try:
        rows = con.execute(query, params).fetchall()
        con.commit()
        return rows
    finally:
        con.close()


def example_key(name: str) -> str:
    return canonicalize(analyse(load_example(name))).key


def example_json_keys() -> set[str]:
    """The graph fields of the examples' schema (atlas/data/examples/*.json without name/expected)."""
    from atlas.model import example_names

    keys = None
    for nm in example_names():
        d = json.loads((Path(__file__).resolve().parent.parent / "atlas" / "data" / "examples" / f"{nm}.json").read_text())
        k = set(d) - {"name", "expected", "description", "source"}
        keys = k if keys is None else keys & k
    return keys


def counts_of(db: Path) -> list[dict]:
    return json.loads(ok("counts", "--db", db, "--format", "json").stdout)


# fixtures shared by the CLI and store test modules (each imports them by name)


@pytest.fixture(autouse=True)
def _isolated(monkeypatch, tmp_path):
    """No test sees $ATLAS_DB or could create the repo's db/atlas.sqlite."""
    monkeypatch.delenv("ATLAS_DB", raising=False)
    monkeypatch.chdir(tmp_path)


@pytest.fixture(scope="module")
def db310(tmp_path_factory):
    """An atlas of 3 DOF up to 10 links, built once per module (copy it before changing it)."""
    return built_db(tmp_path_factory, 3, 10)


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def serving(db, timeout: float = 60, extra=(), glb_dir=None):
    """`grm-atlas serve --db DB EXTRA...` on a free port of 127.0.0.1, once it answers: yields
    (base URL, the process); terminated on exit unless it has ended. With ``glb_dir``, 3D models
    are read from glb_dir/<rank>.glb (install in tests/glb_samples.py) instead of built by the CAD extra."""
    import subprocess
    import sys
    import time
    import urllib.request

    port = free_port()
    cmd = [sys.executable, "-m", "atlas.cli"]
    if glb_dir is not None:
        here = str(Path(__file__).resolve().parent)
        cmd = [sys.executable, "-c", f"import sys; sys.path.insert(0, {here!r}); import glb_samples; "
               f"glb_samples.install({str(glb_dir)!r}); from atlas.cli import main; main()"]
    proc = subprocess.Popen([*cmd, "serve", "--db", str(db), "--port", str(port), *map(str, extra)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.time() + timeout
        while True:
            try:
                with urllib.request.urlopen(base + "/-/versions.json", timeout=10) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            assert proc.poll() is None, proc.communicate()
            assert time.time() < deadline, f"serve did not answer within {timeout} s"
            time.sleep(0.3)
        yield base, proc
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()


# ------------------------------------------------------------------ PostgreSQL

# The one variable naming a PostgreSQL server for the tests (.ci/postgres.sh sets it); the tests
# that need it are skipped without it.
PG_URL = os.environ.get("ATLAS_TEST_PG_URL")
needs_postgres = pytest.mark.skipif(not PG_URL, reason="needs a PostgreSQL server: set ATLAS_TEST_PG_URL (see .ci/postgres.sh)")


@contextlib.contextmanager
def pg_database(prefix: str = "atlas_test"):
    """A fresh, empty database on the server of ATLAS_TEST_PG_URL (its URL), dropped afterwards."""
    import uuid

    import sqlalchemy
    from sqlalchemy.engine import make_url

    base = make_url(PG_URL)
    name = f"{prefix}_{uuid.uuid4().hex[:12]}"
    admin = sqlalchemy.create_engine(base, isolation_level="AUTOCOMMIT")
    with admin.connect() as c:
        c.exec_driver_sql(f'CREATE DATABASE "{name}"')
    try:
        yield base.set(database=name).render_as_string(hide_password=False)
    finally:
        with admin.connect() as c:
            c.exec_driver_sql(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        admin.dispose()
