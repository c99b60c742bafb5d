"""Drawings of GRM graphs in the paper's style (Chen & Huang 2001, Figures 1a and 3c).

Primary links are solid circles in a row from the base (left) to the end-effector (right), input
links solid rectangles (a direct-drive primary link 1 too), other links hollow circles; turning
pairs are thin lines labelled with their axis, gear pairs heavy lines.

:func:`layout` is a pure function of the graph (link ids, pairs; not their order in the file):
primary link i sits at (2i, 0); secondary links go on integer grid slots above and below the row
(and on the row beyond its ends). A cost counts edge length, height, edge crossings, lines running
through nodes, axis labels on nodes, on other labels or on lines, and nearly parallel edges at a
node. Three deterministic starts (greedy by placed neighbours, greedy by thin-tree depth, stress
majorisation snapped to the grid) descend by relocations and swaps to a local optimum; the
cheapest is improved by an iterated local search that kicks the links in penalised terms to their
next-best slots. No randomness: candidates are visited in a fixed order, costs are rounded before
comparison and ties go to the first, so every run and every process gives the same coordinates.

:func:`draw` renders with matplotlib's Agg/SVG/PDF backends (never a display). Every artist has a
gid, which the SVG writes as ``id="..."`` on a ``<g>`` group:

- nodes ``primary-link-<id>``, ``input-link-<id>``, ``secondary-link-<id>``
  (node numbers ``label-link-<id>``),
- turning pairs ``thin-<pivot>-<link>`` (axis letters ``axis-<pivot>-<link>``),
- gear pairs ``gear-<j>-<k>``,
- unit shading ``unit-<i>`` with caption ``unit-caption-<i>`` (a translucent band around the
  unit's links and the pairs between them).

Each group also gets ``class="..."`` (``node primary``, ``edge thin``, ``edge gear``, ...).
"""
from __future__ import annotations

import io
import math
from collections import deque
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from .canonical import analyse
from .model import GRM, GRMError

FORMATS = ("svg", "png", "pdf")

# Grid: primary link i at (2i, 0); secondary links on integer slots with y != 0.
PRIMARY_STEP = 2

# Cost weights (grid units; nodes are at least 1 apart).
W_LEN = 1.0
W_CROSS = 6.0
W_NODE_ON_EDGE = 60.0
NODE_EDGE_CLEAR = 0.5
W_LABEL_NODE = 15.0
LABEL_NODE_CLEAR = 0.48
W_LABEL_LABEL = 15.0
LABEL_LABEL_CLEAR = 0.55
W_LABEL_EDGE = 4.0
LABEL_EDGE_CLEAR = 0.3
W_ANGLE = 4.0
MIN_ANGLE_COS = math.cos(math.radians(20))
W_HEIGHT = 0.15
MAX_ROUNDS = 40
KICKS = 3  # next-best slots tried per link in the iterated local search
KICK_BUDGET = 40  # kicks at most
STRESS_SCALE = 1.2
BIG = 30  # more secondary links than this: one start and fewer kicks
MAX_DRAW_LINKS = 60
STRESS_ITERATIONS = 200


# --------------------------------------------------------------------------- layout


