"""Gear trains with sizes: modules of a series, centre distances in mm shared by pairs of different
modules, fixed link lengths, idler teeth, planets, the work bound and Ctrl-C. Every design is
re-checked here from its JSON alone, by rules written apart from atlas.gears."""
import json
import os
import signal
import subprocess
import sys
import time
from fractions import Fraction
from pathlib import Path

import pytest

from atlas_helpers import assert_one_line_error, invoke, ok

ROOT = Path(__file__).resolve().parent.parent
FIG3 = "x x x / 0 0 x / 0 x 0"
ISO54 = {Fraction(x) for x in "1 1.25 1.5 2 2.5 3 4 5 6 8 10 12 16 20 25 32 40 50".split()}


def F(x) -> Fraction:
    return Fraction(str(x))


def gears(*args) -> dict:
    return json.loads(ok("gears", *args, "--format", "json", "-q").stdout)


def cycles(edges):
    """Simple cycles of a small graph given as {(u, v): id}: brute force over edge subsets."""
    import itertools

    ids = list(edges)
    out = []
    for r in range(3, len(ids) + 1):
        for sub in itertools.combinations(ids, r):
            deg = {}
            for u, v in sub:
                deg[u] = deg.get(u, 0) + 1
                deg[v] = deg.get(v, 0) + 1
            if all(d == 2 for d in deg.values()) and len(deg) == r:
                # connected: walk it
                adj = {}
                for u, v in sub:
                    adj.setdefault(u, []).append(v)
                    adj.setdefault(v, []).append(u)
                seen, stack = set(), [sub[0][0]]
                while stack:
                    x = stack.pop()
                    if x not in seen:
                        seen.add(x)
                        stack.extend(adj[x])
                if len(seen) == r:
                    out.append([edges[e] for e in sub])
    return out


def recheck(out: dict, design: dict, lengths=None, series=ISO54, planets=1, z_min=18, ring_min=34):
    """The sizes of one design from its JSON: modules, centre distances, idler chains, lengths,
    closure of each carrier, undercut and ring limits, planet assembly."""
    groups = {g["group"]: g for g in out["train"]["groups"]}
    gsize = {g["group"]: g for g in design["groups"]}
    by_group = {}
    for p in design["pairs"]:
        by_group.setdefault(p["group"], []).append(p)
        m = F(p["module"])
        assert m in series
        nj, nk = p["teeth"]
        if p["kind"] == "bevel":
            assert p["idlers"] == 0 and gsize[p["group"]]["kind"] == "bevel"
            continue
        assert gsize[p["group"]]["kind"] == "spur"
        a = F(gsize[p["group"]]["centre_distance_mm"])
        assert a > 0
        ring = p.get("ring")
        if p["kind"] == "internal":
            big, small = (nj, nk) if ring == p["pair"][0] else (nk, nj)
            assert big >= ring_min and big - small >= 12 and small >= z_min
        else:
            assert min(nj, nk) >= z_min
        assert len(p["idler_teeth"]) == p["idlers"] and all(t >= z_min for t in p["idler_teeth"])
        if p["idlers"] == 0:
            c = nj + nk if p["kind"] == "external" else abs(nj - nk)
            assert m * c / 2 == a, (p, a)
        else:
            i = p["idler_teeth"][0]
            n = p["idlers"]
            if p["kind"] == "external":
                assert a <= m * (nj + nk) / 2 + n * m * i  # the chain reaches
                assert a >= m * (nj + 2 + nk + 2) / 2  # the end gears do not touch
            else:
                big, small = (nj, nk) if ring == p["pair"][0] else (nk, nj)
                assert a + m * (small + 2) / 2 <= m * (big - 2) / 2  # the pinion inside the ring
                assert m * (big - small) / 2 - n * m * i <= a
                assert big - i >= 12
    # a gear has one module: every pair it serves
    for g in design["gears"]:
        mods = {F(p["module"]) for p in design["pairs"] if p["pair"] in g["pairs"]}
        assert mods == {F(g["module"])}
    # fixed lengths met exactly
    for (carrier, axes), mm in (lengths or {}).items():
        gi = [g["group"] for g in groups.values() if g["carrier"] == carrier and g["axes"] == sorted(axes)][0]
        assert F(gsize[gi]["centre_distance_mm"]) == F(mm)
    # closure: on one carrier no centre distance of a cycle of parallel axes exceeds the others' sum
    per_carrier = {}
    for gi, g in groups.items():
        if gsize[gi]["kind"] == "spur":
            per_carrier.setdefault(g["carrier"], {})[tuple(g["axes"])] = gi
    for edges in per_carrier.values():
        for cyc in cycles(edges):
            ds = [F(gsize[g]["centre_distance_mm"]) for g in cyc]
            assert all(2 * d <= sum(ds) for d in ds)
    # planets: a planet gear meshing a sun and a ring assembles equally spaced iff N | Z_s + Z_r
    if planets > 1:
        for pl in out["train"]["planet_links"]:
            mine = [g for g in design["gears"] if g["link"] == pl["link"]]
            if len(mine) == 1 and len(mine[0]["pairs"]) == 2:
                others = []
                for p in design["pairs"]:
                    if p["pair"] in mine[0]["pairs"]:
                        j, k = p["pair"]
                        other = p["teeth"][1] if j == pl["link"] else p["teeth"][0]
                        others.append((other, p["kind"]))
                (za, ka), (zb, kb) = others
                total = za + zb if (ka == "internal") != (kb == "internal") else za - zb
                if ka != "bevel":
                    assert total % planets == 0


