"""The enumerator's jump-over path (atlas.jumpover.find_jump_overs_fast) against the sympy-based
one over the same factored cells: the same records, byte for byte, on whole atlases; and its
printing helpers against sympy's printing on random polynomials."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import atlas.jumpover as J
from atlas.enumerate import Stats, enumerate_grms
from atlas.ratfun import _factor_terms, _sympy_gen_key

# names whose orders differ: string order puts e_5_10 before e_5_9 and e_10_2 before e_3_9,
# sympy's generator order compares a trailing number as a number, natural order every number
NAMES = ["e_5_10", "e_5_9", "e_10_2", "e_3_9", "e_n3_2", "e_2_n3", "e_1_3", "e_7_6"]


@pytest.mark.parametrize("dof,links,units", [(3, 11, "published"), (4, 14, "published"), (3, 11, "derived-extended")])
def test_fast_path_gives_the_sympy_path_records(monkeypatch, dof, links, units):
    fast = J.find_jump_overs_fast
    seen = {"grms": 0, "records": 0, "polys": set()}

    def both(cells, inputs):
        got = fast(cells, inputs)
        want = [j.to_json() for j in J.find_jump_overs_factored(cells, inputs)]
        assert got == want, [[x.text() for x in row] for row in cells]
        seen["grms"] += 1
        seen["records"] += len(want)
        for row in cells:
            for x in row:
                seen["polys"].update(q for q in x.f if len(q) > 1)
        return got

    monkeypatch.setattr(J, "find_jump_overs_fast", both)
    recs = enumerate_grms(dof, links, units=units, stats_out=Stats())
    assert seen["grms"] > 20 and seen["records"] >= seen["grms"]
    # a key met in several shards is analysed in each of them
    assert 0 < sum(bool(r.jump_over) for r in recs) <= seen["grms"]
    for q in seen["polys"]:
        check_poly(q)


def check_poly(q):
    f = J._factor_expr(q)
    assert J._factor_text_fast(q) == str(f)
    assert J._side_text_fast(q) == J.side_text(f)
    slow, fast = J._choose_poly(q), J._choose_fast(q)
    assert (slow is None) == (fast is None)
    if slow is not None:
        assert fast[0] == slow.ratio.name
        assert fast[1] == str(slow.value)
        assert fast[4] == slow.value_polys


monomial = st.tuples(*[st.integers(0, 1) for _ in NAMES]).map(
    lambda es: tuple((nm, e) for nm, e in sorted(zip(NAMES, es)) if e)
)
polynomial = st.dictionaries(monomial, st.sampled_from([-3, -2, -1, 1, 2, 3]), min_size=2, max_size=5)


@settings(max_examples=150, deadline=None)
@given(polynomial)
def test_printing_helpers_match_sympy(terms):
    fr = _factor_terms(terms)
    for q in fr.f:
        if len(q) > 1:
            check_poly(q)


def test_trailing_numbers_order_generators_as_sympy_does():
    # e_5_9 x - e_5_10: sympy factors with e_5_9 before e_5_10 (9 < 10), string order the reverse
    q = next(iter(_factor_terms({(("e_1_3", 1), ("e_5_9", 1)): 1, (("e_5_10", 1),): -1}).f))
    check_poly(q)
    assert _sympy_gen_key("e_5_9") < _sympy_gen_key("e_5_10")
    assert J._choose_fast(q)[1] == str(J._choose_poly(q).value)


def test_value_with_a_rational_coefficient():
    # 2*e_1_3*e_7_6 - 3: solved for e_1_3 the value is 3/(2*e_7_6)
    q = next(iter(_factor_terms({(("e_1_3", 1), ("e_7_6", 1)): 2, (): -3}).f))
    assert J._choose_fast(q)[:2] == ("e_1_3", "3/(2*e_7_6)")


irreducible = polynomial.map(_factor_terms).map(lambda fr: [q for q in fr.f if len(q) > 1]).filter(bool).map(lambda qs: qs[0])


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.tuples(st.sampled_from(NAMES), st.integers(-3, 3).filter(bool)), max_size=4, unique_by=lambda t: t[0]),
    st.lists(st.tuples(irreducible, st.integers(-2, 2).filter(bool)), max_size=3, unique_by=lambda t: t[0]),
    st.fractions(min_value=-5, max_value=5, max_denominator=6).filter(bool),
)
def test_factor_text_is_sympys_canonical_text(syms, sums, c):
    """atlas.ratfun.factor_text, which prints jump-over values and unit gains without sympy."""
    from atlas.exprs import canonical
    from atlas.ratfun import FR, factor_text

    fr = FR(c)
    for name, e in syms:
        fr = fr * FR.var(name, e)
    for q, e in sums:
        fr = fr * FR(1, {q: e})
    assert factor_text(fr) == str(canonical(fr.to_sympy()))
