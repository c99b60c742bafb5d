"""Derive the unit atlas from structural rules instead of trusting the table (docs/THEORY.md section 8).

A *local unit* is drawn on its primary link ``p`` with the port links (``x``, ``y`` for a
disjointed unit; ``xU``, ``xL``, ``yU``, ``yL`` for a jointed unit) and up to a few private links
``1``, ``2``, ...; local axes ``A`` (before p), ``B`` (after p) and private axes ``C``, ``D``, ...

Rules (section 8, disjointed units; the jointed analogue below):

1. the thin tree, rooted at ``p``, is in canonical form with contiguous labels: every axis is one
   star hung on its member nearest ``p``; so every ``A``/``B`` turning pair is pivoted on ``p``
   (``p``-``x`` carries ``A`` and ``p``-``y`` carries ``B``) and a private axis is a star on one
   link whose own turning pair has another axis;
2. the ports are pivoted on ``p`` on their axes: IU ``x``, ``y`` on ``B`` (an IU has no axis ``A``);
   TU ``x`` on ``A``, ``y`` on ``B``; JU ``xU``, ``xL`` on ``A``, ``yU``, ``yL`` on ``B``;
3. ``L-1-dof`` gear pairs (``L-2`` for a disjointed unit), each with exactly one transfer vertex;
4. every private link has at least two of (gear pairs, links pivoted on it);
5. the kinematic system has a unique solution, and the gain is neither 0 nor constant (a constant
   gain means a locked loop);
6. the output ``y`` carries nothing (no link is pivoted on it); dropped for ``extended``.

Isomorphic results (ports and ``A``, ``B`` fixed; private link names and private labels free)
count once: a coloured graph (one vertex per link, thin edge, gear edge and axis) and its
pynauty certificate. IU-1 (``x = y``, two links) is the trivial case outside the search.

Jointed units (2 DOF, paper Table II): rules 1-4 with ``L-3`` gear pairs; the gain matrix ``G``
(``[q_xU,p; q_xL,p] = G [q_yU,p; q_yL,p]``) has ``G21 = 0`` and ``G12 != 0``; ``G11``, ``G22`` are
neither 0 nor constant; no link is locked to its pivot (every relative rotation of the thin tree
is non-zero); and the 2-DOF chain is *non-fractionated*: no link is a cut vertex of the graph
(thin and gear edges) whose removal leaves two parts of one DOF each (:func:`fractionation`).
Rule 6 does not apply (JU-2 and JU-4 carry a link on an output).

This module only uses the core (canonical form, solver, unit model); the CLI calls it.
"""
from __future__ import annotations

import hashlib
from collections import Counter
from dataclasses import dataclass, field
from functools import lru_cache
from itertools import combinations, product

import networkx as nx
import pynauty
import sympy

from .canonical import _circuit, build_tree
from .exprs import ratio
from .kinematics import SingularError, solve_symbolic
from .model import GRMError
from .units import Unit, register, units as catalogue_units

KINDS = ("IU", "TU", "JU")
PORTS = {"IU": ("x", "y"), "TU": ("x", "y"), "JU": ("xU", "xL", "yU", "yL")}
INPUTS = {"IU": ("x",), "TU": ("x",), "JU": ("xU", "xL")}
OUTPUTS = {"IU": ("y",), "TU": ("y",), "JU": ("yU", "yL")}
PORT_AXIS = {
    "IU": {"x": "B", "y": "B"},
    "TU": {"x": "A", "y": "B"},
    "JU": {"xU": "A", "xL": "A", "yU": "B", "yL": "B"},
}
DOF = {"IU": 1, "TU": 1, "JU": 2}
PRIVATE_AXES = tuple("CDEFGH")
# Hard bounds: what the search may be asked for from the command line.
MAX_LINKS = {"IU": 6, "TU": 6, "JU": 7}
DEFAULT_LINKS = {"IU": 5, "TU": 5, "JU": 7}

