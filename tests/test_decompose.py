"""Decomposition of GRM graphs into MTLs of catalogue units (atlas.decompose)."""
import random

import pytest
import sympy

from atlas.canonical import analyse
from atlas.compose import Disjointed, Jointed, compose
from atlas.decompose import (
    DecompositionBudgetError,
    decompose,
    undecomposable_links,
    unitwise_in_file_numbering,
    verify,
)
from atlas.exprs import parse
from atlas.kinematics import check_solvable, tsai_matrix
from atlas.model import GRM, GRMError, load_example
from atlas.units import units

FIG1_ITEMS = (Disjointed(("IU-1",)), Jointed(1, "JU-1", ("IU-1",), ("IU-1",), ("TU-1",), ()))
FIG3_ITEMS = (Disjointed(("IU-1",)), Jointed(1, "JU-3", ("IU-1",), ("IU-1",), ("TU-1",), ()))


def same_matrix(A, B):
    return A.shape == B.shape and all(sympy.cancel(a - b) == 0 for a, b in zip(A, B))


def pairs(dec):
    """{(item, the GRM inputs it drives)}: a decomposition independent of item order."""
    out, i = set(), 0
    for it in dec.items:
        out.add((it, tuple(dec.inputs[i : i + it.width])))
        i += it.width
    return out


def check_cover(grm, dec):
    """Every gear pair used by exactly one unit; every secondary link an input, a running link or
    a private link of exactly one unit."""
    st = analyse(grm)
    used = []
    private = []
    for pls in dec.placements:
        for pl in pls:
            used += [frozenset(g) for _, g in pl.gears]
            private += [v for loc, v in pl.links if loc not in ("p", "x", "y", "xU", "xL", "yU", "yL")]
    assert sorted(map(sorted, used)) == sorted(sorted(g) for g in grm.gear_pairs)
    assert len(private) == len(set(private))
    assert not set(private) & set(grm.inputs) and not set(private) & set(grm.primary)
    named = {v for pls in dec.placements for pl in pls for _, v in pl.links}
    assert named | set(grm.primary) == set(st.links)


# --------------------------------------------------------------------------- the paper's GRMs


def test_fig1_decomposes_as_section_4_4():
    g = load_example("fig1")
    ds = decompose(g)
    assert not ds.truncated
    assert len(ds) == 1  # the paper's decomposition is the only one
    d = ds[0]
    assert d.items == FIG1_ITEMS
    assert d.inputs == (1, 5, 4) and d.columns == (0, 1, 2)
    assert d.describe() == g.extra["expected"]["decomposition"]
    assert not d.all_disjointed
    ju = d.placements[1][2]
    assert ju.unit == "JU-1" and ju.link == 1
    assert ju.mapping() == {"p": 1, "xU": 5, "xL": 4, "1": 6, "2": 7, "yU": 8, "yL": 2}
    assert dict(ju.axes)["A"] == "a" and dict(ju.axes)["B"] == "b" and dict(ju.axes)["C"] == "d"
    check_cover(g, d)
    # the extended units add nothing here
    assert [x.describe() for x in decompose(g, extended=True)] == [d.describe()]


def test_fig3_decomposes_with_ju3_on_link_2():
    g = load_example("fig3")
    ds = decompose(g)
    assert len(ds) == 1
    d = ds[0]
    assert d.items == FIG3_ITEMS
    assert d.inputs == (2, 5, 9)
    # fig3.json writes "input 2: [IU-1] ..." without the words "disjointed MTL"
    want = g.extra["expected"]["decomposition"].replace("input 2: [", "input 2: disjointed MTL [")
    assert d.describe() == want
    pl = d.placements[1]
    assert [(p.unit, p.link) for p in pl] == [("IU-1", 1), ("IU-1", 1), ("JU-3", 2), ("TU-1", 3)]
    assert pl[2].mapping() == {"p": 2, "xU": 5, "xL": 9, "1": 6, "2": 7, "yU": 8, "yL": 3}
    check_cover(g, d)


