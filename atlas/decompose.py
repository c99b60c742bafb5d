"""Decomposition of a GRM graph into MTLs of catalogue units (docs/THEORY.md sections 3 and 4).

The inverse of :func:`atlas.compose.compose`: given any valid GRM (any link ids, any base, any axis
names, gear pairs written either way round) find every multiset of MTL items that composes to it,
with the link mapping that shows how.

How the search works
--------------------
1. ``analyse`` gives the canonical form (parent, axis of every link, coaxial groups).
2. A unit placed on primary link ``p = P_q`` is matched as a template anchored at ``p`` and its
   known local input(s) (``x``, or ``xU``/``xL``).  The remaining local links are assigned one at a
   time (first those meshing with an assigned link, candidates = its gear neighbours; then those
   hanging on an assigned link or on a primary link), each candidate checked at once against the
   rules compose() implies in canonical form:

   * a link on local axis ``B`` hangs on ``P_q`` about ``alpha_{q+1}`` (for an IU: on the base about
     ``alpha_1``); on ``A`` it hangs on ``P_{q-1}`` about ``alpha_q``;
   * a private axis (and ``A`` of a JU on the base, m = 0) is a coaxial group that holds exactly the
     unit's links on it, hung on the image of the unit's own pivot, and on no other unit;
   * every local gear pair is a gear pair of the GRM; a private link is secondary, is no input, and
     has as many gear pairs and as many links hung on it as in the unit;
   * an output ``y`` is the next primary link (the MTL ends there) or a fresh secondary link.

   Matches do not depend on what other units use, so they are computed once (memoised) and
   combined afterwards under "disjoint links and gear pairs".
3. Chains: from each input, IU + TUs along the primary chain until some ``y`` is a primary link
   (disjointed MTLs, and the post-chains after a JU), or exactly ``m`` units ending on a running
   link (the pre-chains of a jointed pair).  Jointed pairs: every ordered pair of inputs (upper,
   lower), every ``m`` from 0 to n-2 and every JU.
4. Exact cover: inputs in the file's order; the first unassigned input takes a disjointed MTL or a
   jointed pair with a later input; links and gear pairs claimed by the MTLs must be disjoint and,
   at the end, cover every secondary link and every gear pair.
5. Every candidate is VERIFIED: its items are composed again with :func:`compose`, the composed
   graph is mapped onto the GRM through the found link mapping and must give the same canonical
   parents (axis names free, as a bijection), the same gear pairs (unordered) and the same inputs.
   Only verified candidates are returned, once per (items, inputs), in a deterministic order.

Bounds: ``budget`` counts candidate checks, chain combinations and cover nodes; when it runs out,
:class:`DecompositionBudgetError` is raised (it carries what was found so far).  ``limit`` caps the
number of decompositions returned; a truncated answer has ``.truncated = True``.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Iterable

import sympy

from .canonical import Structure, analyse
from .compose import Disjointed, Item, Jointed, compose, item_to_json
from .exprs import ratio
from .model import GRM, GRMError
from .words import counted
from .units import Unit, units
from .unitwise import unitwise_matrix

DEFAULT_BUDGET = 1_000_000

END, RUN, EITHER = "end", "run", "either"


class DecompositionBudgetError(GRMError):
    """The search budget ran out before the search was complete."""

    def __init__(self, message: str, found=()):
        super().__init__(message)
        self.found = tuple(found)


# --------------------------------------------------------------------------- public records


@dataclass(frozen=True)
class UnitPlacement:
    """One unit of a decomposition, in the GRM's own numbering."""

    unit: str
    index: int  # primary index q of the unit's link p (0 for an IU, and for a JU with m = 0)
    link: int  # the GRM's id of p
    links: tuple[tuple[str, int], ...]  # local link -> GRM link
    axes: tuple[tuple[str, str], ...]  # local axis -> GRM axis label
    gears: tuple[tuple[tuple[str, str], tuple[int, int]], ...]  # local gear [j, k] -> the pair as written in the GRM

    def mapping(self) -> dict:
        return dict(self.links)

    def subs(self) -> dict:
        """Local ratio symbols -> the GRM file's ratio symbols (1/e when the file writes the pair the other way)."""
        m = self.mapping()
        out = {}
        for (j, k), (a, b) in self.gears:
            out[ratio(j, k)] = ratio(a, b) if (m[j], m[k]) == (a, b) else 1 / ratio(a, b)
        return out

    def to_json(self) -> dict:
        return {
            "unit": self.unit,
            "primary_index": self.index,
            "link": self.link,
            "links": {k: v for k, v in self.links},
            "axes": {k: v for k, v in self.axes},
        }


