"""Jump-over in the atlas and design by pattern."""
import json
from fractions import Fraction

import pytest
import sympy
from click.testing import CliRunner

from atlas.canonical import analyse, canonicalize
from atlas.cli import cli
from atlas.enumerate import enumerate_grms
from atlas.exprs import parse
from atlas.model import load_example

FIG = "atlas/data/examples"


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    path = tmp_path_factory.mktemp("design") / "atlas.sqlite"
    r = CliRunner().invoke(cli, ["enumerate", "--dof", "3", "--max-links", "9", "--db", str(path), "--quiet"])
    assert r.exit_code == 0, r.output
    return str(path)


def test_analyze_reports_paper_jump_overs():
    r = CliRunner().invoke(cli, ["analyze", f"{FIG}/fig3.json", "--format", "json"])
    assert r.exit_code == 0, r.output
    jo = json.loads(r.stdout)["jump_over"]
    assert [(j["joint"], j["input"]) for j in jo] == [(2, 5)]
    cond = jo[0]["condition"]
    lhs, rhs = (parse(x) for x in cond.split("="))
    # equivalent to Eq. (39): e_8_7 = e_9_6*e_6_7*e_3_9
    e87, e96, e67, e39 = (sympy.Symbol(n) for n in ("e_8_7", "e_9_6", "e_6_7", "e_3_9"))
    assert sympy.simplify((lhs - rhs).subs(e87, e96 * e67 * e39)) == 0
    assert "e_6_7*e_9_6 != 1" in jo[0]["side_conditions"]  # Eq. (38)
    r1 = CliRunner().invoke(cli, ["analyze", f"{FIG}/fig1.json", "--format", "json"])
    jo1 = json.loads(r1.stdout)["jump_over"]
    assert [(j["joint"], j["input"]) for j in jo1] == [(2, 5)]
    lhs, rhs = (parse(x) for x in jo1[0]["condition"].split("="))
    upper = parse("e_6_5*e_7_6*e_8_7 + e_2_4*(1 - e_6_5*e_7_6)")  # JU-1's upper forward gain
    assert lhs.is_Symbol and sympy.cancel(upper.subs(lhs, rhs)) == 0