@pytest.mark.parametrize("name", ["fig1", "fig3"])
def test_unitwise_in_file_numbering_paper(name):
    g = load_example(name)
    d = decompose(g)[0]
    A = unitwise_in_file_numbering(g, d)
    assert same_matrix(A, tsai_matrix(analyse(g)))
    rows = g.extra["expected"]["structure_matrix_rows_joints_cols_inputs"]
    assert same_matrix(A, sympy.Matrix([[parse(x) for x in r] for r in rows]))
    # the file's own symbols, oriented as the file writes the pairs
    names = {s.name for s in A.free_symbols}
    assert names <= {f"e_{k}_{j}" for j, k in g.gear_pairs}


def test_unitwise_in_file_numbering_flipped_gears_and_columns():
    g = load_example("fig3")
    flipped = GRM(g.primary, (9, 2, 5), g.turning_pairs, tuple((b, a) for a, b in g.gear_pairs))
    d = decompose(flipped)[0]
    assert d.inputs == (5, 9, 2) and d.columns == (2, 0, 1)  # items in the order of their first input
    A = unitwise_in_file_numbering(flipped, d)
    assert same_matrix(A, tsai_matrix(analyse(flipped)))
    assert {s.name for s in A.free_symbols} <= {f"e_{k}_{j}" for j, k in flipped.gear_pairs}


# --------------------------------------------------------------------------- generated GRMs


def _names(kind, extended=False):
    return [u.name for u in units(extended=extended, kind=kind)]


def _jointed(rng, n, m, ju, IU, TU):
    ku, kl = rng.randint(m + 1, n), rng.randint(m + 1, n)
    if ku == m + 1 and kl == m + 1:  # yU and yL must be different links
        if rng.random() < 0.5:
            ku = rng.randint(m + 2, n)
        else:
            kl = rng.randint(m + 2, n)

    def pre():
        return () if m == 0 else (rng.choice(IU),) + tuple(rng.choice(TU) for _ in range(m - 1))

    def post(k):
        return tuple(rng.choice(TU) for _ in range(k - m - 1))

    return Jointed(m, ju, pre(), pre(), post(ku), post(kl))


def random_items(rng, n, extended=False, force=None):
    IU, TU, JU = _names("IU", extended), _names("TU", extended), _names("JU", extended)
    items, width, direct = [], 0, False
    if force:
        items.append(_jointed(rng, n, force[0], force[1], IU, TU))
        width = 2
    while width < n:
        if n - width >= 2 and rng.random() < 0.5:
            items.append(_jointed(rng, n, rng.randrange(0, n - 1), rng.choice(JU), IU, TU))
            width += 2
            continue
        k = rng.randint(1, n)
        chain = (rng.choice(IU),) + tuple(rng.choice(TU) for _ in range(k - 1))
        if k == 1 and chain[0] == "IU-1":
            if direct:  # a second direct drive would repeat primary link 1 as an input
                chain = (rng.choice(IU[1:]),)
            direct = True
        items.append(Disjointed(chain))
        width += 1
    rng.shuffle(items)
    return items


def scramble(rng, grm):
    """The same mechanism written differently: new link ids (negative ones too), new axis names,
    coaxial groups as random trees instead of stars, turning and gear pairs in any orientation
    and order, inputs in another order. Returns (grm, old link -> new link)."""
    st = analyse(grm)
    lm = dict(zip(st.links, rng.sample(range(-30, 400), len(st.links))))
    labs = sorted(st.groups)
    pool = [f"ax{i}" for i in range(60)] + list("abcdefghijklmnopqrstuvwxyz")
    newlab = dict(zip(labs, rng.sample(pool, len(labs))))
    thin = []
    for lab, (root, members) in sorted(st.groups.items()):
        placed, members = [root], list(members)
        rng.shuffle(members)
        for v in members:
            u = rng.choice(placed)
            placed.append(v)
            a, b = (lm[u], lm[v]) if rng.random() < 0.7 else (lm[v], lm[u])
            thin.append((a, b, newlab[lab]))
    rng.shuffle(thin)
    gears = [(lm[a], lm[b]) if rng.random() < 0.5 else (lm[b], lm[a]) for a, b in grm.gear_pairs]
    rng.shuffle(gears)
    inputs = [lm[v] for v in grm.inputs]
    rng.shuffle(inputs)
    return GRM(tuple(lm[v] for v in grm.primary), tuple(inputs), tuple(thin), tuple(gears)), lm


