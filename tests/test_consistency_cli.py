"""The commands agree with each other: the same inputs (--example), the same output conventions
(-o -), the same option ranges and forms, messages that say why a filter found nothing, help
and suggestions, singular nouns for one."""
from __future__ import annotations

import json
from pathlib import Path

import atlas
from atlas_helpers import assert_one_line_error, built_db, invoke, ok

EXAMPLES = Path(atlas.__file__).parent / "data" / "examples"
FIG3_RATIOS = ["--ratio", "e_3_9=2", "--ratio", "e_4_8=-3", "--ratio", "e_6_7=5/2", "--ratio", "e_9_6=-1/3",
               "--ratio", "e_8_7=4"]


def test_evaluate_takes_an_example_as_analyze_does():
    by_example = json.loads(ok("evaluate", "--example", "fig3", *FIG3_RATIOS, "--format", "json").stdout)
    by_file = json.loads(ok("evaluate", EXAMPLES / "fig3.json", *FIG3_RATIOS, "--format", "json").stdout)
    assert by_example["structure_matrix"] == by_file["structure_matrix"] and by_example["target"] == "fig3"
    assert len(by_example["structure_matrix"]) == 3
    r = invoke("evaluate", "--example", "fig3", EXAMPLES / "fig3.json", *FIG3_RATIOS)
    assert r.exit_code == 2 and "not both" in r.stderr
    r = invoke("evaluate", *FIG3_RATIOS)
    assert r.exit_code == 2 and "--example" in r.stderr


def test_draw_to_stdout():
    svg = ok("draw", "--example", "fig1", "-o", "-").stdout_bytes
    assert svg.startswith(b"<?xml") and b"</svg>" in svg and b"wrote" not in svg
    png = ok("draw", "--example", "fig1", "-o", "-", "--format", "png").stdout_bytes
    assert png.startswith(b"\x89PNG\r\n\x1a\n")


def test_jump_over_is_the_list_and_jump_over_capable_the_flag(tmp_path_factory, tmp_path):
    db = built_db(tmp_path_factory, 3, 9)
    listed = json.loads(ok("list", "--db", db, "--format", "json", "--fields", "key,jump_over_capable").stdout)
    exported = {r["key"]: r for r in json.loads(ok("export", "--db", db, "--format", "json").stdout)}
    assert sum(r["jump_over_capable"] for r in listed) == 4
    for r in listed:
        e = exported[r["key"]]
        assert r["jump_over_capable"] is e["jump_over_capable"] is bool(e["jump_over"]) and isinstance(e["jump_over"], list)
    capable = next(r["key"] for r in listed if r["jump_over_capable"])
    shown = json.loads(ok("show", capable, "--db", db, "--format", "json").stdout)
    assert shown["jump_over_capable"] is True and shown["jump_over"] == exported[capable]["jump_over"]
    f = tmp_path / "g.json"
    f.write_text(json.dumps(shown["graph"]))
    analyzed = json.loads(ok("analyze", f, "--format", "json").stdout)
    assert analyzed["jump_over_capable"] is True and analyzed["jump_over"] == shown["jump_over"]
    counts = json.loads(ok("counts", "--db", db, "--format", "json").stdout)
    assert sum(c["jump_over_capable"] for c in counts) == 4 and all("jump_over" not in c for c in counts)
    designed = json.loads(ok("design", "--pattern", "x x x / 0 x x / 0 0 x", "--db", db, "--format", "json",
                             "--fields", "key,jump_over").stdout)
    assert designed and all(isinstance(m["jump_over"], list) for m in designed)


def test_bare_command_prints_help_and_exits_0():
    r = invoke()
    assert r.exit_code == 0 and r.stderr == ""
    assert r.stdout.startswith("Usage: ") and "Commands:" in r.stdout and "analyze" in r.stdout


def test_unknown_command_suggests_the_near_ones():
    assert "did you mean 'list'?" in assert_one_line_error(invoke("lst"), "no such command 'lst'")
    assert "did you mean 'export'?" in assert_one_line_error(invoke("exp"), "no such command 'exp'")
    assert "did you mean 'verify'?" in assert_one_line_error(invoke("verfy"), "no such command")
    assert "did you mean" not in assert_one_line_error(invoke("zzzz"), "no such command 'zzzz'", "--help")


def test_one_is_singular(tmp_path, tmp_path_factory):
    one = tmp_path / "one.json"  # 1 DOF, 3 links: one gear pair
    one.write_text(json.dumps({"primary": [0, 1], "inputs": [2], "turning_pairs": [[0, 1, "a"], [0, 2, "b"]],
                               "gear_pairs": [[2, 1]]}))
    assert "3 links, 1 gear pair\n" in ok("analyze", one).stdout
    two = tmp_path / "two.json"
    two.write_text(json.dumps({"primary": [0, 1], "inputs": [1, 2], "turning_pairs": [[0, 1, "a"], [0, 2, "b"]],
                               "gear_pairs": [[2, 1]]}))
    assert_one_line_error(invoke("analyze", two), "a 1-DOF GRM needs 1 input, got 2")
    short = tmp_path / "short.json"
    short.write_text(json.dumps({"primary": [0, 1], "inputs": [1], "turning_pairs": [[0]], "gear_pairs": []}))
    assert_one_line_error(invoke("analyze", short), "expected [pivot, link, axis] (3 items), got 1 item")
    r = invoke("evaluate", one, "--ratio", "e_1_2=3", "--torque", "1,2")
    assert_one_line_error(r, "--torque needs 1 value (one per input [2]), got 2")
    db = tmp_path / "a.sqlite"
    out = ok("enumerate", "--dof", "1", "--max-links", "2", "--db", db).stdout
    assert "1 candidate," in out and "1 distinct GRM (" in out
    assert ok("list", "--db", db).stderr == "1 GRM\n"
    assert ok("verify", "--db", db).stdout.startswith("verified 1 GRM:")
    assert_one_line_error(invoke("list", "--db", db, "--pattern", "x", "--dof", "2"), "--pattern has 1 row but --dof is 2")
    assert ok("design", "--pattern", "x x x / 0 x x / 0 0 x", "--db", built_db(tmp_path_factory, 3, 9),
              "--max-links", "7").stdout.startswith("1 GRM realises")


