"""`verify` re-derives everything stored: a clean atlas passes, and each kind of
damage is caught and named (which GRM, which entry as "joint r, input i", which decomposition,
which run), with exit 1. `counts`, `list` and `verify` warn on stderr about an interrupted or
running run that no later finished run covers."""
from __future__ import annotations

import json

import pytest

from atlas.store import atlas as A
from atlas.store.db import open_store

from atlas_helpers import built_db, copy_db, invoke, ok, sql, _isolated, db310


@pytest.fixture
def db(db310, tmp_path):
    return copy_db(db310, tmp_path)


def failing(db, *extra) -> list[str]:
    """verify's problem lines (it must exit 1 and say how many)."""
    r = invoke("verify", "--db", db, *extra)
    assert r.exit_code == 1, (r.exit_code, r.stdout, r.stderr)
    lines = r.stdout.splitlines()
    assert lines[-1].endswith(f"{len(lines) - 1} with differences")
    return lines[:-1]


def one_grm(db, where: str, params=()):
    return sql(db, f"SELECT id, key, graph, dof FROM grms WHERE {where} ORDER BY id LIMIT 1", params)[0]


def test_a_clean_atlas_verifies(db310):
    n = sql(db310, "SELECT COUNT(*) FROM grms")[0][0]
    r = ok("verify", "--db", db310, "-q")
    assert r.stdout == f"verified {n} GRMs: everything stored re-derives\n"
    assert r.stderr == ""  # a finished run: no warning (and -q: no progress bar)


def test_deleted_decomposition_is_missing(db):
    # a jointed composition of a GRM that also has an all-disjointed one: the jointed flag still agrees
    gid, key, _, _ = one_grm(db, "id IN (SELECT grm_id FROM decompositions GROUP BY grm_id HAVING COUNT(DISTINCT all_disjointed) = 2)")
    did, text = sql(db, "SELECT id, text FROM decompositions WHERE grm_id = ? AND NOT all_disjointed ORDER BY id LIMIT 1", (gid,))[0]
    sql(db, "DELETE FROM decompositions WHERE id = ?", (did,))
    lines = failing(db)
    assert lines[0].startswith(f"{key}: ")
    assert "decomposition missing: " in lines[0]
    # the run's count of decompositions is not what is checked: the GRM itself names the gap
    assert len([x for x in lines if x.startswith(key)]) == 1


def test_deleted_only_disjointed_decomposition_flips_jointed(db):
    gid, key, _, _ = one_grm(db, "id IN (SELECT grm_id FROM decompositions GROUP BY grm_id HAVING COUNT(DISTINCT all_disjointed) = 2 "
                                 "AND SUM(all_disjointed) = 1)")
    sql(db, "DELETE FROM decompositions WHERE grm_id = ? AND all_disjointed", (gid,))
    line = failing(db)[0]
    assert line.startswith(key) and "jointed flag is false, its decompositions say true" in line
    assert "decomposition missing" in line


def test_flipped_jump_over_flag(db):
    gid, key, graph, _ = one_grm(db, "jump_over_capable")
    sql(db, "UPDATE grms SET jump_over_capable = 0 WHERE id = ?", (gid,))
    assert failing(db)[0] == f"{key}: jump-over flag is false, recomputed true"
    gid2, key2, _, _ = one_grm(db, "NOT jump_over_capable")
    sql(db, "UPDATE grms SET jump_over_capable = 1 WHERE id = ?", (gid2,))
    lines = failing(db)
    assert f"{key2}: jump-over flag is true, recomputed false" in lines


def test_deleted_jump_over_record(db):
    gid, key, graph, _ = one_grm(db, "jump_over_capable")
    joint, inp, data = sql(db, "SELECT joint, input, data FROM jump_overs WHERE grm_id = ? ORDER BY ordinal LIMIT 1", (gid,))[0]
    sql(db, "DELETE FROM jump_overs WHERE grm_id = ? AND joint = ? AND input = ?", (gid, joint, inp))
    line = failing(db)[0]
    assert line.startswith(key) and "jump-over records differ from the recomputed ones" in line
    assert f"missing joint {joint}, input {inp}: {json.loads(data)['condition']}" in line


def test_edited_matrix_entry_names_joint_and_input(db):
    gid, key, graph, n = one_grm(db, "jointed")
    inputs = json.loads(graph)["inputs"]
    row, col, expr = sql(db, "SELECT row, col, expr FROM matrix_entries WHERE grm_id = ? AND expr != '0' AND row > 1 ORDER BY row, col LIMIT 1", (gid,))[0]
    sql(db, "UPDATE matrix_entries SET expr = ? WHERE grm_id = ? AND row = ? AND col = ?", (f"2*{expr}", gid, row, col))
    line = failing(db)[0]
    where = f"joint {row}, input {inputs[col]}"
    assert line.startswith(f"{key}: ")
    assert f"the entry of {where} differs from Tsai's solution" in line
    assert f"the entry of {where} differs from its unit-by-unit evaluation" in line
    # a deleted entry is named as missing (it would read back as 0)
    sql(db, "DELETE FROM matrix_entries WHERE grm_id = ? AND row = ? AND col = ?", (gid, row, col))
    assert f"matrix entries missing at {where}" in failing(db)[0]


