"""Structural validation, Tsai's canonical form, transfer vertices and the isomorphism key.

docs/THEORY.md section 1 (canonical form: every coaxial group re-hung as a star on its member nearest
the base) and section 6 (isomorphism key with pynauty).
"""
from __future__ import annotations

import hashlib
from collections import deque
from dataclasses import dataclass, field
from functools import lru_cache

import pynauty

from .model import GRM, GRMError
from .words import counted

# Hard bound on the size of what we analyse: nothing a user hands us may run for minutes.
MAX_LINKS = 200


@dataclass(frozen=True)
class Circuit:
    """The fundamental circuit of gear pair [j, k]: q_{j,c} = e_k_j * q_{k,c}."""

    j: int
    k: int
    carrier: int
    path_j: tuple[tuple[int, int], ...]  # signed edge variables giving q_{j,c}: (link, +1/-1)
    path_k: tuple[tuple[int, int], ...]
    # (link, a, b): the link's coefficient in q_{j,c} - e q_{k,c} is a + b e (derived from the
    # paths once: a circuit is shared by the compositions holding its item, see _item_circuits)
    terms: tuple = field(init=False, compare=False, repr=False)

    def __post_init__(self):
        ab: dict = {}
        for v, s in self.path_j:
            a, b = ab.get(v, (0, 0))
            ab[v] = (a + s, b)
        for v, s in self.path_k:
            a, b = ab.get(v, (0, 0))
            ab[v] = (a, b - s)
        object.__setattr__(self, "terms", tuple([(v, a, b) for v, (a, b) in ab.items()]))


@dataclass(frozen=True)
class Structure:
    """A validated GRM in canonical form."""

    grm: GRM
    parent: dict  # link -> its pivot in canonical form (base absent)
    plabel: dict  # link -> axis of the turning pair to its pivot
    depth: dict
    groups: dict  # axis -> (root, members other than the root, sorted)
    circuits: tuple[Circuit, ...]

    @property
    def base(self) -> int:
        return self.grm.base

    @property
    def links(self) -> tuple[int, ...]:
        return tuple(sorted(self.depth))

    def canonical_grm(self) -> GRM:
        thin = tuple(sorted((self.parent[v], v, self.plabel[v]) for v in self.parent))
        g = self.grm
        return GRM(g.primary, g.inputs, thin, g.gear_pairs, g.name)

    def primary_axes(self) -> tuple[str, ...]:
        return tuple(self.plabel[v] for v in self.grm.primary[1:])


def _fmt_edge(e) -> str:
    return "[" + ", ".join(str(x) if not isinstance(x, str) else repr(x) for x in e) + "]"