def test_one_links_range_and_one_dof_form(tmp_path_factory):
    db = built_db(tmp_path_factory, 3, 9)
    for cmd in (["list", "--db", db], ["export", "--db", db], ["verify", "--db", db], ["report", "--out", "r", "--db", db],
                ["design", "--pattern", "x", "--db", db], ["enumerate", "--dof", "1", "--db", db]):
        for opt in ("--max-links", "--links"):
            if opt == "--links" and cmd[0] in ("design", "enumerate"):
                continue
            for bad in ("1", "41"):
                assert_one_line_error(invoke(*cmd, opt, bad), f"'{opt}'", "2<=x<=40")
    assert ok("list", "--db", db, "--max-links", "40").stderr == "49 GRMs\n"
    pat = ("design", "--pattern", "x x x / 0 x x / 0 0 x", "--db", db, "--format", "json")
    want = ok(*pat).stdout
    assert json.loads(want) and ok(*pat, "--dof", "3").stdout == ok(*pat, "--dof", "2-3").stdout == want
    assert_one_line_error(invoke(*pat, "--dof", "1-2"), "--pattern has 3 rows but --dof is 1-2")
    assert_one_line_error(invoke(*pat, "--dof", "x"), "--dof must be N or N-M")


def test_design_limit_stops_early_with_the_same_order(tmp_path_factory, monkeypatch):
    from atlas import design as D
    from atlas.pattern import parse_pattern
    from atlas.store import atlas as A
    from atlas.store.db import open_store

    store = open_store(str(built_db(tmp_path_factory, 3, 9)))
    recs = [A.row_to_record(r) for r in A.query(store, A.Filters(dof=(3,)))]
    store.close()
    pat = parse_pattern("x x x / 0 x x / 0 * x")
    full = D.design(recs, pat)
    assert len(full) > 5 and [m.record.links for m in full] == sorted(m.record.links for m in full)
    calls = []
    real = D.match_record
    monkeypatch.setattr(D, "match_record", lambda r, p: calls.append(r.key) or real(r, p))
    for n in range(1, len(full) + 2):
        calls.clear()
        got, found, complete = D.design_first(recs, pat, n)
        assert [m.record.key for m in got] == [m.record.key for m in full[:n]]
        assert [m.conditions for m in got] == [m.conditions for m in full[:n]]
        size = full[min(n, len(full)) - 1].record.links
        assert complete == (size == recs[-1].links)
        if not complete:  # matched only up to the size of the n-th match
            assert len(calls) == sum(r.links <= size for r in recs) < len(recs) and found >= n


def test_list_and_analyze_say_what_the_atlas_lacks(tmp_path_factory):
    db = built_db(tmp_path_factory, 3, 9)
    r = ok("list", "--db", db, "--pattern", "x x x / 0 0 x / 0 x 0")
    assert r.stderr.splitlines() == [
        "grm-atlas: note: --pattern matches structural zeros only: `grm-atlas design --pattern 'x x x / 0 0 x / 0 x 0'` "
        "also finds the GRMs whose entries gear-ratio conditions make zero", "0 GRMs"]
    designed = json.loads(ok("design", "--pattern", "x x x / 0 0 x / 0 x 0", "--db", db, "--format", "json").stdout)
    assert len(designed) > 0  # what list cannot find
    assert "structural zeros only" in ok("list", "--help").stdout
    assert ok("list", "--db", db, "--pattern", "x x x / x x x / x x x").stderr == "0 GRMs\n"  # no 0: nothing to say
    r = ok("list", "--db", db, "--dof", "4")
    assert r.stderr.splitlines() == ["grm-atlas: note: the atlas holds no complete 4-DOF enumeration: run "
                                     "`grm-atlas enumerate --dof 4 --max-links 10`", "0 GRMs"]
    r = ok("list", "--db", db, "--dof", "3", "--max-links", "11")
    assert r.stderr.splitlines()[0] == ("grm-atlas: note: the atlas holds 3-DOF GRMs only up to 9 links: run "
                                        "`grm-atlas enumerate --dof 3 --max-links 11` to search up to 11")
    assert ok("list", "--db", db, "--dof", "3").stderr == "49 GRMs\n"
    one = built_db(tmp_path_factory, 1, 4)
    r = ok("analyze", "--example", "fig1", "--db", one)
    assert ("grm-atlas: note: the atlas holds no complete 3-DOF enumeration: run "
            "`grm-atlas enumerate --dof 3 --max-links 9`") in r.stderr.splitlines()
    r = ok("analyze", "--example", "fig1", "--db", db)
    assert "note" not in r.stderr and "atlas: in the atlas" in r.stdout
