"""Output that cannot be written: a full device (`> /dev/full`) is one error line and a non-zero
exit, never a traceback; a reader that closes the pipe early (`| head -1`) ends the command
quietly. Run as real processes: the point is the process's own standard output."""
from __future__ import annotations

import subprocess
import sys

import pytest

from atlas_helpers import built_db


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    return str(built_db(tmp_path_factory, "2-3", 8))


def _grm_atlas(*args, stdout):
    return subprocess.run([sys.executable, "-m", "atlas.cli", *args], stdout=stdout, stderr=subprocess.PIPE,
                          text=True, timeout=120)


@pytest.mark.parametrize("args", [["units"], ["units", "--format", "json"], ["list", "--format", "csv"],
                                  ["list"], ["counts"], ["export"], ["export", "--format", "graphml"]])
def test_full_device_is_one_line(db, args):
    if args[0] != "units":
        args = args + ["--db", db]
    with open("/dev/full", "w") as full:
        r = _grm_atlas(*args, stdout=full)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr and "Exception ignored" not in r.stderr
    lines = [x for x in r.stderr.splitlines() if x.startswith("grm-atlas: error:")]
    assert lines == ["grm-atlas: error: cannot write the output: No space left on device"], r.stderr


@pytest.mark.parametrize("args", [["units"], ["list"], ["export"], ["export", "--format", "graphml"]])
def test_closed_pipe_is_quiet(db, args):
    if args[0] != "units":
        args = args + ["--db", db]
    proc = subprocess.Popen([sys.executable, "-m", "atlas.cli", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    first = proc.stdout.readline()
    proc.stdout.close()  # as `| head -1` does
    err = proc.stderr.read()
    proc.wait(timeout=120)
    assert first.strip()
    assert "Traceback" not in err and "Exception ignored" not in err and "error" not in err, err