@dataclass(frozen=True)
class Decomposition:
    """One way to build the GRM from catalogue units.

    ``items`` are ordered by the file position of their first input; ``inputs`` lists the GRM's
    input links in the order the items cover them (a jointed pair: upper, then lower) and
    ``columns`` their positions in ``grm.inputs``.  ``placements`` follow compose()'s chain order
    per item (disjointed: IU, TUs; jointed: upper pre, lower pre, JU, upper post, lower post)."""

    items: tuple[Item, ...]
    inputs: tuple[int, ...]
    columns: tuple[int, ...]
    placements: tuple[tuple[UnitPlacement, ...], ...]
    primary: tuple[int, ...]

    @property
    def all_disjointed(self) -> bool:
        return all(isinstance(it, Disjointed) for it in self.items)

    def key(self):
        return (self.items, self.inputs)

    def describe(self) -> str:
        """Like compose.describe, with links in the GRM's own numbering (joints are 1..n)."""
        P = self.primary
        out, i = [], 0
        for it in self.items:
            ins = self.inputs[i : i + it.width]
            i += it.width
            if isinstance(it, Disjointed):
                out.append(f"input {ins[0]}: disjointed MTL [{', '.join(_onlink(it.units, 0, P))}] ending at joint {it.end}")
                continue
            ju = f"{it.ju} on link {P[it.m]}"
            up = _onlink(it.upper_pre, 0, P) + [ju] + _onlink(it.upper_post, it.m + 1, P)
            lo = _onlink(it.lower_pre, 0, P) + [ju] + _onlink(it.lower_post, it.m + 1, P)
            out.append(
                f"inputs {ins[0]} and {ins[1]}: jointed MTLs, upper [{', '.join(up)}] ending at joint "
                f"{it.k_upper}, lower [{', '.join(lo)}] ending at joint {it.k_lower}"
            )
        return "; ".join(out)

    def to_json(self) -> dict:
        return {
            "describe": self.describe(),
            "items": [item_to_json(it) for it in self.items],
            "inputs": list(self.inputs),
            "all_disjointed": self.all_disjointed,
            "placements": [[pl.to_json() for pl in pls] for pls in self.placements],
        }


class DecompositionList(list):
    """The list decompose() returns; ``truncated`` is True when ``limit`` stopped the search."""

    truncated: bool = False


@dataclass(frozen=True)
class Unassigned:
    """What could not be built from catalogue units (see :func:`undecomposable_links`)."""

    links: tuple[int, ...]
    gear_pairs: tuple[tuple[int, int], ...]  # as written in the GRM
    inputs: tuple[int, ...]  # inputs from which no MTL of catalogue units starts
    reason: str

    def message(self) -> str:
        parts = []
        if self.links:
            parts.append("links " + ", ".join(map(str, self.links)))
        if self.gear_pairs:
            parts.append("gear pairs " + ", ".join(f"[{a}, {b}]" for a, b in self.gear_pairs))
        what = " and ".join(parts) if parts else "the whole graph"
        msg = f"no decomposition into catalogue units: {what} {self.reason}"
        if self.inputs:
            msg += "; no MTL of catalogue units starts at input " + ", ".join(map(str, self.inputs))
        return msg

    def to_json(self) -> dict:
        return {
            "links": list(self.links),
            "gear_pairs": [list(p) for p in self.gear_pairs],
            "inputs": list(self.inputs),
            "message": self.message(),
        }