# Rejection reasons (for the statistics and for explaining a catalogue unit that is not derived).
R_TREE = "thin tree not canonical/contiguous"
R_PORTS = "a port not pivoted on p on its axis (or an IU using axis A)"
R_COUNT = "wrong number of gear pairs"
R_TRANSFER = "a gear pair without exactly one transfer vertex"
R_PRIVATE = "a private link with fewer than two of (gear pairs, links pivoted on it)"
R_SINGULAR = "no unique solution (singular)"
R_ZERO = "gain identically 0"
R_CONST = "constant gain (locked loop)"
R_YCARRIES = "the output y carries a link"
R_G21 = "G21 != 0"
R_G12 = "G12 = 0"
R_LOCKED = "a link locked to its pivot (locked loop)"
R_FRACTIONATED = "fractionated"


# --------------------------------------------------------------------------- candidate graphs


def _private_names(n: int) -> tuple[str, ...]:
    return tuple(str(i + 1) for i in range(n))


def canonical_trees(kind: str, n_private: int):
    """Every thin tree of a local unit in canonical form with contiguous labels.

    Ports pivoted on ``p`` on their axes; the private links ``1..n`` take any pivot and axis such
    that every axis is a star on one centre (``A``, ``B`` on ``p``) whose own axis differs.
    Private axes are named in order of first use (C, D, ...), so relabelled copies are not
    repeated; private-link permutations are left to the isomorphism filter.
    Yields tuples of ``(pivot, link, axis)``.
    """
    ports = PORTS[kind]
    fixed = tuple(("p", v, PORT_AXIS[kind][v]) for v in ports)
    privs = _private_names(n_private)
    links = ("p",) + ports + privs
    port_labels = ("B",) if kind == "IU" else ("A", "B")
    labels = port_labels + PRIVATE_AXES[:n_private]
    choices = [[(u, lab) for u in links if u != v for lab in labels] for v in privs]
    for combo in product(*choices):
        parent = {v: "p" for v in ports}
        plabel = dict(PORT_AXIS[kind])
        for v, (u, lab) in zip(privs, combo):
            parent[v], plabel[v] = u, lab
        if not _is_tree(parent):
            continue
        # first-use order of private axes
        used = [plabel[v] for v in privs if plabel[v] in PRIVATE_AXES]
        firsts = list(dict.fromkeys(used))
        if firsts != list(PRIVATE_AXES[: len(firsts)]):
            continue
        if not _canonical_stars(parent, plabel):
            continue
        yield fixed + tuple((parent[v], v, plabel[v]) for v in privs)


def _is_tree(parent) -> bool:
    for v in parent:
        seen = set()
        while v != "p":
            if v in seen:
                return False
            seen.add(v)
            v = parent[v]
    return True


def _canonical_stars(parent, plabel) -> bool:
    centre = {}
    for v, lab in plabel.items():
        c = parent[v]
        if centre.setdefault(lab, c) != c:
            return False  # one axis on two centres: not contiguous, or not canonical
        if c != "p" and plabel[c] == lab:
            return False  # coaxial with its pivot: not canonical
    return True


@dataclass(frozen=True)
class _Tree:
    thin: tuple
    parent: dict
    plabel: dict
    depth: dict
    links: tuple
    valid_pairs: tuple  # unordered link pairs with exactly one transfer vertex


def _tree(kind: str, thin) -> _Tree:
    links = {"p"}
    for a, b, _ in thin:
        links.update((a, b))
    parent, plabel, depth, _ = build_tree("p", links, thin)
    # the tree must already be canonical: build_tree's re-hanging leaves it as it is
    if not all(parent[b] == a and plabel[b] == lab for a, b, lab in thin):
        raise GRMError("thin tree not in canonical form")
    order = _link_order(kind, links)
    pairs = []
    for a, b in combinations(order, 2):
        try:
            _circuit(a, b, parent, plabel, depth, "")
        except GRMError:
            continue
        pairs.append((a, b))
    return _Tree(tuple(thin), parent, plabel, depth, tuple(order), tuple(pairs))


