"""Gear-train design: `grm-atlas gears`. Every returned design is re-checked here
independently of atlas.gears: the structure matrix through `grm-atlas evaluate`, the gear rules
from the canonical graph (atlas.canonical) and the design's own numbers."""
import json
from fractions import Fraction
from pathlib import Path

import pytest

from atlas.canonical import analyse
from atlas.model import GRM, load_example

from atlas_helpers import assert_one_line_error, built_db, invoke, ok

FIG = Path(__file__).resolve().parent.parent / "atlas" / "data" / "examples"
FIG3_PATTERN = "x x x / 0 0 x / 0 x 0"
PAPER_FIG3 = ["--share", "6:7,9", "--bevel", "5:a,d", "--spur", "2:a,b", "--spur", "3:b,c"]


def F(s) -> Fraction:
    return Fraction(s)


def det(M):
    """Exact determinant by cofactor expansion (independent of atlas.kinematics)."""
    if len(M) == 1:
        return M[0][0]
    return sum((-1) ** c * M[0][c] * det([row[:c] + row[c + 1:] for row in M[1:]]) for c in range(len(M)) if M[0][c])


def groups_of(grm: GRM):
    """(carrier, {axes}) and the axis of each gear, from the canonical form."""
    st = analyse(grm)
    out = {}
    for c in st.circuits:
        aj, ak = st.plabel[c.path_j[0][0]], st.plabel[c.path_k[0][0]]
        out[(c.j, c.k)] = (c.carrier, aj, ak)
    return out


def gears_json(*args):
    r = ok("gears", *args, "--format", "json")
    return json.loads(r.stdout)


def check_independently(grm: GRM, target: str, design: dict, zeros, nonzero, teeth=(18, 100), max_idlers=2, db=None):
    """The design's gears obey the model and `evaluate` shows the required matrix."""
    geo = groups_of(grm)
    ratios = {}
    by_pair = {}
    for p in design["pairs"]:
        j, k = p["pair"]
        nj, nk = p["teeth"]
        assert (j, k) in geo
        carrier, aj, ak = geo[(j, k)]
        assert p["carrier"] == carrier and p["axes"] == [aj, ak]
        assert teeth[0] <= nj <= teeth[1] and teeth[0] <= nk <= teeth[1]
        assert 0 <= p["idlers"] <= max_idlers
        r = F(p["ratio"])
        assert abs(r) == Fraction(nk, nj)
        s = 1 if r > 0 else -1
        if p["kind"] == "external":
            assert s == (-1) ** (p["idlers"] + 1)
        elif p["kind"] == "internal":
            assert s == (-1) ** p["idlers"]
            ring, other = (nj, nk) if p["ring"] == j else (nk, nj)
            assert p["ring"] in (j, k) and ring - other >= 12
        else:
            assert p["kind"] == "bevel" and p["idlers"] == 0
        name = f"e_{k}_{j}"
        assert design["ratios"][name] == p["ratio"]
        ratios[name] = r
        by_pair[(j, k)] = p
    # one geometry per group; idler-free spur pairs of a group share the centre distance in mm,
    # m (N_j + N_k) / 2 or m |N_j - N_k| / 2, whatever their modules
    groups = {}
    for (j, k), (carrier, aj, ak) in geo.items():
        groups.setdefault((carrier, frozenset((aj, ak))), []).append(by_pair[(j, k)])
    for ps in groups.values():
        assert len({p["kind"] == "bevel" for p in ps}) == 1
        cds = {F(p["module"]) * (p["teeth"][0] + p["teeth"][1] if p["kind"] == "external" else abs(p["teeth"][0] - p["teeth"][1])) / 2
               for p in ps if p["kind"] != "bevel" and p["idlers"] == 0}
        assert len(cds) <= 1
        if cds and ps[0]["kind"] != "bevel":
            assert cds == {F(design["groups"][ps[0]["group"]]["centre_distance_mm"])}
    # shared gears: one link, one axis, one tooth number, one kind
    for sh in design["shared"]:
        link = sh["link"]
        kinds, axes = set(), set()
        for j, k in sh["pairs"]:
            p = by_pair[(j, k)]
            assert link in (j, k)
            assert p["teeth"][0 if link == j else 1] == sh["teeth"]
            kinds.add("bevel" if p["kind"] == "bevel" else ("ring" if p.get("ring") == link else "spur"))
            axes.add(geo[(j, k)][1 if link == j else 2])
        assert len(kinds) == 1 and len(axes) == 1
        if kinds == {"bevel"}:  # one pitch cone: the pairs of one carrier, equal partners
            assert len({geo[(j, k)][0] for j, k in sh["pairs"]}) == 1
            assert len({by_pair[(j, k)]["teeth"][1 if link == j else 0] for j, k in sh["pairs"]}) == 1
    # the structure matrix, evaluated by `grm-atlas evaluate`
    args = ["evaluate", target, "--format", "json"] + [a for nm, v in ratios.items() for a in ("--ratio", f"{nm}={v}")]
    if db:
        args += ["--db", db]
    ev = json.loads(ok(*args).stdout)
    M = [[F(x) for x in row] for row in ev["structure_matrix"]]
    assert [[F(x) for x in row] for row in design["structure_matrix"]] == M
    for r, c in zeros:
        assert M[r][c] == 0
    for r, c in nonzero:
        assert M[r][c] != 0
    assert det(M) != 0 and F(design["det"]) == det(M)
    return ratios, ev