def _onlink(names, first, P):
    return [nm if nm.startswith("IU") else f"{nm} on link {P[first + i]}" for i, nm in enumerate(names)]


# --------------------------------------------------------------------------- unit templates


class _Tpl:
    """A catalogue unit prepared for matching."""

    def __init__(self, u: Unit):
        self.name = u.name
        self.kind = u.kind
        parent, plabel, _, groups, _ = u.structure
        self.parent = dict(parent)
        self.plabel = dict(plabel)
        self.groups = {lab: (root, tuple(mem)) for lab, (root, mem) in groups.items()}
        self.links = tuple(v for v in u.local_links if v != "p")
        self.gears = tuple(u.gears)
        self.gear_nbrs = {v: [] for v in u.local_links}
        for j, k in self.gears:
            self.gear_nbrs[j].append(k)
            self.gear_nbrs[k].append(j)
        self.children = {v: [] for v in u.local_links}
        for v, par in self.parent.items():
            self.children[par].append(v)
        self.privates = frozenset(u.private_links)
        self.port = u.port
        self.in_ports = tuple(u.port(q) for q in u.input_ports)
        self.out_ports = tuple(u.port(q) for q in u.output_ports)
        self.labels = tuple(sorted(groups))
        self._orders = {}

    def order(self, fixed: Iterable[str]) -> tuple[str, ...]:
        key = frozenset(fixed)
        if key in self._orders:
            return self._orders[key]
        done, out = set(key), []
        rest = [v for v in self.links if v not in done]

        def rank(w):
            if any(o in done for o in self.gear_nbrs[w]):
                return 0
            lab = self.plabel[w]
            if lab in ("A", "B") or self.groups[lab][0] in done:
                return 1
            if any(c in done for c in self.children[w]):
                return 2
            return 3

        while rest:
            w = min(rest, key=lambda v: (rank(v), v))
            out.append(w)
            done.add(w)
            rest.remove(w)
        self._orders[key] = tuple(out)
        return self._orders[key]


_TPL_CACHE: dict[str, _Tpl] = {}


def _templates(extended: bool) -> dict[str, list[_Tpl]]:
    out = {"IU": [], "TU": [], "JU": []}
    for u in units(extended=extended):
        if u.name not in _TPL_CACHE:
            _TPL_CACHE[u.name] = _Tpl(u)
        out[u.kind].append(_TPL_CACHE[u.name])
    return out


# --------------------------------------------------------------------------- the search


@dataclass(frozen=True)
class _Match:
    tpl: str
    q: int
    m: tuple  # sorted (local, global)
    lam: tuple  # sorted (local free label, global label)
    links: frozenset  # secondary links the unit claims (privates, fresh outputs, its inputs if on the base)
    gears: frozenset  # gear ids


@dataclass(frozen=True)
class _Chain:
    names: tuple
    matches: tuple
    last: int
    end: int | None
    links: frozenset
    gears: frozenset


@dataclass(frozen=True)
class _Alt:
    item: Item
    inputs: tuple
    matches: tuple
    links: frozenset
    gears: frozenset