def test_design_finds_fig3_with_its_condition(db):
    key3 = canonicalize(analyse(load_example("fig3"))).key
    r = CliRunner().invoke(cli, ["design", "--pattern", "x x x / 0 0 x / 0 x 0", "--max-links", "9", "--db", db, "--format", "json",
                                 "--fields", "key,conditions,jump_over"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    keys = [m["key"] for m in out]
    assert key3 in keys and all(list(m) == ["key", "conditions", "jump_over"] for m in out)
    m = out[keys.index(key3)]
    assert len(m["jump_over"]) == 1 and m["jump_over"][0]["joint"] == 2
    cond = m["conditions"][0]
    name, rhs = (x.strip() for x in cond.split("="))
    rhs_e = parse(rhs)
    # pick ratios satisfying the condition: every other ratio 2, 3, 5, ... and the solved one from it
    show = CliRunner().invoke(cli, ["show", key3, "--db", db, "--format", "json"])
    rec = json.loads(show.stdout)
    names = sorted(f"e_{k}_{j}" for j, k in rec["graph"]["gear_pairs"])
    vals = {}
    primes = iter([2, 3, 5, 7, 11, 13, 17])
    for n in names:
        if n != name:
            vals[n] = Fraction(next(primes))
    v = rhs_e.xreplace({sympy.Symbol(k): sympy.Rational(x.numerator, x.denominator) for k, x in vals.items()})
    vals[name] = Fraction(int(sympy.numer(v)), int(sympy.denom(v)))
    args = ["evaluate", key3, "--db", db, "--format", "json"]
    for k, x in vals.items():
        args += ["--ratio", f"{k}={x}"]
    ev = json.loads(CliRunner().invoke(cli, args).stdout)
    col = rec["graph"]["inputs"].index(m["jump_over"][0]["input"])
    assert ev["structure_matrix"][1][col] == "0" and ev["structure_matrix"][2][col] != "0"
    assert ev["jump_over"][0]["holds"] is True
    vals[name] += 1
    args = ["evaluate", key3, "--db", db, "--format", "json"] + [a for k, x in vals.items() for a in ("--ratio", f"{k}={x}")]
    ev2 = json.loads(CliRunner().invoke(cli, args).stdout)
    assert ev2["structure_matrix"][1][col] != "0"
    assert ev2["jump_over"][0]["holds"] is False


def test_design_says_when_the_atlas_is_too_small(db):
    r = CliRunner().invoke(cli, ["design", "--pattern", "x x x / 0 0 x / 0 x 0", "--max-links", "11", "--db", db])
    assert r.exit_code == 0
    assert "only up to 9 links" in r.stderr and "--max-links 11" in r.stderr
    r = CliRunner().invoke(cli, ["design", "--pattern", "x x / 0 x", "--db", db])
    assert "no complete 2-DOF enumeration" in r.stderr


@pytest.mark.parametrize("args,msg", [
    (["--ratio", "e_8_7"], "NAME=VALUE"),
    (["--ratio", "e_99_98=2"], "unknown gear ratio"),
    (["--ratio", "e_3_9=0", "--ratio", "e_4_8=1", "--ratio", "e_8_7=1", "--ratio", "e_9_6=2", "--ratio", "e_6_7=2"], "cannot be zero"),
])
def test_evaluate_errors(args, msg):
    r = CliRunner().invoke(cli, ["evaluate", f"{FIG}/fig3.json", *args])
    assert r.exit_code == 2 and msg in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_evaluate_missing_and_vanishing_denominator():
    base = {"e_3_9": "2", "e_4_8": "3", "e_8_7": "5", "e_9_6": "1/2", "e_6_7": "2"}  # e_6_7*e_9_6 = 1
    args = ["evaluate", f"{FIG}/fig3.json"] + [a for k, v in base.items() for a in ("--ratio", f"{k}={v}")]
    r = CliRunner().invoke(cli, args[:-2])
    assert r.exit_code == 2 and "missing gear ratio" in r.stderr and "e_6_7" in r.stderr
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 2 and "denominator vanish" in r.stderr
    r = CliRunner().invoke(cli, args[:-2] + ["--ratio", "e_6_7=3", "--torque", "1,2"])
    assert r.exit_code == 2 and "--torque needs 3" in r.stderr


def test_evaluate_torques_fig3():
    vals = {"e_3_9": "2", "e_4_8": "3", "e_8_7": "5", "e_9_6": "1/2", "e_6_7": "3"}
    args = ["evaluate", f"{FIG}/fig3.json", "--torque", "1,1,1", "--format", "json"] + [a for k, v in vals.items() for a in ("--ratio", f"{k}={v}")]
    out = json.loads(CliRunner().invoke(cli, args).stdout)
    # A[1][1] = (e_8_7 - e_9_6 e_6_7 e_3_9)/(1 - e_6_7 e_9_6) = (5 - 3)/(1 - 3/2) = -4
    assert out["structure_matrix"][1] == ["0", "-4", "2"]
    assert out["torques"] == ["3", "-2", str(Fraction(5 * 3) / Fraction(-1, 2))]


def test_jump_over_flags_match_independent_check():
    """Every GRM up to 3 DOF / 10 links: the stored flag equals a direct sympy check (solve the
    vanishing entry for each ratio, substitute, test a later entry and the determinant)."""
    recs = enumerate_grms(3, 10)
    flagged = 0
    for r in recs:
        A = sympy.Matrix([[parse(x) for x in row] for row in r.structure_matrix])
        assert r.jump_over_capable == _independent(A), r.key
        flagged += r.jump_over_capable
    assert flagged > 0


def _independent(A):
    n = A.rows
    dens = [sympy.fraction(sympy.cancel(x))[1] for x in A]
    for c in range(n):
        for r in range(n - 1):
            e = sympy.cancel(A[r, c])
            if e == 0:
                continue
            num = sympy.fraction(e)[0]
            for s in sorted(num.free_symbols, key=str):
                for sol in sympy.solve(num, s):
                    if sol == 0:
                        continue
                    sub = {s: sol}
                    if any(sympy.cancel(d.subs(sub)) == 0 for d in dens):
                        continue
                    if sympy.cancel(A.subs(sub).det()) == 0:
                        continue
                    if any(sympy.cancel(A[rr, c].subs(sub)) != 0 for rr in range(r + 1, n)):
                        return True
    return False