def _link_order(kind: str, links) -> list:
    """Inputs, private links, p, outputs: gear [a, b] is written with a before b (ratio e_b_a)."""
    privs = sorted((v for v in links if v != "p" and v not in PORTS[kind]), key=lambda s: (len(s), s))
    return list(INPUTS[kind]) + privs + ["p"] + list(OUTPUTS[kind])


def _private_rule_ok(kind, thin, gears) -> bool:
    count = Counter()
    for a, _, _ in thin:
        count[a] += 1
    for a, b in gears:
        count[a] += 1
        count[b] += 1
    ports = set(PORTS[kind]) | {"p"}
    links = {b for _, b, _ in thin}
    return all(count[v] >= 2 for v in links if v not in ports)


def _y_carries(kind, thin) -> bool:
    outs = set(OUTPUTS[kind])
    return any(a in outs for a, _, _ in thin)


# --------------------------------------------------------------------------- isomorphism


def _encode(kind: str, thin, gears):
    """Coloured graph: links (p, each port, private), thin edges, gear edges, axes (A, B, private).

    Returns (number of vertices, adjacency lists, colour classes in a fixed order, vertex names).
    """
    links = ["p"] + list(PORTS[kind])
    links += sorted({b for _, b, _ in thin} - set(links), key=lambda s: (len(s), s))
    idx = {v: i for i, v in enumerate(links)}
    names = list(links)
    adj: dict[int, list[int]] = {i: [] for i in range(len(links))}
    classes = [[idx["p"]]] + [[idx[v]] for v in PORTS[kind]]
    classes.append([idx[v] for v in links if v != "p" and v not in PORTS[kind]])

    def add(name, nbrs):
        i = len(names)
        names.append(name)
        adj[i] = []
        for j in nbrs:
            adj[i].append(j)
            adj[j].append(i)
        return i

    thin_v = [add(("thin", a, b), [idx[a], idx[b]]) for a, b, _ in thin]
    gear_v = [add(("gear", a, b), [idx[a], idx[b]]) for a, b in gears]
    axes = sorted({lab for _, _, lab in thin})
    axis_v = {}
    for lab in axes:
        axis_v[lab] = add(("axis", lab), [t for t, (_, _, l2) in zip(thin_v, thin) if l2 == lab])
    classes.append(thin_v)
    classes.append(gear_v)
    classes.append([axis_v["A"]] if "A" in axis_v else [])
    classes.append([axis_v["B"]] if "B" in axis_v else [])
    classes.append([axis_v[lab] for lab in axes if lab not in ("A", "B")])
    return len(names), adj, classes, names


def _nauty(kind, thin, gears):
    n, adj, classes, names = _encode(kind, thin, gears)
    g = pynauty.Graph(n, adjacency_dict={i: sorted(set(v)) for i, v in adj.items()},
                      vertex_coloring=[set(c) for c in classes if c])
    sizes = tuple(len(c) for c in classes)
    return g, sizes, names


def iso_key(kind: str, thin, gears) -> str:
    """Isomorphism key of a local unit (ports and A, B fixed; private names and labels free)."""
    g, sizes, _ = _nauty(kind, thin, gears)
    h = hashlib.sha256((kind + ":" + "-".join(map(str, sizes)) + ":").encode() + pynauty.certificate(g))
    return h.hexdigest()[:24]


def _nx_graph(kind, thin, gears):
    n, adj, classes, names = _encode(kind, thin, gears)
    G = nx.Graph()
    for ci, cls in enumerate(classes):
        for i in cls:
            G.add_node(i, colour=ci, name=names[i])
    for i, nbrs in adj.items():
        for j in nbrs:
            G.add_edge(i, j)
    return G