class _Search:
    def __init__(self, grm: GRM, extended: bool, budget: int):
        st = analyse(grm)
        self.grm, self.st = grm, st
        self.budget, self.nodes = budget, 0
        self.P = tuple(grm.primary)
        self.n = grm.dof
        self.pidx = {v: i for i, v in enumerate(self.P)}
        self.parent = st.parent
        self.plabel = st.plabel
        self.groups = {lab: (root, frozenset(mem)) for lab, (root, mem) in st.groups.items()}
        self.alpha = (None,) + st.primary_axes()
        self.inputs = tuple(grm.inputs)
        self.input_set = frozenset(grm.inputs)
        self.children = {v: [] for v in st.links}
        for v, par in sorted(st.parent.items()):
            self.children[par].append(v)
        self.gear_pairs = tuple(grm.gear_pairs)
        self.gear_id = {frozenset(p): i for i, p in enumerate(self.gear_pairs)}
        self.gnbrs = {v: [] for v in st.links}
        for a, b in self.gear_pairs:
            self.gnbrs[a].append(b)
            self.gnbrs[b].append(a)
        for v in self.gnbrs:
            self.gnbrs[v].sort()
        self.secondary = frozenset(v for v in st.links if v not in self.pidx)
        self.tpls = _templates(extended)
        self._runs_memo: dict = {}
        self._match_memo: dict = {}
        self._ju_memo: dict = {}
        self._alt_memo: dict = {}
        self.touched_links: set = set()
        self.touched_gears: set = set()
        self.best = (-1, frozenset(), frozenset())
        self.found: dict = {}

    # ---------------------------------------------------------------- bookkeeping
    def tick(self, k: int = 1):
        self.nodes += k
        if self.nodes > self.budget:
            raise DecompositionBudgetError(
                f"decomposition search stopped after {self.budget} steps ({counted(len(self.found), 'decomposition')} found so far); "
                "the graph is too large or too ambiguous for an exhaustive search",
                found=self.found.values(),
            )

    # ---------------------------------------------------------------- one unit
    def _expect(self, tpl: _Tpl, lab: str, q: int, m: dict):
        """(parent link or None if not yet known, axis label or None, free?) for local axis lab."""
        if lab == "B":
            return self.P[q], self.alpha[q + 1], False
        if lab == "A":
            if q >= 1:
                return self.P[q - 1], self.alpha[q], False
            return self.P[0], None, True
        return m.get(tpl.groups[lab][0]), None, True

    def match(self, tpl: _Tpl, q: int, fixed: dict, rules: dict) -> list[_Match]:
        """Every placement of tpl on P_q with the given local links fixed, whose outputs obey
        rules (END: the next primary link, RUN: a fresh secondary link, EITHER). State-free and
        memoised (the search itself runs with EITHER; the rules filter its results)."""
        if q + 1 > self.n:
            return []
        key = (tpl.name, q, tuple(sorted(fixed.items())))
        if key not in self._match_memo:
            self._match_memo[key] = self._match(tpl, q, fixed, {w: EITHER for w in tpl.out_ports})
        nxt = self.P[q + 1]
        out = []
        for mt in self._match_memo[key]:
            mm = dict(mt.m)
            good = True
            for w, rule in rules.items():
                y = mm[w]
                if (rule == RUN and y == nxt) or (rule == END and y != nxt):
                    good = False
            if good:
                out.append(mt)
        return out

    def _match(self, tpl: _Tpl, q: int, fixed: dict, rules: dict) -> list[_Match]:
        m = dict(fixed)
        used = {}
        for loc, g in m.items():
            if used.setdefault(g, loc) != loc:
                return []
        lam: dict = {}
        order = tpl.order(fixed)
        out: list[_Match] = []
        nxt = self.P[q + 1]

        def ok(w, g):
            if g in used:
                return False
            if w in tpl.privates:
                if g not in self.secondary or g in self.input_set:
                    return False
                if len(self.gnbrs[g]) != len(tpl.gear_nbrs[w]) or len(self.children[g]) != len(tpl.children[w]):
                    return False
            elif w in rules:
                rule = rules[w]
                if g == nxt:
                    if rule == RUN:
                        return False
                elif rule == END or g not in self.secondary or g in self.input_set:
                    return False
            else:  # pragma: no cover - every non-fixed local link is a private link or an output
                return False
            lab = tpl.plabel[w]
            R, lab_g, free = self._expect(tpl, lab, q, m)
            if R is not None and self.parent.get(g) != R:
                return False
            gl = self.plabel.get(g)
            if not free:
                if gl != lab_g:
                    return False
            elif lab in lam and lam[lab] != gl:
                return False
            for o in tpl.gear_nbrs[w]:
                if o in m and frozenset((g, m[o])) not in self.gear_id:
                    return False
            for c in tpl.children[w]:
                if c in m and self.parent.get(m[c]) != g:
                    return False
            return True

        def candidates(w):
            for o in tpl.gear_nbrs[w]:
                if o in m:
                    return self.gnbrs[m[o]]
            lab = tpl.plabel[w]
            R, lab_g, free = self._expect(tpl, lab, q, m)
            if R is not None:
                want = lab_g if not free else lam.get(lab)
                return [c for c in self.children[R] if want is None or self.plabel[c] == want]
            for c in tpl.children[w]:
                if c in m and c in self.parent:
                    return [self.parent[m[c]]]
            return sorted(self.secondary)

        def final():
            lam_f = {}
            for w in tpl.links:
                g = m[w]
                lab = tpl.plabel[w]
                R, lab_g, free = self._expect(tpl, lab, q, m)
                if self.parent.get(g) != R:
                    return None
                gl = self.plabel[g]
                if not free:
                    if gl != lab_g:
                        return None
                elif lam_f.setdefault(lab, gl) != gl:
                    return None
            for lab, gl in lam_f.items():
                root, mem = tpl.groups[lab]
                R = self._expect(tpl, lab, q, m)[0]
                if self.groups.get(gl) != (R, frozenset(m[v] for v in mem)):
                    return None
            gids = []
            for j, k in tpl.gears:
                gi = self.gear_id.get(frozenset((m[j], m[k])))
                if gi is None:
                    return None
                gids.append(gi)
            for w in tpl.out_ports:  # outputs fixed beforehand (IU-1: y is x)
                if w in fixed:
                    g = m[w]
                    rule = rules.get(w, EITHER)
                    if g == nxt:
                        if rule == RUN:
                            return None
                    elif rule == END or g not in self.secondary:
                        return None
            claims = {m[v] for v in tpl.privates}
            claims.update(m[v] for v in tpl.out_ports)
            if q == 0:
                claims.update(m[v] for v in tpl.in_ports)
            claims &= self.secondary
            return _Match(tpl.name, q, tuple(sorted(m.items())), tuple(sorted(lam_f.items())), frozenset(claims), frozenset(gids))

        def rec(i):
            if i == len(order):
                r = final()
                if r is not None:
                    out.append(r)
                    self.touched_links.update(r.links)
                    self.touched_gears.update(r.gears)
                return
            w = order[i]
            lab = tpl.plabel[w]
            for g in candidates(w):
                self.tick()
                if not ok(w, g):
                    continue
                m[w] = g
                used[g] = w
                set_lab = False
                if lab not in ("A", "B") or (lab == "A" and q == 0):
                    if lab not in lam:
                        lam[lab] = self.plabel.get(g)
                        set_lab = True
                rec(i + 1)
                if set_lab:
                    del lam[lab]
                del used[g]
                del m[w]

        rec(0)
        return out

    # ---------------------------------------------------------------- chains
    def runs(self, q: int, x: int, stop: int | None) -> list[_Chain]:
        """Chains of units on P_q, P_{q+1}, ... whose first local input is x.

        stop None: until an output is a primary link (the MTL ends there); stop = m: exactly the
        units on q..m-1, every output a fresh secondary link (a pre-chain of a JU on m)."""
        key = (q, x, stop)
        if key in self._runs_memo:
            return self._runs_memo[key]
        self._runs_memo[key] = []  # guards against re-entry (cannot happen: q grows)
        out = []
        kind = "IU" if q == 0 else "TU"
        for tpl in self.tpls[kind]:
            xl, yl = tpl.port("x"), tpl.port("y")
            if q == 0 and x in self.pidx and xl != yl:
                continue  # compose() makes a primary input only by direct drive (IU-1)
            if stop is not None:
                rule = RUN
            else:
                rule = END if q + 1 == self.n else EITHER
            for mt in self.match(tpl, q, {"p": self.P[q], xl: x}, {yl: rule}):
                y = dict(mt.m)[yl]
                if stop is not None and q + 1 == stop:
                    out.append(_Chain((tpl.name,), (mt,), y, None, mt.links, mt.gears))
                elif y == self.P[q + 1]:
                    if stop is None:
                        out.append(_Chain((tpl.name,), (mt,), y, q + 1, mt.links, mt.gears))
                else:
                    for t in self.runs(q + 1, y, stop):
                        self.tick()
                        if t.links.isdisjoint(mt.links) and t.gears.isdisjoint(mt.gears):
                            out.append(
                                _Chain((tpl.name,) + t.names, (mt,) + t.matches, t.last, t.end, mt.links | t.links, mt.gears | t.gears)
                            )
        self._runs_memo[key] = out
        return out

    def jus(self, m: int, xu: int, xl: int) -> list[_Match]:
        key = (m, xu, xl)
        if key not in self._ju_memo:
            out = []
            for tpl in self.tpls["JU"]:
                fixed = {"p": self.P[m], tpl.port("xU"): xu, tpl.port("xL"): xl}
                rules = {tpl.port("yU"): EITHER, tpl.port("yL"): EITHER}
                out += self.match(tpl, m, fixed, rules)
            self._ju_memo[key] = out
        return self._ju_memo[key]

    def disjointed(self, i: int) -> list[_Alt]:
        key = ("d", i)
        if key not in self._alt_memo:
            self._alt_memo[key] = [
                _Alt(Disjointed(c.names), (i,), c.matches, c.links, c.gears) for c in self.runs(0, i, None)
            ]
        return self._alt_memo[key]

    def jointed(self, iu: int, il: int) -> list[_Alt]:
        key = ("j", iu, il)
        if key in self._alt_memo:
            return self._alt_memo[key]
        out = []
        n = self.n
        a1 = self.alpha[1]
        lu, ll = self.plabel[iu], self.plabel[il]
        if lu != ll:
            ms = []  # the two inputs of a jointed pair are coaxial: alpha_1 (m >= 1) or a new base axis (m = 0)
        elif lu == a1:
            ms = range(1, n - 1)
        else:
            ms = [0] if n >= 2 else []
        for m in ms:
            if m == 0:
                pres = [(None, None)]
            else:
                pres = []
                for cu in self.runs(0, iu, m):
                    for cl in self.runs(0, il, m):
                        self.tick()
                        if cu.links.isdisjoint(cl.links) and cu.gears.isdisjoint(cl.gears):
                            pres.append((cu, cl))
            for cu, cl in pres:
                xu = cu.last if cu else iu
                xl = cl.last if cl else il
                pre_links = (cu.links | cl.links) if cu else frozenset()
                pre_gears = (cu.gears | cl.gears) if cu else frozenset()
                for jm in self.jus(m, xu, xl):
                    self.tick()
                    if not (jm.links.isdisjoint(pre_links) and jm.gears.isdisjoint(pre_gears)):
                        continue
                    tpl = _TPL_CACHE[jm.tpl]
                    jmap = dict(jm.m)
                    yu, yl = jmap[tpl.port("yU")], jmap[tpl.port("yL")]
                    acc_links, acc_gears = pre_links | jm.links, pre_gears | jm.gears
                    nxt = self.P[m + 1]
                    posts_u = [None] if yu == nxt else self.runs(m + 1, yu, None)
                    posts_l = [None] if yl == nxt else self.runs(m + 1, yl, None)
                    for pu in posts_u:
                        if pu is not None and not (pu.links.isdisjoint(acc_links) and pu.gears.isdisjoint(acc_gears)):
                            continue
                        l2 = acc_links | (pu.links if pu else frozenset())
                        g2 = acc_gears | (pu.gears if pu else frozenset())
                        for pl in posts_l:
                            self.tick()
                            if pl is not None and not (pl.links.isdisjoint(l2) and pl.gears.isdisjoint(g2)):
                                continue
                            item = Jointed(
                                m,
                                jm.tpl,
                                cu.names if cu else (),
                                cl.names if cl else (),
                                pu.names if pu else (),
                                pl.names if pl else (),
                            )
                            matches = (
                                (cu.matches if cu else ())
                                + (cl.matches if cl else ())
                                + (jm,)
                                + (pu.matches if pu else ())
                                + (pl.matches if pl else ())
                            )
                            out.append(
                                _Alt(
                                    item,
                                    (iu, il),
                                    matches,
                                    l2 | (pl.links if pl else frozenset()),
                                    g2 | (pl.gears if pl else frozenset()),
                                )
                            )
        self._alt_memo[key] = out
        return out

    # ---------------------------------------------------------------- exact cover
    def cover(self, limit: int) -> bool:
        """Fill self.found (key -> Decomposition); True when stopped by limit."""
        all_links = self.secondary
        n_gears = len(self.gear_pairs)
        order = self.inputs

        class _Stop(Exception):
            pass

        def rec(remaining, links, gears, acc):
            self.tick()
            score = len(links) + len(gears)
            if score > self.best[0]:
                self.best = (score, links, gears)
            if not remaining:
                if links == all_links and len(gears) == n_gears:
                    dec = self.build(acc)
                    self.tick(5 * len(self.st.links))  # a verification costs about that much
                    if dec is not None and dec.key() not in self.found:
                        self.found[dec.key()] = dec
                        if len(self.found) >= limit:
                            raise _Stop
                return
            i, rest = remaining[0], remaining[1:]
            options = list(self.disjointed(i))
            for j in rest:
                options += self.jointed(i, j)
                options += self.jointed(j, i)
            for alt in options:
                if alt.links.isdisjoint(links) and alt.gears.isdisjoint(gears):
                    left = tuple(v for v in rest if v not in alt.inputs)
                    rec(left, links | alt.links, gears | alt.gears, acc + (alt,))

        try:
            rec(order, frozenset(), frozenset(), ())
        except _Stop:
            return True
        return False

    # ---------------------------------------------------------------- records and verification
    def placement(self, mt: _Match) -> UnitPlacement:
        tpl = _TPL_CACHE[mt.tpl]
        m = dict(mt.m)
        q = mt.q
        axes = dict(mt.lam)
        for lab in tpl.labels:
            if lab == "B":
                axes[lab] = self.alpha[q + 1]
            elif lab == "A" and q >= 1:
                axes[lab] = self.alpha[q]
        gears = []
        for j, k in tpl.gears:
            gi = self.gear_id[frozenset((m[j], m[k]))]
            gears.append(((j, k), self.gear_pairs[gi]))
        return UnitPlacement(mt.tpl, q, self.P[q], mt.m, tuple(sorted(axes.items())), tuple(gears))

    def build(self, alts) -> Decomposition | None:
        items = tuple(a.item for a in alts)
        inputs = tuple(v for a in alts for v in a.inputs)
        pos = {v: i for i, v in enumerate(self.inputs)}
        dec = Decomposition(
            items,
            inputs,
            tuple(pos[v] for v in inputs),
            tuple(tuple(self.placement(mt) for mt in a.matches) for a in alts),
            self.P,
        )
        return dec if verify(self.grm, dec, self.st) else None