def analyse(grm: GRM) -> Structure:
    """Check every structural rule of docs/THEORY.md section 1; return the canonical form."""
    base = grm.base
    links = {a for a, _, _ in grm.turning_pairs}
    links.update([b for _, b, _ in grm.turning_pairs])
    links.add(base)
    if len(links) > MAX_LINKS:
        raise GRMError(f"{len(links)} links: more than the {MAX_LINKS} this tool analyses")
    if len(grm.gear_pairs) > MAX_LINKS:
        raise GRMError(f"{len(grm.gear_pairs)} gear pairs: more than the {MAX_LINKS} this tool analyses")

    # Every link named anywhere must be joined by a turning pair (the set test first: the loops
    # only find the one to name).
    if not (links.issuperset(grm.primary) and links.issuperset(grm.inputs)):
        for where, seq in (("primary", grm.primary), ("inputs", grm.inputs)):
            for v in seq:
                if v not in links:
                    raise GRMError(f"{where} names link {v}, which no turning pair joins")
    if not links.issuperset([v for pair in grm.gear_pairs for v in pair]):
        for j, k in grm.gear_pairs:
            for v in (j, k):
                if v not in links:
                    raise GRMError(f"gear pair {_fmt_edge((j, k))} names link {v}, which no turning pair joins")

    if len(set(grm.primary)) != len(grm.primary):
        dup = next(v for v in grm.primary if grm.primary.count(v) > 1)
        raise GRMError(f"primary chain repeats link {dup}")

    parent, plabel, cdepth, groups = build_tree(base, links, grm.turning_pairs)

    # Primary chain: a thin path from the base with distinct axes, in canonical form.
    prim = grm.primary
    for i in range(1, len(prim)):
        v, u = prim[i], prim[i - 1]
        if parent.get(v) != u:
            if v == base:
                raise GRMError(f"primary chain: link {v} is the base")
            axes_before = [plabel[w] for w in prim[1:i]]
            if plabel[v] in axes_before:
                raise GRMError(
                    f"primary chain repeats axis '{plabel[v]}': joint {i} (link {u}-{v}) is coaxial with an earlier joint"
                )
            raise GRMError(f"primary chain is not a thin path from the base: link {v} is not pivoted on link {u}")

    n = len(prim) - 1
    inputs = grm.inputs
    if len(inputs) != n:
        raise GRMError(f"a {n}-DOF GRM needs {counted(n, 'input')}, got {len(inputs)}")
    if len(set(inputs)) != len(inputs):
        dup = next(v for v in inputs if inputs.count(v) > 1)
        raise GRMError(f"input link {dup} is repeated")
    for v in inputs:
        if v == base:
            raise GRMError(f"input link {v} is the base")
        if parent.get(v) != base:
            raise GRMError(f"input link {v} is not pivoted on the base {base} (it pivots on link {parent[v]})")

    L = len(links)
    if len(grm.gear_pairs) != L - 1 - n:
        raise GRMError(f"{L} links and {n} DOF need {counted(L - 1 - n, 'gear pair')}, got {len(grm.gear_pairs)}")

    seen_pairs = set()
    circuits = []
    for j, k in grm.gear_pairs:
        if j == k:
            raise GRMError(f"gear pair {_fmt_edge((j, k))} meshes link {j} with itself")
        pair = (j, k) if j < k else (k, j)
        if pair in seen_pairs:
            raise GRMError(f"gear pair {_fmt_edge((j, k))} is repeated")
        seen_pairs.add(pair)
        circuits.append(_circuit(j, k, parent, plabel, cdepth, None))

    return Structure(grm, parent, plabel, cdepth, groups, tuple(circuits))


def analyse_composed(grm: GRM, tree: tuple) -> Structure:
    """analyse() for a GRM that atlas.compose built, whose turning pairs are already the canonical
    stars: each link pivots on the root of its axis group (``tree``: the stars as compose's
    finish_tree gives them, (parent, axis, depth, groups)). The checks that construction does not
    make certain are kept (the primary chain, the inputs on the base, the link and gear counts,
    every gear pair's circuit); where one fails, analyse() names the fault."""
    base = grm.base
    parent, plabel, depth, groups = tree[:4]
    if len(parent) != len(grm.turning_pairs):  # a link reached twice (compose refuses that)
        return analyse(grm)
    if len(depth) > MAX_LINKS or len(grm.gear_pairs) != len(depth) - 1 - grm.dof:
        return analyse(grm)
    prim = grm.primary
    if any(parent.get(prim[i]) != prim[i - 1] for i in range(1, len(prim))):
        return analyse(grm)
    inputs = grm.inputs
    if len(inputs) != grm.dof or len(set(inputs)) != len(inputs) or any(parent.get(v) != base for v in inputs):
        return analyse(grm)
    seen = set()
    for j, k in grm.gear_pairs:
        pair = (j, k) if j < k else (k, j)
        if j == k or pair in seen or j not in depth or k not in depth:
            return analyse(grm)
        seen.add(pair)
    n = grm.dof
    hints = tree[4] if len(tree) > 4 and all(plabel.get(i) == _primary_axis(i) for i in range(1, n + 1)) else None
    if hints is None:
        circuits = [_circuit(j, k, parent, plabel, depth, None) for j, k in grm.gear_pairs]
    else:
        circuits, at = [], 0
        gears = grm.gear_pairs
        for t, off, aoff in hints:
            ng = len(t.gears)
            pairs = gears[at : at + ng]
            own = _item_circuits(t, off, aoff, parent, plabel, n, pairs)
            circuits += own if own is not None else [_circuit(j, k, parent, plabel, depth, None) for j, k in pairs]
            at += ng
    return Structure(grm, parent, plabel, depth, groups, tuple(circuits))


@lru_cache(maxsize=None)
def _primary_axis(i: int) -> str:
    return f"P{i}"


@lru_cache(maxsize=None)
def _created_axis(k: int) -> str:
    return f"F{k}"