def isomorphism(kind: str, thin1, gears1, thin2, gears2) -> dict | None:
    """Link map (and axis map, under key ``"axes"``) of unit 1 onto unit 2, or None."""
    G1, G2 = _nx_graph(kind, thin1, gears1), _nx_graph(kind, thin2, gears2)
    gm = nx.algorithms.isomorphism.GraphMatcher(G1, G2, node_match=lambda a, b: a["colour"] == b["colour"])
    if not gm.is_isomorphic():
        return None
    links, axes = {}, {}
    for i, j in gm.mapping.items():
        a, b = G1.nodes[i]["name"], G2.nodes[j]["name"]
        if isinstance(a, str):
            links[a] = b
        elif a[0] == "axis":
            axes[a[1]] = b[1]
    return {"links": links, "axes": axes}


def canonical_names(kind: str, thin, gears):
    """The unit with private links renamed 1, 2, ... and private axes C, D, ... in pynauty's
    canonical order, gears oriented inputs -> privates -> p -> outputs: isomorphic units give the
    identical text."""
    g, _, names = _nauty(kind, thin, gears)
    lab = pynauty.canon_label(g)
    rank = {names[v]: pos for pos, v in enumerate(lab)}
    ports = set(PORTS[kind]) | {"p"}
    privs = sorted({b for _, b, _ in thin} - ports, key=lambda v: rank[v])
    lm = {v: v for v in ports}
    lm.update({v: str(i + 1) for i, v in enumerate(privs)})
    paxes = sorted({lab for _, _, lab in thin} - {"A", "B"}, key=lambda a: rank[("axis", a)])
    am = {"A": "A", "B": "B"}
    am.update({a: PRIVATE_AXES[i] for i, a in enumerate(paxes)})
    order = {v: i for i, v in enumerate(_link_order(kind, set(lm.values())))}
    thin2 = tuple(sorted(((lm[a], lm[b], am[l]) for a, b, l in thin),
                         key=lambda e: (e[0] != "p", order[e[0]], order[e[1]])))
    gears2 = []
    for a, b in gears:
        a, b = lm[a], lm[b]
        if order[a] > order[b]:
            a, b = b, a
        gears2.append((a, b))
    gears2 = tuple(sorted(gears2, key=lambda e: (order[e[0]], order[e[1]])))
    return thin2, gears2


# --------------------------------------------------------------------------- gains and rules


def _is_const(expr) -> bool:
    return not sympy.sympify(expr).free_symbols


def _zero(expr) -> bool:
    return sympy.cancel(expr) == 0


def _solve(kind, thin, gears):
    links = {"p"}
    for a, b, _ in thin:
        links.update((a, b))
    parent, plabel, depth, _ = build_tree("p", links, thin)
    circuits = tuple(_circuit(j, k, parent, plabel, depth, f"[{j}, {k}]") for j, k in gears)
    return solve_symbolic(parent, circuits, list(OUTPUTS[kind]), what="unit")


def fractionation(kind: str, thin, gears):
    """A cut vertex splitting the chain (thin and gear edges) into two parts of one DOF each, with
    the parts' link sets, or None. A part's DOF is its turning pairs less its gear pairs (the cut
    vertex belongs to every part)."""
    G = nx.MultiGraph()
    edges = [(a, b, "t") for a, b, _ in thin] + [(a, b, "g") for a, b in gears]
    for a, b, t in edges:
        G.add_edge(a, b, t=t)
    for v in nx.articulation_points(nx.Graph(G)):
        H = G.copy()
        H.remove_node(v)
        parts = []
        for comp in nx.connected_components(H):
            comp = set(comp)
            dof = sum(1 if t == "t" else -1 for a, b, t in edges if (a in comp or b in comp))
            parts.append((dof, comp))
        if any(d == 1 for d, _ in parts) and sum(d for d, _ in parts) == DOF[kind]:
            return v, [sorted(c) for d, c in parts]
    return None