def composed_pairs(comp, lm):
    cols = [lm[c.input] for c in comp.columns]
    out, i = set(), 0
    for it in comp.items:
        out.add((it, tuple(cols[i : i + it.width])))
        i += it.width
    return out


def _cases():
    rng = random.Random(20240601)
    cases = []
    # every JU at m = 0, 1, 2 (a JU on link m needs m <= n - 2)
    for ju in _names("JU"):
        for m in (0, 1, 2):
            cases.append((f"{ju}-m{m}", m + 2, False, (m, ju), rng.randrange(10**9)))
    for i in range(72):
        n = 1 + i % 3 if i < 60 else 4
        cases.append((f"rand{i}-dof{n}", n, i % 4 == 3, None, rng.randrange(10**9)))
    return cases


@pytest.mark.parametrize("case", _cases(), ids=lambda c: c[0])
def test_generated_grm_is_recovered(case):
    _, n, extended, force, seed = case
    rng = random.Random(seed)
    items = random_items(rng, n, extended, force)
    comp = compose(n, items)
    g, lm = scramble(rng, comp.grm)
    st = analyse(g)
    ds = decompose(g, extended=extended)
    assert not ds.truncated
    assert composed_pairs(comp, lm) in [pairs(d) for d in ds]
    T = tsai_matrix(st)
    for d in ds[:4]:
        assert verify(g, d)
        check_cover(g, d)
        assert same_matrix(unitwise_in_file_numbering(g, d), T), d.describe()
    # the same search twice gives the same answer, in the same order
    assert [d.describe() for d in decompose(g, extended=extended)] == [d.describe() for d in ds]


@pytest.mark.parametrize("name", ["fig1", "fig3"])
def test_scrambled_paper_grm(name):
    rng = random.Random(name)
    g0 = load_example(name)
    for _ in range(5):
        g, lm = scramble(rng, g0)
        ds = decompose(g)
        assert len(ds) == 1
        d = ds[0]
        want = {(it, tuple(lm[v] for v in ins)) for it, ins in pairs(decompose(g0)[0])}
        assert pairs(d) == want
        assert same_matrix(unitwise_in_file_numbering(g, d), tsai_matrix(analyse(g)))


# --------------------------------------------------------------------------- several compositions


@pytest.mark.parametrize("ju,tu", [("JU-2", "TU-5"), ("JU-4", "TU-8"), ("JU-5", "TU-7")])
def test_jointed_equals_disjointed(ju, tu):
    """docs/THEORY.md section 4: JU-2/4/5 whose lower output is the next primary link, with the upper
    sub-MTL continuing, is the same mechanism as two disjointed MTLs with TU-5/8/7."""
    items = [Jointed(1, ju, ("IU-1",), ("IU-2",), ("TU-1",), ()), Disjointed(("IU-1",))]
    comp = compose(3, items)
    ds = decompose(comp.grm)
    got = sorted((d.all_disjointed, d.describe()) for d in ds)
    assert len(ds) == 2
    assert got[0][0] is False and got[1][0] is True
    dis = [d for d in ds if d.all_disjointed][0]
    assert set(dis.items) == {Disjointed(("IU-1", "TU-1", tu)), Disjointed(("IU-2", "TU-1")), Disjointed(("IU-1",))}
    assert ds[0].all_disjointed  # all-disjointed compositions come first
    T = tsai_matrix(analyse(comp.grm))
    for d in ds:
        assert same_matrix(unitwise_in_file_numbering(comp.grm, d), T)


def test_ju1_and_ju3_have_no_disjointed_equivalent():
    for ju in ("JU-1", "JU-3"):
        comp = compose(3, [Jointed(1, ju, ("IU-1",), ("IU-2",), ("TU-1",), ()), Disjointed(("IU-1",))])
        ds = decompose(comp.grm, extended=True)
        assert len(ds) == 1 and not ds[0].all_disjointed