# --------------------------------------------------------------------------- verification


def _link_map(dec: Decomposition, comp) -> dict | None:
    """Composed link -> GRM link, from the placements; None if inconsistent."""
    lm = {i: v for i, v in enumerate(dec.primary)}
    if len(comp.placements) != len(dec.placements):
        return None
    for cpls, fpls in zip(comp.placements, dec.placements):
        if len(cpls) != len(fpls):
            return None
        for cp, fp in zip(cpls, fpls):
            if cp.unit != fp.unit:
                return None
            fm = fp.mapping()
            for loc, c in cp.links:
                if loc not in fm or lm.setdefault(c, fm[loc]) != fm[loc]:
                    return None
    if len(set(lm.values())) != len(lm):
        return None
    return lm


def verify(grm: GRM, dec: Decomposition, st: Structure | None = None) -> bool:
    """Compose dec.items again and check the result is the GRM under dec's link mapping."""
    st = st or analyse(grm)
    try:
        comp = compose(grm.dof, dec.items)
    except GRMError:
        return False
    lm = _link_map(dec, comp)
    if lm is None:
        return False
    cg = comp.grm
    if set(lm) != set(cg.links) or set(lm.values()) != set(st.links):
        return False
    try:
        st2 = analyse(cg.relabel(links=lm))
    except GRMError:
        return False
    if st2.parent != st.parent:
        return False
    fwd, back = {}, {}
    for v, lab in st2.plabel.items():
        if fwd.setdefault(lab, st.plabel[v]) != st.plabel[v] or back.setdefault(st.plabel[v], lab) != lab:
            return False
    if {frozenset(p) for p in st2.grm.gear_pairs} != {frozenset(p) for p in grm.gear_pairs}:
        return False
    return tuple(st2.grm.inputs) == dec.inputs and sorted(dec.inputs) == sorted(grm.inputs)