# ----------------------------------------------------------------------------- the paper's GRMs


def test_fig3_designs_meet_eq38_and_eq39_exactly():
    # a work bound that lets the summary reach every geometry
    out = gears_json("--example", "fig3", "--pattern", FIG3_PATTERN, "--per-geometry", "--work", "80")
    designs = out["designs"]
    assert 3 <= len(designs) <= 10 and out["count"]["at_least"] >= len(designs)
    # the best design of each of the 8 geometries (each of the 3 groups spur or bevel) comes too;
    # Fig. 3d's (2 spur, 5 bevel, 3 spur) and the all-spur planetary among them
    per_geo = out["best_per_geometry"]
    assert len(per_geo) == 8
    assert len({tuple(x["kind"] for x in g["geometry"]) for g in per_geo}) == 8
    found = {tuple(x["kind"] for x in g["geometry"]) for g in per_geo if g["design"] is not None}
    assert {("spur", "bevel", "spur"), ("spur", "spur", "spur")} <= found
    per_geo = [g for g in per_geo if g["design"] is not None]
    for g in per_geo:
        kinds = {(x["carrier"], tuple(x["axes"])): x["kind"] for x in g["geometry"]}
        for p in g["design"]["pairs"]:
            spur = kinds[(p["carrier"], tuple(sorted(p["axes"])))] == "spur"
            assert (p["kind"] != "bevel") == spur
    grm = load_example("fig3")
    one_bevel_6 = False
    for d in designs + [g["design"] for g in per_geo]:
        ratios, ev = check_independently(grm, str(FIG / "fig3.json"), d, zeros=[(1, 1)],
                                         nonzero=[(0, 0), (0, 1), (0, 2), (1, 2), (2, 1)])
        e = ratios
        assert e["e_8_7"] == e["e_3_9"] * e["e_6_7"] * e["e_9_6"]  # Eq. (39)
        assert e["e_6_7"] * e["e_9_6"] != 1  # Eq. (38)
        assert ev["jump_over"] == [{"joint": 2, "input": 5, "condition": "e_8_7 = e_3_9*e_6_7*e_9_6", "holds": True}]
        for sh in d["shared"]:
            if sh["link"] == 6 and sorted(map(tuple, sh["pairs"])) == [(6, 9), (7, 6)]:
                kinds = {p["kind"] for p in d["pairs"] if tuple(p["pair"]) in ((7, 6), (6, 9))}
                one_bevel_6 |= kinds == {"bevel"}
    assert one_bevel_6
    ranks = [(bool(d["warnings"]), d["idlers"], d["distinct_gears"], d["total_teeth"]) for d in designs]
    best = ranks[0]
    assert all((bool(g["design"]["warnings"]), g["design"]["idlers"], g["design"]["distinct_gears"],
                g["design"]["total_teeth"]) >= best for g in per_geo)
    assert ranks == sorted(ranks) and [d["rank"] for d in designs] == list(range(1, len(designs) + 1))