class _Problem:
    """Every term of the layout cost as a table of node indices, for vectorised evaluation.

    Term kinds (columns are node indices):
      len (a, b)            edge length
      height (w,)           distance from the primary row
      cross (a, b, c, d)    edges a-b and c-d (no common end) cross
      node_edge (w, a, b)   node w lies on edge a-b
      label_label (a, b, c, d)  axis labels of thin edges a-b and c-d collide
      label_node (a, b, w)  axis label of thin edge a-b sits on node w
      label_edge (a, b, c, d)   axis label of thin edge a-b sits on the line c-d
      angle (s, f, g)       edges s-f and s-g leave s nearly parallel
    """

    KINDS = ("len", "height", "cross", "node_edge", "label_label", "label_node", "label_edge", "angle")

    def __init__(self, grm: GRM):
        analyse(grm)  # the layout assumes a valid GRM (thin edges form a tree, primary chain)
        self.links = list(grm.primary) + sorted(set(grm.links) - set(grm.primary))
        idx = {v: i for i, v in enumerate(self.links)}
        self.n = grm.dof
        self.n_primary = len(grm.primary)
        V = len(self.links)
        self.n_links_secondary = V - self.n_primary
        # a turning pair and a gear pair never join the same two links in a valid GRM
        edges = sorted({(min(idx[a], idx[b]), max(idx[a], idx[b]), True) for a, b, _ in grm.turning_pairs}
                       | {(min(idx[a], idx[b]), max(idx[a], idx[b]), False) for a, b in grm.gear_pairs})
        E = len(edges)
        thin = [e for e in edges if e[2]]
        t = {k: [] for k in self.KINDS}
        for a, b, _ in edges:
            t["len"].append((a, b))
        for w in range(V):
            t["height"].append((w,))
        for i in range(E):
            a, b, _ = edges[i]
            for j in range(i + 1, E):
                c, d, _ = edges[j]
                common = {a, b} & {c, d}
                if not common:
                    t["cross"].append((a, b, c, d))
                elif len(common) == 1:
                    (s_,) = common
                    t["angle"].append((s_, a + b - s_, c + d - s_))
            for w in range(V):
                if w not in (a, b):
                    t["node_edge"].append((w, a, b))
        for i, (a, b, _) in enumerate(thin):
            for c, d, _ in thin[i + 1:]:
                t["label_label"].append((a, b, c, d))
            for w in range(V):
                if w not in (a, b):
                    t["label_node"].append((a, b, w))
            for c, d, _ in edges:
                if (c, d) != (a, b):
                    t["label_edge"].append((a, b, c, d))
        width = {"len": 2, "height": 1, "cross": 4, "node_edge": 3, "label_label": 4, "label_node": 3,
                 "label_edge": 4, "angle": 3}
        self.terms = {k: np.array(t[k], dtype=int).reshape(-1, width[k]) for k in self.KINDS}
        # per node: the sub-tables of the terms that involve it
        self.by_node = [{k: N[(N == v).any(axis=1)] for k, N in self.terms.items()} for v in range(V)]
        self._pair_cache: dict = {}
        self.nbrs = {i: set() for i in range(V)}
        for a, b, _ in edges:
            self.nbrs[a].add(b)
            self.nbrs[b].add(a)
        # thin-tree depth from the base, and hop distances over all edges (for the stress start)
        thin_nbrs = {i: [] for i in range(V)}
        for a, b, is_thin in edges:
            if is_thin:
                thin_nbrs[a].append(b)
                thin_nbrs[b].append(a)
        self.depth = _bfs(thin_nbrs, 0, V)
        self.hops = np.array([_bfs({i: sorted(self.nbrs[i]) for i in range(V)}, a, V) for a in range(V)], dtype=float)

    def terms_of(self, nodes) -> dict:
        """The sub-tables of the terms involving any of ``nodes`` (one or two nodes)."""
        if len(nodes) == 1:
            return self.by_node[nodes[0]]
        key = tuple(nodes)
        got = self._pair_cache.get(key)
        if got is None:
            a, b = nodes
            got = {k: N[((N == a) | (N == b)).any(axis=1)] for k, N in self.terms.items()}
            self._pair_cache[key] = got
        return got

    def costs(self, X: np.ndarray, act: np.ndarray | None = None, terms: dict | None = None) -> np.ndarray:
        """Cost of S configurations X (S, V) of complex positions, over the given term tables (all
        terms by default); act masks the nodes placed so far (terms with an unplaced node count 0)."""
        total = np.zeros(X.shape[0])
        terms = self.terms if terms is None else terms
        for kind in self.KINDS:
            N = terms[kind]
            if act is not None:
                N = N[act[N].all(axis=1)]
            if not len(N):
                continue
            G = X[:, N]  # (S, K, columns)
            total += _TERM[kind](*(G[:, :, c] for c in range(N.shape[1]))).sum(axis=1)
        # rounding makes ties exact, so argmin picks the first slot in the fixed order
        return np.round(total, 6)


# Positions are complex numbers x + iy: cross(u, w) = Im(conj(u) w), dot(u, w) = Re(conj(u) w).


def _t_len(a, b):
    return W_LEN * np.abs(b - a)


def _t_height(w):
    return W_HEIGHT * np.abs(w.imag)


def _t_cross(a, b, c, d):
    ab, cd = np.conj(b - a), np.conj(d - c)
    o1, o2 = (ab * (c - a)).imag, (ab * (d - a)).imag
    o3, o4 = (cd * (a - c)).imag, (cd * (b - c)).imag
    return W_CROSS * ((o1 * o2 < -1e-9) & (o3 * o4 < -1e-9))


def _t_node_edge(w, a, b):
    return W_NODE_ON_EDGE * (_seg_dist(w, a, b) < NODE_EDGE_CLEAR)