def test_limit_and_budget():
    # two JU-2 pairs whose lower outputs are primary link 2: several compositions
    items = [Disjointed(("IU-1",))] + [Jointed(1, "JU-2", ("IU-2",), ("IU-2",), ("TU-1",), ())] * 2
    g = compose(5, items).grm
    full = decompose(g)
    assert len(full) == 7 and not full.truncated
    one = decompose(g, limit=1)
    assert len(one) == 1 and one.truncated
    with pytest.raises(DecompositionBudgetError) as err:
        decompose(g, budget=200)
    assert "stopped after 200 steps" in str(err.value)
    assert isinstance(err.value, GRMError)


def test_big_grm_is_bounded():
    """A 45-DOF GRM near the size limit decomposes quickly."""
    n = 45
    items = [Disjointed(("IU-1",) + ("TU-1",) * (n - 1))] + [Disjointed(("IU-2",))] * (n - 1)
    g = compose(n, items).grm
    ds = decompose(g)
    assert len(ds) == 1 and set(ds[0].items) == set(items)


# --------------------------------------------------------------------------- not made of units


def fig1_with_extra_planet():
    """Fig. 1 with a planet 9 on the JU's private link 6, meshing with input 4: a valid GRM whose
    pattern is no catalogue unit."""
    g = load_example("fig1")
    return GRM(g.primary, g.inputs, g.turning_pairs + ((6, 9, "e"),), g.gear_pairs + ((9, 4),))


def test_not_made_of_units():
    g = fig1_with_extra_planet()
    st = analyse(g)
    check_solvable(st)  # a valid, solvable GRM
    assert decompose(g) == [] and decompose(g, extended=True) == []
    u = undecomposable_links(g)
    assert 9 in u.links and (9, 4) in u.gear_pairs
    assert 1 not in u.links and u.inputs == (5,)
    assert "9" in u.message() and "[9, 4]" in u.message()
    assert undecomposable_links(load_example("fig1")) is None


def test_units_that_do_not_fit_together():
    """Every link fits some unit, but no set of MTLs covers the graph: the closest cover names
    what it leaves over. (A composed GRM with one gear pair moved: [16, 1] was [16, x].)"""
    g = GRM(
        (0, 1, 2, 3),
        (4, 5, 14),
        ((0, 1, "P1"), (0, 4, "F1"), (0, 5, "F1"), (0, 6, "P1"), (0, 7, "P1"), (0, 8, "P1"), (0, 14, "P1"),
         (0, 17, "P1"), (1, 2, "P2"), (1, 10, "P2"), (1, 11, "F3"), (1, 13, "P2"), (1, 15, "P2"), (2, 3, "P3"),
         (2, 12, "P3"), (2, 18, "P3"), (2, 19, "F5"), (7, 9, "F2"), (14, 16, "F4")),
        ((4, 8), (8, 9), (9, 6), (5, 7), (6, 11), (11, 10), (10, 12), (12, 13), (13, 3), (7, 15), (16, 1),
         (16, 17), (17, 15), (15, 18), (18, 19), (19, 3)),
    )
    check_solvable(analyse(g))
    assert decompose(g, extended=True) == []
    u = undecomposable_links(g)
    assert u.links == (14, 16, 17) and u.gear_pairs == ((16, 1), (16, 17), (17, 15))
    assert "left over" in u.message()


def test_extended_units_are_opt_in():
    comp = compose(2, [Disjointed(("IU-3y", "TU-1")), Disjointed(("IU-1",))])
    g = comp.grm
    assert decompose(g) == []
    ds = decompose(g, extended=True)
    assert len(ds) == 1 and set(ds[0].items) == set(comp.items)
    assert "extended=True" in undecomposable_links(g).message()


def test_verify_rejects_a_wrong_decomposition():
    g = load_example("fig1")
    d = decompose(g)[0]
    assert verify(g, d)
    other = load_example("fig3")
    assert not verify(other.relabel(links={9: 4, 4: 9}), d)
    from dataclasses import replace

    bad = replace(d, items=(d.items[0], Jointed(1, "JU-3", ("IU-1",), ("IU-1",), ("TU-1",), ())))
    assert not verify(g, bad)


def test_invalid_grm_raises():
    g = load_example("fig1")
    with pytest.raises(GRMError):
        decompose(GRM(g.primary, g.inputs, g.turning_pairs, g.gear_pairs[:-1]))