def _item_circuits(t, off: int, aoff: int, parent: dict, plabel: dict, n: int, pairs: tuple) -> list | None:
    """The circuits of an item's gear pairs ``pairs`` in a composition (``t``: its atlas.compose
    template; ``off``, ``aoff``: the links and axes the items before it created), from the item's
    own circuits renumbered, when they are its gear pairs renumbered and the composition hangs
    every link the item created as the item alone does (the same pivot and axis, renumbered) on
    the same primary chain: a circuit's path is then the same path renumbered. None otherwise
    (or where the item alone has no such tree)."""
    if t.tree is None:
        return None
    for v, pv, lab, k in t.own:
        w = v + off
        if parent.get(w) != (pv + off if pv > n else pv) or plabel.get(w) != (_created_axis(k + aoff) if k else lab):
            return None
    cache = t.circuits
    out = cache.get(off)
    if out is None:
        own = cache.get("alone")
        if own is None:
            tp, ta, td = t.tree
            try:
                own = [_circuit(j, k, tp, ta, td, None) for j, k in t.gears]
            except (GRMError, KeyError):  # named by the composition's own circuits
                own = False
            cache["alone"] = own
        if own is False:
            out = False
        else:
            def sh(v):
                return v + off if v > n else v

            out = [Circuit(sh(c.j), sh(c.k), sh(c.carrier), tuple((sh(v), x) for v, x in c.path_j),
                           tuple((sh(v), x) for v, x in c.path_k)) for c in own]
            out = (tuple((c.j, c.k) for c in out), out)
        cache[off] = out
    if out is False or out[0] != pairs:
        return None
    return out[1]


def build_tree(base, links, turning_pairs):
    """Spanning-tree and contiguity checks, then the canonical re-hanging.

    Returns (parent, axis of the edge to the parent, depth, groups) of the canonical form.
    """
    adj: dict[int, list[tuple[int, str]]] = {v: [] for v in links}
    for a, b, lab in turning_pairs:
        adj[a].append((b, lab))
        adj[b].append((a, lab))
    depth, tparent, tlabel = _bfs(base, adj)
    # n - 1 edges reaching all n links are a spanning tree: no self-loop, cycle or second part
    # (composed GRMs, the bulk of the work); otherwise find the first offending pair for the message
    if len(turning_pairs) != len(links) - 1 or len(depth) != len(links):
        _tree_errors(base, links, turning_pairs, depth)

    # Each axis label must be one connected group of turning pairs.
    by_label: dict[str, set[int]] = {}
    for v, lab in tlabel.items():
        by_label.setdefault(lab, set()).update((v, tparent[v]))
    groups = {}
    for lab, members in by_label.items():
        # the root: the member nearest the base (unique when the group is contiguous: a second
        # member as near has its parent edge outside the group, which the check below refuses)
        root = min(members, key=depth.__getitem__)
        others = sorted(v for v in members if v != root)
        # connected iff every non-root member's tree parent edge carries the label
        for v in others:
            if tlabel.get(v) != lab:
                _not_contiguous(lab, members, depth, tlabel)
        groups[lab] = (root, tuple(others))

    # Re-hang: every link pivots on the root of the group of its parent edge.
    parent = {}
    for lab, (root, members) in groups.items():
        for v in members:
            parent[v] = root
    plabel = dict(tlabel)
    cdepth = {base: 0}
    order = sorted(parent, key=lambda v: depth[v])
    for v in order:
        cdepth[v] = cdepth[parent[v]] + 1

    return parent, plabel, cdepth, groups


def _not_contiguous(lab, members, depth, tlabel):
    root = min(members, key=lambda v: (depth[v], v))
    for v in members:
        if v != root and tlabel.get(v) != lab:
            raise GRMError(f"axis '{lab}' is not contiguous: link {v} is on it but not joined to link {root} through it")
    raise AssertionError("a non-contiguous axis without an offending link")  # pragma: no cover


def _bfs(base, adj):
    """Depth, parent and axis of the parent edge of every link reached from the base, breadth first
    (neighbours by link, then axis)."""
    depth = {base: 0}
    tparent: dict[int, int] = {}
    tlabel: dict[int, str] = {}
    dq = deque([base])
    while dq:
        u = dq.popleft()
        du = depth[u] + 1
        for w, lab in sorted(adj[u]):
            if w not in depth:
                depth[w] = du
                tparent[w] = u
                tlabel[w] = lab
                dq.append(w)
    return depth, tparent, tlabel