# --------------------------------------------------------------------------- API


def _sort_key(dec: Decomposition):
    return (
        sum(isinstance(it, Jointed) for it in dec.items),
        dec.columns,
        json.dumps([item_to_json(it) for it in dec.items]),
    )


def decompose(grm: GRM, extended: bool = False, limit: int = 1000, budget: int = DEFAULT_BUDGET) -> list[Decomposition]:
    """Every decomposition of the GRM into MTLs of catalogue units (verified by recomposition).

    Raises GRMError for an invalid graph and DecompositionBudgetError when the search budget runs
    out. The result (a list) has ``.truncated = True`` when ``limit`` decompositions were found
    before the search was complete. Order: all-disjointed first, then by columns and items."""
    s = _Search(grm, extended, budget)
    truncated = s.cover(max(1, limit))
    out = DecompositionList(sorted(s.found.values(), key=_sort_key))
    out.truncated = truncated
    return out


def undecomposable_links(grm: GRM, extended: bool = False, budget: int = DEFAULT_BUDGET) -> Unassigned | None:
    """None if the GRM decomposes; else what could not be assigned to units (best effort).

    Links and gear pairs that no catalogue unit placement ever covers are named first; if every
    one of them fits some unit but the MTLs do not fit together, the closest partial cover found
    by the search names what it leaves over."""
    s = _Search(grm, extended, budget)
    s.cover(1)
    if s.found:
        return None
    no_alt = tuple(
        i
        for i in grm.inputs
        if not s.disjointed(i) and not any(s.jointed(i, j) or s.jointed(j, i) for j in grm.inputs if j != i)
    )
    links = sorted(s.secondary - s.touched_links - set(grm.inputs))
    gears = sorted(set(range(len(s.gear_pairs))) - s.touched_gears)
    reason = "fit no unit of the catalogue"
    if not links and not gears:
        _, bl, bg = s.best
        links = sorted(s.secondary - bl)
        gears = sorted(set(range(len(s.gear_pairs))) - bg)
        reason = "are left over by the closest combination of MTLs"
    if not extended:
        try:
            if decompose(grm, extended=True, limit=1, budget=budget):
                reason += " (it does decompose with the extended units: extended=True)"
        except DecompositionBudgetError:
            pass
    return Unassigned(tuple(links), tuple(s.gear_pairs[i] for i in gears), no_alt, reason)