def check(kind: str, thin, gears, extended: bool = False):
    """(the first rule the local unit breaks, as one of the ``R_*`` strings, or None; the gain,
    when the unit got as far as being solved). ``thin`` as ``(pivot, link, axis)`` rooted at ``p``,
    in canonical form (a non-canonical tree is reported as such)."""
    try:
        t = _tree(kind, thin)
    except GRMError:
        return R_TREE, None
    if not _canonical_stars(t.parent, t.plabel):
        return R_TREE, None
    if any(t.parent.get(v) != "p" or t.plabel.get(v) != PORT_AXIS[kind][v] for v in PORTS[kind]):
        return R_PORTS, None
    if kind == "IU" and "A" in t.plabel.values():
        return R_PORTS, None
    if len(gears) != len(t.links) - 1 - DOF[kind] or len({frozenset(g) for g in gears}) != len(gears):
        return R_COUNT, None
    valid = {frozenset(p) for p in t.valid_pairs}
    if any(frozenset(g) not in valid for g in gears):
        return R_TRANSFER, None
    if not _private_rule_ok(kind, thin, gears):
        return R_PRIVATE, None
    if kind != "JU" and not extended and _y_carries(kind, thin):
        return R_YCARRIES, None
    return _check_solution(kind, thin, gears)


def _check_solution(kind, thin, gears):
    try:
        sol = _solve(kind, thin, gears)
    except SingularError:
        return R_SINGULAR, None
    if kind != "JU":
        g = sympy.cancel(sol["x"][0])
        if g == 0:
            return R_ZERO, g
        if _is_const(g):
            return R_CONST, g
        return None, g
    G = sympy.Matrix([[sympy.cancel(e) for e in sol["xU"]], [sympy.cancel(e) for e in sol["xL"]]])
    if G[1, 0] != 0:
        return R_G21, G
    if G[0, 1] == 0:
        return R_G12, G
    for e in (G[0, 0], G[1, 1]):
        if e == 0:
            return R_ZERO, G
        if _is_const(e):
            return R_CONST, G
    for v, row in sol.items():
        if all(_zero(e) for e in row):
            return R_LOCKED, G
    if fractionation(kind, thin, gears) is not None:
        return R_FRACTIONATED, G
    return None, G


# --------------------------------------------------------------------------- the search


@dataclass
class Derived:
    """One derived unit: its graph as a :class:`Unit`, the catalogue unit it matches (if any)."""

    unit: Unit  # named after the catalogue unit when matched, else e.g. "TU-d1"
    key: str
    matched: str | None = None
    link_map: dict | None = None  # derived local link -> catalogue local link
    axis_map: dict | None = None

    @property
    def gain(self):
        return self.unit.gain

    def mapped_gain(self):
        """The derived gain written in the matched catalogue unit's ratio symbols."""
        if self.matched is None:
            return self.gain
        return map_gain(self.gain, self.unit, self.link_map, _catalogue()[self.matched])

    def to_json(self) -> dict:
        d = self.unit.to_json()
        d["provenance"] = "derived"
        d["matched"] = self.matched
        d["key"] = self.key
        return d


@dataclass
class Derivation:
    kind: str
    max_links: int
    extended: bool
    derived: list[Derived]
    missing: list[str]  # catalogue units of this kind (and mode) not derived
    rejected: dict = field(default_factory=dict)  # reason -> number of candidates
    candidates: int = 0

    @property
    def matched(self) -> list[str]:
        return [d.matched for d in self.derived if d.matched]

    @property
    def new(self) -> list[Derived]:
        return [d for d in self.derived if d.matched is None]

    def to_json(self) -> dict:
        return {
            "kind": self.kind,
            "max_links": self.max_links,
            "extended": self.extended,
            "matched": self.matched,
            "new": [d.to_json() for d in self.new],
            "missing": self.missing,
            "candidates": self.candidates,
            "rejected": dict(self.rejected),
            "derived": [d.to_json() for d in self.derived],
        }