def _tree_errors(base, links, turning_pairs, depth):
    """Raise GRMError for the first turning pair (in the given order) that joins a link to itself
    or closes a cycle, else for the lowest link the base does not reach."""
    adj: dict[int, list[tuple[int, str]]] = {v: [] for v in links}
    uf = {v: v for v in links}

    def find(v):
        while uf[v] != v:
            uf[v] = uf[uf[v]]
            v = uf[v]
        return v

    for a, b, lab in turning_pairs:
        if a == b:
            raise GRMError(f"turning pair {_fmt_edge((a, b, lab))} joins link {a} to itself")
        ra, rb = find(a), find(b)
        if ra == rb:
            path = _tree_path(adj, a, b)
            raise GRMError(
                f"turning pairs form a cycle: {_fmt_edge((a, b, lab))} closes the loop through links "
                + "-".join(map(str, path))
            )
        uf[ra] = rb
        adj[a].append((b, lab))
        adj[b].append((a, lab))
    missing = sorted(links - set(depth))
    if missing:
        raise GRMError(f"link {missing[0]} is not connected to the base {base} by turning pairs")
    raise AssertionError("not a spanning tree, yet no offending turning pair")  # pragma: no cover


def _tree_path(adj, a, b):
    """Path a..b in the forest built so far (for the cycle message)."""
    prev = {a: None}
    dq = deque([a])
    while dq:
        u = dq.popleft()
        if u == b:
            break
        for w, _ in adj[u]:
            if w not in prev:
                prev[w] = u
                dq.append(w)
    path, v = [], b
    while v is not None:
        path.append(v)
        v = prev.get(v)
    return path[::-1]


def _circuit(j, k, parent, plabel, depth, e) -> Circuit:
    """``e``: how the gear pair is named in a message (None: ``[j, k]``)."""
    # Thin path j .. lca .. k: up from j to the lowest common ancestor, then down to k.
    up_j, up_k = [j], [k]
    a, b = j, k
    da, db = depth[a], depth[b]
    while da > db:
        a = parent[a]
        up_j.append(a)
        da -= 1
    while db > da:
        b = parent[b]
        up_k.append(b)
        db -= 1
    while a != b:
        a, b = parent[a], parent[b]
        up_j.append(a)
        up_k.append(b)
    # edge i joins verts[i] and verts[i + 1]; its variable is the link on its child side: the
    # first nu edges go up (child verts[i]), the others down (child verts[i + 1])
    nu = len(up_j) - 1
    child = up_j[:-1] + up_k[-2::-1]
    labels = [plabel[v] for v in child]
    changes = [i for i in range(1, len(labels)) if labels[i] != labels[i - 1]]
    if len(changes) != 1:
        e = _fmt_edge((j, k)) if e is None else e
        if not changes:
            raise GRMError(
                f"gear pair {e} has no transfer vertex: links {j} and {k} are coaxial (axis '{labels[0]}') and cannot mesh"
            )
        verts = up_j + up_k[-2::-1]
        raise GRMError(
            f"gear pair {e} has {len(changes) + 1} axes on its circuit (path "
            + "-".join(map(str, verts))
            + "); it needs exactly one transfer vertex"
        )
    ci = changes[0]
    c = up_j[ci] if ci <= nu else up_k[len(up_k) - 1 - (ci - nu)]
    # q_{j,c} and q_{k,c} as signed edge variables, walking away from the carrier c
    # from c to j: +1 on an up edge (its child nearer j), -1 on a down edge; from c to k the reverse
    if ci <= nu:
        path_j = tuple([(v, 1) for v in reversed(child[:ci])])
        path_k = tuple([(v, -1) for v in child[ci:nu]] + [(v, 1) for v in child[nu:]])
    else:
        path_j = tuple([(v, -1) for v in reversed(child[nu:ci])] + [(v, 1) for v in reversed(child[:nu])])
        path_k = tuple([(v, 1) for v in child[ci:]])
    return Circuit(j, k, c, path_j, path_k)


# --------------------------------------------------------------------------- isomorphism key

