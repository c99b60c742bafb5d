"""Reproduction of the paper's tables and equations (docs/THEORY.md section 7)."""
from pathlib import Path

import pytest
import sympy

from atlas import units
from atlas.canonical import analyse, canonicalize
from atlas.compose import Disjointed, Jointed, compose
from atlas.exprs import parse
from atlas.kinematics import tsai_matrix
from atlas.model import load_example
from atlas.unitwise import unitwise_matrix

SHARED_UNITS = Path(__file__).resolve().parent.parent / "atlas" / "data" / "units.json"


def same(a, b):
    return sympy.cancel(sympy.sympify(a) - sympy.sympify(b)) == 0


def s(name):
    return sympy.Symbol(name)


@pytest.mark.parametrize("u", units.units(extended=True), ids=lambda u: u.name)
def test_gain_derived_equals_catalogue(u):
    """Every gain is computed from the unit's graph; it equals the catalogue's formula."""
    if u.kind == "JU":
        assert all(same(a, b) for a, b in zip(list(u.gain), u.published_gain))
        assert u.gain[1, 0] == 0 and u.gain[0, 1] != 0
    else:
        assert same(u.gain, u.published_gain)


# The seed's own printed formulas (Table I/II, Sec. 4.4), typed from the paper, not from units.json.
PAPER_TABLE = {
    "IU-1": "1",
    "IU-2": "e_y_1*e_1_x",
    "IU-3": "1/(1 - e_p_1*e_1_y)",
    "IU-4": "e_y_2*e_2_1*e_1_x",
    "IU-5": "1/(1 - e_p_1*e_1_2*e_2_y)",
    "TU-1": "e_y_x",
    "JU-1": ["e_1_xU*e_2_1*e_yU_2", "e_yL_xL*(1 - e_1_xU*e_2_1)", "0", "e_yL_xL"],
    "JU-2": ["e_1_xU*e_2_1*e_yU_2", "e_1_xU*(1 - e_2_1*e_yU_2)", "0", "e_yL_xL"],
    "JU-3": ["e_yU_2/(1 - e_1_2*e_xL_1)", "e_xL_1*e_1_2*e_yL_xL/(e_1_2*e_xL_1 - 1)", "0", "e_yL_xL"],
    "JU-4": ["e_1_xU*(1 - e_2_1*e_yL_2)", "e_1_xU*e_2_1*e_yL_2", "0", "e_yL_xL"],
    "JU-5": ["e_1_xU/(1 - e_yL_2*e_2_yU)", "e_1_xU*e_yL_2*e_2_yU/(e_yL_2*e_2_yU - 1)", "0", "e_yL_xL"],
}
UPPER_FORWARD = {
    "JU-1": "e_1_xU*e_2_1*e_yU_2 + e_yL_xL*(1 - e_1_xU*e_2_1)",
    "JU-2": "e_1_xU",
    "JU-3": "(e_xL_1*e_1_2*e_yL_xL - e_yU_2)/(e_1_2*e_xL_1 - 1)",
    "JU-4": "e_1_xU",
    "JU-5": "e_1_xU",
}


@pytest.mark.parametrize("name", sorted(PAPER_TABLE))
def test_paper_tables(name):
    u = units.get(name)
    assert u.provenance == "paper"
    want = PAPER_TABLE[name]
    if isinstance(want, list):
        for got, w in zip(list(u.gain), want):
            assert same(got, parse(w))
        assert same(u.upper_forward_gain, parse(UPPER_FORWARD[name]))
    else:
        assert same(u.gain, parse(want))


def test_every_paper_unit_is_checked():
    marked = {u.name for u in units.units() if u.provenance == "paper"}
    assert marked == set(PAPER_TABLE)


def test_eq9_ju1_by_fundamental_circuits():
    """Eq. (3)-(8) solved give Eq. (9)."""
    G = units.get("JU-1").gain
    e1xU, e21, eyU2, eyLxL = s("e_1_xU"), s("e_2_1"), s("e_yU_2"), s("e_yL_xL")
    want = sympy.Matrix([[e1xU * e21 * eyU2, eyLxL * (1 - e1xU * e21)], [0, eyLxL]])
    assert all(same(a, b) for a, b in zip(G, want))


def expected(name):
    g = load_example(name)
    rows = g.extra["expected"]["structure_matrix_rows_joints_cols_inputs"]
    return g, sympy.Matrix([[parse(x) for x in r] for r in rows])


def test_eq31_33_fig1_tsai():
    g, want = expected("fig1")
    A = tsai_matrix(analyse(g))
    assert all(same(a, b) for a, b in zip(A, want))
    # Eq. (33) in the paper's symbols
    e65, e76, e87, e24, e38 = (s(f"e_{k}") for k in ("6_5", "7_6", "8_7", "2_4", "3_8"))
    assert same(A[1, 1], e65 * e76 * e87 + e24 * (1 - e65 * e76))
    assert same(A[2, 1], e65 * e76 * e87 * e38)
    assert A[2, 0] == 0 and A[2, 2] == 0 and same(A[1, 2], e24)


def test_eq36_fig3_tsai():
    g, want = expected("fig3")
    A = tsai_matrix(analyse(g))
    assert all(same(a, b) for a, b in zip(A, want))
    # Eq. (36) built from Table I/II gains with the figure's link names
    G = units.get("JU-3").gain.xreplace(
        {s("e_yU_2"): s("e_8_7"), s("e_1_2"): s("e_6_7"), s("e_xL_1"): s("e_9_6"), s("e_yL_xL"): s("e_3_9")}
    )
    assert same(A[1, 1], G[0, 0] + G[0, 1])
    assert same(A[1, 2], G[1, 1])
    assert same(A[2, 1], G[0, 0] * s("e_4_8"))


@pytest.mark.parametrize("name,ju", [("fig1", "JU-1"), ("fig3", "JU-3")])
def test_paper_composition_unitwise(name, ju):
    """The paper's decomposition, composed and evaluated unit by unit, is the figure's GRM."""
    items = (Disjointed(("IU-1",)), Jointed(1, ju, ("IU-1",), ("IU-1",), ("TU-1",), ()))
    comp = compose(3, items)
    st = analyse(comp.grm)
    A_t, A_u = tsai_matrix(st), unitwise_matrix(comp)
    assert all(same(a, b) for a, b in zip(A_t, A_u))
    assert canonicalize(st).key == canonicalize(analyse(load_example(name))).key