def test_fig3_paper_solution_with_one_module_needs_an_idler():
    """Fig. 3d: link 6 one bevel gear meshing 7 and 9 (opposite signs, so Eq. 38 always holds),
    [7,8] and [9,3] spur on carrier 2: with ONE module they need an idler or a ring over 100 teeth
    (with two modules they need neither: tests/test_gears_build.py)."""
    one = PAPER_FIG3 + ["--modules", "1"]
    out = gears_json("--example", "fig3", "--pattern", FIG3_PATTERN, *one, "--limit", "4")
    grm = load_example("fig3")
    assert out["designs"]
    for d in out["designs"]:
        check_independently(grm, str(FIG / "fig3.json"), d, zeros=[(1, 1)], nonzero=[(0, 0), (0, 1), (0, 2), (1, 2), (2, 1)])
        kinds = {tuple(p["pair"]): p for p in d["pairs"]}
        assert kinds[(7, 6)]["kind"] == kinds[(6, 9)]["kind"] == "bevel"
        assert F(d["ratios"]["e_6_7"]) * F(d["ratios"]["e_9_6"]) == -1  # N7 = N9, opposite sides
        assert {"link": 6, "teeth": kinds[(7, 6)]["teeth"][1], "pairs": [[7, 6], [6, 9]]} in d["shared"]
        assert kinds[(7, 8)]["kind"] != "bevel" and kinds[(9, 3)]["kind"] != "bevel"
        assert d["idlers"] == 1  # one idler is enough
    # without idlers the shared centre distance and Eq. (39) exclude each other
    r = invoke("gears", "--example", "fig3", "--pattern", FIG3_PATTERN, *one, "--max-idlers", "0")
    assert_one_line_error(r, "idlers")
    # ... unless a ring may have more than 100 teeth: N7'(1 + r) = N9'|1 - r| with r = N8/N7' = N3/N9'
    # (r = 2: [7,8] 18:36 and [9,3] 54:108, the ring on 3)
    out = gears_json("--example", "fig3", "--pattern", FIG3_PATTERN, *one, "--max-idlers", "0",
                     "--teeth", "18-108", "--limit", "1")
    d = out["designs"][0]
    pairs = {tuple(p["pair"]): p for p in d["pairs"]}
    assert {pairs[(7, 8)]["kind"], pairs[(9, 3)]["kind"]} == {"external", "internal"}
    assert max(pairs[(7, 8)]["teeth"] + pairs[(9, 3)]["teeth"]) > 100 and d["idlers"] == 0
    check_independently(load_example("fig3"), str(FIG / "fig3.json"), d, zeros=[(1, 1)],
                        nonzero=[(0, 0), (0, 1), (0, 2), (1, 2), (2, 1)], teeth=(18, 108), max_idlers=0)


def test_fig1_jump_over():
    out = gears_json("--example", "fig1", "--jump-over", "2:5", "--limit", "3")
    grm = load_example("fig1")
    assert len(out["designs"]) == 3
    for d in out["designs"]:
        e, _ = check_independently(grm, str(FIG / "fig1.json"), d, zeros=[(1, 1)], nonzero=[(2, 1)])
        P = e["e_6_5"] * e["e_7_6"]
        assert P * e["e_8_7"] + e["e_2_4"] * (1 - P) == 0  # JU-1's upper forward gain vanishes
    # the same through --pattern
    out2 = gears_json("--example", "fig1", "--pattern", FIG3_PATTERN, "--limit", "3")
    assert [d["ratios"] for d in out2["designs"]] == [d["ratios"] for d in out["designs"]]


