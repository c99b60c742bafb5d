"""Every command on an atlas of every unit set `enumerate --units` builds (published, extended,
derived, derived-extended): a derived set's new units (JU-d1) are not in the catalogue, and the
commands know them from the atlas's own units table. 2 DOF up to 8 links: the derived atlases
hold two GRMs whose only decompositions use JU-d1.

Each command runs as in a fresh process: the units the derivation registered while building the
atlases are forgotten first (atlas.units._REGISTERED), as they are for a later `grm-atlas` run."""
from __future__ import annotations

import json
import re
import sqlite3
import urllib.error
import urllib.request

import pytest
import sympy

from atlas import units as catalogue
from atlas.exprs import parse
from atlas_helpers import invoke, serving

SETS = ("published", "extended", "derived", "derived-extended")


@pytest.fixture(scope="module")
def atlases(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("unit_sets")
    out = {}
    for s in SETS:
        db = str(tmp / f"{s}.sqlite")
        r = invoke("enumerate", "--dof", "1-2", "--max-links", "8", "--units", s, "--db", db, "-q")
        assert r.exit_code == 0, r.output
        out[s] = db
    return out


@pytest.fixture
def fresh(monkeypatch):
    monkeypatch.setattr(catalogue, "_REGISTERED", {})


def _sql(db, q, *args):
    with sqlite3.connect(db) as c:
        return c.execute(q, args).fetchall()


def _unit_keys(db, unit):
    return sorted(k for (k,) in _sql(db, "SELECT g.key FROM grms g JOIN grm_units u ON u.grm_id = g.id WHERE u.unit = ?", unit))


def _probe_unit(s):
    return "JU-d1" if s.startswith("derived") else "JU-1"


def test_the_derived_atlases_hold_derived_units(atlases):
    for s in ("derived", "derived-extended"):
        assert len(_unit_keys(atlases[s], "JU-d1")) == 2
    for s in ("published", "extended"):
        assert _unit_keys(atlases[s], "JU-d1") == []


@pytest.mark.parametrize("s", SETS)
def test_list_export_counts_show(atlases, fresh, s):
    db = atlases[s]
    total = _sql(db, "SELECT count(*) FROM grms")[0][0]
    r = invoke("list", "--db", db, "--format", "json")
    assert r.exit_code == 0, r.stderr
    rows = json.loads(r.stdout)
    assert len(rows) == total and r.stderr.strip() == f"{total} GRMs"
    unit = _probe_unit(s)
    keys = _unit_keys(db, unit)
    r = invoke("list", "--db", db, "--unit", unit, "--format", "json")
    assert r.exit_code == 0, r.stderr
    assert sorted(x["key"] for x in json.loads(r.stdout)) == keys and all(unit in x["units"] for x in json.loads(r.stdout))
    r = invoke("export", "--db", db)
    assert r.exit_code == 0, r.stderr
    exported = json.loads(r.stdout)
    assert len(exported) == total
    assert sorted(x["key"] for x in exported if unit in x["units"]) == keys
    r = invoke("export", "--db", db, "--format", "graphml")
    assert r.exit_code == 0, r.stderr
    assert r.stdout.count("<graph ") == total
    r = invoke("counts", "--db", db, "--format", "json")
    assert r.exit_code == 0 and sum(x["total"] for x in json.loads(r.stdout)) == total
    r = invoke("show", keys[0], "--db", db, "--format", "json")
    assert r.exit_code == 0, r.stderr
    assert unit in json.loads(r.stdout)["units"]
    r = invoke("show", keys[0], "--db", db)
    assert r.exit_code == 0 and f"{unit} on link" in r.stdout


@pytest.mark.parametrize("s", SETS)
def test_verify_finds_no_difference(atlases, fresh, s):
    db = atlases[s]
    total = _sql(db, "SELECT count(*) FROM grms")[0][0]
    r = invoke("verify", "--db", db, "-q")
    assert r.exit_code == 0, r.stdout
    assert r.stdout.strip() == f"verified {total} GRMs: everything stored re-derives"


@pytest.mark.parametrize("s", SETS)
def test_report_draw_design_evaluate_analyze(atlases, fresh, s, tmp_path):
    db = atlases[s]
    unit = _probe_unit(s)
    key = _unit_keys(db, unit)[0]
    r = invoke("report", "--out", tmp_path / "rep", "--db", db, "-q", "--unit", unit)
    assert r.exit_code == 0, r.stderr
    assert key in (tmp_path / "rep" / "data.js").read_text()
    r = invoke("draw", key, "--units", "-o", tmp_path / "d.svg", "--db", db)
    assert r.exit_code == 0, r.stderr
    assert unit in (tmp_path / "d.svg").read_text()  # the unit's caption
    r = invoke("design", "--pattern", "x x / 0 x", "--db", db, "--format", "json", "--fields", "key")
    assert r.exit_code == 0, r.stderr
    assert "no complete" not in r.stderr  # a finished run of any unit set is complete
    rec = json.loads(invoke("show", key, "--db", db, "--format", "json").stdout)
    ratios = sorted({x for row in rec["structure_matrix"] for x in re.findall(r"e_\d+_\d+", " ".join(row))})
    args = [a for i, e in enumerate(ratios) for a in ("--ratio", f"{e}={i + 2}")]
    r = invoke("evaluate", key, "--db", db, "--format", "json", *args)
    assert r.exit_code == 0, r.stderr
    values = {e: i + 2 for i, e in enumerate(ratios)}
    want = [[str(parse(x).subs({sympy.Symbol(k): v for k, v in values.items()})) for x in row] for row in rec["structure_matrix"]]
    assert json.loads(r.stdout)["structure_matrix"] == want
    (tmp_path / "g.json").write_text(json.dumps(rec["graph"]))
    r = invoke("analyze", tmp_path / "g.json", "--db", db, "--format", "json")
    assert r.exit_code == 0, r.stderr
    place = json.loads(r.stdout)["atlas"]
    assert place["in_atlas"] and place["atlas_key"] == key


def test_serve_pages_on_every_unit_set(atlases):
    pytest.importorskip("datasette")
    for s in SETS:
        db = atlases[s]
        key = _unit_keys(db, _probe_unit(s))[0]
        with serving(db) as (base, _):
            try:
                with urllib.request.urlopen(f"{base}/-/grm/{key}", timeout=30) as resp:
                    status, body = resp.status, resp.read().decode()
            except urllib.error.HTTPError as e:
                status, body = e.code, e.read().decode(errors="replace")
        assert status == 200, (s, body[:500])
        assert key in body and _probe_unit(s) in body