# Colour classes of the nauty encoding, in a fixed order (docs/THEORY.md section 6).
ROLE_BASE, ROLE_PRIMARY, ROLE_PRIMARY_INPUT, ROLE_EE, ROLE_EE_INPUT, ROLE_SEC_INPUT, ROLE_SEC = range(7)
CLASS_THIN, CLASS_GEAR, CLASS_AXIS = 7, 8, 9
N_CLASSES = 10


def _roles(st: Structure) -> dict[int, int]:
    g = st.grm
    inputs = set(g.inputs)
    roles = dict.fromkeys(st.links, ROLE_SEC)  # in link order
    for v in inputs:
        if v in roles:
            roles[v] = ROLE_SEC_INPUT
    prim = g.primary
    for v in prim[1:-1]:
        roles[v] = ROLE_PRIMARY_INPUT if v in inputs else ROLE_PRIMARY
    roles[prim[-1]] = ROLE_EE_INPUT if prim[-1] in inputs else ROLE_EE
    roles[prim[0]] = ROLE_BASE
    return roles


@dataclass(frozen=True)
class Canonical:
    key: str
    grm: GRM  # canonical numbering, labels and gear orientation
    link_map: dict  # original link -> canonical link
    label_map: dict  # original axis -> canonical axis
    flipped: frozenset  # canonical gear pairs (j, k) whose original orientation was [k, j]
    column_order: tuple[int, ...]  # canonical column c comes from original column column_order[c]


class _Graph(pynauty.Graph):
    """A pynauty.Graph built in one go: pynauty's constructor checks every vertex number and
    copies every list, which costs more than nauty itself on these small graphs, and the
    encoding is valid by construction (vertices 0..nv-1, a partition of all of them)."""

    def __init__(self, nv: int, adjacency: dict, partition: list):
        self.number_of_vertices = nv
        self.directed = False
        self._adjacency_dict = adjacency
        self._vertex_coloring = partition if len(partition) > 1 else []


def _encode(st: Structure):
    roles = _roles(st)
    links = st.links
    nl = len(links)
    parent = st.parent
    thin = sorted(parent)  # one thin edge per non-base link (child)
    axes = sorted(st.groups)
    nt, nc = len(thin), len(st.circuits)
    nv = nl + nt + nc + len(axes)
    colours = [[] for _ in range(N_CLASSES)]
    adj: dict[int, list[int]] = {}  # undirected: the edges listed from their non-link end only
    off = nl
    # links 0..nl-1 (every composition) are their own index
    idx = range(nl) if links[0] == 0 and links[-1] == nl - 1 else {v: i for i, v in enumerate(links)}
    for v in links:
        colours[roles[v]].append(idx[v])
    for t, v in enumerate(thin, off):
        adj[t] = [idx[v], idx[parent[v]]]
    colours[CLASS_THIN] = list(range(off, off + nt))
    off += nt
    for t, c in enumerate(st.circuits, off):
        adj[t] = [idx[c.j], idx[c.k]]
    colours[CLASS_GEAR] = list(range(off, off + nc))
    off += nc
    axis_v = {a: off + t for t, a in enumerate(axes)}
    for a in axes:
        adj[axis_v[a]] = []
    plabel = st.plabel
    for t, v in enumerate(thin):
        adj[axis_v[plabel[v]]].append(nl + t)
    colours[CLASS_AXIS] = list(axis_v.values())
    sizes = tuple(len(c) for c in colours)
    partition = [set(c) for c in colours if c]
    return _Graph(nv, adj, partition), sizes, links, roles


def networkx_encoding(st: Structure):
    """The same coloured encoding as a networkx graph (node attribute 'c'), for an independent
    isomorphism check with VF2: links by role, one node per thin edge, per axis and per gear pair."""
    import networkx as nx

    roles = _roles(st)
    G = nx.Graph()
    for v in st.links:
        G.add_node(("l", v), c=roles[v])
    for v, u in st.parent.items():
        G.add_node(("t", v), c="thin")
        G.add_edge(("t", v), ("l", v))
        G.add_edge(("t", v), ("l", u))
        G.add_node(("a", st.plabel[v]), c="axis")
        G.add_edge(("a", st.plabel[v]), ("t", v))
    for i, c in enumerate(st.circuits):
        G.add_node(("g", i), c="gear")
        G.add_edge(("g", i), ("l", c.j))
        G.add_edge(("g", i), ("l", c.k))
    return G


def nauty_key(st: Structure) -> str:
    graph, sizes, _, _ = _encode(st)
    return _key(sizes, pynauty.certificate(graph))