def test_entry_class_and_canonical_text(db):
    gid, key, graph, _ = one_grm(db, "id IN (SELECT grm_id FROM matrix_entries WHERE cls = 'can_vanish')")
    inputs = json.loads(graph)["inputs"]
    row, col, expr = sql(db, "SELECT row, col, expr FROM matrix_entries WHERE grm_id = ? AND cls = 'can_vanish' LIMIT 1", (gid,))[0]
    sql(db, "UPDATE matrix_entries SET cls = 'monomial' WHERE grm_id = ? AND row = ? AND col = ?", (gid, row, col))
    assert f"the entry of joint {row}, input {inputs[col]} has class monomial, recomputed can_vanish" in failing(db)[0]


def test_wrong_key(db):
    gid, key, _, _ = one_grm(db, "1")
    sql(db, "UPDATE grms SET key = ? WHERE id = ?", ("0" * 24, gid))
    line = failing(db)[0]
    assert line.startswith("000000000000000000000000: its graph gives key " + key)
    assert "not this GRM" in line  # every decomposition composes to the real key


def test_edited_link_mapping(db):
    did, data = sql(db, "SELECT id, data FROM decompositions ORDER BY id LIMIT 1")[0]
    key = sql(db, "SELECT key FROM grms g JOIN decompositions d ON d.grm_id = g.id WHERE d.id = ?", (did,))[0][0]
    d = json.loads(data)
    pl = d["mtls"][0]["placements"][0]
    a, b = sorted(pl["links"])[:2]
    pl["links"][a], pl["links"][b] = pl["links"][b], pl["links"][a]
    from atlas.store.db import dumps

    sql(db, "UPDATE decompositions SET data = ? WHERE id = ?", (dumps(d), did))
    line = failing(db)[0]
    assert line.startswith(key) and "digest does not match its data" in line
    assert "link mapping, inputs or text differ from its recomposition" in line


def test_run_counts(db):
    (rid, stats), = sql(db, "SELECT id, stats FROM runs")
    s = json.loads(stats)
    # a GRM gone entirely (with all its rows): only the run's counts can tell
    gid, key, _, _ = one_grm(db, "1")
    for t in ("matrix_entries", "decompositions", "grm_units", "jump_overs"):
        sql(db, f"DELETE FROM {t} WHERE grm_id = ?", (gid,))
    sql(db, "DELETE FROM grms WHERE id = ?", (gid,))
    lines = failing(db)
    assert lines == [
        f"run {rid} (grm-atlas enumerate --dof 3 --max-links 10): recorded {s['new']} new GRMs, {s['new'] - 1} GRMs name it as their first run",
        f"run {rid} (grm-atlas enumerate --dof 3 --max-links 10): recorded {s['distinct']} distinct GRMs, the atlas holds {s['distinct'] - 1} in its scope",
    ]
    # with a filter, the runs are not checked (the filtered GRMs all agree)
    assert ok("verify", "--db", db, "--links", "9").exit_code == 0


def test_incomplete_runs_warn(db, tmp_path):
    sql(db, "UPDATE runs SET status = 'interrupted'")
    for cmd in (["counts"], ["list"], ["verify"]):
        r = ok(*cmd, "--db", db)
        assert r.stderr.startswith("grm-atlas: warning: the atlas may be incomplete: run 1 "
                                   "(grm-atlas enumerate --dof 3 --max-links 10) is interrupted"), (cmd, r.stderr)
        assert sum("warning" in x for x in r.stderr.splitlines()) == 1
    store = open_store(str(db))
    with store.session() as s:
        assert [(r.id, r.status) for r in A.incomplete_runs(s)] == [(1, "interrupted")]
    # a run still marked running (killed, or writing now) is named too
    sql(db, "UPDATE runs SET status = 'running'")
    assert "run 1 (grm-atlas enumerate --dof 3 --max-links 10) is running" in ok("counts", "--db", db).stderr
    # a smaller finished run does not cover it; the same command run again does
    ok("enumerate", "--dof", "3", "--max-links", "9", "--db", db, "--quiet")
    assert "run 1 " in ok("counts", "--db", db).stderr
    ok("enumerate", "--dof", "3", "--max-links", "10", "--db", db, "--quiet")
    assert ok("counts", "--db", db).stderr == ""
    with store.session() as s:
        assert A.incomplete_runs(s) == []
    store.close()