def unitwise_in_file_numbering(grm: GRM, decomposition: Decomposition) -> sympy.Matrix:
    """The structure matrix by unit-by-unit evaluation, in the GRM file's links, ratio symbols
    (e_k_j for the pair written [j, k]) and column order."""
    comp = compose(grm.dof, decomposition.items)
    lm = _link_map(decomposition, comp)
    if lm is None or set(lm) != set(comp.grm.links):
        raise GRMError("the decomposition does not match its own composition")
    written = {frozenset(p): tuple(p) for p in grm.gear_pairs}
    extra = {}
    for j, k in comp.grm.gear_pairs:
        a, b = lm[j], lm[k]
        w = written.get(frozenset((a, b)))
        if w is None:
            raise GRMError(f"the decomposition's gear pair [{a}, {b}] is not a gear pair of the GRM")
        extra[ratio(j, k)] = ratio(a, b) if w == (a, b) else 1 / ratio(b, a)
    A = unitwise_matrix(comp, extra)
    n = grm.dof
    out = sympy.zeros(n, n)
    pos = {v: i for i, v in enumerate(grm.inputs)}
    for c, inp in enumerate(comp.grm.inputs):
        fc = pos[lm[inp]]
        for r in range(n):
            out[r, fc] = A[r, c]
    return out
