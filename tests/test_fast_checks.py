"""The per-candidate fast paths against their slow, independent counterparts, on every
candidate of small atlases: compose from cached item templates against placing every unit with
the builder, in any order of the items; Tsai modulo p (sparse elimination) and unit-by-unit
modulo p (positional gear values) against exact rational arithmetic; the nauty graph built in one
go against pynauty's own constructor."""
import random

import pynauty
import pytest

from atlas import compose as C
from atlas import enumerate as E
from atlas.canonical import _encode, analyse
from atlas.exprs import ratio_name, sample_value
from atlas.kinematics import PRIME, det_mod, det_numeric, sample_mod, to_mod, tsai_mod, tsai_mod_rows, tsai_numeric
from atlas.model import GRM
from atlas.unitwise import unitwise_mod, unitwise_mod_rows, unitwise_numeric


def _candidates(n, links):
    budget = links - (n + 1)
    items = E._items(n, budget, "published", "any")
    for idx in E.Generator(n, items, budget).subtree():
        yield [items[i].item for i in idx]


def _builder_compose(n, items):
    b = C._Builder(n)
    placements, columns, inputs = [], [], []
    for idx, it in enumerate(items):
        C._add_item(b, idx, it, placements, columns, inputs)
    return C.Composed(n, tuple(items), b.finish(inputs), tuple(placements), tuple(columns))


@pytest.mark.parametrize("n,links", [(2, 9), (3, 11), (4, 13)])
def test_template_compose_equals_builder_in_any_order(n, links):
    rnd = random.Random(n * 100 + links)
    seen = 0
    for items in _candidates(n, links):
        rnd.shuffle(items)  # the direct drive (and every other item) also placed after others
        assert C.compose(n, items) == _builder_compose(n, items)
        seen += 1
    assert seen > 100


def _mod_matrix(M):
    return [[to_mod(x) for x in row] for row in M]


@pytest.mark.parametrize("n,links", [(2, 9), (3, 10)])
def test_modular_checks_equal_exact_rationals(n, links):
    seen = 0
    for items in _candidates(n, links):
        comp = C.compose(n, items)
        st = analyse(comp.grm)
        names = [ratio_name(j, k) for j, k in comp.grm.gear_pairs]
        exact = {nm: sample_value(nm, 2) for nm in names}
        A = tsai_numeric(st, exact)
        assert A is not None
        vals = [sample_mod(nm, 2) for nm in names]
        assert vals == [to_mod(exact[nm]) for nm in names]
        want = _mod_matrix(A)
        assert tsai_mod_rows(st, vals) == want
        assert tsai_mod(st, dict(zip(names, vals))) == want
        assert unitwise_mod_rows(comp, vals) == want
        assert unitwise_mod(comp, dict(zip(names, vals))) == want
        assert _mod_matrix(unitwise_numeric(comp, exact)) == want
        assert all(0 <= x < PRIME for row in want for x in row)
        seen += 1
    assert seen > 50


@pytest.mark.parametrize("n", range(6))
def test_det_mod_equals_the_exact_determinant_modulo_p(n):
    # n <= 3 by the expansion, larger by elimination; singular matrices included
    from fractions import Fraction

    rng = random.Random(n)
    for trial in range(200):
        M = [[rng.choice([0, 0, 1, -1, rng.randrange(-9, 10), rng.randrange(PRIME)]) for _ in range(n)] for _ in range(n)]
        if n > 1 and trial % 5 == 0:
            M[-1] = [2 * x for x in M[0]]  # singular
        want = to_mod(det_numeric([[Fraction(x) for x in r] for r in M]))
        assert det_mod(M) == want
        assert det_mod([[x % PRIME for x in r] for r in M]) == want


def test_singular_system_is_refused_modulo_p():
    # the only gear pair meshes the base with primary link 2: input link 3 is free to turn
    g = GRM.from_json({"primary": [0, 1, 2], "inputs": [1, 3], "turning_pairs": [[0, 1, "a"], [1, 2, "b"], [0, 3, "c"]],
                       "gear_pairs": [[0, 2]]})
    st = analyse(g)
    names = [ratio_name(j, k) for j, k in g.gear_pairs]
    assert tsai_numeric(st, {nm: sample_value(nm, 1) for nm in names}) is None
    assert tsai_mod_rows(st, [sample_mod(nm, 1) for nm in names]) is None


def test_nauty_graph_built_in_one_go_equals_pynauty_constructor():
    for items in _candidates(3, 10):
        st = analyse(C.compose(3, items).grm)
        fast, _, _, _ = _encode(st)
        slow = pynauty.Graph(fast.number_of_vertices, adjacency_dict=fast.adjacency_dict, vertex_coloring=fast.vertex_coloring)
        assert pynauty.certificate(fast) == pynauty.certificate(slow)
        assert pynauty.canon_label(fast) == pynauty.canon_label(slow)


def test_vanishing_gain_denominator_falls_back_to_exact_rationals(monkeypatch):
    # pow(0, -1, p) raises ValueError: the check must then compare the exact matrices instead
    import atlas.enumerate as E

    items = E.mtl_items(3, 5)
    checked = 0
    for idx in list(E.candidates(3, items, 5))[:20]:
        its, sup = [items[i].item for i in idx], [s for i in idx for s in items[i].supports]
        want = E.evaluate_candidate(3, its, sup)
        if want.status != "ok":
            continue
        with monkeypatch.context() as m:
            m.setattr("atlas.enumerate.evaluate.unitwise_mod_rows", lambda comp, vals: pow(0, -1, (1 << 61) - 1))
            got = E.evaluate_candidate(3, its, sup)
        assert got.status == "ok" and got.key == want.key
        checked += 1
    assert checked >= 3


