"""The search for gear trains (docs/GEARS.md): one OR-Tools CP-SAT model per arrangement (column
assignment x geometry, each group spur or bevel x sharing, which gear ends are one gear), searched
best first and level by level of the ranking.

In an arrangement every gear is one tooth variable; per pair its kind, idlers and sign are booleans
and small integers. The required zeros (the jump-over factors of atlas.jumpover), the non-zero
requirements and the wanted gains are polynomials in the ratios ``e_k_j = s N_k / N_j``; each is
rewritten in the teeth, cleared of denominators and divided by its monomial content in the teeth
(positive), so that a shared gear cancels symbolically before the solver sees the product.

Ranking: one integer objective orders designs lexicographically (wanted gains not met exactly,
idlers, distinct gears, total teeth); designs equal in all four are ordered by their exact gain
error, then by a total order of their numbers. Level by level: the smallest objective value any
arrangement reaches, then EVERY solution at that value (every variable of a model is a function of
the design, so solutions and designs correspond one to one), re-checked exactly (atlas.gears.check)
and sorted; then the next value. One worker, a fixed seed and a deterministic work limit: the
output does not depend on the machine or its load.
"""
from __future__ import annotations

import dataclasses
import itertools
import math
import threading
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Sequence

import sympy
from ortools.sat.python import cp_model

from ..jumpover import JumpOver, _natural, _nonmonomial_factors, _Prepared
from ..model import GRMError
from .model import (ADDENDUM, DEFAULT_CLEARANCE, DEFAULT_LIMIT, DEFAULT_MAX_GAIN, DEFAULT_MAX_IDLERS, DEFAULT_PRESSURE_ANGLE,
                    DEFAULT_SHAFT_ANGLE, DEFAULT_TEETH, ISO54_FIRST, RING_MIN_DIFF, Design, Gear, PairDesign, Train,
                    geometry_ok, min_pinion_teeth, min_ring_teeth, min_teeth, two_cos)

INT_LIMIT = 2**62
# CP-SAT's deterministic work limit per solve (about seconds on a current core): unlike a wall-clock
# limit it gives the same answer under any load; a model not settled within it is reported
SOLVE_WORK = 2.0
UNSETTLED = "unsettled"
MAX_LEVEL_SOLUTIONS = 1000
# work charged for checking one design (exact and physical checks, ~5-10 ms), in deterministic s
DESIGN_WORK = 0.01
# sizes of one set of teeth tried after a failed check before those teeth are given up
MAX_SIZE_TRIES = 3
# designs of one arrangement that may fail the physical checks, none passing, before it is given up
MAX_ARRANGEMENT_FAILS = 25
MAX_LEVELS = 500


@dataclass(frozen=True)
class Spec:
    """What the structure matrix must meet, in matrix columns (0-based rows and columns)."""

    zeros: tuple[JumpOver, ...]  # entries made zero by their jump-over condition's factor
    nonzero: tuple[tuple[int, int], ...]  # entries that must stay non-zero
    gains: tuple[tuple[int, int, Fraction], ...] = ()
    columns: tuple[int, ...] = ()  # pattern column -> input link (for the report)


# the whole search's deterministic work (CP-SAT's deterministic seconds summed over its solves):
# the bound that keeps one request within about half a minute; a search it cuts says so
DEFAULT_WORK = 6.0


@dataclass(frozen=True)
class Options:
    teeth: tuple[int, int] = DEFAULT_TEETH
    max_idlers: int = DEFAULT_MAX_IDLERS
    share: str = "auto"  # auto | none
    forced: tuple[tuple[int, tuple[int, ...]], ...] = ()  # (link, partners): one gear for these
    gain_tolerance: Fraction = Fraction(0)
    limit: int = DEFAULT_LIMIT
    geometry: tuple[tuple[int, bool], ...] = ()  # (group index, bevel?) fixed by --spur / --bevel
    pressure_angle: Fraction = DEFAULT_PRESSURE_ANGLE  # degrees
    shaft_angle: Fraction = DEFAULT_SHAFT_ANGLE  # degrees, every bevel group
    modules: tuple[Fraction, ...] = ISO54_FIRST  # mm, ascending
    lengths: tuple[tuple[int, Fraction], ...] = ()  # (spur group index, centre distance in mm) fixed
    planets: int = 1  # copies of every planet link (atlas.gears.model.Planet)
    clearance: Fraction = DEFAULT_CLEARANCE  # mm between solids that do not mesh
    max_gain: Fraction = DEFAULT_MAX_GAIN
    work: float = DEFAULT_WORK

    @property
    def z_min(self) -> int:
        return min_teeth(self.pressure_angle)

    @property
    def ring_min(self) -> int:
        return min_ring_teeth(self.pressure_angle)

    @property
    def scale(self) -> int:
        """Modules times this are integers; a centre distance a is held as 2 a scale."""
        return math.lcm(*(m.denominator for m in self.modules))


@dataclass
class Found:
    design: Design
    spec: Spec


@dataclass
class Result:
    found: list[Found]
    total: int  # designs seen and checked valid
    exhausted: bool  # True: total is the exact number of designs within the bounds
    discarded: int = 0  # solver solutions that failed the exact check
    notes: list[str] = field(default_factory=list)
    arrangements: int = 0  # models (column assignment x geometry x sharing)
    unsettled: int = 0  # models the solver could not settle in time (their designs are missing)
    failed_checks: dict = field(default_factory=dict)  # check name -> designs that failed it


def _set_partitions(items: list[int]):
    """Every partition of ``items`` into blocks, in a fixed order (singletons first)."""
    if not items:
        yield []
        return
    first, rest = items[0], items[1:]
    for part in _set_partitions(rest):
        yield [[first]] + part
        for i in range(len(part)):
            yield part[:i] + [[first] + part[i]] + part[i + 1:]


def sharings(train: Train, bevel: tuple[bool, ...], opts: Options):
    """Every admissible assignment of gear ends to gears (a list of blocks of end indices): one
    gear serves ends of one link on one axis, of one geometry; a bevel gear meshes at most two
    partners of one group; ``--share none`` keeps one gear per end unless forced."""
    forced = []
    for link, partners in opts.forced:
        forced.append({e.index for e in train.ends_of(link) if e.partner in partners})
    families: dict[tuple, list[int]] = {}
    for e in train.ends:
        families.setdefault((e.link, e.axis), []).append(e.index)
    choices = []
    for key, es in sorted(families.items(), key=lambda t: t[1][0]):
        opts_here = []
        for part in _set_partitions(es):
            if _block_ok(train, bevel, part, forced, opts.share, two_cos(opts.shaft_angle) is not None):
                opts_here.append([tuple(sorted(b)) for b in part])
        choices.append(opts_here)
    for combo in itertools.product(*choices):
        blocks = sorted(b for fam in combo for b in fam)
        if all(len(bs) <= 2 for bs in plane_axis_blocks(train, bevel, blocks)):
            yield blocks


