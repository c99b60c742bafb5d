"""Jump-over detection (docs/THEORY.md section 5, seed Eq. 34-40)."""
from fractions import Fraction

import pytest
import sympy

from atlas.canonical import analyse
from atlas.exprs import parse
from atlas.jumpover import (
    JumpOver,
    condition_holds,
    evaluate,
    find_jump_overs,
    impose,
    is_jump_over_capable,
    side_text,
    torques,
)
from atlas.kinematics import tsai_matrix
from atlas.model import GRMError, load_example

F = Fraction


def s(name):
    return sympy.Symbol(name)


def zero(expr):
    return sympy.cancel(sympy.sympify(expr)) == 0


@pytest.fixture(scope="module")
def fig1():
    g = load_example("fig1")
    return tsai_matrix(analyse(g)), g.inputs


@pytest.fixture(scope="module")
def fig3():
    g = load_example("fig3")
    return tsai_matrix(analyse(g)), g.inputs


# ------------------------------------------------------------------ paper cases


def test_fig3_one_jump_over_eq_39(fig3):
    A, inputs = fig3
    jos = find_jump_overs(A, inputs)
    assert len(jos) == 1
    jo = jos[0]
    assert (jo.joint, jo.column, jo.input) == (2, 1, 5)
    assert jo.ratio == "e_8_7"
    assert jo.condition == "e_8_7 = e_3_9*e_6_7*e_9_6"
    # equivalent to Eq. (39): substituting Eq. (39) into the solved value is an identity,
    # and substituting the condition makes the entry vanish
    eq39 = s("e_9_6") * s("e_6_7") * s("e_3_9")
    assert zero(jo.value - eq39)
    assert zero(A[1, 1].xreplace({s("e_8_7"): jo.value}))
    assert zero(A[1, 1].xreplace({s("e_8_7"): eq39}))
    assert "e_6_7*e_9_6 != 1" in jo.side_conditions  # Eq. (38)
    assert jo.side_conditions == ("e_6_7*e_9_6 != 1",)
    assert jo.later_joints == (3,)
    assert jo.entry == "(e_3_9*e_6_7*e_9_6 - e_8_7)/(e_6_7*e_9_6 - 1)"
    assert jo.to_json() == {
        "joint": 2,
        "input": 5,
        "condition": "e_8_7 = e_3_9*e_6_7*e_9_6",
        "side_conditions": ["e_6_7*e_9_6 != 1"],
        "entry": "(e_3_9*e_6_7*e_9_6 - e_8_7)/(e_6_7*e_9_6 - 1)",
        "ratio": "e_8_7",
        "later_joints": [3],
    }
    assert is_jump_over_capable(A, inputs)


def test_fig3_eq_40_after_impose(fig3):
    A, inputs = fig3
    (jo,) = find_jump_overs(A, inputs)
    B = impose(A, [jo])
    assert B[1, 1] == 0
    # Eq. (40) with e_4_8 (the seed prints e58): e_87 e_48 / (1 - e_67 e_96)
    assert zero(B[2, 1] - jo.value * s("e_4_8") / (1 - s("e_6_7") * s("e_9_6")))
    assert B[1, 2] == s("e_3_9") and B[2, 2] == 0
    assert B.det() != 0
    # once imposed, the entry is identically zero: nothing left to jump over
    assert find_jump_overs(B, inputs) == []


def test_fig1_ju1_upper_forward_gain(fig1):
    A, inputs = fig1
    jos = find_jump_overs(A, inputs)
    assert len(jos) == 1
    jo = jos[0]
    assert (jo.joint, jo.column, jo.input) == (2, 1, 5)
    upper = parse("e_6_5*e_7_6*e_8_7 + e_2_4*(1 - e_6_5*e_7_6)")
    assert zero(parse(jo.entry) - upper)
    assert jo.ratio == "e_8_7"
    assert zero(jo.value - s("e_2_4") * (s("e_6_5") * s("e_7_6") - 1) / (s("e_6_5") * s("e_7_6")))
    assert zero(upper.xreplace({s(jo.ratio): jo.value}))
    assert jo.side_conditions == ("e_6_5*e_7_6 != 1",)
    assert jo.later_joints == (3,)