def _t_label_label(a, b, c, d):
    return W_LABEL_LABEL * (np.abs((a + b) - (c + d)) < 2 * LABEL_LABEL_CLEAR)


def _t_label_node(a, b, w):
    return W_LABEL_NODE * (np.abs((a + b) - 2 * w) < 2 * LABEL_NODE_CLEAR)


def _t_label_edge(a, b, c, d):
    return W_LABEL_EDGE * (_seg_dist((a + b) / 2, c, d) < LABEL_EDGE_CLEAR)


def _t_angle(s, f, g):
    u, w = f - s, g - s
    cos = (np.conj(u) * w).real / (np.abs(u) * np.abs(w) + 1e-12)
    return W_ANGLE * (cos > MIN_ANGLE_COS)


_TERM = {"len": _t_len, "height": _t_height, "cross": _t_cross, "node_edge": _t_node_edge,
         "label_label": _t_label_label, "label_node": _t_label_node, "label_edge": _t_label_edge,
         "angle": _t_angle}


def _seg_dist(p, a, b):
    """Distance from point p to segment a-b."""
    ab = b - a
    L2 = (ab * np.conj(ab)).real
    t = np.clip((np.conj(ab) * (p - a)).real / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
    return np.abs(p - a - t * ab)


def _bfs(nbrs, src, V):
    dist = [math.inf] * V
    dist[src] = 0
    dq = deque([src])
    while dq:
        u = dq.popleft()
        for w in nbrs[u]:
            if dist[w] == math.inf:
                dist[w] = dist[u] + 1
                dq.append(w)
    return dist


def _slots(n: int, n_secondary: int) -> np.ndarray:
    """Candidate slots in a fixed preference order: near the row first, above before below."""
    rows = 2 + math.ceil(n_secondary / (n + 1))
    xs = range(-2, PRIMARY_STEP * n + 3)
    centre = PRIMARY_STEP * n / 2
    out = [(x, y) for x in xs for r in range(1, rows + 1) for y in (r, -r)]
    out += [(x, 0) for x in xs if x < 0 or x > PRIMARY_STEP * n]  # the row, beyond its ends
    out.sort(key=lambda s: (abs(s[1]), s[1] < 0, abs(s[0] - centre), s[0]))
    return np.array([complex(x, y) for x, y in out])


class _Search:
    """Deterministic local search over slot assignments of the secondary links."""

    def __init__(self, pb: _Problem):
        self.pb = pb
        self.V = len(pb.links)
        self.P = pb.n_primary
        self.secondary = list(range(self.P, self.V))
        self.slots = _slots(pb.n, len(self.secondary))
        self.pos = np.zeros(self.V, dtype=complex)
        for i in range(self.P):
            self.pos[i] = PRIMARY_STEP * i
        self.act = np.zeros(self.V, dtype=bool)
        self.act[: self.P] = True

    def cost(self) -> float:
        return float(self.pb.costs(self.pos[None])[0])

    def candidates(self, v, window=None):
        """v's current slot first (when placed), then the free slots (near its neighbours)."""
        pos, act = self.pos, self.act
        cand = self.slots[~np.isin(self.slots, pos[act])]
        if window is not None:
            nb = [w for w in self.pb.nbrs[v] if act[w] and w != v]
            if nb:
                p = pos[nb]
                inside = ((cand.real >= p.real.min() - window) & (cand.real <= p.real.max() + window)
                          & (cand.imag >= p.imag.min() - window) & (cand.imag <= p.imag.max() + window))
                if inside.any():
                    cand = cand[inside]
        if act[v]:
            cand = np.concatenate([pos[v : v + 1], cand])
        return cand

    def moving_costs(self, v, cand, act=None):
        """Cost of the terms that involve v, for v on each candidate slot."""
        X = np.repeat(self.pos[None], len(cand), axis=0)
        X[:, v] = cand
        return self.pb.costs(X, act, self.pb.by_node[v])

    def place_greedy(self, order=None):
        """Place the links one by one on the cheapest slot given those placed so far. Order: the
        given one, or next the unplaced link with the most placed neighbours (ties: smallest)."""
        pb, act = self.pb, self.act
        todo = list(order) if order is not None else None
        left = set(self.secondary)
        while left:
            if todo is not None:
                v = todo.pop(0)
            else:
                v = min(left, key=lambda i: (-sum(act[w] for w in pb.nbrs[i]), i))
            mask = act.copy()
            mask[v] = True
            cand = self.candidates(v)
            self.pos[v] = cand[int(np.argmin(self.moving_costs(v, cand, mask)))]
            act[v] = True
            left.discard(v)

    def place_stress(self):
        """Stress majorisation (target distance ~ hops) with the primary row fixed, started from
        the greedy placement, then snapped to the nearest free slots (links nearest the row first)."""
        self.place_greedy()
        pb, V = self.pb, self.V
        D_ = STRESS_SCALE * pb.hops
        W = np.where(pb.hops > 0, 1.0 / np.where(pb.hops > 0, D_, 1.0) ** 2, 0.0)
        W[~np.isfinite(D_)] = 0.0
        D_[~np.isfinite(D_)] = 0.0
        fixed = np.arange(V) < self.P
        x = self.pos.copy()
        for _ in range(STRESS_ITERATIONS):
            diff = x[:, None] - x[None, :]
            dist = np.abs(diff)
            dist[dist == 0] = 1e-9
            target = x[None, :] + D_ * diff / dist
            x = np.where(fixed, x, (W * target).sum(axis=1) / W.sum(axis=1))
        x = np.round(x, 6)
        self.act[self.P:] = False
        for v in sorted(self.secondary, key=lambda i: (abs(x[i].imag), i)):
            cand = self.candidates(v)
            self.pos[v] = cand[int(np.argmin(np.round(np.abs(cand - x[v]), 6)))]
            self.act[v] = True

    def relocate(self, nodes) -> bool:
        improved = False
        for v in nodes:
            cand = self.candidates(v, window=2)
            c = self.moving_costs(v, cand)
            k = int(np.argmin(c))
            if c[k] < c[0] - 1e-6:
                self.pos[v] = cand[k]
                improved = True
        return improved

    def swap(self, nodes) -> bool:
        improved = False
        pos, pb = self.pos, self.pb
        for i, a in enumerate(nodes):
            for b in nodes[i + 1:]:
                if abs(pos[a] - pos[b]) > 3 and not (pb.nbrs[a] & pb.nbrs[b]):
                    continue
                X = np.repeat(pos[None], 2, axis=0)
                X[1, a], X[1, b] = pos[b], pos[a]
                c = pb.costs(X, None, pb.terms_of((a, b)))
                if c[1] < c[0] - 1e-6:
                    pos[a], pos[b] = pos[b], pos[a]
                    improved = True
        return improved

    def descend(self, nodes=None):
        nodes = self.secondary if nodes is None else nodes
        for _ in range(MAX_ROUNDS):
            if not (self.relocate(nodes) or self.swap(nodes)):
                break

    def troubled(self) -> list[int]:
        """Secondary links in a penalised term (crossing, node on an edge, label clash, angle)."""
        X = self.pos[None]
        out = set()
        for kind, N in self.pb.terms.items():
            if kind in ("len", "height") or not len(N):
                continue
            G = X[:, N]
            bad = _TERM[kind](*(G[:, :, c] for c in range(N.shape[1])))[0] > 0
            out.update(int(v) for v in N[bad].ravel() if v >= self.P)
        return sorted(out)

    def kick(self, budget: int):
        """Iterated local search on the troubled links: move one to one of its next-best slots,
        descend around it, keep the result only when the whole layout got cheaper."""
        best = self.cost()
        tried = set()
        attempts = 0
        while attempts < budget:
            todo = [v for v in self.troubled() if v not in tried]
            if not todo:
                break
            v = todo[0]
            tried.add(v)
            cand = self.candidates(v, window=3)
            c = self.moving_costs(v, cand)
            near = sorted({v} | {w for u in self.pb.nbrs[v] | {v} for w in self.pb.nbrs[u]} - set(range(self.P)))
            for k in [int(k) + 1 for k in np.argsort(c[1:], kind="stable")[:KICKS]]:
                attempts += 1
                saved = self.pos.copy()
                self.pos[v] = cand[k]
                self.descend(near)
                if self.cost() < best - 1e-6:
                    self.descend()
                    best = self.cost()
                    tried.clear()
                    break
                self.pos[:] = saved


def layout(grm: GRM, quick: bool = False) -> dict[int, tuple[float, float]]:
    """Coordinates of every link: primary link i at (2i, 0), secondary links on integer slots.

    Three deterministic starts (greedy by placed neighbours, greedy by thin-tree depth, stress
    majorisation snapped to the grid) each descend to a local optimum; the cheapest (first on a
    tie) is then improved by the iterated local search. ``quick=True`` (the HTML report's
    thousands of drawings) keeps only the first start and its descent: ~8x faster, as
    deterministic, sometimes with a crossing or a label clash the full search would remove."""
    if grm.n_links > MAX_DRAW_LINKS:
        raise GRMError(f"{grm.n_links} links: more than the {MAX_DRAW_LINKS} this tool draws")
    pb = _Problem(grm)
    big = pb.n_links_secondary > BIG or quick
    best = None
    for start in ("neighbours",) if big else ("neighbours", "depth", "stress"):
        s = _Search(pb)
        if not s.secondary:
            best = s
            break
        if start == "neighbours":
            s.place_greedy()
        elif start == "depth":
            s.place_greedy(sorted(s.secondary, key=lambda i: (pb.depth[i], i)))
        else:
            s.place_stress()
        s.descend()
        if best is None or s.cost() < best.cost() - 1e-6:
            best = s
    if best.secondary and not quick:
        best.kick(KICK_BUDGET // 4 if big else KICK_BUDGET)
    return {v: (float(best.pos[i].real), float(best.pos[i].imag)) for i, v in enumerate(pb.links)}


def layout_cost(grm: GRM, coords: Mapping) -> float:
    """The layout cost of given coordinates (for tests and tuning)."""
    pb = _Problem(grm)
    X = np.array([complex(coords[v][0], coords[v][1]) for v in pb.links])
    return float(pb.costs(X[None])[0])


# --------------------------------------------------------------------------- units


def unit_groups(units) -> list[tuple[str, tuple[int, ...]]]:
    """Normalise ``units`` to (caption, links) pairs.

    Accepts, per unit: a plain iterable of link ids; a ``(name, links)`` pair; a mapping with
    ``unit``/``links``; or an object with ``.unit`` and ``.links`` (a Placement, whose links are a
    local -> global mapping or a tuple of (local, global) pairs)."""
    out = []
    for i, u in enumerate(units or ()):
        name, links = None, None
        if isinstance(u, Mapping) and "links" in u:
            name, links = u.get("unit"), u["links"]
        elif hasattr(u, "links") and hasattr(u, "unit"):
            name, links = u.unit, u.links
        elif isinstance(u, tuple) and len(u) == 2 and isinstance(u[0], str):
            name, links = u
        else:
            links = u
        if isinstance(links, Mapping):
            vals = list(links.values())
        else:
            vals = [x[1] if isinstance(x, (tuple, list)) and len(x) == 2 else x for x in links]
        ids = []
        for x in vals:
            if isinstance(x, bool) or not isinstance(x, int):
                raise GRMError(f"unit {i + 1}: link ids must be integers, got {x!r}")
            if x not in ids:
                ids.append(x)
        out.append((str(name) if name is not None else f"unit {i + 1}", tuple(ids)))
    return out


def _bubble(coords, edges, r):
    """A unit's shading: discs of radius r on its links and bands of width 2r along the edges
    inside it, as one compound path of counter-clockwise rings (filled once under the non-zero
    rule, so a translucent fill does not darken where the pieces overlap)."""
    from matplotlib.path import Path as MPath

    rings = []
    for x, y in coords.values():
        rings.append([(x + r * math.cos(2 * math.pi * k / 32), y + r * math.sin(2 * math.pi * k / 32)) for k in range(32)])
    for a, b in edges:
        (xa, ya), (xb, yb) = coords[a], coords[b]
        L = math.hypot(xb - xa, yb - ya) or 1.0
        nx, ny = -(yb - ya) / L * r, (xb - xa) / L * r
        rings.append([(xa - nx, ya - ny), (xb - nx, yb - ny), (xb + nx, yb + ny), (xa + nx, ya + ny)])
    verts, codes = [], []
    for ring in rings:
        verts += [(round(x, 9), round(y, 9)) for x, y in ring] + [ring[0]]
        codes += [MPath.MOVETO] + [MPath.LINETO] * (len(ring) - 1) + [MPath.CLOSEPOLY]
    return MPath(verts, codes)


def _caption_spot(points, avoid_pts, avoid_segs, taken):
    """Where to put a unit's caption: of the spots around its links, the one farthest from nodes,
    labels, lines and other captions (text is wide, so horizontal distance counts less)."""
    best, best_score = None, -1.0
    for x, y in points:
        for dx, dy in ((0, 0.5), (0, -0.5), (0.55, 0.38), (-0.55, 0.38), (0.55, -0.38), (-0.55, -0.38)):
            cx, cy = x + dx, y + dy
            score = 9.0
            for px, py in avoid_pts + taken:
                score = min(score, math.hypot((cx - px) / 1.8, cy - py))
            for (ax_, ay), (bx, by) in avoid_segs:
                score = min(score, _pt_seg(cx, cy, ax_, ay, bx, by) * 1.2)
            score = round(score, 6)
            if score > best_score:
                best, best_score = (cx, cy), score
    return best


def _pt_seg(px, py, ax_, ay, bx, by):
    dx, dy = bx - ax_, by - ay
    L2 = dx * dx + dy * dy
    t = 0.0 if L2 == 0 else max(0.0, min(1.0, ((px - ax_) * dx + (py - ay) * dy) / L2))
    return math.hypot(px - ax_ - t * dx, py - ay - t * dy)


# --------------------------------------------------------------------------- drawing

NODE_R = 0.26
RECT = 0.46
INCH_PER_UNIT = 0.62
THIN_LW = 1.1
GEAR_LW = 3.6
UNIT_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22")


def output_format(out_path, fmt):
    if fmt is None:
        suffix = Path(str(out_path)).suffix.lower().lstrip(".")
        if suffix not in FORMATS:
            if not suffix:
                raise GRMError(f"output {out_path} has no suffix: name it .svg, .png or .pdf")
            raise GRMError(f"output {out_path}: '.{suffix}' is not a drawing format (use .svg, .png or .pdf)")
        return suffix
    f = str(fmt).lower().lstrip(".")
    if f not in FORMATS:
        raise GRMError(f"format '{fmt}' is not a drawing format (use svg, png or pdf)")
    return f


def render(grm: GRM, fmt: str = "svg", units=None, coords=None, title: str | None = None) -> bytes:
    """The drawing as bytes in ``fmt`` (svg, png or pdf)."""
    # Figure + FigureCanvasAgg directly: no pyplot, so no display backend is ever touched.
    from matplotlib import rc_context
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, PathPatch, Rectangle

    fmt = output_format("", fmt or "svg")
    if coords is None:
        coords = layout(grm)
    elif set(coords) != set(grm.links):
        raise GRMError("coordinates must give exactly the links of the GRM")
    groups = unit_groups(units)
    for name, links in groups:
        for v in links:
            if v not in coords:
                raise GRMError(f"unit {name} names link {v}, which is not a link of the GRM")

    xs = [c[0] for c in coords.values()]
    ys = [c[1] for c in coords.values()]
    margin = 0.75 + (0.35 if groups else 0.0)
    x0, x1 = min(xs) - margin, max(xs) + margin
    y0, y1 = min(ys) - margin, max(ys) + margin
    top = 0.45 if title else 0.0
    w, h = (x1 - x0) * INCH_PER_UNIT, (y1 - y0 + top) * INCH_PER_UNIT

    rc = {
        "svg.hashsalt": "grm-atlas",
        "svg.fonttype": "path",
        "font.family": "DejaVu Sans",
        "path.simplify": False,
        "pdf.compression": 6,
    }
    with rc_context(rc):
        fig = Figure(figsize=(w, h), dpi=100)
        FigureCanvasAgg(fig)
        ax = fig.add_axes((0, 0, 1, 1))
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1 + top)
        ax.set_aspect("equal")
        ax.set_axis_off()
        if title:
            ax.text((x0 + x1) / 2, y1 + top / 2, title, ha="center", va="center", fontsize=9, gid="title",
                    parse_math=False)

        all_edges = [(a, b) for a, b, _ in grm.turning_pairs] + list(grm.gear_pairs)
        avoid_pts = [coords[v] for v in coords]
        avoid_pts += [((coords[a][0] + coords[b][0]) / 2, (coords[a][1] + coords[b][1]) / 2) for a, b, _ in grm.turning_pairs]
        avoid_segs = [(coords[a], coords[b]) for a, b in all_edges]
        taken: list = []
        # bigger units first and wider, so that a small unit inside a big one stays visible
        order = sorted(range(len(groups)), key=lambda i: (-len(groups[i][1]), i))
        for rank, i in enumerate(order):
            name, links = groups[i]
            if not links:
                continue
            colour = UNIT_COLOURS[i % len(UNIT_COLOURS)]
            r = max(0.33, 0.44 - 0.035 * rank)
            inside = set(links)
            sub = {v: coords[v] for v in links}
            path = _bubble(sub, [e for e in all_edges if e[0] in inside and e[1] in inside], r)
            ax.add_patch(PathPatch(path, facecolor=colour, edgecolor="none", alpha=0.22, zorder=0,
                                   gid=f"unit-{i + 1}"))
            spot = _caption_spot(list(sub.values()), avoid_pts, avoid_segs, taken)
            taken.append(spot)
            ax.text(spot[0], spot[1], name, ha="center", va="center", fontsize=6.5, color=colour,
                    fontweight="bold", zorder=6, gid=f"unit-caption-{i + 1}", parse_math=False)

        for a, b in grm.gear_pairs:
            (xa, ya), (xb, yb) = coords[a], coords[b]
            ax.plot([xa, xb], [ya, yb], color="black", lw=GEAR_LW, solid_capstyle="butt", zorder=1,
                    gid=f"gear-{a}-{b}")
        for a, b, lab in grm.turning_pairs:
            (xa, ya), (xb, yb) = coords[a], coords[b]
            ax.plot([xa, xb], [ya, yb], color="black", lw=THIN_LW, zorder=2, gid=f"thin-{a}-{b}")
            ax.text((xa + xb) / 2, (ya + yb) / 2, str(lab), ha="center", va="center", fontsize=8.5,
                    style="italic", zorder=3, gid=f"axis-{a}-{b}", parse_math=False,
                    bbox=dict(boxstyle="round,pad=0.12", fc="white", ec="none"))

        primary, inputs = set(grm.primary), set(grm.inputs)
        for v in sorted(coords):
            x, y = coords[v]
            if v in inputs:
                kind = "input"
                patch = Rectangle((x - RECT / 2, y - RECT / 2), RECT, RECT, facecolor="black",
                                  edgecolor="black", lw=1.2, zorder=4, gid=f"input-link-{v}")
            elif v in primary:
                kind = "primary"
                patch = Circle((x, y), NODE_R, facecolor="black", edgecolor="black", lw=1.2, zorder=4,
                               gid=f"primary-link-{v}")
            else:
                kind = "secondary"
                patch = Circle((x, y), NODE_R, facecolor="white", edgecolor="black", lw=1.4, zorder=4,
                               gid=f"secondary-link-{v}")
            ax.add_patch(patch)
            label = str(v)
            fs = 9 if len(label) <= 2 else max(5.0, 9 - 1.6 * (len(label) - 2))
            ax.text(x, y, label, ha="center", va="center_baseline", fontsize=fs,
                    color="black" if kind == "secondary" else "white", fontweight="bold", zorder=5,
                    gid=f"label-link-{v}", parse_math=False)

        buf = io.BytesIO()
        meta = {"svg": {"Date": None, "Creator": "grm-atlas"},
                "pdf": {"CreationDate": None, "ModDate": None, "Creator": "grm-atlas", "Producer": "grm-atlas"},
                "png": {"Software": "grm-atlas"}}[fmt]
        fig.savefig(buf, format=fmt, metadata=meta, dpi=200 if fmt == "png" else 100, facecolor="white")
    data = buf.getvalue()
    return _svg_classes(data) if fmt == "svg" else data


_CLASSES = (
    (rb"(primary|input|secondary)-link-", lambda m: b"node " + m.group(1)),
    (rb"label-link-", lambda m: b"link-label"),
    (rb"thin-", lambda m: b"edge thin"),
    (rb"gear-", lambda m: b"edge gear"),
    (rb"axis-", lambda m: b"axis-label"),
    (rb"unit-caption-", lambda m: b"unit-caption"),
    (rb"unit-", lambda m: b"unit"),
)


def _svg_classes(svg: bytes) -> bytes:
    """Add class="..." to the groups matplotlib wrote for our gids (for styling and counting)."""
    import re

    def repl(m):
        gid = m.group(1)
        for pat, cls in _CLASSES:
            mm = re.match(pat, gid)
            if mm:
                return b'<g id="' + gid + b'" class="' + cls(mm) + b'"'
        return m.group(0)

    return re.sub(rb'<g id="([^"]+)"', repl, svg)


def draw(grm: GRM, out_path, fmt: str | None = None, units=None, title: str | None = None) -> Path:
    """Render ``grm`` to ``out_path`` (.svg, .png or .pdf, chosen by the suffix unless ``fmt``).

    ``units``: optional groups of link ids (one per unit of a decomposition, see
    :func:`unit_groups`) shaded as translucent bands behind the nodes, captioned with the unit name.
    The file is written only once the drawing is complete."""
    f = output_format(out_path, fmt)
    data = render(grm, f, units=units, title=title)
    path = Path(out_path)
    try:
        with open(path, "wb") as fh:
            fh.write(data)
    except IsADirectoryError:
        raise GRMError(f"cannot write {out_path}: it is a directory") from None
    except OSError as exc:
        raise GRMError(f"cannot write {out_path}: {exc.strerror or exc}") from None
    return path


# --------------------------------------------------------------------------- SVG text, no matplotlib

SVG_PX = 40  # pixels per grid unit


def svg_text(grm: GRM, coords=None, title: str | None = None, quick: bool = False) -> str:
    """The drawing as SVG text written straight from the layout (no matplotlib figure): the same
    shapes, ids and classes as :func:`render`, with text as SVG ``<text>`` (a few kB per GRM).
    Used where thousands of drawings are made (the HTML report, the served atlas)."""
    from html import escape

    if coords is None:
        coords = layout(grm, quick=quick)
    elif set(coords) != set(grm.links):
        raise GRMError("coordinates must give exactly the links of the GRM")
    s = SVG_PX
    margin = 0.75
    xs = [c[0] for c in coords.values()]
    ys = [c[1] for c in coords.values()]
    top = 0.45 if title else 0.0
    x0, y1 = min(xs) - margin, max(ys) + margin + top
    w = (max(xs) - min(xs) + 2 * margin) * s
    h = (max(ys) - min(ys) + 2 * margin + top) * s

    def P(v):  # grid -> pixels, y up -> y down
        x, y = coords[v]
        return round((x - x0) * s, 2), round((y1 - y) * s, 2)

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w:g}" height="{h:g}" viewBox="0 0 {w:g} {h:g}" '
           f'font-family="DejaVu Sans, Verdana, sans-serif">',
           f'<rect width="{w:g}" height="{h:g}" fill="white"/>']
    if title:
        out.append(f'<text id="title" x="{w / 2:g}" y="{top * s / 2 + 4:g}" text-anchor="middle" font-size="12">'
                   f'{escape(title)}</text>')
    for a, b in grm.gear_pairs:
        (xa, ya), (xb, yb) = P(a), P(b)
        out.append(f'<g id="gear-{a}-{b}" class="edge gear"><line x1="{xa}" y1="{ya}" x2="{xb}" y2="{yb}" '
                   f'stroke="black" stroke-width="{GEAR_LW * 1.4:g}"/></g>')
    for a, b, _ in grm.turning_pairs:
        (xa, ya), (xb, yb) = P(a), P(b)
        out.append(f'<g id="thin-{a}-{b}" class="edge thin"><line x1="{xa}" y1="{ya}" x2="{xb}" y2="{yb}" '
                   f'stroke="black" stroke-width="{THIN_LW * 1.4:g}"/></g>')
    for a, b, lab in grm.turning_pairs:
        (xa, ya), (xb, yb) = P(a), P(b)
        cx, cy = round((xa + xb) / 2, 2), round((ya + yb) / 2, 2)
        out.append(f'<g id="axis-{a}-{b}" class="axis-label"><rect x="{cx - 6:g}" y="{cy - 8:g}" width="12" '
                   f'height="15" rx="3" fill="white"/><text x="{cx}" y="{cy + 4.5:g}" text-anchor="middle" '
                   f'font-size="12.5" font-style="italic">{escape(str(lab))}</text></g>')
    primary, inputs = set(grm.primary), set(grm.inputs)
    r, half = NODE_R * s, RECT * s / 2
    for v in sorted(coords):
        x, y = P(v)
        if v in inputs:
            out.append(f'<g id="input-link-{v}" class="node input"><rect x="{x - half:g}" y="{y - half:g}" '
                       f'width="{2 * half:g}" height="{2 * half:g}" fill="black" stroke="black"/></g>')
            colour = "white"
        elif v in primary:
            out.append(f'<g id="primary-link-{v}" class="node primary"><circle cx="{x}" cy="{y}" r="{r:g}" '
                       f'fill="black" stroke="black"/></g>')
            colour = "white"
        else:
            out.append(f'<g id="secondary-link-{v}" class="node secondary"><circle cx="{x}" cy="{y}" r="{r:g}" '
                       f'fill="white" stroke="black" stroke-width="1.6"/></g>')
            colour = "black"
        fs = 12 if v < 100 else 9
        out.append(f'<g id="label-link-{v}" class="link-label"><text x="{x}" y="{y + fs * 0.36:g}" '
                   f'text-anchor="middle" font-size="{fs}" font-weight="bold" fill="{colour}">{v}</text></g>')
    out.append("</svg>")
    return "\n".join(out) + "\n"