# ----------------------------------------------------------------------------- Fig. 3d


def test_fig3_paper_geometry_two_modules_and_no_idler():
    """Carriers 2 spur and 5 bevel, link 6 one bevel gear: [7,8] and [9,3] share link 2's length
    with two modules and no idler (one module needs an idler or a ring over 100 teeth)."""
    out = gears("--example", "fig3", "--pattern", FIG3, "--share", "6:7,9", "--bevel", "5:a,d", "--spur", "2:a,b",
                "--max-idlers", "0", "--limit", "3")
    assert out["designs"]
    two = False
    for d in out["designs"]:
        recheck(out, d)
        pairs = {tuple(p["pair"]): p for p in d["pairs"]}
        assert d["idlers"] == 0
        assert pairs[(7, 6)]["kind"] == pairs[(6, 9)]["kind"] == "bevel"
        assert F(d["ratios"]["e_6_7"]) * F(d["ratios"]["e_9_6"]) == -1  # Eq. (38) always holds
        assert F(d["ratios"]["e_8_7"]) == -F(d["ratios"]["e_3_9"])  # Eq. (39) with the differential
        two |= pairs[(7, 8)]["module"] != pairs[(9, 3)]["module"]
        assert F(d["structure_matrix"][1][1]) == 0
    assert two
    # one module: no idler-free design within 18-100 teeth ...
    r = invoke("gears", "--example", "fig3", "--pattern", FIG3, "--share", "6:7,9", "--bevel", "5:a,d", "--spur", "2:a,b",
               "--max-idlers", "0", "--modules", "1")
    assert_one_line_error(r, "idlers")
    # ... and with one idler the sign flips in one pair (the paper's two idlers keep it)
    out = gears("--example", "fig3", "--pattern", FIG3, "--share", "6:7,9", "--bevel", "5:a,d", "--spur", "2:a,b",
                "--modules", "1", "--limit", "2")
    for d in out["designs"]:
        recheck(out, d, series={Fraction(1)})
        assert d["idlers"] == 1


def test_the_issue_two_module_design_is_admitted():
    """[7,8] 20:60 at m = 1 and [9,3] 32:96 (ring on 3) at m = 1.25: both 40 mm; fixing link 2 at
    40 mm and those teeth, the search finds it."""
    out = gears("--example", "fig3", "--pattern", FIG3, "--share", "6:7,9", "--bevel", "5:a,d", "--spur", "2:a,b",
                "--max-idlers", "0", "--length", "2=40", "--limit", "20")
    seen = set()
    for d in out["designs"]:
        recheck(out, d, lengths={(2, ("a", "b")): 40})
        pairs = {tuple(p["pair"]): p for p in d["pairs"]}
        seen.add((tuple(pairs[(7, 8)]["teeth"]), pairs[(7, 8)]["module"], tuple(pairs[(9, 3)]["teeth"]), pairs[(9, 3)]["module"]))
    assert out["designs"] and all(F(d["groups"][0]["centre_distance_mm"]) == 40 for d in out["designs"])
    assert any(m1 != m2 for _t1, m1, _t2, m2 in seen)


@pytest.mark.parametrize("length", ["2=62.5", "2:a,b=36", "3=27"])
def test_fixed_lengths_are_met_exactly(length):
    out = gears("--example", "fig3", "--pattern", FIG3, "--bevel", "5:a,d", "--length", length, "--limit", "2")
    spec, mm = length.split("=")
    key = (2, ("a", "b")) if spec.startswith("2") else (3, ("b", "c"))
    for d in out["designs"]:
        recheck(out, d, lengths={key: mm})