def test_gain_exact_and_ranked():
    out = gears_json("--example", "fig3", "--pattern", FIG3_PATTERN, "--gain", "3,5=2/3", "--limit", "3")
    for d in out["designs"]:
        assert F(d["structure_matrix"][2][1]) == Fraction(2, 3) and d["gain_error"] == "0"
    # within a tolerance: exact designs still come first when they exist
    out = gears_json("--example", "fig3", "--pattern", FIG3_PATTERN, "--gain", "3,5=2/3", "--gain-tolerance", "0.01",
                     "--teeth", "17-40", "--limit", "2")
    assert [d["gains_inexact"] for d in out["designs"]] == [0, 0]
    # e_3_9 = 101/100 needs 101 teeth; within 2% the best designs use 17:17 (error 1/101)
    out = gears_json("--example", "fig3", "--pattern", FIG3_PATTERN, "--gain", "2,9=101/100", "--gain-tolerance", "0.02",
                     "--teeth", "17-40", "--modules", "1", "--limit", "3")
    keys = []
    for d in out["designs"]:
        err = abs(F(d["structure_matrix"][1][2]) - Fraction(101, 100)) / Fraction(101, 100)
        assert err <= Fraction(2, 100) and F(d["gain_error"]) == err == Fraction(1, 101)
        assert d["gains_inexact"] == 1
        keys.append((d["gains_inexact"], d["idlers"], d["distinct_gears"], d["total_teeth"], err))
    assert len(keys) == 3 and keys == sorted(keys)


def test_deterministic_output():
    a = ok("gears", "--example", "fig3", "--pattern", FIG3_PATTERN, "--format", "json", "--limit", "5").stdout
    b = ok("gears", "--example", "fig3", "--pattern", FIG3_PATTERN, "--format", "json", "--limit", "5").stdout
    assert a == b
    text = ok("gears", "--example", "fig3", "--pattern", FIG3_PATTERN, "--limit", "2").stdout
    assert "2 of at least" in text and "#1" in text and "#2" in text and "#3" not in text


def test_exact_check_rejects_a_broken_design():
    """The checker is not a rubber stamp: a flipped sign or a wrong tooth count fails it."""
    import dataclasses

    import sympy

    from atlas.gears.check import check_design
    from atlas.gears.model import train_of
    from atlas.gears.solve import Options, search, specs_for_pattern
    from atlas.kinematics import tsai_matrix
    from atlas.pattern import parse_pattern

    grm = load_example("fig3")
    st = analyse(grm)
    A = tsai_matrix(st)
    train = train_of(st)
    specs = specs_for_pattern(A, list(grm.inputs), parse_pattern(FIG3_PATTERN))
    opts = Options(limit=1)
    d = search(train, A, specs, opts).found[0].design
    assert all(check_design(train, A, specs[0], opts, d).values())
    pd = d.pairs[0]
    flipped = dataclasses.replace(d, pairs=(dataclasses.replace(pd, sign=-pd.sign),) + d.pairs[1:])
    res = check_design(train, A, specs[0], opts, flipped)
    assert not res["required_zeros"] or not res["signs_follow_kinds"]
    assert not res["required_zeros"]
    bigger = dataclasses.replace(d, pairs=(dataclasses.replace(pd, teeth=(pd.teeth[0], pd.teeth[1] + 1)),) + d.pairs[1:])
    res = check_design(train, A, specs[0], opts, bigger)
    assert not all(res.values())
    assert isinstance(A, sympy.Matrix)


