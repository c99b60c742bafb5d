"""Property tests: presentation changes never change the mechanism (docs/THEORY.md sections 1, 2, 6).

For a GRM g and a presentation change (rename axis labels, renumber links, reorder turning / gear
pairs, reorder inputs, flip gear pairs, re-hang coaxial links on other members of their coaxial
group), Tsai's structure matrix of the changed GRM equals the original one with the ratio symbols
renamed by the link map (a flipped gear pair [k, j] has e_j_k = 1/e_k_j) and the columns in the
new input order, and the isomorphism key and the canonical record are unchanged.
"""
import json
from functools import lru_cache

import pytest
import sympy
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from atlas.canonical import analyse, canonicalize
from atlas.compose import Disjointed, Jointed, compose
from atlas.exprs import ratio
from atlas.kinematics import check_solvable, tsai_matrix
from atlas.model import GRM, load_example

COMPOSITIONS = {
    # the paper's Fig. 1a decomposition (the same mechanism as fig1.json)
    "compose-fig1": (3, (Disjointed(("IU-1",)), Jointed(1, "JU-1", ("IU-1",), ("IU-1",), ("TU-1",), ()))),
    "compose-d2": (2, (Disjointed(("IU-1",)), Disjointed(("IU-2", "TU-2")))),
    # gear pairs on the base, three coaxial groups on secondary links, 19 links
    "compose-d3": (3, (Disjointed(("IU-3",)), Disjointed(("IU-4", "TU-1")), Disjointed(("IU-5", "TU-3", "TU-9")))),
    # a jointed unit on the base (m = 0: its inputs on a new base axis)
    "compose-j0": (2, (Jointed(0, "JU-2", (), (), ("TU-1",), ()),)),
    "compose-j5": (3, (Disjointed(("IU-1",)), Jointed(1, "JU-5", ("IU-2",), ("IU-1",), ("TU-1",), ()))),
}
BASES = ["fig1", "fig3", *COMPOSITIONS]

SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@lru_cache(maxsize=None)
def base_grm(name: str) -> GRM:
    if name in COMPOSITIONS:
        n, items = COMPOSITIONS[name]
        return compose(n, items).grm
    return load_example(name)


@lru_cache(maxsize=None)
def reference(name: str):
    g = base_grm(name)
    s = analyse(g)
    check_solvable(s)
    c = canonicalize(s)
    return s, tsai_matrix(s), c.key, c.grm


def same_matrix(A, B) -> bool:
    return A.shape == B.shape and all(sympy.cancel(a - b) == 0 for a, b in zip(A, B))


# ----------------------------------------------------------------------------- transformations


class Variant:
    """A presentation of the base GRM, with what is needed to predict its structure matrix."""

    def __init__(self, g: GRM):
        self.links = {v: v for v in g.links}  # original link -> new link
        self.labels = {lab: lab for _, _, lab in g.turning_pairs}  # original axis -> new axis
        self.turning = list(g.turning_pairs)  # in original link names / labels
        self.gears = list(g.gear_pairs)  # original pairs, in output order
        self.flipped = [False] * len(g.gear_pairs)  # per entry of self.gears
        self.input_order = list(range(len(g.inputs)))  # new column c = original column input_order[c]
        self.g = g
        self.int_labels = False  # write integer-like labels as JSON integers

    def grm(self) -> GRM:
        m, lab = self.links, self.labels
        doc = {
            "primary": [m[v] for v in self.g.primary],
            "inputs": [m[self.g.inputs[i]] for i in self.input_order],
            "turning_pairs": [[m[a], m[b], self._label(lab[s])] for a, b, s in self.turning],
            "gear_pairs": [[m[k], m[j]] if f else [m[j], m[k]] for (j, k), f in zip(self.gears, self.flipped)],
        }
        # Through JSON text, as a user would hand it to the CLI.
        return GRM.from_text(json.dumps(doc))

    def _label(self, s: str):
        if self.int_labels:
            try:
                if str(int(s)) == s:
                    return int(s)
            except ValueError:
                pass
        return s

    def expected_matrix(self, A: sympy.Matrix) -> sympy.Matrix:
        m = self.links
        subs = {}
        for (j, k), f in zip(self.gears, self.flipped):
            # pair [j, k] carries e_k_j; written [m(k), m(j)] it carries e_m(j)_m(k) = 1/e_m(k)_m(j)
            subs[ratio(j, k)] = 1 / ratio(m[k], m[j]) if f else ratio(m[j], m[k])
        B = A.xreplace(subs)
        return B[:, self.input_order]


LABEL_TEXT = st.one_of(
    st.text(min_size=1, max_size=10),
    st.integers(-10**6, 10**6).map(str),  # integers-as-strings (also written as JSON integers)
    st.sampled_from(["a", "b", "c", "d", "A", "B", "P1", "F1", "0", "1", "e_1_2", " ", "é", "x" * 64]),
)
LINK_ID = st.one_of(st.integers(-30, 60), st.integers(-10**9, 10**9))