def test_planets_assemble():
    out = gears("--example", "fig3", "--pattern", FIG3, "--spur", "5:a,d", "--planets", "3", "--limit", "3")
    assert out["options"]["planets"] == 3
    for d in out["designs"]:
        assert d["planets"] == 3
        recheck(out, d, planets=3)


# ----------------------------------------------------------------------------- impossible requests


@pytest.mark.parametrize("args,needles", [
    (["--length", "2=40.1"], ["--length 2=40.1", "multiples of"]),
    (["--length", "4=40"], ["--length 4=40", "link 4"]),
    (["--length", "2:a,c=40"], ["--length", "no gear pairs"]),
    (["--length", "2=x"], ["--length"]),
    (["--length", "2=" + "9" * 5000], ["--length", "characters"]),
    (["--length", "2=5"], ["--length"]),
    (["--modules", "7", "--length", "2=40"], ["--length"]),
    (["--modules", "0.001"], ["--modules"]),
    (["--spur", "5:a,d", "--length", "5:a,d=20", "--planets", "12"], ["--planets 12"]),
    (["--pressure-angle", "50"], ["--pressure-angle"]),
    (["--shaft-angle", "abc"], ["--shaft-angle"]),
    (["--bevel", "2:a,b", "--length", "2=40"], ["--bevel"]),
    (["--teeth", "1" * 10000], ["--teeth", "characters"]),
])
def test_impossible_requests_one_line(args, needles):
    assert_one_line_error(invoke("gears", "--example", "fig3", "--pattern", FIG3, *args), *needles)


# ----------------------------------------------------------------------------- the exact checker


def _one_design(**opts):
    from atlas.canonical import analyse
    from atlas.gears.model import train_of
    from atlas.gears.solve import Options, search, specs_for_pattern
    from atlas.kinematics import tsai_matrix
    from atlas.model import load_example
    from atlas.pattern import parse_pattern

    grm = load_example("fig3")
    st = analyse(grm)
    A = tsai_matrix(st)
    train = train_of(st)
    specs = specs_for_pattern(A, list(grm.inputs), parse_pattern(FIG3))
    o = Options(limit=1, geometry=((0, False), (1, True), (2, False)), max_idlers=0, **opts)
    return train, A, specs[0], o, search(train, A, specs, o).found[0].design


def test_the_exact_check_rejects_wrong_sizes():
    import dataclasses

    from atlas.gears.check import check_design

    train, A, spec, opts, d = _one_design(lengths=((0, Fraction(40)),))
    assert all(check_design(train, A, spec, opts, d).values())
    pd = d.pairs[0]
    odd = dataclasses.replace(d, pairs=(dataclasses.replace(pd, module=Fraction(7, 5)),) + d.pairs[1:])
    assert not check_design(train, A, spec, opts, odd)["modules"]
    moved = dataclasses.replace(d, centre_distances={**d.centre_distances, 0: d.centre_distances[0] + Fraction(1, 8)})
    res = check_design(train, A, spec, opts, moved)
    assert not res["centre_distances"] and not res["lengths"]


# ----------------------------------------------------------------------------- Ctrl-C and the work bound