def plane_axis_blocks(train: Train, bevel: tuple[bool, ...], blocks) -> list[list[int]]:
    """Gears (blocks) joined by spur meshes turn in one plane: for each plane and axis line with
    more than one of its gears, their block indices. Two fit only as a ring and a gear inside it;
    three never (the physical check ``mesh_planes`` says the same of a design)."""
    root = _block_roots(train, blocks, bevel)
    on: dict = {}
    for i, b in enumerate(blocks):
        e = train.ends[b[0]]
        if not bevel[train.pairs[e.pair].group]:
            on.setdefault((root[i], e.axis), []).append(i)
    return [bs for _k, bs in sorted(on.items()) if len(bs) > 1]


def _block_roots(train: Train, blocks, bevel: tuple[bool, ...] | None = None) -> list[int]:
    """Each block's class root when the pairs join their two gears (only the spur pairs when
    ``bevel`` is given): union-find over the blocks."""
    block_of = {e: i for i, b in enumerate(blocks) for e in b}
    uf = list(range(len(blocks)))

    def find(x):
        while uf[x] != x:
            uf[x] = uf[uf[x]]
            x = uf[x]
        return x

    for p in train.pairs:
        if bevel is None or not bevel[p.group]:
            uf[find(block_of[2 * p.index])] = find(block_of[2 * p.index + 1])
    return [find(i) for i in range(len(blocks))]


def _block_ok(train, bevel, part, forced, share, coaxial_ok: bool = True) -> bool:
    for f in forced:
        hit = [b for b in part if set(b) & f]
        if hit and not f <= set(hit[0]):
            return False
    for b in part:
        if len(b) == 1:
            continue
        if share == "none" and not any(set(b) <= f for f in forced):
            return False
        geo = {bevel[train.pairs[train.ends[e].pair].group] for e in b}
        if len(geo) != 1:
            return False  # one gear is spur or bevel
        if geo == {True}:
            # planets of two carriers that turn relative to each other would meet on its one
            # pitch cone: a bevel gear serves the pairs of one carrier only
            if len({train.groups[train.pairs[train.ends[e].pair].group].carrier for e in b}) != 1:
                return False
            per_group: dict[int, int] = {}
            for e in b:
                g = train.pairs[train.ends[e].pair].group
                per_group[g] = per_group.get(g, 0) + 1
            if max(per_group.values()) > 2:
                return False  # a bevel gear has two sides
            if max(per_group.values()) == 2 and not coaxial_ok:
                return False  # N_b - N_a = 2 cos(S) N_L has no integer solution for this shaft angle
    return True


def _classes(train: Train, blocks) -> list[int]:
    """Module class of each block: the gears of a pair mesh, so they share a module; a shared gear
    joins the classes of its pairs."""
    root = _block_roots(train, blocks)
    roots = sorted(set(root))
    return [roots.index(r) for r in root]


def _cycles(edges: list[tuple[str, str, int]]) -> list[list[int]]:
    """Every simple cycle (as edge ids) of a small undirected graph of axes."""
    adj: dict[str, list[tuple[str, int]]] = {}
    for u, v, g in edges:
        adj.setdefault(u, []).append((v, g))
        adj.setdefault(v, []).append((u, g))
    nodes = sorted(adj)
    out, seen = [], set()

    def walk(start, node, used_nodes, used_edges):
        for nxt, g in adj[node]:
            if g in used_edges:
                continue
            if nxt == start and len(used_edges) >= 2:
                key = frozenset(used_edges + [g])
                if key not in seen:
                    seen.add(key)
                    out.append(sorted(key))
            elif nxt not in used_nodes and nodes.index(nxt) > nodes.index(start):
                walk(start, nxt, used_nodes | {nxt}, used_edges + [g])

    for n in nodes:
        walk(n, n, {n}, [])
    return out


