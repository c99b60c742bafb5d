"""`report --out DIR` over an existing report: written beside it and renamed into place, so an
interrupted run leaves the previous report whole (no truncated data.js next to the old
index.html), a finished run leaves only the new report's files, and a folder holding other files
is refused rather than replaced."""
from __future__ import annotations

import hashlib

import pytest

import atlas.report as R
from atlas_helpers import assert_one_line_error, built_db, invoke


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    return str(built_db(tmp_path_factory, "2", 7))


def _tree(d):
    return {str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(d.rglob("*")) if p.is_file()}


def test_an_interrupted_report_leaves_the_old_one_whole(db, tmp_path, monkeypatch):
    out = tmp_path / "site"
    assert invoke("report", "--out", out, "--db", db, "-q", "--limit", "3").exit_code == 0
    before = _tree(out)
    assert len([k for k in before if k.startswith("svg/")]) == 3
    calls = []
    real = R._card_files

    def interrupted(arg):
        calls.append(1)
        if len(calls) == 5:
            raise KeyboardInterrupt
        return real(arg)

    monkeypatch.setattr(R, "_card_files", interrupted)
    r = invoke("report", "--out", out, "--db", db, "-q")
    assert r.exit_code == 130 and r.stderr == "grm-atlas: interrupted\n"
    assert _tree(out) == before  # the old report, byte for byte
    assert sorted(p.name for p in tmp_path.iterdir()) == ["site"]  # nothing left beside it
    monkeypatch.undo()
    # a finished run replaces it: the old report's drawings do not linger
    r = invoke("report", "--out", out, "--db", db, "-q", "--links", "7", "--limit", "2")
    assert r.exit_code == 0, r.stderr
    after = _tree(out)
    assert len([k for k in after if k.startswith("svg/")]) == 2
    assert not {k for k in before if k.startswith("svg/")} & set(after)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["site"]


def test_a_folder_with_other_files_is_not_replaced(db, tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me\n")
    assert_one_line_error(invoke("report", "--out", out, "--db", db, "-q"), "notes.txt", "not a report's")
    assert (out / "notes.txt").read_text() == "keep me\n" and sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    f = tmp_path / "file"
    f.write_text("x")
    assert_one_line_error(invoke("report", "--out", f, "--db", db, "-q"), "is a file")