def test_ctrl_c_exits_130_and_prints_no_design():
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.Popen([sys.executable, "-m", "atlas.cli", "gears", "--example", "fig3", "--pattern", FIG3,
                          "--per-geometry", "--limit", "1000", "--work", "600", "--format", "json"],
                         cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(4)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert out == ""
    assert len(err.strip().splitlines()) == 1


def test_the_work_bound_is_reported():
    out = gears("--example", "fig3", "--pattern", FIG3, "--limit", "1000", "--work", "1")
    assert out["count"]["exact"] is False
    assert any("work bound" in n for n in out["notes"])
    r = ok("gears", "--example", "fig3", "--pattern", FIG3, "--limit", "1000", "--work", "1")
    assert "work bound" in r.stderr


# ----------------------------------------------------------------------------- atlas GRMs


@pytest.fixture(scope="module")
def small_atlases(tmp_path_factory):
    from atlas_helpers import built_db

    return {2: built_db(tmp_path_factory, 2, 8), 3: built_db(tmp_path_factory, 3, 9), 4: built_db(tmp_path_factory, 4, 13)}


@pytest.mark.parametrize("dof,pattern", [
    (2, "x x / 0 x"), (2, "x 0 / x x"), (3, "x x x / 0 0 x / 0 x 0"), (3, "x x x / 0 x x / 0 0 x"), (4, None)])
def test_atlas_designs_pass_every_check_again(small_atlases, dof, pattern):
    """Designs for atlas GRMs of 2 to 4 DOF and several patterns: the sizes re-checked from the
    JSON here, the physical checks run again on the JSON alone (atlas.gears.physics, which the
    search does not import), and the structure matrix meets the pattern."""
    from atlas.gears.physics import physical_checks
    from atlas.model import GRM

    db = str(small_atlases[dof])
    if pattern is None:  # a jump-over of the first jump-over capable GRM
        listed = json.loads(ok("list", "--jump-over", "--dof", dof, "--db", db, "--format", "json", "--limit", "1").stdout)
        rec = json.loads(ok("show", listed[0]["key"], "--db", db, "--format", "json").stdout)
        jo = rec["jump_over"][0]
        keys, request = [listed[0]["key"]], ["--jump-over", f"{jo['joint']}:{jo['input']}"]
    else:
        found = json.loads(ok("design", "--pattern", pattern, "--db", db, "--format", "json", "--limit", "2").stdout)
        keys, request = [m["key"] for m in found], ["--pattern", pattern]
    assert keys
    checked = 0
    for key in keys:
        r = invoke("gears", key, *request, "--db", db, "--limit", "2", "--format", "json", "-q")
        if r.exit_code == 2:  # no design within the bounds: one line, said why
            assert_one_line_error(r)
            continue
        out = json.loads(r.stdout)
        grm = GRM.from_json(out["grm"])
        for d in out["designs"]:
            recheck(out, d)
            assert all(d["checks"].values())
            again = physical_checks(grm, out["train"], d, d["geometry"], out["options"])
            assert again and all(again.values()), again
            rows = pattern.split("/") if pattern else None
            if rows:
                cols = [out["inputs"].index(c) for c in d["columns"]]
                for i, row in enumerate(rows):
                    for pc, v in enumerate(row.split()):
                        assert (F(d["structure_matrix"][i][cols[pc]]) == 0) == (v == "0")
            checked += 1
    assert checked


def test_draw_writes_one_drawing_per_design(tmp_path):
    import xml.etree.ElementTree as ET

    out = tmp_path / "out"
    r = ok("gears", "--example", "fig3", "--pattern", FIG3, "--bevel", "5:a,d", "--spur", "2:a,b", "--max-idlers", "0",
           "--limit", "2", "--draw", out, "-q")
    assert sorted(p.name for p in out.iterdir()) == ["design-1.svg", "design-2.svg"]
    for p in out.iterdir():
        root = ET.fromstring(p.read_text())
        assert root.tag.endswith("svg")
        assert "z=40" in p.read_text() and "m=3" in p.read_text()  # the ring 9 of the two-module design
    assert "wrote 2 drawings" in r.stderr
    # the same JSON saved and drawn again gives the same drawing
    saved = tmp_path / "saved.json"
    saved.write_text(ok("gears", "--example", "fig3", "--pattern", FIG3, "--bevel", "5:a,d", "--spur", "2:a,b",
                        "--max-idlers", "0", "--limit", "2", "--format", "json", "-q").stdout)
    ok("draw", saved, "--design", "1", "-o", tmp_path / "again.svg")
    assert (tmp_path / "again.svg").read_text() == (out / "design-1.svg").read_text()


def test_warned_designs_rank_after_the_others():
    """A design with a warning (near-locked, a gain above --max-gain) comes after every design
    without one that the search found, whatever its teeth: here a hook warns of every design
    whose [8,4] is not 18:18."""
    from atlas.canonical import analyse
    from atlas.gears.model import train_of
    from atlas.gears.solve import Options, search, specs_for_pattern
    from atlas.kinematics import tsai_matrix
    from atlas.model import load_example
    from atlas.pattern import parse_pattern

    grm = load_example("fig3")
    st = analyse(grm)
    A, train = tsai_matrix(st), train_of(st)
    specs = specs_for_pattern(A, list(grm.inputs), parse_pattern(FIG3))

    def warn(d):
        if d.pairs[4].teeth != (18, 18):
            d.warnings = ["a warning"]

    res = search(train, A, specs, Options(limit=8, modules=(Fraction(1),), max_idlers=0), physical=warn)
    flags = [bool(f.design.warnings) for f in res.found]
    assert flags == sorted(flags) and True in flags and False in flags
    assert [f.design.rank for f in res.found] == list(range(1, len(res.found) + 1))
    # and the CLI flags a gain above --max-gain; pitch diameters are m N
    out = gears("--example", "fig3", "--pattern", FIG3, "--gain", "2,9=3/2", "--max-gain", "1", "--limit", "1")
    (d,) = out["designs"]
    assert d["warnings"] and F(d["structure_matrix"][1][2]) == Fraction(3, 2), d["warnings"]
    for p in d["pairs"]:
        assert [F(x) for x in p["diameters_mm"]] == [F(p["module"]) * n for n in p["teeth"]]