@pytest.mark.parametrize("n,budget,units", [(2, 7, "extended"), (3, 9, "extended"), (4, 11, "published")])
def test_cached_describe_parts_format_as_the_item_does(n, budget, units):
    """describe() fills each item's cached text around its inputs: the same text as the item's
    own describe, for every item and inputs of any width."""
    seen = 0
    for info in E._items(n, budget, units, "any"):
        it = info.item
        assert C._describe_parts(it) is not None
        for ins in ([1] * it.width, list(range(7, 7 + it.width)), list(range(123, 123 + it.width))):
            assert C.describe([it, it], ins + ins) == it.describe(ins) + "; " + it.describe(ins)
        seen += 1
    assert seen > 100


@pytest.mark.parametrize("n,links", [(2, 9), (3, 11), (4, 13)])
def test_structure_of_a_composition_equals_analyse(n, links):
    """analyse_composed takes the canonical stars compose() builds: the same Structure as the
    full analysis (tree, re-hanging, depths, groups, circuits), on every candidate."""
    from atlas.canonical import analyse_composed

    seen = 0
    for items in _candidates(n, links):
        comp = C.compose(n, items)
        assert analyse_composed(comp.grm, comp.tree) == analyse(comp.grm)
        seen += 1
    assert seen > 100


def _built(n, edges, gears, inputs):
    """A GRM and its stars as the composition's builder hangs them, from any turning pairs."""
    b = C._Builder(n)
    b.edges += edges
    b.gears += gears
    return b.finish_tree(inputs)


@pytest.mark.parametrize("n,links", [(2, 9), (3, 11)])
def test_item_circuits_are_reused_only_where_the_composition_hangs_the_item_alike(n, links, monkeypatch):
    """analyse_composed takes an item's gear circuits from its template, renumbered, where the
    composition hangs the item's links as the item alone does: on every candidate here. Told
    wrong offsets (links or axes), the check refuses the template and the circuits are walked
    in the composition: the same Structure as analyse either way."""
    import atlas.canonical as K

    calls = {"reused": 0, "refused": 0}
    real = K._item_circuits

    def counting(*a):
        r = real(*a)
        calls["reused" if r is not None else "refused"] += 1
        return r

    monkeypatch.setattr(K, "_item_circuits", counting)
    seen = 0
    for items in _candidates(n, links):
        comp = C.compose(n, items)
        want = analyse(comp.grm)
        assert K.analyse_composed(comp.grm, comp.tree) == want
        hints = comp.tree[4]
        if len(hints) > 1 and hints[1][1]:
            wrong_links = tuple((t, off + 1, aoff) for t, off, aoff in hints[:1]) + hints[1:]
            wrong_axes = tuple((t, off, aoff + 1) for t, off, aoff in hints)
            for h in (wrong_links, wrong_axes, tuple((t, 0, 0) for t, _o, _a in hints)):
                assert K.analyse_composed(comp.grm, comp.tree[:4] + (h,)) == want
            seen += 1
        assert K.analyse_composed(comp.grm, comp.tree[:4]) == want  # no templates: walked
    assert seen > 50 and calls["reused"] > 0 and calls["refused"] > 0


def test_structure_where_construction_does_not_make_it_valid_is_analysed_in_full():
    """What the builder's stars do not make certain (an input not on the base, a gear pair
    without a transfer vertex) gets analyse()'s result or its own error, never a shortcut."""
    from atlas.canonical import analyse_composed
    from atlas.model import GRMError

    items = next(it for it in _candidates(2, 8) if len(it) == 2)
    g0 = C.compose(2, items).grm
    edges, gears, inputs = list(g0.turning_pairs), list(g0.gear_pairs), list(g0.inputs)
    g, tree = _built(2, edges, gears, inputs)
    assert analyse_composed(g, tree) == analyse(g0)  # rebuilt as it was: the same structure
    cases = [
        _built(2, edges, gears, [inputs[0], 2]),  # link 2 pivots on link 1, not on the base
        _built(2, edges, [(0, 1)] + gears[1:], inputs),  # links 0 and 1 are coaxial: no transfer vertex
    ]
    for g, tree in cases:
        with pytest.raises(GRMError) as full:
            analyse(g)
        with pytest.raises(GRMError) as short:
            analyse_composed(g, tree)
        assert str(short.value) == str(full.value)


@pytest.mark.parametrize("n,budget", [(2, 7), (3, 9)])
def test_an_item_placed_alone_is_its_composition_alone(n, budget):
    """unitwise's per-item columns take the item's placements and gear pairs from its template:
    those of compose(n, [item]), for every item."""
    seen = 0
    for info in E._items(n, budget, "published", "any"):
        comp = C.compose(n, [info.item])
        assert C.placed_alone(n, info.item) == (comp.placements[0], comp.grm.gear_pairs)
        seen += 1
    assert seen > 100


def test_solving_for_some_links_gives_their_part_of_the_full_solution():
    """Tsai modulo p for the wanted links only (back-substitution over what they depend on)
    gives the same vectors as the full solve, for any choice of wanted links."""
    from atlas.kinematics import _solve_mod_rows, solve_mod_rows

    rng = random.Random(5)
    seen = 0
    for items in _candidates(3, 10):
        comp = C.compose(3, items)
        st = analyse(comp.grm)
        vals = [sample_mod(ratio_name(j, k), 3) for j, k in comp.grm.gear_pairs]
        driven = comp.grm.primary[1:]
        full = solve_mod_rows(st.parent, st.circuits, driven, vals)
        links = sorted(full)
        for want in (comp.grm.inputs, rng.sample(links, rng.randint(1, len(links))), links):
            got = _solve_mod_rows(st.parent, st.circuits, driven, vals, want)
            assert got == [full[v] for v in want]
        seen += 1
    assert seen > 50