class _Model:
    """The CP-SAT model of one geometry (group index -> bevel?), one sharing and one Spec.

    Sizes: every module class (the gears linked by meshes and shared gears) takes a module of the
    series, held as M = module * scale; every spur group a centre distance held as D = 2 a scale.
    An idler-free spur pair meets D = M (N_j +- N_k) exactly; a pair with idlers (all of one size,
    the pair's module) meets the closure of its chain of meshes, and its two end gears clear each
    other (or the pinion stays inside its ring). Carriers close: on one carrier the centre
    distances of a cycle of parallel axes obey the polygon inequalities."""

    def __init__(self, train: Train, prep: _Prepared, spec: Spec, opts: Options, bevel: tuple[bool, ...], blocks,
                 budget: "Budget"):
        self.train, self.prep, self.spec, self.opts, self.bevel = train, prep, spec, opts, bevel
        self.budget = budget
        self.blocks = [tuple(b) for b in blocks]
        self.block_of = {e: i for i, b in enumerate(self.blocks) for e in b}
        lo, hi = opts.teeth
        self.lo, self.hi = lo, hi
        m = self.m = cp_model.CpModel()
        T = train
        zmin, rmin = opts.z_min, opts.ring_min
        K = opts.max_idlers
        S = opts.scale
        Ms = sorted({int(x * S) for x in opts.modules})
        self.Mvals = Ms
        ha = int(2 * ADDENDUM)  # a tip radius r + h_a* m is M (N + ha) in D units
        clr = math.ceil(2 * opts.clearance * S)
        spur_block = [not all(bevel[T.pairs[T.ends[e].pair].group] for e in b) for b in self.blocks]
        # every gear within --teeth; a spur gear at least z_min (no undercut)
        if any(spur_block) and max(lo, zmin) > hi:
            m.AddBoolOr([])  # no spur gear fits --teeth
        self.G = [m.NewIntVar(min(hi, max(lo, zmin)) if spur_block[i] else lo, hi, f"G{i}") for i in range(len(self.blocks))]
        self.N = [self.G[self.block_of[e.index]] for e in T.ends]
        self._prods: dict[tuple[int, ...], cp_model.IntVar] = {}
        # a spur gear is external-toothed in all its meshes or a ring in all of them
        self.ringb = [m.NewBoolVar(f"ring{i}") for i in range(len(self.blocks))]
        for i, rb in enumerate(self.ringb):
            m.Add(self.G[i] >= rmin).OnlyEnforceIf(rb)
        for i, j in plane_axis_blocks(train, bevel, self.blocks):  # one axis, one plane: a ring and a gear in it
            m.Add(self.ringb[i] + self.ringb[j] == 1)
        # fewest teeth of a pinion (or idler) meshing a ring of N teeth without involute interference
        self.pinion_min = [min_pinion_teeth(n, opts.pressure_angle) if n > 2 * ADDENDUM else hi + 1 for n in range(hi + 1)]
        # module classes and their modules
        self.cls = _classes(T, self.blocks)
        n_cls = max(self.cls, default=-1) + 1
        self.M = [m.NewIntVarFromDomain(cp_model.Domain.FromValues(Ms), f"M{c}") for c in range(n_cls)]
        self.Dmax = Dmax = d_max(opts)
        self.D = {g.index: m.NewIntVar(1, Dmax, f"D{g.index}") for g in T.groups if not bevel[g.index]}
        for g, a in opts.lengths:
            if g in self.D:
                m.Add(self.D[g] == int(2 * a * S))
        self.ext, self.int_, self.idl, self.pos, self.cd, self.zero, self.idt, self.idsum = [], [], [], [], [], [], [], []
        for p in T.pairs:
            b = bevel[p.group]
            ext = m.NewBoolVar(f"ext{p.index}")
            inn = m.NewBoolVar(f"int{p.index}")
            pos = m.NewBoolVar(f"pos{p.index}")  # s = +1
            rj, rk = self.ringb[self.block_of[2 * p.index]], self.ringb[self.block_of[2 * p.index + 1]]
            Nj, Nk = self.N[2 * p.index], self.N[2 * p.index + 1]
            cd = m.NewIntVar(0, 2 * hi, f"cd{p.index}")
            z = m.NewBoolVar(f"zero{p.index}")
            Mp = self.M[self.cls[self.block_of[2 * p.index]]]
            if b:
                m.Add(ext == 0)
                m.Add(inn == 0)
                m.Add(rj == 0)
                m.Add(rk == 0)
                idl = m.NewConstant(0)
                it = m.NewConstant(0)
                isum = m.NewConstant(0)
                m.Add(cd == 0)
                m.Add(z == 0)
            else:
                m.Add(ext + inn == 1)
                idl = m.NewIntVar(0, K, f"idl{p.index}")
                half = m.NewIntVar(0, K // 2, f"half{p.index}")
                odd = m.NewBoolVar(f"odd{p.index}")
                m.Add(idl == 2 * half + odd)
                # each idler flips s: external s = -(-1)^m, internal s = (-1)^m
                m.AddBoolXOr([inn, odd, pos.Not()])
                m.Add(rj + rk == inn)
                m.Add(Nj >= Nk + RING_MIN_DIFF).OnlyEnforceIf(rj)
                m.Add(Nk >= Nj + RING_MIN_DIFF).OnlyEnforceIf(rk)
                pmin_j, pmin_k = self._pinion_min(Nj, f"pj{p.index}"), self._pinion_min(Nk, f"pk{p.index}")
                m.Add(Nk >= pmin_j).OnlyEnforceIf([rj, z])
                m.Add(Nj >= pmin_k).OnlyEnforceIf([rk, z])
                m.Add(cd == Nj + Nk).OnlyEnforceIf(ext)
                m.Add(cd == Nj - Nk).OnlyEnforceIf(rj)
                m.Add(cd == Nk - Nj).OnlyEnforceIf(rk)
                m.Add(idl == 0).OnlyEnforceIf(z)
                m.Add(idl >= 1).OnlyEnforceIf(z.Not())
                # the pair's idlers: one size, z_min..hi teeth, 0 when there are none
                it = m.NewIntVarFromDomain(cp_model.Domain.FromIntervals([[0, 0], [max(lo, zmin), hi]]), f"it{p.index}")
                m.Add(it == 0).OnlyEnforceIf(z)
                m.Add(it >= pmin_j).OnlyEnforceIf([rj, z.Not()])  # the idler meshing the ring
                m.Add(it >= pmin_k).OnlyEnforceIf([rk, z.Not()])
                m.Add(it >= 1).OnlyEnforceIf(z.Not())
                isum = m.NewIntVar(0, K * hi, f"isum{p.index}")
                m.AddMultiplicationEquality(isum, [idl, it])
                self._sizes(p, Mp, Nj, Nk, ext, rj, rk, z, idl, it, cd, ha, clr, K)
            self.ext.append(ext)
            self.int_.append(inn)
            self.idl.append(idl)
            self.pos.append(pos)
            self.cd.append(cd)
            self.zero.append(z)
            self.idt.append(it)
            self.idsum.append(isum)
        for i, blk in enumerate(self.blocks):
            if not spur_block[i]:
                m.Add(self.ringb[i] == 0)
        self._closure()
        self._planets(ha, clr)
        # shared bevel gears: one pitch cone, so partners on one side have equal teeth; two coaxial
        # partners (one group) are meshed from opposite sides, with opposite signs and
        # N_b - N_a = +-2 cos(shaft angle) N_L (equal at 90 degrees)
        tc = two_cos(opts.shaft_angle)
        for blk in self.blocks:
            if len(blk) < 2 or not bevel[T.pairs[T.ends[blk[0]].pair].group]:
                continue
            L = self.G[self.block_of[blk[0]]]
            for a, b in itertools.combinations(blk, 2):
                pa, pb = T.ends[a].pair, T.ends[b].pair
                if T.pairs[pa].group == T.pairs[pb].group:
                    m.Add(self.pos[pa] != self.pos[pb])
                    if tc == 0:
                        m.Add(self.N[a ^ 1] == self.N[b ^ 1])
                    else:
                        d = m.NewIntVar(-hi, hi, "bd")
                        m.Add(d == self.N[a ^ 1] - self.N[b ^ 1])
                        m.AddAbsEquality(L, d)  # |2 cos S| = 1 (60 or 120 degrees)
                else:
                    m.Add(self.N[a ^ 1] == self.N[b ^ 1])
        # ---- the structure matrix requirements
        for jo in spec.zeros:
            self._require(jo.factor, zero=True)
        nz = list(prep.den_factors)
        for r, c in spec.nonzero:
            nz.extend(_nonmonomial_factors(prep.nd[r, c][0]))
        for f in dict.fromkeys(nz):
            self._require(f, zero=False)
        inexact = []
        tol = opts.gain_tolerance
        for r, c, v in spec.gains:
            num, den = prep.nd[r, c]
            (P, bP), (Q, bQ) = self._cleared_quotient(num, den)
            a, b = v.numerator, v.denominator
            diff = b * P - a * Q  # A - V = diff / (b Q)
            if tol == 0:
                self._add(diff == 0)
                continue
            # |A - V| <= tol |V|  <=>  tol.q * |diff| <= tol.p * |a Q|: linear in the products
            ub_d, ub_q = self._check(abs(b) * bP + abs(a) * bQ), self._check(abs(a) * bQ)
            dabs = m.NewIntVar(0, ub_d, f"d{r}_{c}")
            m.AddAbsEquality(dabs, diff)
            qabs = m.NewIntVar(1, ub_q, f"q{r}_{c}")
            m.AddAbsEquality(qabs, a * Q)
            self._check(tol.denominator * ub_d + tol.numerator * ub_q)
            m.Add(tol.denominator * dabs <= tol.numerator * qabs)
            x = m.NewBoolVar(f"inexact{r}_{c}")
            m.Add(dabs == 0).OnlyEnforceIf(x.Not())
            m.Add(dabs >= 1).OnlyEnforceIf(x)
            inexact.append(x)
        self.n_gears = len(self.blocks)
        w_gears, w_idlers, w_gain, w_size = weights(T, opts)
        rank = sum(self.G) + sum(self.idsum) + w_idlers * sum(self.idl) + w_gears * self.n_gears
        self.inexact = inexact
        if inexact:
            rank = rank + w_gain * sum(inexact)
        if w_size * w_gain * (len(inexact) + 1) > INT_LIMIT:
            raise GRMError("the ranking objective is too large for the integer model: narrow --teeth or --modules")
        # last key: the smallest machine (total centre distance, then modules)
        self.obj = w_size * rank + sum(self.D.values()) + sum(self.M)

    def _times(self, M, expr, ub: int, name: str):
        """A variable equal to M * expr (expr a linear expression of the teeth, 0..ub)."""
        m = self.m
        x = m.NewIntVar(0, ub, name + "x")
        m.Add(x == expr)
        v = m.NewIntVar(0, self.Mvals[-1] * ub, name)
        m.AddMultiplicationEquality(v, [M, x])
        return v

    def _pinion_min(self, N, name):
        """The fewest teeth a pinion meshing N as a ring may have (a table over N's values)."""
        v = self.m.NewIntVar(0, self.hi + 1, name)
        self.m.AddElement(N, self.pinion_min, v)
        return v

    def _sizes(self, p, Mp, Nj, Nk, ext, rj, rk, z, idl, it, cd, ha, clr, K):
        """The centre distance D of pair p's group (D = 2 a scale; a tip radius is M (N + ha) in
        these units): exact without idlers, the closure of the chain of meshes with them (the
        pair's idlers are of one size ``it`` and mesh in series at m (N1 +- N2) / 2)."""
        m, hi = self.m, self.hi
        D = self.D[p.group]
        exact = self._times(Mp, cd, 2 * hi, f"Mcd{p.index}")  # M (N_j + N_k), or M (N_ring - N_pinion)
        m.Add(D == exact).OnlyEnforceIf(z)
        if K == 0:
            m.Add(z == 1)
            return
        with_idlers = [z.Not()]
        MI = self._times(Mp, it, hi, f"MI{p.index}")
        nMI = m.NewIntVar(0, self.Mvals[-1] * K * hi, f"nMI{p.index}")
        m.AddMultiplicationEquality(nMI, [MI, idl])
        # external: the chain stretched out is M (N_j + N_k) + 2 n M I long; the end gears, which
        # do not mesh each other, clear each other's tips
        tips = self._times(Mp, Nj + Nk + 2 * ha, 2 * hi + 2 * ha, f"Mtip{p.index}")
        m.Add(D <= exact + 2 * nMI).OnlyEnforceIf(with_idlers + [ext])
        m.Add(D >= tips + clr).OnlyEnforceIf(with_idlers + [ext])
        # internal: the pinion stays inside the ring's tip circle, D + M (N_p + ha) + c <= M (N_r - ha);
        # the chain reaches the ring, M (N_r - N_p) - 2 n M I <= D; the last idler meshes the ring
        # internally, so it obeys the ring's tooth difference
        m.Add(D + 2 * ha * Mp + clr <= exact).OnlyEnforceIf(with_idlers + [ext.Not()])
        m.Add(exact - 2 * nMI <= D).OnlyEnforceIf(with_idlers + [ext.Not()])
        m.Add(it + RING_MIN_DIFF <= Nj).OnlyEnforceIf(with_idlers + [rj])
        m.Add(it + RING_MIN_DIFF <= Nk).OnlyEnforceIf(with_idlers + [rk])

    def _closure(self):
        """Polygon inequalities: on one carrier, a cycle of parallel axes closes only if no centre
        distance exceeds the sum of the others."""
        T, m = self.train, self.m
        by_carrier: dict[int, list] = {}
        for g in T.groups:
            if g.index in self.D:
                by_carrier.setdefault(g.carrier, []).append((g.axes[0], g.axes[1], g.index))
        for edges in by_carrier.values():
            for cyc in _cycles(edges):
                for g in cyc:
                    m.Add(2 * self.D[g] <= sum(self.D[h] for h in cyc))

    def _planets(self, ha, clr):
        """With N planets: equal spacing needs (Z_A +- Z_B) divisible by N for a planet gear meshing
        central gears A and B (+ when one mesh is internal), and neighbouring planets clear each
        other: 2 a sin(pi/N) >= tip diameter + clearance."""
        N = self.opts.planets
        if N <= 1:
            return
        T, m = self.train, self.m
        sin_lb = Fraction(math.floor(math.sin(math.pi / N) * 10**6), 10**6)
        for pl in T.planets:
            ends = [e for e in T.ends if e.link == pl.link]
            blocks = sorted({self.block_of[e.index] for e in ends})
            spur = not self.bevel[T.pairs[ends[0].pair].group]
            if spur:
                D = self.D[T.pairs[ends[0].pair].group]
                for b in blocks:
                    Mb = self.M[self.cls[b]]
                    tip = self._times(Mb, self.G[b] + ha, self.hi + ha, f"Mptip{pl.link}_{b}")
                    # 2 a sin(pi/N) >= d_tip + c: in D units D sin >= M (N_p + ha) + c scale (a lower
                    # bound of the sine and 2 c scale for c scale: on the safe side)
                    m.Add(sin_lb.numerator * D >= sin_lb.denominator * (tip + clr))
            if len(blocks) != 1 or len(ends) != 2:
                continue  # compound planets: the exact condition is checked after the search
            a, b = (T.ends[e.index ^ 1] for e in ends)
            ZA, ZB = self.N[a.index], self.N[b.index]
            if not spur:
                k = m.NewIntVar(0, 2 * self.hi, f"asm{pl.link}")
                m.Add(ZA + ZB == N * k)
                continue
            ia, ib = self.int_[a.pair], self.int_[b.pair]
            mixed = m.NewBoolVar(f"mixed{pl.link}")
            m.Add(ia + ib == 1).OnlyEnforceIf(mixed)
            m.Add(ia + ib != 1).OnlyEnforceIf(mixed.Not())
            k1 = m.NewIntVar(0, 2 * self.hi, f"asm{pl.link}")
            k2 = m.NewIntVar(-self.hi, self.hi, f"asmd{pl.link}")
            m.Add(ZA + ZB == N * k1).OnlyEnforceIf(mixed)
            m.Add(ZA - ZB == N * k2).OnlyEnforceIf(mixed.Not())

    @staticmethod
    def _check(bound: int) -> int:
        if bound > INT_LIMIT:
            raise GRMError("the conditions are too large for the integer model: narrow --teeth")
        return max(bound, 1)

    def _add(self, c) -> None:
        if isinstance(c, bool):
            if not c:
                self.m.AddBoolOr([])  # a constant that cannot meet the requirement
            return
        self.m.Add(c)

    def _prod(self, idxs: tuple[int, ...]):
        if len(idxs) == 1:
            return self.G[idxs[0]]
        v = self._prods.get(idxs)
        if v is None:
            ub = self.hi ** len(idxs)
            if ub > INT_LIMIT:
                raise GRMError(f"a product of {len(idxs)} tooth numbers up to {self.hi} is too large for the integer model: narrow --teeth")
            head = self._prod(idxs[:-1])
            v = self.m.NewIntVar(self.lo ** len(idxs), ub, "prod" + "_".join(map(str, idxs)))
            self.m.AddMultiplicationEquality(v, [head, self.G[idxs[-1]]])
            self._prods[idxs] = v
        return v

    # -- polynomials in the ratios as polynomials in the teeth of this sharing

    def _teeth_form(self, expr: sympy.Expr) -> tuple[sympy.Expr, sympy.Expr]:
        """expr with e_k_j -> s_p * g_(gear of k) / g_(gear of j), as numerator/denominator."""
        sub = {}
        for p in self.train.pairs:
            gj = sympy.Symbol(f"g{self.block_of[2 * p.index]}", positive=True)
            gk = sympy.Symbol(f"g{self.block_of[2 * p.index + 1]}", positive=True)
            sub[sympy.Symbol(p.ratio)] = sympy.Symbol(f"s{p.index}") * gk / gj
        names = {s.name for s in expr.free_symbols}
        unknown = sorted(names - {p.ratio for p in self.train.pairs}, key=_natural)
        if unknown:
            raise GRMError(f"{unknown[0]} is not a gear ratio of this GRM")
        n, d = sympy.fraction(sympy.together(expr.xreplace(sub)))
        return sympy.expand(n), sympy.expand(d)

    def _linear(self, polys: Sequence[sympy.Expr]) -> list[tuple[object, int]]:
        """CP-SAT expressions for polynomials in g_i and s_p (s_p^2 = 1), after dividing all of
        them by their common monomial content in the teeth (teeth are positive)."""
        gs = sorted({s for P in polys for s in P.free_symbols if s.name.startswith("g")}, key=lambda s: int(s.name[1:]))
        ss = sorted({s for P in polys for s in P.free_symbols if s.name.startswith("s")}, key=lambda s: int(s.name[1:]))
        gens = gs + ss or [sympy.Symbol("g_unused")]
        Ps = [sympy.Poly(P, *gens, domain="QQ") for P in polys]
        content = [min((mon[i] for P in Ps for mon, c in P.terms() if c != 0), default=0) for i in range(len(gs))]
        L = math.lcm(*[int(sympy.Rational(c).q) for P in Ps for _, c in P.terms()] or [1])
        out = []
        for P in Ps:
            acc: dict[tuple, int] = {}
            for mon, co in P.terms():
                g_exp = tuple(mon[i] - content[i] for i in range(len(gs)))
                s_par = tuple(mon[len(gs) + i] % 2 for i in range(len(ss)))
                acc[g_exp, s_par] = acc.get((g_exp, s_par), 0) + int(sympy.Rational(co) * L)
            expr, bound = 0, 0
            for (g_exp, s_par), co in sorted(acc.items()):
                if co == 0:
                    continue
                idxs = tuple(int(gs[i].name[1:]) for i, k in enumerate(g_exp) for _ in range(k))
                signs = [self.pos[int(ss[i].name[1:])].Not() for i, k in enumerate(s_par) if k]
                term, ub = self._term(idxs, signs)
                expr = expr + co * term
                bound += abs(co) * ub
            out.append((expr, self._check(bound)))
        return out

    def _term(self, idxs, signs):
        if not idxs:
            mag, ub = 1, 1
        else:
            mag, ub = self._prod(idxs), self.hi ** len(idxs)
        if not signs:
            return mag, ub
        m = self.m
        neg = m.NewBoolVar("neg")
        m.AddBoolXOr(signs + [neg.Not()])  # neg: an odd number of the signs are -1
        t = m.NewIntVar(-ub, ub, "term")
        m.Add(t == mag).OnlyEnforceIf(neg.Not())
        m.Add(t == -mag).OnlyEnforceIf(neg)
        return t, ub

    def _require(self, f: sympy.Expr, zero: bool) -> None:
        n, _d = self._teeth_form(f)
        (x, _b), = self._linear([n])
        self._add(x == 0 if zero else x != 0)

    def _cleared_quotient(self, num, den):
        n1, d1 = self._teeth_form(num)
        n2, d2 = self._teeth_form(den)
        return self._linear([sympy.expand(n1 * d2), sympy.expand(d1 * n2)])

    # -- solving

    def _solver(self, enumerate_all: bool = False) -> cp_model.CpSolver:
        s = cp_model.CpSolver()
        s.parameters.num_workers = 1
        s.parameters.random_seed = 1
        s.parameters.max_deterministic_time = self.budget.allowance()
        # the products of teeth need the stronger relaxation: level 1 leaves some models unsettled
        # after minutes that level 2 settles in a tenth of a second
        s.parameters.linearization_level = 2
        # Ctrl-C is the caller's: CP-SAT would stop as at a time limit and its best-so-far would
        # look like an answer (see _solve)
        s.parameters.catch_sigint_signal = False
        if enumerate_all:
            s.parameters.enumerate_all_solutions = True
        return s

    def _solve(self, s: cp_model.CpSolver, m: cp_model.CpModel, cb=None):
        st = _solve_interruptibly(s, m, cb)
        self.budget.spend(s.deterministic_time)
        return st

    def minimum(self, at_least: int, at_most: int | None = None):
        """The smallest objective value in [at_least, at_most]: an int, None when there is none,
        or UNSETTLED when the solver runs out of time."""
        m = self.m.clone()
        m.Add(self.obj >= at_least)
        if at_most is not None:
            m.Add(self.obj <= at_most)
        m.Minimize(self.obj)
        s = self._solver()
        st = self._solve(s, m)
        if st == cp_model.OPTIMAL:
            return int(s.Value(self.obj))
        if st == cp_model.INFEASIBLE:
            return None
        return UNSETTLED

    def level(self, value: int):
        """Every design at this objective value (UNSETTLED when the solver runs out of time)."""
        m = self.m.clone()
        m.Add(self.obj == value)
        s = self._solver(enumerate_all=True)
        cb = _Collect(self)
        st = self._solve(s, m, cb)
        if cb.overflow:
            # more designs tie at this rank: the solver's first ones (the same on every run) are
            # ranked and the search counts as cut
            self.budget.cut = True
            self.budget.ties = True
            return cb.designs
        if st == cp_model.OPTIMAL or st == cp_model.INFEASIBLE:
            return cb.designs
        return UNSETTLED

    def design_of(self, value) -> Design:
        T = self.train
        S = self.opts.scale
        G = [int(value(v)) for v in self.G]
        N = [G[self.block_of[e.index]] for e in T.ends]
        ring = [bool(value(v)) for v in self.ringb]
        pairs = []
        for p in T.pairs:
            Nj, Nk = N[2 * p.index], N[2 * p.index + 1]
            if self.bevel[p.group]:
                kind = "bevel"
            else:
                kind = "external" if value(self.ext[p.index]) else "internal"
            rl = None
            if kind == "internal":
                rl = p.j if ring[self.block_of[2 * p.index]] else p.k
            n_idl = int(value(self.idl[p.index]))
            module = Fraction(int(value(self.M[self.cls[self.block_of[2 * p.index]]])), S)
            pairs.append(PairDesign(p, (Nj, Nk), kind, n_idl, 1 if value(self.pos[p.index]) else -1, rl, module,
                                    (int(value(self.idt[p.index])),) * n_idl))
        gears = tuple(Gear(T.ends[b[0]].link, G[i], b, Fraction(int(value(self.M[self.cls[i]])), S),
                           "bevel" if self.bevel[T.pairs[T.ends[b[0]].pair].group] else ("ring" if ring[i] else "spur"))
                      for i, b in enumerate(self.blocks))
        cds = {g: Fraction(int(value(D)), 2 * S) for g, D in self.D.items()}
        return Design(tuple(pairs), gears, gains_inexact=sum(int(value(x)) for x in self.inexact), centre_distances=cds,
                      planets=self.opts.planets)

    def forbid(self, d: Design) -> None:
        """No later solve of this model gives ``d``'s teeth, kinds and idlers again (in another
        size): a design is listed once, in its smallest size that passes every check."""
        m = self.m
        lits = []
        for v, x in [(self.G[i], g.teeth) for i, g in enumerate(d.gears)] + \
                    [(self.idl[pd.pair.index], pd.idlers) for pd in d.pairs]:
            b = m.NewBoolVar("")
            m.Add(v != x).OnlyEnforceIf(b)
            lits.append(b)
        for pd in d.pairs:
            lits.append(self.ext[pd.pair.index].Not() if pd.kind == "external" else self.ext[pd.pair.index])
            lits.append(self.pos[pd.pair.index].Not() if pd.sign > 0 else self.pos[pd.pair.index])
        m.AddBoolOr(lits)


def _solve_interruptibly(s: cp_model.CpSolver, m: cp_model.CpModel, cb=None):
    """CP-SAT's Solve in a thread, so that Ctrl-C reaches Python at once: the search is stopped and
    KeyboardInterrupt raised (the command then exits 130 and prints no design)."""
    out: dict = {}
    done = threading.Event()

    def work():
        try:
            out["status"] = s.Solve(m, cb) if cb is not None else s.Solve(m)
        except BaseException as exc:  # noqa: BLE001 - re-raised in the caller's thread
            out["error"] = exc
        finally:
            done.set()

    t = threading.Thread(target=work, name="cp-sat", daemon=True)
    t.start()
    try:
        # an Event, not Thread.join: a join interrupted by KeyboardInterrupt may return early later
        while not done.wait(0.05):
            pass
    except KeyboardInterrupt:
        s.StopSearch()
        done.wait()
        raise
    if "error" in out:
        raise out["error"]
    return out["status"]


class OutOfWork(Exception):
    """The search's work bound is spent."""


class Budget:
    """The deterministic work (CP-SAT's deterministic seconds) the whole search may spend: the same
    on any machine and under any load, so the same request gives the same output."""

    def __init__(self, total: float, progress=None):
        self.total, self.used, self.progress = total, 0.0, progress
        self.cut = False
        self.ties = False  # a rank held more than MAX_LEVEL_SOLUTIONS designs

    def allowance(self) -> float:
        left = self.total - self.used
        if left <= 1e-6:
            self.cut = True
            raise OutOfWork()
        return min(SOLVE_WORK, left)

    def spend(self, t: float) -> None:
        self.used += t
        if self.progress is not None:
            self.progress(self.used, self.total)


def d_max(opts: Options) -> int:
    """The largest centre distance a model holds (D units, 2 a scale)."""
    M = int(max(opts.modules) * opts.scale)
    return M * (2 * opts.teeth[1] * (opts.max_idlers + 1) + 8) + math.ceil(2 * opts.clearance * opts.scale)


def weights(train: Train, opts: Options) -> tuple[int, int, int, int]:
    """Weights that make one integer objective order (gain error, idlers, gears, teeth, size)."""
    n_ends = len(train.ends)
    w_gears = (n_ends + len(train.pairs) * opts.max_idlers) * opts.teeth[1] + 1
    w_idlers = w_gears * (n_ends + 1)
    w_gain = w_idlers * (len(train.pairs) * opts.max_idlers + 1)
    w_size = len(train.groups) * d_max(opts) + n_ends * int(max(opts.modules) * opts.scale) + 1
    return w_gears, w_idlers, w_gain, w_size


class _Collect(cp_model.CpSolverSolutionCallback):
    def __init__(self, model: _Model):
        super().__init__()
        self.model, self.designs, self.overflow = model, [], False

    def on_solution_callback(self):
        if len(self.designs) >= MAX_LEVEL_SOLUTIONS:
            self.overflow = True
            self.StopSearch()
            return
        self.designs.append(self.model.design_of(self.Value))


# --------------------------------------------------------------------------- what to meet


def specs_for_pattern(A: sympy.Matrix, inputs, pat) -> list[Spec]:
    """One Spec per column assignment by which ``A`` can realise the pattern (atlas.design)."""
    from ..design import realisations

    out = []
    n = A.rows
    for perm, conds in realisations(A, inputs, pat):
        nonzero = tuple((r, perm[pc]) for pc in range(n) for r in range(n) if pat.rows[r][pc] == "x")
        out.append(Spec(tuple(conds), nonzero, (), tuple(inputs[perm[i]] for i in range(n))))
    return out


def spec_for_jump_overs(A: sympy.Matrix, inputs, wanted: Sequence[tuple[int, int]]) -> Spec:
    """The Spec for ``--jump-over JOINT:INPUT`` items: each entry made zero by its jump-over
    condition, its later joints still driven."""
    from ..jumpover import find_jump_overs

    jos = {(j.joint, j.input): j for j in find_jump_overs(A, inputs)}
    conds = []
    for joint, inp in wanted:
        if inp not in inputs:
            raise GRMError(f"--jump-over {joint}:{inp}: link {inp} is not an input (inputs: {', '.join(map(str, inputs))})")
        if not 1 <= joint <= A.rows:
            raise GRMError(f"--jump-over {joint}:{inp}: joint must be 1..{A.rows}")
        jo = jos.get((joint, inp))
        if jo is None:
            have = ", ".join(f"{j}:{i}" for j, i in sorted(jos)) or "none"
            raise GRMError(f"--jump-over {joint}:{inp}: entry A[{joint}, input {inp}] cannot be made zero by a jump-over (this GRM has: {have})")
        conds.append(jo)
    if len({c.ratio for c in conds}) != len(conds):
        raise GRMError("--jump-over: two conditions are solved for the same ratio; they cannot be imposed together")
    zeros = {(c.joint - 1, c.column) for c in conds}
    nonzero = tuple(sorted({(r - 1, c.column) for c in conds for r in c.later_joints} - zeros))
    return Spec(tuple(conds), nonzero, (), tuple(inputs))


# --------------------------------------------------------------------------- the search


def search(train: Train, A: sympy.Matrix, specs: Sequence[Spec], opts: Options, physical=None, progress=None,
           budget: Budget | None = None) -> Result:
    """The best ``opts.limit`` designs meeting any of ``specs``, ranked, each checked exactly.

    Best first over the models (spec x geometry x sharing): a model not yet solved is known only
    by a lower bound (its gears at the fewest teeth, no idlers); a rank is enumerated once no
    unsolved model could reach below it. ``physical(design)`` (atlas.gears.run) lays a design out
    and adds the physical checks, written apart from this search, to ``design.checks``; a design
    that fails any check is discarded. ``progress(used, total)`` is told the work spent."""
    from .check import check_design

    prep = _Prepared(A)
    geoms = geometries(train, opts)
    if not geoms:
        raise GRMError("no geometry meets --spur/--bevel: parallel axes make an intersecting pair parallel")
    w_gears, _wi, _wg, w_size = weights(train, opts)
    cands = []  # (spec, geometry, blocks)
    for spec in specs:
        for b in geoms:
            for blocks in sharings(train, b, opts):
                cands.append((spec, b, blocks))
    if not cands:
        raise GRMError("no arrangement of gears meets the --share request")
    budget = budget or Budget(opts.work, progress)
    lower = [w_size * len(bl) * (w_gears + opts.teeth[0]) for _s, _b, bl in cands]
    built: dict[int, _Model] = {}
    exact: dict[int, int | None] = {}  # model -> its next objective value (None: no more)
    floor = {i: 0 for i in range(len(cands))}  # unsolved: objective >= floor
    found: list[Found] = []
    seen = set()  # teeth keys listed (a design once, in its smallest size that passes)
    failed: dict = {}  # teeth key -> sizes of it that failed a check
    failed_checks: dict = {}
    fails_of: dict = {}  # arrangement -> designs of it that failed a check
    passed_in: set = set()  # arrangements that gave a design passing every check
    given_up: set = set()
    discarded = levels = 0
    notes = []

    def model(i):
        if i not in built:
            spec, b, blocks = cands[i]
            built[i] = _Model(train, prep, spec, opts, b, blocks, budget)
        return built[i]

    unsettled = 0

    def drop(i):
        nonlocal unsettled
        unsettled += 1
        exact.pop(i, None)
        floor.pop(i, None)

    try:
        while len(found) < opts.limit:
            # settle every pending model that could reach the best exact value (or below it)
            while True:
                best = min((v for v in exact.values() if v is not None), default=None)
                pend = [(max(lower[i], floor[i]), i) for i in floor]
                if not pend:
                    break
                lb, i = min(pend)
                if best is not None and lb > best:
                    break
                r = model(i).minimum(floor[i], best)
                if r == UNSETTLED:
                    drop(i)
                elif r is None and best is not None:
                    floor[i] = best + 1  # nothing up to the best: still pending above it
                else:
                    del floor[i]
                    exact[i] = r
            v = min((x for x in exact.values() if x is not None), default=None)
            if v is None:
                break
            levels += 1
            if levels > MAX_LEVELS:
                notes.append(f"stopped after {MAX_LEVELS} ranks of designs that failed a check")
                budget.cut = True
                break
            batch = []
            for i in [i for i, x in exact.items() if x == v]:
                designs = built[i].level(v)
                if designs == UNSETTLED:
                    drop(i)
                    continue
                for d in designs:
                    if d.teeth_key() not in seen:  # the same design through another column assignment
                        batch.append((d, cands[i][0], i))
                del exact[i]
                floor[i] = v + 1
            checked = []
            for d, spec, i in batch:
                if budget.used >= budget.total:
                    budget.cut = True  # the rest of this rank is not checked
                    break
                budget.spend(DESIGN_WORK)  # the checks' own cost, so that the bound holds them too
                checked.append((d, spec, i))
                d.checks = check_design(train, A, spec, opts, d)  # also sets the exact gain error
                if all(d.checks.values()) and physical is not None:
                    physical(d)
                if not all(d.checks.values()):
                    fails_of[i] = fails_of.get(i, 0) + 1
                    for name, ok in d.checks.items():
                        if not ok:
                            failed_checks[name] = failed_checks.get(name, 0) + 1
                    # its smallest sizes failed: a few larger ones may pass (other modules nest two
                    # bevel cones, say), then these teeth are given up
                    key = d.teeth_key()
                    failed[key] = failed.get(key, 0) + 1
                    if failed[key] == MAX_SIZE_TRIES:
                        built[i].forbid(d)
            good = [(d, spec, i) for d, spec, i in checked if all(d.checks.values())]
            discarded += len(checked) - len(good)
            for i in {i for _d, _s, i in good}:
                passed_in.add(i)
            for i, n in list(fails_of.items()):
                if n >= MAX_ARRANGEMENT_FAILS and i not in passed_in and (i in exact or i in floor):
                    # an arrangement whose designs keep failing the physical checks (two bevel sets
                    # of one apex at equal cones, say): given up, and said
                    given_up.add(i)
                    exact.pop(i, None)
                    floor.pop(i, None)
            good.sort(key=lambda t: t[0].sort_key())
            for d, spec, i in good:
                if d.teeth_key() in seen:
                    continue  # a larger size of a design kept at this rank
                seen.add(d.teeth_key())
                built[i].forbid(d)
                found.append(Found(d, spec))
            if budget.cut:
                break
    except OutOfWork:
        pass
    if unsettled:
        notes.append(f"{unsettled} of {len(cands)} gear arrangements were not settled within the solver's work limit "
                     f"({SOLVE_WORK:g} deterministic s each); their designs are not listed")
    if given_up:
        notes.append(f"{len(given_up)} of {len(cands)} gear arrangements were given up after {MAX_ARRANGEMENT_FAILS} "
                     "of their designs failed the physical checks and none passed; their other designs are not listed")
    if budget.ties:
        notes.append(f"more than {MAX_LEVEL_SOLUTIONS} designs tie at one rank: the first {MAX_LEVEL_SOLUTIONS} the solver "
                     "gave are ranked (narrow --teeth or fix --length to see others)")
    elif budget.cut:
        notes.append(f"the search's work bound ({opts.work:g} deterministic s, --work) cut the search: "
                     "more or better designs may exist")
    # exhausted: every model is settled with nothing left
    exhausted = not floor and all(x is None for x in exact.values()) and not unsettled and not budget.cut and not given_up
    # designs with a warning (near-locked, large gains) after the others, each side in rank order
    found.sort(key=lambda f: bool(f.design.warnings))
    shown = found[: opts.limit]
    for r, f in enumerate(shown, 1):
        f.design.rank = r
    return Result(shown, len(found), exhausted, discarded, notes, len(cands), unsettled, failed_checks)


# more geometries than this and the per-geometry summary is left out (fix some with --spur/--bevel)
MAX_GEOMETRIES = 16


def geometries(train: Train, opts: Options) -> list[tuple[bool, ...]]:
    """Every admissible geometry (each group spur or bevel) that --spur/--bevel leave open."""
    return [b for b in itertools.product((False, True), repeat=len(train.groups))
            if geometry_ok(train, b) and all(b[g] == bv for g, bv in opts.geometry)]


def best_per_geometry(train: Train, A: sympy.Matrix, specs: Sequence[Spec], opts: Options, physical=None, progress=None,
                      budget: Budget | None = None):
    """The best design of each admissible geometry, as (geometry, Found or None), in the order of
    their designs' rank (geometries with no design last). The ranked list of ``search`` is
    dominated by the cheapest geometry; an arm's joint axes usually fix the geometry of some
    groups, so this shows the designer what every other choice costs. One work bound for all of
    them (``budget``, else ``opts.work``): a geometry it leaves unsearched gives None and a note."""
    out = []
    budget = budget or Budget(opts.work, progress)
    cut = 0
    for b in geometries(train, opts):
        one = dataclasses.replace(opts, geometry=tuple(enumerate(b)), limit=1)
        try:
            res = search(train, A, specs, one, physical, budget=budget)
        except OutOfWork:
            res = None
        if res is None or (not res.found and budget.cut):
            cut += 1
        out.append((b, res.found[0] if res and res.found else None))
    out.sort(key=lambda t: (t[1] is None, t[1].design.sort_key() if t[1] else ()))
    return out, cut


def diagnose(train: Train, A: sympy.Matrix, specs: Sequence[Spec], opts: Options, physical=None,
             budget: Budget | None = None) -> str:
    """Why no design exists: the first constraint (in a fixed order) whose relaxation, together
    with the ones before it, gives a design."""
    from .model import ISO54_SECOND, MAX_IDLERS, MAX_TEETH

    lo, hi = opts.teeth
    # bounds first (the numbers a user tunes), then the explicit choices
    steps = []
    if opts.planets > 1:
        steps.append((f"--planets {opts.planets}", "planets", 1))
    if opts.lengths:
        steps.append(("the lengths given by --length", "lengths", ()))
    if opts.max_idlers < MAX_IDLERS:
        steps.append((f"at most {opts.max_idlers} idlers per pair", "max_idlers", MAX_IDLERS))
    wide = (min(lo, DEFAULT_TEETH[0]), min(MAX_TEETH, max(2 * hi, 200)))
    if wide != (lo, hi):
        steps.append((f"teeth {lo}-{hi}", "teeth", wide))
    every = tuple(sorted(set(ISO54_FIRST) | set(ISO54_SECOND) | set(opts.modules)))
    if set(opts.modules) != set(every):
        steps.append(("the module series (--modules)", "modules", every))
    if opts.share != "auto" or opts.forced:
        steps.append(("the --share request", "share", None))
    if opts.geometry:
        steps.append(("the geometry given by --spur/--bevel", "geometry", ()))
    if any(s.gains for s in specs):
        exact = "exactly" if opts.gain_tolerance == 0 else f"within relative error {opts.gain_tolerance}"
        steps.append((f"the wanted gains cannot be met {exact}", "gains", None))
    cur_specs, cur = list(specs), opts
    budget = budget or Budget(opts.work)
    budget.cut = False
    for text, what, value in steps:
        if what == "gains":
            cur_specs = [dataclasses.replace(s, gains=()) for s in cur_specs]
        elif what == "share":
            cur = dataclasses.replace(cur, share="auto", forced=())
        else:
            cur = dataclasses.replace(cur, **{what: value})
        cur = dataclasses.replace(cur, limit=1)
        try:
            if search(train, A, cur_specs, cur, physical, budget=budget).found:
                return f"no design within the bounds: the first constraint that fails is {text} (relaxing it gives designs)"
        except OutOfWork:
            break
        except GRMError:
            continue
    if budget.cut:
        return (f"no design found within the search's work bound ({opts.work:g} deterministic s): "
                "raise --work, or relax --teeth, --max-idlers, --length, --planets")
    return (f"no design with teeth {lo}-{hi}: the conditions, centre distances, ring clearance ({RING_MIN_DIFF} teeth) "
            "and shared-gear rules cannot all be met")