# ------------------------------------------------------------------ numeric evaluation


def fig3_ratios(**over):
    r = {"e_3_9": F(2), "e_6_7": F(-1, 2), "e_9_6": F(3), "e_4_8": F(5, 3), "e_8_7": F(7)}
    r.update(over)
    return r


def test_evaluate_fig3_on_and_off_condition(fig3):
    A, inputs = fig3
    (jo,) = find_jump_overs(A, inputs)
    on = fig3_ratios(e_8_7=F(2) * F(-1, 2) * F(3))  # e_9_6*e_6_7*e_3_9 = -3
    assert condition_holds(jo, on)
    M = evaluate(A, on)
    assert M[1][1] == 0
    assert M[2][1] != 0
    # exactly Eq. (40): e_87 e_48 / (1 - e_67 e_96) = (-3)(5/3) / (1 + 3/2)
    assert M[2][1] == F(-3) * F(5, 3) / (1 - F(-1, 2) * 3)
    assert M[1][2] == 2 and M[0] == [1, 1, 1]
    tau = torques(M, [F(0), F(1), F(0)])  # only the actuator on link 5
    assert tau[1] == 0 and tau[2] != 0 and tau[0] == 1

    off = fig3_ratios()
    assert not condition_holds(jo, off)
    M2 = evaluate(A, off)
    assert M2[1][1] != 0
    assert M2[1][1] == (F(2) * F(-1, 2) * 3 - 7) / (F(-1, 2) * 3 - 1)


def test_evaluate_errors(fig3):
    A, inputs = fig3
    r = fig3_ratios()
    del r["e_4_8"], r["e_3_9"]
    with pytest.raises(GRMError, match=r"missing gear ratios: e_3_9, e_4_8"):
        evaluate(A, r)
    with pytest.raises(GRMError, match=r"unknown gear ratio: e_1_2"):
        evaluate(A, fig3_ratios(e_1_2=F(1)))
    # a name the GRM has but A does not use is accepted when the caller declares it
    assert evaluate(A, fig3_ratios(e_1_2=F(1)), known={"e_1_2"})[1][2] == 2
    with pytest.raises(GRMError, match=r"e_6_7 cannot be zero"):
        evaluate(A, fig3_ratios(e_6_7=F(0)))
    # e_6_7*e_9_6 = 1 violates Eq. (38): the denominator of A[1][1] vanishes
    # (1-based messages: joint 2, and the input link of the column, as the paper says "input 5")
    with pytest.raises(GRMError, match=r"denominator vanish in the entry of joint 2, input 5:") as exc:
        evaluate(A, fig3_ratios(e_6_7=F(1, 3), e_9_6=F(3)), inputs=inputs)
    assert "\n" not in str(exc.value)
    with pytest.raises(GRMError, match=r"denominator vanish in the entry of joint 2, column 2:"):
        evaluate(A, fig3_ratios(e_6_7=F(1, 3), e_9_6=F(3)))
    with pytest.raises(GRMError):
        evaluate(A, fig3_ratios(e_8_7=1.5))
    assert evaluate(A, fig3_ratios(e_8_7="7"))[1][1] == evaluate(A, fig3_ratios())[1][1]


def test_torques_and_condition_errors(fig3):
    A, inputs = fig3
    (jo,) = find_jump_overs(A, inputs)
    assert torques([[F(1), F(2)], [F(0), F(3)]], [F(1), F(-1)]) == [F(-1), F(-3)]
    with pytest.raises(GRMError):
        torques([[F(1), F(2)]], [F(1)])
    with pytest.raises(GRMError, match="missing"):
        condition_holds(jo, {"e_8_7": F(1)})
    with pytest.raises(GRMError):
        find_jump_overs(A, inputs[:2])


# ------------------------------------------------------------------ general criterion