def test_groups_and_axes_of_fig3():
    from atlas.gears.model import Group, Train, geometry_ok, train_of

    t = train_of(analyse(load_example("fig3")))
    assert [(g.carrier, g.axes, [t.pairs[i].links for i in g.pairs]) for g in t.groups] == [
        (2, ("a", "b"), [(7, 8), (9, 3)]), (5, ("a", "d"), [(7, 6), (6, 9)]), (3, ("b", "c"), [(8, 4)])]
    assert [(p.links, p.axis_j, p.axis_k) for p in t.pairs] == [
        ((7, 8), "a", "b"), ((7, 6), "a", "d"), ((6, 9), "d", "a"), ((9, 3), "a", "b"), ((8, 4), "b", "c")]
    # parallelism is transitive: a || b and b || c forbid a bevel pair between a and c
    tri = Train((), (Group(0, 1, ("a", "b"), ()), Group(1, 2, ("b", "c"), ()), Group(2, 3, ("a", "c"), ())), ())
    assert not geometry_ok(tri, (False, False, True))
    assert geometry_ok(tri, (False, True, True)) and geometry_ok(tri, (False, False, False))


def test_exact_count_matches_brute_force():
    """Teeth fixed at 18 and no idlers: every spur pair is external (s = -1; a ring needs 12 more
    teeth) and every bevel pair has s = +-1. Counting geometries x sharings x signs by hand gives
    the number of designs, which the search must reach exactly."""
    import itertools

    group = {"78": 0, "76": 1, "69": 1, "93": 0, "84": 2}
    carrier = {"78": 2, "76": 5, "69": 5, "93": 2, "84": 3}
    shares = [("78", "76"), ("76", "69"), ("69", "93"), ("78", "84")]  # links 7, 6, 9, 8
    count = arrangements = 0
    for bevel in itertools.product([False, True], repeat=3):  # all 8 pass the parallelism rule here
        for share in itertools.product([False, True], repeat=4):
            if any(sh and bevel[group[a]] != bevel[group[b]] for (a, b), sh in zip(shares, share)):
                continue  # one gear is spur or bevel
            if any(sh and bevel[group[a]] and carrier[a] != carrier[b] for (a, b), sh in zip(shares, share)):
                continue  # a bevel gear serves the pairs of one carrier only
            arrangements += 1
            free = [p for p in group if bevel[group[p]]]
            for signs in itertools.product([-1, 1], repeat=len(free)):
                s = dict.fromkeys(group, -1) | dict(zip(free, signs))
                if any(sh and bevel[group[a]] and group[a] == group[b] and s[a] == s[b] for (a, b), sh in zip(shares, share)):
                    continue  # coaxial partners of one bevel gear mesh from opposite sides
                if s["78"] == s["93"] * s["76"] * s["69"] and s["76"] * s["69"] != 1:  # Eq. (39), (38)
                    count += 1
    # the search alone (no layout: at equal cones many of these arrangements collide, which the
    # physical checks then refuse; tests/test_gears_physics.py)
    from atlas.gears.model import train_of
    from atlas.gears.solve import Options, search, spec_for_jump_overs
    from atlas.kinematics import tsai_matrix

    grm = load_example("fig3")
    st = analyse(grm)
    A, train = tsai_matrix(st), train_of(st)
    res = search(train, A, [spec_for_jump_overs(A, list(grm.inputs), [(2, 5)])],
                 Options(teeth=(18, 18), max_idlers=0, limit=1000, work=600))
    assert (count, arrangements) == (24, 38)
    assert (len(res.found), res.total, res.exhausted, res.arrangements, res.unsettled) == (count, count, True, arrangements, 0)
    keys = {(tuple((p.kind, p.sign, p.teeth) for p in f.design.pairs), tuple(g.ends for g in f.design.gears)) for f in res.found}
    assert len(keys) == count


# ----------------------------------------------------------------------------- atlas GRMs