def rename_labels(draw, v: Variant):
    old = sorted(v.labels)
    new = draw(st.lists(LABEL_TEXT, min_size=len(old), max_size=len(old), unique=True))
    v.labels = dict(zip(old, new))
    v.int_labels = draw(st.booleans())


def renumber_links(draw, v: Variant):
    old = sorted(v.links)
    new = draw(st.lists(LINK_ID, min_size=len(old), max_size=len(old), unique=True))
    v.links = dict(zip(old, new))


def reorder_pairs(draw, v: Variant):
    v.turning = draw(st.permutations(v.turning))
    order = draw(st.permutations(range(len(v.gears))))
    v.gears = [v.gears[i] for i in order]
    v.flipped = [v.flipped[i] for i in order]


def reorder_inputs(draw, v: Variant):
    v.input_order = list(draw(st.permutations(range(len(v.g.inputs)))))


def flip_gears(draw, v: Variant):
    v.flipped = draw(st.lists(st.booleans(), min_size=len(v.gears), max_size=len(v.gears)))


def rehang(draw, v: Variant):
    """Replace every coaxial star by a random tree on the same members (root kept nearest the base)."""
    s = analyse(v.g)
    turning = []
    for lab in sorted(s.groups):
        root, members = s.groups[lab]
        placed = [root]
        for w in draw(st.permutations(members)):
            pivot = draw(st.sampled_from(placed))
            turning.append((pivot, w, lab))
            placed.append(w)
    v.turning = turning


TRANSFORMS = {
    "labels": [rename_labels],
    "links": [renumber_links],
    "order": [reorder_pairs, reorder_inputs],
    "flip": [flip_gears],
    "rehang": [rehang],
    "all": [rehang, rename_labels, renumber_links, reorder_pairs, reorder_inputs, flip_gears],
}


def check_variant(name: str, v: Variant):
    _, A, key, cgrm = reference(name)
    g2 = v.grm()
    s2 = analyse(g2)
    check_solvable(s2)
    A2 = tsai_matrix(s2)
    want = v.expected_matrix(A)
    assert same_matrix(A2, want), (g2, A2, want)
    c2 = canonicalize(s2)
    assert c2.key == key, g2
    assert c2.grm == cgrm, (g2, c2.grm, cgrm)


@pytest.mark.parametrize("name", BASES)
@pytest.mark.parametrize("what", [k for k in TRANSFORMS if k != "all"])
@settings(max_examples=8, **SETTINGS)
@given(data=st.data())
def test_single_transform_keeps_mechanism(what, name, data):
    v = Variant(base_grm(name))
    for t in TRANSFORMS[what]:
        t(data.draw, v)
    check_variant(name, v)


@pytest.mark.parametrize("name", BASES)
@settings(max_examples=25, **SETTINGS)
@given(data=st.data())
def test_all_transforms_keep_mechanism(name, data):
    v = Variant(base_grm(name))
    for t in TRANSFORMS["all"]:
        t(data.draw, v)
    check_variant(name, v)


# ----------------------------------------------------------------------------- fixed cases


def test_rehang_is_not_vacuous():
    """fig1 with input 5 re-pivoted on primary link 1 and link 7 on link 5 (all axis 'a')."""
    g = base_grm("fig1")
    tp = [list(t) for t in g.turning_pairs]
    tp[1] = [1, 5, "a"]
    tp[3] = [5, 7, "a"]
    g2 = GRM(g.primary, g.inputs, tuple(map(tuple, tp)), g.gear_pairs, g.name)
    assert g2.turning_pairs != g.turning_pairs
    s1, s2 = analyse(g), analyse(g2)
    assert s2.parent == s1.parent and s2.canonical_grm() == s1.canonical_grm()
    assert same_matrix(tsai_matrix(s2), tsai_matrix(s1))
    assert canonicalize(s2).key == canonicalize(s1).key


def test_compositions_are_valid_and_distinct():
    keys = {}
    for name in BASES:
        keys[name] = reference(name)[2]
    # the paper's composition is Fig. 1a; the rest are different mechanisms
    assert keys["compose-fig1"] == keys["fig1"]
    others = [k for n, k in keys.items() if n != "compose-fig1"]
    assert len(set(others)) == len(others)


def test_key_sees_a_real_change():
    """Control: moving one gear mesh to another link changes the key (the key is not constant)."""
    g = base_grm("fig1")
    gears = list(g.gear_pairs)
    gears[4] = (4, 8)  # the lower output meshes link 8 instead of primary link 2
    g2 = GRM(g.primary, g.inputs, g.turning_pairs, tuple(gears))
    s2 = analyse(g2)
    assert canonicalize(s2).key != reference("fig1")[2]