def M(rows):
    return sympy.Matrix([[parse(x) for x in row] for row in rows])


CASES = {
    # entry (1,1) can vanish (e_1_2 = -e_3_4) and joint 2 stays driven; det stays non-zero
    "simple": (M([["e_1_2 + e_3_4", "1"], ["e_5_6", "0"]]), 1),
    # the vanishing entry is on the last row: nothing later to drive
    "last_row": (M([["1", "e_1_2"], ["0", "e_3_4 - e_5_6"]]), 0),
    # the later entry shares the factor and vanishes with it
    "shared_factor": (M([["e_1_2 - e_3_4", "1"], ["e_5_6*(e_1_2 - e_3_4)", "0"]]), 0),
    # vanishing makes A singular
    "singular": (M([["e_1_2 - e_3_4", "0"], ["e_7_8", "e_1_2 - e_3_4 + e_9_1"]]), 0),
    # vanishing makes a denominator of A vanish
    "denominator": (M([["e_1_2 - e_3_4", "1"], ["1/(e_1_2 - e_3_4 + e_5_6*(e_1_2 - e_3_4))", "0"]]), 0),
    # two factors: the first one tried fails (kills the later entry), the second works
    "two_factors": (M([["(e_1_2 - e_3_4)*(e_5_6 + e_7_8)", "1"], ["e_9_1*(e_1_2 - e_3_4)", "0"]]), 1),
    # not the paper's case: a jump-over in a first row and in a disjointed-looking column
    "three": (M([["1", "e_1_2*e_3_4 - 1", "0"], ["0", "e_5_6", "e_7_8 - e_9_1*e_3_4"], ["0", "0", "e_9_1"]]), 2),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_general_cases(name):
    A, expected = CASES[name]
    jos = find_jump_overs(A, list(range(10, 10 + A.cols)))
    assert len(jos) == expected
    assert is_jump_over_capable(A, list(range(A.cols))) == (expected > 0)
    for jo in jos:
        r, c = jo.joint - 1, jo.column
        assert zero(A[r, c].xreplace({s(jo.ratio): jo.value}))
        for rr in jo.later_joints:
            assert not zero(A[rr - 1, c].xreplace({s(jo.ratio): jo.value}))


def test_two_factor_case_picks_working_factor():
    A, _ = CASES["two_factors"]
    (jo,) = find_jump_overs(A, [1, 2])
    assert jo.ratio == "e_5_6" and jo.condition == "e_5_6 = -e_7_8"
    assert jo.later_joints == (2,) and jo.side_conditions == ()


def test_side_text_format():
    assert side_text(parse("1 - e_6_7*e_9_6")) == "e_6_7*e_9_6 != 1"
    assert side_text(parse("e_6_7*e_9_6 - 1")) == "e_6_7*e_9_6 != 1"
    assert side_text(parse("e_1_2 + e_3_4")) == "e_1_2 != -e_3_4"
    assert side_text(parse("2*e_1_2 - 3*e_3_4*e_5_6")) == "3*e_3_4*e_5_6 != 2*e_1_2"
    assert side_text(parse("e_1_2 + e_3_4 - e_5_6")) == "e_1_2 + e_3_4 - e_5_6 != 0"
    assert side_text(parse("-e_1_2 - e_3_4 + e_5_6")) == "e_1_2 + e_3_4 - e_5_6 != 0"


def test_side_conditions_collect_value_factors():
    # e_7_8 is the ratio in the fewest terms; its value must be non-zero, hence e_3_4 != e_5_6
    A = M([["e_1_2*e_3_4 - e_5_6*e_1_2 + e_7_8", "1"], ["e_9_1", "0"]])
    (jo,) = find_jump_overs(A, [1, 2])
    assert jo.ratio == "e_7_8"
    assert jo.condition == "e_7_8 = -e_1_2*(e_3_4 - e_5_6)"
    assert jo.side_conditions == ("e_3_4 != e_5_6",)


def test_fast_path_monomials():
    n = 5
    A = sympy.Matrix(n, n, lambda r, c: sympy.Mul(*[s(f"e_{c}_{k}") for k in range(r + 1)]) if r <= c else 0)
    for _ in range(200):
        assert find_jump_overs(A, list(range(n))) == []


# ------------------------------------------------------------------ independent brute check


def naive_capable_entries(A):
    """(joint, column) pairs by sympy.solve, for each symbol, of each vanishing entry."""
    out = set()
    dens = [sympy.fraction(sympy.cancel(e))[1] for e in A]
    for c in range(A.cols):
        for r in range(A.rows):
            e = sympy.cancel(A[r, c])
            if e == 0:
                continue
            for x in sorted(e.free_symbols, key=str):
                for sol in sympy.solve(e, x):
                    if zero(sol):
                        continue
                    sub = {x: sol}
                    if any(zero(d.xreplace(sub)) for d in dens):
                        continue
                    if zero(A.xreplace(sub).det()):
                        continue
                    if any(not zero(A[rr, c].xreplace(sub)) for rr in range(r + 1, A.rows)):
                        out.add((r + 1, c))
    return out


BRUTE = ["fig1", "fig3"] + sorted(CASES)


@pytest.mark.parametrize("name", BRUTE)
def test_brute_against_solve(name, fig1, fig3):
    A = {"fig1": fig1[0], "fig3": fig3[0]}[name] if name in ("fig1", "fig3") else CASES[name][0]
    got = {(jo.joint, jo.column) for jo in find_jump_overs(A, list(range(A.cols)))}
    assert got == naive_capable_entries(A)


def test_brute_relabelled_and_transposed(fig3):
    """The same check on variants of the paper's matrix: columns permuted, a ratio inverted."""
    A, inputs = fig3
    B = A[:, [2, 0, 1]]
    got = find_jump_overs(B, [inputs[2], inputs[0], inputs[1]])
    assert [(j.joint, j.column, j.input) for j in got] == [(2, 2, 5)]
    assert {(j.joint, j.column) for j in got} == naive_capable_entries(B)
    C = A.xreplace({s("e_8_7"): 1 / s("e_7_8")}).applyfunc(sympy.cancel)
    got = find_jump_overs(C, inputs)
    assert {(j.joint, j.column) for j in got} == naive_capable_entries(C) == {(2, 1)}
    assert zero(C[1, 1].xreplace({s(got[0].ratio): got[0].value}))


def _composed_cases():
    from atlas.compose import Disjointed, Jointed

    out = []
    for ju in ("JU-1", "JU-2", "JU-3", "JU-4", "JU-5"):
        out.append((ju, (Disjointed(("IU-1",)), Jointed(1, ju, ("IU-1",), ("IU-1",), ("TU-1",), ()))))
        out.append((ju, (Disjointed(("IU-3",)), Jointed(1, ju, ("IU-2",), ("IU-1",), ("TU-2",), ()))))
        out.append((ju, (Jointed(0, ju, (), (), ("TU-1",), ("TU-1",)), Disjointed(("IU-1", "TU-1", "TU-1")))))
    return out


@pytest.mark.parametrize("ju,items", _composed_cases(), ids=lambda v: v if isinstance(v, str) else "")
def test_brute_on_composed_grms(ju, items):
    """Tsai matrices of GRMs built from units: only JU-1/JU-3 jump over, on the upper column."""
    from atlas.compose import compose

    comp = compose(3, items)
    A = tsai_matrix(analyse(comp.grm))
    jos = find_jump_overs(A, comp.grm.inputs)
    got = {(jo.joint, jo.column) for jo in jos}
    assert got == naive_capable_entries(A)
    if ju in ("JU-1", "JU-3"):
        m = items[0].m if hasattr(items[0], "m") else items[1].m
        col = 0 if hasattr(items[0], "m") else 1
        assert got == {(m + 1, col)}
        (jo,) = jos
        assert jo.input == comp.grm.inputs[col]
        assert zero(A[m, col].xreplace({s(jo.ratio): jo.value}))
    else:
        assert got == set()