@pytest.fixture(scope="module")
def atlases(tmp_path_factory):
    return {2: built_db(tmp_path_factory, 2, 8), 3: built_db(tmp_path_factory, 3, 9), 4: built_db(tmp_path_factory, 4, 13)}


@pytest.mark.parametrize("dof,count,share", [(2, 2, "auto"), (3, 2, "none"), (4, 1, "auto")])
def test_atlas_jump_over_grms(atlases, dof, count, share):
    db = str(atlases[dof])
    listed = json.loads(ok("list", "--jump-over", "--dof", dof, "--db", db, "--format", "json").stdout)
    assert len(listed) >= count
    for item in listed[:count]:
        rec = json.loads(ok("show", item["key"], "--db", db, "--format", "json").stdout)
        grm = GRM.from_json(rec["graph"])
        jo = rec["jump_over"][0]
        col = rec["graph"]["inputs"].index(jo["input"])
        out = gears_json(item["key"], "--db", db, "--jump-over", f"{jo['joint']}:{jo['input']}", "--limit", "2",
                         "--share", share)
        assert len(out["designs"]) == 2
        for d in out["designs"]:
            if share == "none":
                assert d["shared"] == []
            _, ev = check_independently(grm, item["key"], d, zeros=[(jo["joint"] - 1, col)],
                                        nonzero=[(r - 1, col) for r in jo["later_joints"]], db=db)
            assert {"joint": jo["joint"], "input": jo["input"], "condition": jo["condition"], "holds": True} in ev["jump_over"]


# ----------------------------------------------------------------------------- impossible and bad requests


@pytest.mark.parametrize("args,needles", [
    (["--pattern", "x x x / x 0 x / 0 x 0"], ["cannot realise the pattern"]),
    (["--pattern", FIG3_PATTERN, "--teeth", "17-20", *PAPER_FIG3, "--max-idlers", "0"], ["no design"]),
    (["--pattern", FIG3_PATTERN, "--gain", "1,5=2"], ["--gain 1,5", "every gear train"]),
    (["--pattern", FIG3_PATTERN, "--gain", "2,5=3"], ["made zero"]),
    (["--pattern", FIG3_PATTERN, "--gain", "2,9=1000"], ["gains"]),
    (["--pattern", FIG3_PATTERN, "--teeth", "50-20"], ["--teeth"]),
    (["--pattern", FIG3_PATTERN, "--teeth", "17-5000"], ["--teeth"]),
    (["--pattern", FIG3_PATTERN, "--gain", "3,5=1e999999"], ["--gain"]),
    (["--pattern", FIG3_PATTERN, "--gain", "3,5"], ["--gain"]),
    (["--pattern", FIG3_PATTERN, "--gain", "3,4=1"], ["not an input"]),
    (["--pattern", FIG3_PATTERN, "--share", "6:7,3"], ["does not mesh"]),
    (["--pattern", FIG3_PATTERN, "--share", "sometimes"], ["--share"]),
    (["--pattern", FIG3_PATTERN, "--bevel", "2:a,c"], ["--bevel"]),
    (["--jump-over", "3:5"], ["cannot be made zero"]),
    (["--jump-over", "2:7"], ["not an input"]),
])
def test_impossible_requests_one_line(args, needles):
    assert_one_line_error(invoke("gears", "--example", "fig3", *args), *needles)


def test_bad_targets(tmp_path):
    assert_one_line_error(invoke("gears", "deadbeef00", "--pattern", "x x / 0 x", "--db", str(tmp_path / "a.sqlite")))
    assert_one_line_error(invoke("gears", str(tmp_path / "missing.json"), "--pattern", "x x / 0 x"), "no such file")
    assert invoke("gears", "--example", "fig3").exit_code == 2
    assert invoke("gears", "--example", "fig3", "--pattern", FIG3_PATTERN, "--limit", "5000").exit_code == 2