def _candidates(kind: str, n_links: int, extended: bool, stats: Counter):
    """Graphs with n_links links passing the structural rules 1-4 (and 6), one per isomorphism class."""
    n_private = n_links - 1 - len(PORTS[kind])
    if n_private < 0:
        return {}
    n_gears = n_links - 1 - DOF[kind]
    seen = {}
    for thin in canonical_trees(kind, n_private):
        if kind != "JU" and not extended and _y_carries(kind, thin):
            stats["trees: " + R_YCARRIES] += 1
            continue
        t = _tree(kind, thin)
        privs = [v for v in t.links if v != "p" and v not in PORTS[kind]]
        children = Counter(a for a, _, _ in thin)
        for gears in combinations(t.valid_pairs, n_gears):
            stats["candidates"] += 1
            cnt = Counter(children)
            for a, b in gears:
                cnt[a] += 1
                cnt[b] += 1
            if any(cnt[v] < 2 for v in privs):
                stats[R_PRIVATE] += 1
                continue
            key = iso_key(kind, thin, gears)
            if key in seen:
                stats["isomorphic duplicate"] += 1
                continue
            seen[key] = (thin, gears)
    return seen


@lru_cache(maxsize=None)
def _catalogue() -> dict[str, Unit]:
    return {u.name: u for u in catalogue_units(extended=True)}


@lru_cache(maxsize=None)
def _catalogue_keys() -> dict[str, str]:
    """Isomorphism key -> catalogue name (IU-1, the trivial unit, has no graph in the search)."""
    out = {}
    for u in _catalogue().values():
        if u.port("x") == u.port("y") and u.kind != "JU":
            continue
        out[iso_key(u.kind, _canonical_thin(u), u.gears)] = u.name
    return out


def _canonical_thin(u: Unit):
    """A unit's turning pairs in canonical form (as its solver sees them)."""
    parent, plabel, _, _, _ = u.structure
    return tuple((parent[v], v, plabel[v]) for v in sorted(parent))


def map_gain(expr, unit: Unit, link_map: dict, target: Unit):
    """Rewrite ``expr`` (in ``unit``'s ratio symbols) in ``target``'s, through a link map."""
    tg = {frozenset(g): g for g in target.gears}
    subs = {}
    for a, b in unit.gears:
        ma, mb = link_map[a], link_map[b]
        j, k = tg[frozenset((ma, mb))]
        subs[ratio(a, b)] = ratio(ma, mb) if (j, k) == (ma, mb) else 1 / ratio(mb, ma)
    return expr.xreplace(subs) if hasattr(expr, "xreplace") else expr


def _trivial_iu() -> Unit:
    return Unit("IU-1", "IU", "derived (trivial: x = y)", (("p", "x", "B"),), (), (("x", "x"), ("y", "x")))


def derive(kind: str, max_links: int | None = None, extended: bool = False) -> Derivation:
    """Derive the local units of one kind with up to ``max_links`` links and match them to the
    catalogue (``atlas.units.units(extended=True)``) by isomorphism.

    Defaults: 5 links for IU/TU, 7 for JU (the paper's Table II; JUs need at least 5 links).
    The result is cached per (kind, max_links, extended): treat it as read-only.
    """
    if kind not in KINDS:
        raise GRMError(f"unknown unit kind {kind!r} (have: {', '.join(KINDS)})")
    if max_links is None:
        max_links = DEFAULT_LINKS[kind]
    if not isinstance(max_links, int) or not 2 <= max_links <= MAX_LINKS[kind]:
        raise GRMError(f"max links for {kind}: {max_links} is outside 2..{MAX_LINKS[kind]}")
    if kind == "JU":
        extended = False  # rule 6 does not apply to jointed units
    return _derive(kind, max_links, bool(extended))