def _key(sizes, cert: bytes) -> str:
    h = hashlib.sha256(("-".join(map(str, sizes)) + ":").encode() + cert)
    return h.hexdigest()[:24]


@lru_cache(maxsize=1024)
def axis_name(i: int) -> str:
    """a, b, ..., z, aa, ab, ... (primary axes first)."""
    s = ""
    i += 1
    while i:
        i, r = divmod(i - 1, 26)
        s = chr(97 + r) + s
    return s


def canonicalize(st: Structure) -> Canonical:
    """Key and canonical numbering: base 0, primary 1..n, secondary links numbered by a walk over
    the canonically labelled graph, so that isomorphic GRMs give identical records."""
    graph, sizes, links, roles = _encode(st)
    lab = pynauty.canon_label(graph)  # lab[i] = vertex placed at canonical position i
    cert = pynauty.certificate(graph)
    key = _key(sizes, cert)
    nl = len(links)
    rank = {links[vert]: pos for pos, vert in enumerate(lab) if vert < nl}
    g = st.grm
    n = g.dof
    new = {v: i for i, v in enumerate(g.primary)}
    # Secondary links: inputs first (by canonical rank), then a breadth-first walk over gear and
    # thin edges among secondary links, neighbours in canonical rank order.
    # (the walk runs on canonical ranks, so that neighbours sort as plain integers)
    by_rank = {rank[v]: v for v in links if v not in new}
    nbrs: dict[int, set[int]] = {r: set() for r in by_rank}
    for c in st.circuits:
        a, b = rank[c.j], rank[c.k]
        if a in nbrs and b in nbrs:
            nbrs[a].add(b)
            nbrs[b].add(a)
    for v, u in st.parent.items():
        a, b = rank[v], rank[u]
        if a in nbrs and b in nbrs:
            nbrs[a].add(b)
            nbrs[b].add(a)
    rest = sorted(by_rank)
    start = [r for r in rest if roles[by_rank[r]] == ROLE_SEC_INPUT]
    nxt = n + 1
    dq = deque()
    done: set[int] = set()
    for seed in start:
        new[by_rank[seed]] = nxt
        nxt += 1
        done.add(seed)
        dq.append(seed)
    for seed in [None] + rest:
        if seed is not None:
            if seed in done:
                continue
            new[by_rank[seed]] = nxt
            nxt += 1
            done.add(seed)
            dq.append(seed)
        while dq:
            u = dq.popleft()
            for w in sorted(nbrs[u]):
                if w not in done:
                    new[by_rank[w]] = nxt
                    nxt += 1
                    done.add(w)
                    dq.append(w)
    # Axes: primary axes a.. in joint order, then the others by their first canonical turning pair.
    label_map = {}
    for i, v in enumerate(g.primary[1:]):
        label_map[st.plabel[v]] = axis_name(i)
    parent, plabel = st.parent, st.plabel
    thin_new = sorted([(new[parent[v]], new[v], plabel[v]) for v in parent])
    for _, _, lab in thin_new:
        if lab not in label_map:
            label_map[lab] = axis_name(len(label_map))
    thin_new = tuple([(a, b, label_map[lab]) for a, b, lab in thin_new])
    # Gear orientation: secondary before primary, then by number (so the last gear of an MTL
    # reads e_<primary>_<secondary>, as the paper writes it). okey: canonical links are 0..nl-1,
    # so secondary links keep their number and primary ones come after all of them.
    okey = [v + nl if v <= n else v for v in range(nl)]
    keyed = []
    flipped = set()
    for c in st.circuits:
        a, b = new[c.j], new[c.k]
        ka, kb = okey[a], okey[b]
        if ka < kb:
            keyed.append((ka, kb, a, b))
        else:
            keyed.append((kb, ka, b, a))
            flipped.add((b, a))
    keyed.sort()  # by (okey, okey): okey is one-to-one, so the links never decide
    gears = [(a, b) for _ka, _kb, a, b in keyed]
    order = sorted(range(n), key=lambda i: new[g.inputs[i]])
    inputs = tuple(new[g.inputs[i]] for i in order)
    cg = GRM(tuple(range(n + 1)), inputs, thin_new, tuple(gears), "")
    return Canonical(key, cg, new, label_map, frozenset(flipped), tuple(order))