@lru_cache(maxsize=None)
def _derive(kind: str, max_links: int, extended: bool) -> Derivation:
    stats: Counter = Counter()
    found: list[tuple[int, tuple, tuple, object]] = []
    for n_links in range(2, max_links + 1):
        for key, (thin, gears) in _candidates(kind, n_links, extended, stats).items():
            reason, gain = _check_solution(kind, thin, gears)
            if reason is not None:
                stats[reason] += 1
                continue
            found.append((n_links, key, thin, gears))
    cat = _catalogue()
    ckeys = _catalogue_keys()
    derived = []
    if kind == "IU":
        derived.append(Derived(_trivial_iu(), "trivial", "IU-1", {"p": "p", "x": "x"}, {"B": "B"}))
    new_rows = []
    for n_links, key, thin, gears in found:
        name = ckeys.get(key)
        if name is not None:
            cu = cat[name]
            maps = isomorphism(kind, thin, gears, _canonical_thin(cu), cu.gears)
            assert maps is not None
            # the derived graph itself, under its own names, so its gain is computed from it
            du = Unit(name, kind, f"derived = {name}", thin, tuple(gears), (), None)
            derived.append(Derived(du, key, name, maps["links"], maps["axes"]))
        else:
            new_rows.append((n_links, canonical_names(kind, thin, gears), key))
    # New units: named by size, then canonical text, so names do not depend on the search order
    # or on max_links. Those whose output carries a link (extended rules only) are numbered apart,
    # with a "y" suffix, so the published-rule names are the same in both modes.
    new_rows.sort(key=lambda r: (r[0], repr(r[1])))
    counters = {"": 0, "y": 0}
    for n_links, (thin, gears), key in new_rows:
        yflag = "y" if kind != "JU" and _y_carries(kind, thin) else ""
        counters[yflag] += 1
        source = "extended (derived)" if yflag else "derived"
        du = Unit(f"{kind}-d{counters[yflag]}{yflag}", kind, source, thin, gears, (), None)
        derived.append(Derived(du, key))
    derived.sort(key=lambda d: _sort_key(d.unit.name))
    want = [u.name for u in catalogue_units(extended=extended, kind=kind) if u.n_links <= max_links]
    got = {d.matched for d in derived}
    missing = [nm for nm in want if nm not in got]
    stats_out = {k: v for k, v in stats.items() if k != "candidates"}
    return Derivation(kind, max_links, extended, derived, missing, stats_out, stats["candidates"])


def _sort_key(name: str):
    kind, rest = name.split("-", 1)
    d = rest.startswith("d")
    digits = "".join(ch for ch in rest if ch.isdigit())
    return (KINDS.index(kind), d, rest.endswith("y"), int(digits or 0), name)


def explain(name: str, extended: bool = True):
    """Why a catalogue unit is or is not derived: the first rule it breaks (None: it passes)."""
    u = _catalogue()[name]
    if u.kind != "JU" and u.port("x") == u.port("y"):
        return None
    reason, _ = check(u.kind, _canonical_thin(u), u.gears, extended=extended)
    return reason


def derived_catalogue(extended: bool = False, jointed: bool = True, max_links: int = 5) -> list[Unit]:
    """The derived unit set as :class:`atlas.units.Unit` objects.

    A derived unit that matches a catalogue unit is returned as that catalogue unit (same name,
    graph, ratio symbols and gain), so an atlas built on the derived set agrees with one built on
    the catalogue wherever they overlap; a new one is named ``IU-d1``, ``TU-d3``, ``JU-d2``
    (``...y`` when its output carries a link: extended rules only) with source ``derived``.
    The new ones are registered (:func:`atlas.units.register`), so ``atlas.units.get`` resolves
    their names (and so composition, unit-by-unit evaluation and the enumerator can use them).
    ``max_links`` bounds the disjointed units; JUs are searched up to 7 links.
    """
    cat = _catalogue()
    out = []
    kinds = ["IU", "TU"] + (["JU"] if jointed else [])
    for kind in kinds:
        ml = DEFAULT_LINKS["JU"] if kind == "JU" else max_links
        for d in derive(kind, ml, extended).derived:
            out.append(cat[d.matched] if d.matched else d.unit)
    register([u for u in out if u.name not in cat])
    return out


def thin_text(u: Unit) -> str:
    """Turning pairs as ``p-x A, p-1 C, ...``."""
    return ", ".join(f"{a}-{b} {lab}" for a, b, lab in u.thin)


def gears_text(u: Unit) -> str:
    return " ".join(f"[{a},{b}]" for a, b in u.gears) or "none"
