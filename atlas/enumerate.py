"""Enumeration of GRMs from units (docs/THEORY.md sections 4 and 6), as small stages:

``mtl_items`` (every admissible MTL or jointed pair within the link budget)
-> ``candidates`` (multisets of items of total width n, pruned by the budget while generated)
-> ``evaluate_candidate`` (compose, validate, check unit-by-unit against Tsai at an exact random
point, canonical key)
-> ``merge`` (one record per key, every composition kept as a decomposition).

``enumerate_grms(dof, max_links, ...)`` runs the pipeline and yields :class:`GRMRecord` objects in a
deterministic order; no database is involved.
"""
from __future__ import annotations

import heapq
import json
import marshal
import multiprocessing as mp
import operator
import os
import time
from collections import Counter
from dataclasses import dataclass, field, fields
from functools import lru_cache
from math import comb
from typing import Callable, Iterable, Iterator, Sequence

import orjson

from . import units as catalogue
from .canonical import Canonical, analyse_composed, canonicalize
from .compose import Composed, Disjointed, Item, Jointed, compose, describe, item_to_json
from .exprs import ratio_name, sample_value
from .jsontext import record_dumps
from .kinematics import det_mod, sample_mod, tsai_mod_rows, tsai_numeric
from .model import GRMError
from .runtime import fewer_collections
from .unitwise import unitwise_cells_cached, unitwise_mod_rows, unitwise_numeric

UNIT_SETS = ("published", "extended")
_clock = time.process_time
JOINTED_CHOICES = ("any", "none", "only")


class MismatchError(AssertionError):
    """Unit-by-unit and Tsai disagree: a bug, never data."""


@dataclass(frozen=True)
class Params:
    dofs: tuple[int, ...]
    max_links: int
    units: str = "published"
    jointed: str = "any"

    def __post_init__(self):
        if not self.dofs or min(self.dofs) < 1:
            raise GRMError("--dof must be 1 or more")
        if self.max_links < 2:
            raise GRMError("--max-links must be at least 2")
        if self.units not in UNIT_SETS and not self.units.startswith("derived"):
            raise GRMError(f"--units must be one of {', '.join(UNIT_SETS)}, got {self.units!r}")
        if self.jointed not in JOINTED_CHOICES:
            raise GRMError(f"--jointed must be one of {', '.join(JOINTED_CHOICES)}, got {self.jointed!r}")

    def to_json(self) -> dict:
        return {"dofs": list(self.dofs), "max_links": self.max_links, "units": self.units, "jointed": self.jointed}


MAX_DOF = 12


def parse_dof(text: str) -> tuple[int, ...]:
    """'3' or '1-3'."""
    if len(text) > 12:  # int() of a 5000-digit text fails with a traceback, and echoing it is no help
        raise GRMError(f"--dof must be N or N-M (at most {MAX_DOF}), got {len(text)} characters")
    try:
        if "-" in text:
            a, b = text.split("-", 1)
            lo, hi = int(a), int(b)
        else:
            lo = hi = int(text)
    except ValueError:
        raise GRMError(f"--dof must be N or N-M, got {text!r}") from None
    if lo < 1 or hi < lo:
        raise GRMError(f"--dof range {text!r} is empty or starts below 1")
    if hi > MAX_DOF:
        raise GRMError(f"--dof {hi} is beyond what this tool enumerates ({MAX_DOF})")
    return tuple(range(lo, hi + 1))


def unit_names(unit_set: str, kind: str) -> list[str]:
    if unit_set.startswith("derived"):
        from .derive import derived_catalogue  # only for --units derived*: derive imports sympy

        us = [u for u in derived_catalogue(extended=unit_set.endswith("extended")) if u.kind == kind]
        catalogue.register(us)
        return [u.name for u in us]
    return [u.name for u in catalogue.units(extended=unit_set == "extended", kind=kind)]


# ------------------------------------------------------------------ stage 1: items


def _chains(first_kind: list[str], tus: list[str], length: int, budget: int, cost) -> Iterator[tuple[tuple[str, ...], int]]:
    """Unit chains of a given length (first unit from first_kind, the rest TUs) within budget."""
    if length == 0:
        yield (), 0
        return

    def rec(prefix, c):
        if len(prefix) == length:
            yield tuple(prefix), c
            return
        pool = first_kind if not prefix else tus
        for nm in pool:
            cc = c + cost[nm]
            if cc <= budget:
                prefix.append(nm)
                yield from rec(prefix, cc)
                prefix.pop()

    yield from rec([], 0)


@dataclass(frozen=True)
class ItemInfo:
    item: Item
    cost: int
    # per column: the last joint it reaches, modulo the item's other columns. Beyond joint kU the
    # upper column of a jointed pair is (PU*G12)/(PL*G22) times the lower one, so after a column
    # operation (which keeps det A up to a non-zero factor) it reaches joint kU only.
    supports: tuple[int, ...]


def mtl_items(n: int, budget: int, unit_set: str = "published", jointed: str = "any", prune: bool = False) -> list[ItemInfo]:
    """Every admissible MTL (one column) and jointed pair (two columns) costing at most ``budget``
    links, sorted by (cost, item). With ``prune``, only the items that some Hall-admissible
    multiset within the budget can contain (:func:`completion_costs`): the others are in no
    candidate, so the candidate stream is the same (as multisets of items); they are never built."""
    ius, tus, jus = (unit_names(unit_set, k) for k in ("IU", "TU", "JU"))
    cost = {nm: catalogue.get(nm).cost for nm in ius + tus + jus}
    if prune:
        rest = completion_costs(n, unit_set, jointed)

        def cap(sups):  # the most this item may cost
            return budget - rest[sups]
    else:

        def cap(sups):
            return budget

    out: list[ItemInfo] = []
    if jointed != "only" or n >= 2:
        for k in range(1, n + 1):
            for ch, c in _chains(ius, tus, k, cap((k,)), cost):
                out.append(ItemInfo(Disjointed(ch), c, (k,)))
    if jointed != "none" and n >= 2:
        for m in range(0, n):
            for ju in jus:
                cj = cost[ju]
                if cj > budget:
                    continue
                pres = sorted(_chains(ius, tus, m, budget - cj, cost), key=lambda p: p[1])
                for ku in range(m + 1, n + 1):
                    for kl in range(m + 1, n + 1):
                        if ku == m + 1 and kl == m + 1:
                            continue  # yU and yL would both be primary link m+1
                        top = cap((ku, kl)) - cj
                        for up, cu in pres:
                            if cu > top:
                                break
                            for lp, cl in pres:
                                rem = top - cu - cl
                                if rem < 0:
                                    break
                                for upost, cpu in _chains(tus, tus, ku - m - 1, rem, cost):
                                    for lpost, cpl in _chains(tus, tus, kl - m - 1, rem - cpu, cost):
                                        it = Jointed(m, ju, up, lp, upost, lpost)
                                        out.append(ItemInfo(it, cj + cu + cl + cpu + cpl, (ku, kl)))
    out.sort(key=lambda i: (i.cost, _item_sort(i.item)))
    return out


_INF = float("inf")


def _cheapest_per_reach(n: int, unit_set: str, jointed: str) -> tuple[dict, dict]:
    """The cheapest item of each reach, from the cheapest units (no item built): {k: cost} for
    one column reaching joint k, {(kU, kL): cost} for a jointed pair."""
    ius, tus, jus = (unit_names(unit_set, k) for k in ("IU", "TU", "JU"))
    cheapest = {kind: min((catalogue.get(nm).cost for nm in names), default=_INF) for kind, names in (("IU", ius), ("TU", tus), ("JU", jus))}
    mi, mt, mj = cheapest["IU"], cheapest["TU"], cheapest["JU"]

    def tu(k):  # k TUs
        return k * mt if k else 0

    def chain(length):  # an IU then TUs
        return mi + tu(length - 1) if length else 0

    one, two = {}, {}
    if jointed != "only" or n >= 2:
        one = {k: chain(k) for k in range(1, n + 1)}
    if jointed != "none" and n >= 2:
        for m in range(n):
            for ku in range(m + 1, n + 1):
                for kl in range(m + 1, n + 1):
                    if ku == m + 1 and kl == m + 1:
                        continue
                    c = mj + 2 * chain(m) + tu(ku - m - 1) + tu(kl - m - 1)
                    two[(ku, kl)] = min(two.get((ku, kl), _INF), c)
    return one, two


@lru_cache(maxsize=32)
def completion_table(n: int, unit_set: str = "published", jointed: str = "any") -> tuple:
    """g[T]: the fewest links of items whose columns can be matched to exactly the joints in T
    (bit j - 1 for joint j), each column to a joint it reaches (Hall's condition on the reaches
    is a perfect matching of the n columns to joints 1..n). The lowest joint of T is taken by one
    column of some item, a pair's other column by a higher joint of T (every matching can be
    built in this order), so the table has 2^n entries and at most n steps each."""
    one, two = _cheapest_per_reach(n, unit_set, jointed)
    rows = range(1, n + 1)
    single = {r: min((c for k, c in one.items() if k >= r), default=_INF) for r in rows}
    pair = {
        (r, r2): min((c for (ku, kl), c in two.items() if (ku >= r and kl >= r2) or (ku >= r2 and kl >= r)), default=_INF)
        for r in rows for r2 in rows if r2 > r
    }
    full = (1 << n) - 1
    g = [_INF] * (full + 1)
    g[0] = 0
    for T in range(1, full + 1):
        low = T & -T
        r = low.bit_length()
        rest = T ^ low
        best = single[r] + g[rest]
        b = rest
        while b:
            bit = b & -b
            best = min(best, pair[(r, bit.bit_length())] + g[rest ^ bit])
            b ^= bit
        g[T] = best
    return tuple(g)


@lru_cache(maxsize=32)
def completion_costs(n: int, unit_set: str = "published", jointed: str = "any") -> dict:
    """reach(es) of an item -> the fewest links the other n - width columns can cost so that the
    whole multiset satisfies Hall's condition on the reaches: an item costing more than the
    budget minus this is in no candidate."""
    g = completion_table(n, unit_set, jointed)
    one, two = _cheapest_per_reach(n, unit_set, jointed)
    full = (1 << n) - 1
    out = {}
    for k in one:
        out[(k,)] = min(g[full ^ (1 << (r - 1))] for r in range(1, k + 1))
    for ku, kl in two:
        out[(ku, kl)] = min(
            (g[full ^ (1 << (r - 1)) ^ (1 << (r2 - 1))] for r in range(1, ku + 1) for r2 in range(1, kl + 1) if r != r2),
            default=_INF,
        )
    return out


def free_joints(reach: Sequence[int], n: int) -> int:
    """The joints (bitmask) left to the other columns when the columns counted by ``reach``
    (reach[t]: columns reaching no joint beyond t) take the highest joints they can: of all
    matchings theirs leaves the lowest joints free (greedy on a matroid), and a set of columns
    that covers some joints covers any set as many lower ones, so ``completion_table`` of it
    is the cheapest completion."""
    free, avail = 0, 0
    for t in range(n, 0, -1):
        avail += reach[t] - reach[t - 1]
        if avail:
            avail -= 1
        else:
            free |= 1 << (t - 1)
    return free


def _poly_mul(a: list[int], b: list[int], B: int) -> list[int]:
    out = [0] * (B + 1)
    for i, x in enumerate(a):
        if x:
            for j in range(B + 1 - i):
                if b[j]:
                    out[i + j] += x * b[j]
    return out


def item_levels(n: int, budget: int, unit_set: str = "published", jointed: str = "any") -> dict[int, list[int]]:
    """cost -> [items of width 1, items of width 2] of the unpruned ``mtl_items``, counted from
    the units' costs by convolution (no item built)."""
    ius, tus, jus = (unit_names(unit_set, k) for k in ("IU", "TU", "JU"))
    B = budget

    def hist(names):
        h = [0] * (B + 1)
        for nm in names:
            c = catalogue.get(nm).cost
            if c <= B:
                h[c] += 1
        return h

    one_cost = [1] + [0] * B
    hi, ht = hist(ius), hist(tus)

    def chains(first, length):
        if length == 0:
            return one_cost
        h = first
        for _ in range(length - 1):
            h = _poly_mul(h, ht, B)
        return h

    levels: dict[int, list[int]] = {}

    def add(h, w):
        for c, x in enumerate(h):
            if x:
                levels.setdefault(c, [0, 0])[w - 1] += x

    if jointed != "only" or n >= 2:
        for k in range(1, n + 1):
            add(chains(hi, k), 1)
    if jointed != "none" and n >= 2:
        hj = hist(jus)
        for m in range(n):
            pre = _poly_mul(chains(hi, m), chains(hi, m), B)
            base = _poly_mul(hj, pre, B)
            for ku in range(m + 1, n + 1):
                for kl in range(m + 1, n + 1):
                    if ku == m + 1 and kl == m + 1:
                        continue
                    add(_poly_mul(_poly_mul(base, chains(ht, ku - m - 1), B), chains(ht, kl - m - 1), B), 2)
    return levels


def _item_sort(it: Item):
    return json.dumps(item_to_json(it), sort_keys=True)


# ------------------------------------------------------------------ stage 2: candidates


class Completions:
    """How many multisets of ``items[i:]`` have total width exactly ``w`` and cost at most ``b``:
    the size of a subtree of the candidate stream, without walking it (for the counts of what is
    cut, and to balance the shards).

    Items are sorted by cost, so ``items[i:]`` is the rest of the run of items of cost c_i (of
    widths 1 and 2) plus every item of higher cost; the latter's generating function
    prod 1 / (1 - x^width y^cost) is tabulated once per cost level."""

    def __init__(self, items: Sequence[ItemInfo], n: int, budget: int):
        self.n, self.budget = n, budget
        self.costs = [it.cost for it in items]
        widths = [it.item.width for it in items]
        N = len(items)
        # per index: items of width 1 and 2 from i to the end of its cost run
        self.run1, self.run2 = [0] * (N + 1), [0] * (N + 1)
        for i in range(N - 1, -1, -1):
            same = i + 1 < N and self.costs[i + 1] == self.costs[i]
            self.run1[i] = (self.run1[i + 1] if same else 0) + (widths[i] == 1)
            self.run2[i] = (self.run2[i + 1] if same else 0) + (widths[i] == 2)
        levels: dict[int, list[int]] = {}
        for c, w in zip(self.costs, widths):
            levels.setdefault(c, [0, 0])[w - 1] += 1
        table = [[0] * (budget + 1) for _ in range(n + 1)]  # exact width, exact cost
        table[0][0] = 1
        self.above: dict[int, list[list[int]]] = {}  # cost level -> cumulative table of higher costs
        for c in sorted(levels, reverse=True):
            self.above[c] = [self._cumulative(row) for row in table]
            m1, m2 = levels[c]
            table = self._times_run(table, c, m1, m2, n, budget)

    @staticmethod
    def _cumulative(row):
        out, acc = [], 0
        for x in row:
            acc += x
            out.append(acc)
        return out

    @staticmethod
    def _times_run(table, c, m1, m2, n, B):
        """table * (1 - x y^c)^-m1 * (1 - x^2 y^c)^-m2, truncated (exact width and cost)."""
        out = [[0] * (B + 1) for _ in range(n + 1)]
        for k1 in range(n + 1):
            a = comb(m1 + k1 - 1, k1) if k1 else 1
            if not a:
                break
            for k2 in range((n - k1) // 2 + 1):
                b = comb(m2 + k2 - 1, k2) if k2 else 1
                if not b:
                    break
                dw, dc = k1 + 2 * k2, (k1 + k2) * c
                if dc > B:
                    break
                f = a * b
                for w in range(n + 1 - dw):
                    src, dst = table[w], out[w + dw]
                    for cc in range(B + 1 - dc):
                        if src[cc]:
                            dst[cc + dc] += f * src[cc]
        return out

    @classmethod
    def total(cls, levels: dict[int, list[int]], n: int, budget: int, w: int) -> int:
        """How many multisets of width exactly ``w`` and cost at most ``budget`` the items
        counted by ``levels`` (cost -> [width 1, width 2]) make."""
        if w < 0:
            return 0
        table = [[0] * (budget + 1) for _ in range(n + 1)]
        table[0][0] = 1
        for c, (m1, m2) in levels.items():
            table = cls._times_run(table, c, m1, m2, n, budget)
        return sum(table[w])

    def count(self, i: int, w: int, b: int) -> int:
        if b < 0 or w < 0:
            return 0
        if i >= len(self.costs):
            return int(w == 0)
        c, m1, m2 = self.costs[i], self.run1[i], self.run2[i]
        above = self.above[c]
        total = 0
        for k1 in range(w + 1):
            a = comb(m1 + k1 - 1, k1) if k1 else 1
            if not a:
                break
            for k2 in range((w - k1) // 2 + 1):
                bb = comb(m2 + k2 - 1, k2) if k2 else 1
                if not bb:
                    break
                rest = b - (k1 + k2) * c
                if rest < 0:
                    break
                total += a * bb * above[w - k1 - 2 * k2][rest]
        return total


DIRECT_DRIVE = Disjointed(("IU-1",))


class Generator:
    """The candidate stream: multisets (non-decreasing index tuples) of items of total width n and
    cost <= budget, with two kinds of multiset cut while they are built, never composed:

    * ``cut_repeated_input``: the direct drive (IU-1 alone) twice: two equal columns (1, 0, ..., 0);
    * ``cut_singular``: the columns' reaches (``ItemInfo.supports``) violate Hall's condition (more
      than t columns confined to joints 1..t), so det A = 0 for every ratio value.

    A cut prefix is counted with the size of its whole subtree (:class:`Completions`)."""

    def __init__(self, n: int, items: Sequence[ItemInfo], budget: int, rest: Sequence[float] | None = None):
        self.n, self.items, self.budget = n, items, budget
        self.rest = rest  # completion_table: cut a prefix whose cheapest Hall-admissible completion is over budget
        self.widths = [it.item.width for it in items]
        self.costs = [it.cost for it in items]
        self.sups = [it.supports for it in items]
        self.dd = next((i for i, it in enumerate(items) if it.item == DIRECT_DRIVE), -1)
        self._completions = None
        self.cut_repeated_input = 0
        self.cut_singular = 0

    @property
    def completions(self) -> Completions:
        if self._completions is None:
            self._completions = Completions(self.items, self.n, self.budget)
        return self._completions

    def _why_cut(self, prev: int, i: int, reach: list[int]) -> str | None:
        """reach[t] = columns confined to joints 1..t so far; updated in place unless cut."""
        if i == self.dd and prev == self.dd:
            return "repeated_input"
        sups = self.sups[i]
        n = self.n
        lo = min(sups)
        for t in range(lo, n + 1):
            add = 0
            for s in sups:
                if s <= t:
                    add += 1
            if reach[t] + add > t:
                return "singular"
        for s in sups:
            for t in range(s, n + 1):
                reach[t] += 1
        return None

    def _cut(self, why: str, i: int, width: int, cost: int) -> None:
        k = self.completions.count(i, self.n - width, self.budget - cost)
        if why == "repeated_input":
            self.cut_repeated_input += k
        else:
            self.cut_singular += k

    def subtree(self, prefix: tuple[int, ...] = (), lo: int | None = None, step: int = 1) -> Iterator[tuple[int, ...]]:
        """Every uncut candidate that extends ``prefix`` (a non-decreasing tuple that fits); with
        ``lo``, only those whose next item index is one of lo, lo + step, lo + 2 step, ... (the
        prefix then is not complete)."""
        n = self.n
        reach = [0] * (n + 1)
        width = sum(self.widths[i] for i in prefix)
        cost = sum(self.costs[i] for i in prefix)
        prev = -1
        for i in prefix:
            why = self._why_cut(prev, i, reach)
            if why:
                if lo is None:
                    self._cut(why, prefix[-1], width, cost)
                else:  # only this piece's share of the subtree
                    for j in range(lo, len(self.costs), step):
                        c = cost + self.costs[j]
                        if c > self.budget:
                            break
                        w = width + self.widths[j]
                        if w <= n:
                            self._cut(why, j, w, c)
                return
            prev = i
        if lo is None:
            yield from self._rec(list(prefix), prefix[-1] if prefix else 0, width, cost, reach)
        else:
            yield from self._rec(list(prefix), lo, width, cost, reach, step)

    def _rec(self, chosen, start, width, cost, reach, step=1):
        n, budget = self.n, self.budget
        if width == n:
            yield tuple(chosen)
            return
        widths, costs = self.widths, self.costs
        prev = chosen[-1] if chosen else -1
        for i in range(start, len(costs), step):
            c = cost + costs[i]
            if c > budget:
                break
            w = width + widths[i]
            if w > n:
                continue
            r = list(reach)
            why = self._why_cut(prev, i, r)
            if not why and self.rest is not None and i > self.dd and c + self.rest[free_joints(r, n)] > budget:
                # no extension fits and is Hall-admissible: all of them are singular (none of
                # them repeats the direct drive: it comes before item i)
                why = "singular"
            if why:
                self._cut(why, i, w, c)
                continue
            chosen.append(i)
            yield from self._rec(chosen, i, w, c, r)
            chosen.pop()

    def children(self, prefix: tuple[int, ...], width: int, cost: int) -> Iterator[tuple[tuple[int, ...], int, int]]:
        """The prefixes one item longer that fit (cut or not), with their width and cost."""
        start = prefix[-1] if prefix else 0
        for i in range(start, len(self.costs)):
            c = cost + self.costs[i]
            if c > self.budget:
                break
            w = width + self.widths[i]
            if w <= self.n:
                yield prefix + (i,), w, c

    def partition(self, count: int) -> list[list[tuple]]:
        """The stream split into ``count`` disjoint parts of about equal size, as lists of pieces
        ``(prefix, lo, step)`` for :meth:`subtree`; deterministic.

        Subtree sizes are known without walking them (:class:`Completions`). A subtree too large
        for one part is split: its children one by one while they are large (items are sorted by
        cost, so the large ones come first), recursively, then the tail of small children dealt
        by index modulo ``count``, one residue per part. The pieces are dealt largest first to
        the least loaded part."""
        comp = self.completions
        n, budget, N = self.n, self.budget, len(self.costs)
        total = comp.count(0, n, budget)
        big = max(1, total // (2 * count))
        small = max(1, big // count)
        pieces: list[tuple[int, tuple]] = []
        dealt: list[tuple[float, tuple]] = []  # (size share, piece) for the residue classes

        def split(prefix, width, cost):
            j = prefix[-1] if prefix else 0
            covered = 0
            while j < N:
                c = cost + self.costs[j]
                if c > budget:
                    return
                w = width + self.widths[j]
                if w <= n:
                    size = comp.count(j, n - w, budget - c)
                    if size <= small:
                        break
                    if size > big and w < n:
                        split(prefix + (j,), w, c)
                    else:
                        pieces.append((size, (prefix + (j,), None, 1)))
                    covered += size
                j += 1
            if j >= N:
                return
            rest = comp.count(j, n - width, budget - cost) if prefix or j else total
            # the children from j on: the multisets extending prefix whose next index is >= j
            for r in range(count):
                if j + r < N:
                    dealt.append((rest / count, (prefix, j + r, count)))

        split((), 0, 0)
        out: list[list] = [[] for _ in range(count)]
        heap = [(0.0, k) for k in range(count)]
        # residue classes first, round robin (they are of equal size), then the rest largest first
        for idx, (share, piece) in enumerate(dealt):
            k = idx % count
            out[k].append(piece)
            heap[k] = (heap[k][0] + share, k)
        heapq.heapify(heap)
        for size, piece in sorted(pieces, key=lambda x: (-x[0], x[1][0])):
            load, k = heapq.heappop(heap)
            out[k].append(piece)
            heapq.heappush(heap, (load + size, k))
        for ps in out:
            ps.sort(key=_piece_order)
        return out


def candidates(n: int, items: Sequence[ItemInfo], budget: int, jointed: str = "any", gen: Generator | None = None) -> Iterator[tuple[int, ...]]:
    """Multisets (non-decreasing index tuples) of items with total width n and cost <= budget,
    without those cut as repeated direct drives or structurally singular (see :class:`Generator`,
    pass one to read the counts of what was cut)."""
    gen = gen or Generator(n, items, budget)
    for idx in gen.subtree():
        if jointed == "only" and all(gen.widths[i] == 1 for i in idx):
            continue
        yield idx


def _hall_ok(supports: list[int], n: int) -> bool:
    """A column reaching joint s has its non-zeros within rows 1..s: A can be non-singular only if
    the sorted reaches satisfy s_(i) >= i."""
    return all(s >= i + 1 for i, s in enumerate(sorted(supports)))


# ------------------------------------------------------------------ stage 3: one candidate


@dataclass
class Candidate:
    status: str  # 'ok', 'singular', 'repeated_input'
    key: str = ""
    links: int = 0
    comp: Composed | None = None
    canon: Canonical | None = None


def evaluate_candidate(n: int, items: Sequence[Item], supports: Sequence[int], seed: int = 1, times: Counter | None = None) -> Candidate:
    """Compose, validate, check unit-by-unit against Tsai, key. ``times`` (optional) collects CPU
    seconds under 'checks' and 'key'."""
    if sum(1 for it in items if it == DIRECT_DRIVE) > 1:
        return Candidate("repeated_input")
    if not _hall_ok(list(supports), n):
        return Candidate("singular")
    t0 = _clock() if times is not None else 0.0
    comp = compose(n, items)
    st = analyse_composed(comp.grm, comp.tree)
    gears = comp.grm.gear_pairs  # = the circuits' order
    # Exact arithmetic modulo a 61-bit prime at a pseudo-random point: agreement there is
    # agreement of the rational functions except with probability ~1e-18 (tests check exactly).
    for s in (seed, seed + 1, seed + 2):
        vals = [sample_mod(ratio_name(j, k), s) for j, k in gears]
        A_t = tsai_mod_rows(st, vals)
        if A_t is not None and det_mod(A_t) != 0:
            break
    else:
        if times is not None:
            times["checks"] += _clock() - t0
        return Candidate("singular")
    try:
        A_u = unitwise_mod_rows(comp, vals)
    except (ZeroDivisionError, ValueError):
        # a gain's denominator vanishes at this point (pow(0, -1, p) raises ValueError): exact rationals
        point = {nm: sample_value(nm, s) for nm in (ratio_name(j, k) for j, k in gears)}
        A_u, A_t = unitwise_numeric(comp, point), tsai_numeric(st, point)
    if A_u != A_t:
        raise MismatchError(f"unit-by-unit and Tsai disagree for {describe(items, comp.grm.inputs)}")
    if times is not None:
        t1 = _clock()
        times["checks"] += t1 - t0
    canon = canonicalize(st)
    if times is not None:
        times["key"] += _clock() - t1
    return Candidate("ok", canon.key, len(st.links), comp, canon)


@lru_cache(maxsize=4096)
def _item_json(it: Item) -> dict:
    return item_to_json(it)


def decomposition_json(comp: Composed, canon: Canonical) -> dict:
    lm = canon.link_map
    mtls = []
    col = 0
    for it, pls in zip(comp.items, comp.placements):
        ins = [lm[comp.columns[col + w].input] for w in range(it.width)]
        ends = [comp.columns[col + w].end for w in range(it.width)]
        col += it.width
        d = dict(_item_json(it))  # (its lists are shared, never changed)
        d["inputs"] = ins
        d["ends"] = ends
        d["placements"] = [
            {"unit": pl.unit, "link": pl.link, "links": {loc: lm[g] for loc, g in pl.links}} for pl in pls
        ]
        mtls.append(d)
    ins_all = [lm[c.input] for c in comp.columns]
    text = describe(comp.items, ins_all)
    return {"text": text, "all_disjointed": all(isinstance(it, Disjointed) for it in comp.items), "mtls": mtls}


# ------------------------------------------------------------------ records


@dataclass
class GRMRecord:
    key: str
    dof: int
    links: int
    graph: dict  # canonical GRM JSON (primary, inputs, turning_pairs, gear_pairs)
    structure_matrix: list[list[str]]
    decompositions: list[dict] = field(default_factory=list)
    jump_over: list[dict] = field(default_factory=list)
    entry_classes: list[list[str]] | None = field(default=None, compare=False)

    def __reduce__(self):
        # A worker's records reach the main process pickled. pickle memoises every dict, list and
        # string of them: at 3 DOF up to 14 links that was 0.9 CPU s to dump and 0.5 to load,
        # much of --jobs 2's overhead. As one orjson text they dump ~3x faster. orjson refuses
        # non-string keys and integers beyond 64 bits (then plain pickling); the records hold no
        # tuples (orjson would make lists of them: tests compare records and their types).
        values = [self.key, self.dof, self.links, self.graph, self.structure_matrix, self.decompositions, self.jump_over, self.entry_classes]
        try:
            return (_record_from_json, (orjson.dumps(values),))
        except TypeError:
            return (GRMRecord, tuple(values))

    @property
    def gear_pairs(self) -> int:
        return len(self.graph["gear_pairs"])

    @property
    def jointed(self) -> bool:
        return not any(d["all_disjointed"] for d in self.decompositions)

    @property
    def pattern(self) -> str:
        return " / ".join(" ".join("0" if x == "0" else "x" for x in row) for row in self.structure_matrix)

    @property
    def unit_names(self) -> list[str]:
        s = set()
        for d in self.decompositions:
            for m in d["mtls"]:
                for p in m["placements"]:
                    s.add(p["unit"])
        return sorted(s, key=lambda nm: catalogue._order(catalogue.get(nm)))

    @property
    def jump_over_capable(self) -> bool:
        return bool(self.jump_over)

    def to_json(self) -> dict:
        return {
            "key": self.key,
            "dof": self.dof,
            "links": self.links,
            "gear_pairs": self.gear_pairs,
            "jointed": self.jointed,
            "jump_over_capable": self.jump_over_capable,
            "pattern": self.pattern,
            "units": self.unit_names,
            "graph": self.graph,
            "structure_matrix": self.structure_matrix,
            "decompositions": self.decompositions,
            "jump_over": self.jump_over,
        }

    @classmethod
    def from_json(cls, d: dict) -> "GRMRecord":
        return cls(d["key"], d["dof"], d["links"], d["graph"], d["structure_matrix"], d["decompositions"], d.get("jump_over", []))


def _record_from_json(blob: bytes) -> GRMRecord:
    return GRMRecord(*orjson.loads(blob))


@dataclass
class PackedRecord:
    """A record as the store writes it: its JSON values already as text (atlas.jsontext), and
    what the store derives from them. A worker sends these to the main process: strings pickle
    at the speed of a copy, where a record's dicts and lists cost more to pickle and unpickle
    than to compute (with --jobs 2)."""

    key: str
    dof: int
    links: int
    gear_pairs: int
    jump_over_capable: bool
    pattern: str
    graph: str  # JSON text
    structure_matrix: list[list[str]]
    entry_classes: list[list[str]] | None
    decompositions: list[tuple[str, bool, str]]  # (text, all_disjointed, JSON text), in order
    units: list[str]  # of its decompositions, in order of first use
    jump_over: list[tuple[int, int, str]]  # (joint, input, JSON text), in order

    @property
    def jointed(self) -> bool:
        return not any(ad for _t, ad, _d in self.decompositions)


_PACKED_FIELDS = operator.attrgetter(*(f.name for f in fields(PackedRecord)))


class PackedRecords(dict):
    """A shard's {key: PackedRecord}, which crosses to another process as one marshal text of
    the records' fields (str, int, bool, None, lists and tuples of them) and arrives as a plain
    dict of equal PackedRecords. Measured on a 3 DOF / 14 links shard of 1,802 records: 15 ms
    to send and 11 ms to receive, against 17 and 23 ms pickled record by record; the main process
    receives every shard of a --jobs run."""

    def __reduce__(self):
        return (_unpack_records, (marshal.dumps([_PACKED_FIELDS(r) for r in self.values()]),))


def _unpack_records(blob: bytes) -> dict:
    return {t[0]: PackedRecord(*t) for t in marshal.loads(blob)}


def pack_record(rec: GRMRecord) -> PackedRecord:
    units: dict = {}
    for d in rec.decompositions:
        for m in d["mtls"]:
            for p in m["placements"]:
                units.setdefault(p["unit"], None)
    return PackedRecord(
        rec.key, rec.dof, rec.links, rec.gear_pairs, rec.jump_over_capable, rec.pattern, record_dumps(rec.graph),
        rec.structure_matrix, rec.entry_classes, [(d["text"], d["all_disjointed"], record_dumps(d)) for d in rec.decompositions],
        list(units), [(j["joint"], j["input"], record_dumps(j)) for j in rec.jump_over],
    )


def canonical_rename(comp: Composed, canon: Canonical) -> dict:
    """Composition ratio name -> (canonical ratio name, flipped)."""
    lm = canon.link_map
    out = {}
    for j, k in comp.grm.gear_pairs:
        a, b = lm[j], lm[k]
        if (b, a) in canon.flipped:
            out[ratio_name(j, k)] = (ratio_name(b, a), True)
        else:
            out[ratio_name(j, k)] = (ratio_name(a, b), False)
    return out


def symbolic_record(cand: Candidate, with_jump_over: bool = True, times: Counter | None = None) -> GRMRecord:
    """The record of a new key: canonical graph, A by unit-by-unit evaluation in the canonical
    numbering (factored exact form), decomposition, jump-over analysis. ``times`` (optional)
    collects CPU seconds under 'symbolic' and 'jump_over'."""
    t0 = _clock() if times is not None else 0.0
    comp, canon = cand.comp, cand.canon
    F, T, K = unitwise_cells_cached(comp, canonical_rename(comp, canon))
    n = comp.dof
    order = canon.column_order
    cells = [[row[o] for o in order] for row in F]
    rows = [[row[o] for o in order] for row in T]
    classes = [[row[o] for o in order] for row in K]
    g = canon.grm.to_json()
    rec = GRMRecord(cand.key, n, cand.links, g, rows, [decomposition_json(comp, canon)], entry_classes=classes)
    if times is not None:
        t1 = _clock()
        times["symbolic"] += t1 - t0
    if with_jump_over and _may_jump(cells, classes):
        from .jumpover import find_jump_overs_fast

        rec.jump_over = find_jump_overs_fast(cells, g["inputs"])
    if times is not None:
        times["jump_over"] += _clock() - t1
    return rec


def _may_jump(cells, classes) -> bool:
    """Cheap exact pre-filter: an entry can give a jump-over only if one of its vanishing
    numerator factors does not divide every later non-zero entry of its column (a shared factor
    set to zero silences the rest of the column too)."""
    n = len(cells)
    for c in range(n):
        for r in range(n - 1):
            if classes[r][c] != "can_vanish":
                continue
            x = cells[r][c]
            later = [cells[rr][c] for rr in range(r + 1, n) if not cells[rr][c].is_zero()]
            for poly, e in x.f.items():
                if e > 0 and len(poly) > 1 and any(y.f.get(poly, 0) <= 0 for y in later):
                    return True
    return False


# ------------------------------------------------------------------ stage 4: run and merge


@dataclass
class Stats:
    candidates: int = 0  # composed and checked (cut multisets are not candidates)
    invalid_singular: int = 0  # checked and found singular at the sample points
    invalid_repeated_input: int = 0  # checked with a repeated direct drive (0 when cut at generation)
    duplicates: int = 0
    stored: int = 0
    cut_repeated_input: int = 0  # multisets never built: a repeated direct drive
    cut_singular: int = 0  # multisets never built: structurally singular (Hall's condition on the reaches)
    by_size: Counter = field(default_factory=Counter)  # (dof, links, 'jointed'|'disjointed') -> count
    # --jointed only: keys that also have an all-disjointed composition (they are not jointed)
    disjointed_keys: set = field(default_factory=set)
    # CPU seconds per stage, summed over the shards (not part of to_json: it varies run to run)
    seconds: Counter = field(default_factory=Counter, compare=False)

    def merge(self, other: "Stats") -> None:
        self.disjointed_keys |= other.disjointed_keys
        self.seconds.update(other.seconds)
        self.candidates += other.candidates
        self.invalid_singular += other.invalid_singular
        self.invalid_repeated_input += other.invalid_repeated_input
        self.duplicates += other.duplicates
        self.stored += other.stored
        self.cut_repeated_input += other.cut_repeated_input
        self.cut_singular += other.cut_singular
        self.by_size.update(other.by_size)

    def to_json(self) -> dict:
        return {
            "candidates": self.candidates,
            "invalid_singular": self.invalid_singular,
            "invalid_repeated_input": self.invalid_repeated_input,
            "cut_repeated_input": self.cut_repeated_input,
            "cut_singular": self.cut_singular,
            "duplicates_removed": self.duplicates,
            "distinct": self.stored,
            "by_size": [
                {"dof": d, "links": l, "kind": k, "count": c} for (d, l, k), c in sorted(self.by_size.items())
            ],
        }


@dataclass(frozen=True)
class Shard:
    dof: int
    index: int
    count: int


def plan(params: Params) -> list[tuple[int, list[ItemInfo]]]:
    out = []
    for n in params.dofs:
        budget = params.max_links - (n + 1)
        if budget < 0:
            continue
        out.append((n, mtl_items(n, budget, params.units, params.jointed)))
    return out


@lru_cache(maxsize=8)
def _items(n: int, budget: int, units: str, jointed: str) -> tuple[ItemInfo, ...]:
    """mtl_items (pruned: only items some candidate can contain), once per process (a worker runs
    several shards of one run)."""
    return tuple(mtl_items(n, budget, units, jointed, prune=True))


def pruned_cuts(n: int, budget: int, items: Sequence[ItemInfo], units: str, jointed: str) -> tuple[int, int]:
    """(repeated direct drive, structurally singular): the multisets within the budget that
    contain an item pruned from ``items`` (so every one of them fails Hall's condition), split
    as the walk over the unpruned items would count them, so the cut counts stay those of the
    whole stream. The direct drive is the only item of cost 0, the first in both lists, so that
    walk counts a multiset as a repeated input exactly when it holds the direct drive twice."""
    full = item_levels(n, budget, units, jointed)
    mine: dict[int, list[int]] = {}
    for it in items:
        mine.setdefault(it.cost, [0, 0])[it.item.width - 1] += 1
    has_dd = any(it.item == DIRECT_DRIVE for it in items)
    full_dd = "IU-1" in unit_names(units, "IU") and (jointed != "only" or n >= 2)
    every = Completions.total(full, n, budget, n) - Completions.total(mine, n, budget, n)
    rep = (Completions.total(full, n, budget, n - 2) if full_dd else 0) - (Completions.total(mine, n, budget, n - 2) if has_dd else 0)
    return rep, every - rep


@lru_cache(maxsize=8)
def _partition(n: int, budget: int, units: str, jointed: str, count: int) -> list[list[tuple[int, ...]]]:
    """The ``count`` shard parts, the last ``count // 4`` of them half the size of the others.

    Tasks are handed out in order, and the last ones run while other workers may have nothing
    left to do: short last tasks keep that wait short. (Parts equal in multisets are not equal in
    work: their candidates differ by up to ~25% at 3 DOF.) The stream is split into 2 x count -
    count // 4 parts of equal size, and the first ones are taken two by two."""
    half = count // 4
    fine = Generator(n, _items(n, budget, units, jointed), budget).partition(2 * count - half)
    whole = count - half
    out = [sorted(fine[2 * i] + fine[2 * i + 1], key=_piece_order) for i in range(whole)]
    return out + fine[2 * whole :]


def _piece_order(piece: tuple) -> tuple:  # the order in which a part's pieces are walked
    return (piece[0], -1 if piece[1] is None else piece[1])


def run_shard(params: Params, n: int, shard_index: int, shard_count: int, with_jump_over: bool = True, pack: bool = False):
    """Process the shard_index-th of shard_count disjoint parts of the candidate stream (sets of
    prefixes of balanced subtree sizes: no shard walks another's part).

    Returns (records by key, stats); records hold every decomposition seen in this shard, as
    PackedRecords with ``pack``."""
    with fewer_collections():
        recs, st = _run_shard(params, n, shard_index, shard_count, with_jump_over)
        if pack:
            recs = PackedRecords((k, pack_record(r)) for k, r in recs.items())
        return recs, st


def _run_shard(params: Params, n: int, shard_index: int, shard_count: int, with_jump_over: bool):
    budget = params.max_links - (n + 1)
    only = params.jointed == "only"
    # A mechanism is jointed only if none of its compositions is all-disjointed, so --jointed
    # only must still look at the all-disjointed candidates: their keys are collected, not stored.
    kind = "any" if only else params.jointed
    items = _items(n, budget, params.units, kind)
    gen = Generator(n, items, budget, completion_table(n, params.units, kind))
    recs: dict[str, GRMRecord] = {}
    st = Stats()
    T = st.seconds
    t_start = _clock()
    for prefix, lo, step in _partition(n, budget, params.units, kind, shard_count)[shard_index]:
        for idx in gen.subtree(prefix, lo, step):
            its = [items[i].item for i in idx]
            sup = [s for i in idx for s in items[i].supports]
            if only and all(isinstance(it, Disjointed) for it in its):
                c = evaluate_candidate(n, its, sup, times=T)
                if c.status == "ok":
                    st.disjointed_keys.add(c.key)
                continue
            st.candidates += 1
            c = evaluate_candidate(n, its, sup, times=T)
            if c.status == "singular":
                st.invalid_singular += 1
                continue
            if c.status == "repeated_input":
                st.invalid_repeated_input += 1
                continue
            r = recs.get(c.key)
            if r is None:
                recs[c.key] = symbolic_record(c, with_jump_over, times=T)
            else:
                t0 = _clock()
                r.decompositions.append(decomposition_json(c.comp, c.canon))
                T["symbolic"] += _clock() - t0
    st.cut_repeated_input, st.cut_singular = gen.cut_repeated_input, gen.cut_singular
    if shard_index == 0:  # the multisets with a pruned item, counted once per run
        rep, sing = pruned_cuts(n, budget, items, params.units, kind)
        st.cut_repeated_input += rep
        st.cut_singular += sing
    # generation: the walk itself, item lists and the partition (what no other stage took)
    T["generation"] += (_clock() - t_start) - sum(T[k] for k in ("checks", "key", "symbolic", "jump_over"))
    return recs, st


def _run_shard_star(args):
    return run_shard(*args)


def merge(parts: Iterable[tuple[dict, Stats]]) -> tuple[list[GRMRecord], Stats]:
    total = Stats()
    merged: dict[str, GRMRecord] = {}
    for recs, st in parts:
        total.merge(st)
        for key, r in recs.items():
            if key in merged:
                merged[key].decompositions.extend(r.decompositions)
            else:
                merged[key] = r
    for key in total.disjointed_keys:  # --jointed only: not jointed after all
        merged.pop(key, None)
    out = sorted(merged.values(), key=lambda r: (r.dof, r.links, r.key))
    found = 0
    for r in out:
        if len(r.decompositions) > 1:  # (most keys have one: no text to make)
            r.decompositions.sort(key=lambda d: json.dumps(d, sort_keys=True))
        found += len(r.decompositions)
        total.by_size[(r.dof, r.links, "jointed" if r.jointed else "disjointed")] += 1
    total.stored = len(out)
    total.duplicates = found - len(out)
    return out, total


def tasks_for(params: Params, jobs: int = 1, shards: int | None = None, with_jump_over: bool = True, pack: bool = False) -> list[tuple]:
    """Independent shard tasks: (params, dof, shard index, shard count, with_jump_over, pack);
    ``shards`` per DOF, by default 8 for one job and 9 per job for more (see _partition)."""
    k = shards or (8 if jobs <= 1 else 9 * jobs)
    out = []
    for n in params.dofs:
        if params.max_links - (n + 1) < 0:
            continue
        out += [(params, n, s, k, with_jump_over, pack) for s in range(k)]
    return out


def _bounded_unordered(pool, tasks: list[tuple], window: int) -> Iterator[tuple[dict, Stats]]:
    """pool.imap_unordered with at most ``window`` tasks submitted and not yet consumed: when the
    consumer (the database writes) is slower than the workers, finished shards do not pile up in
    memory; the workers wait instead. The first ``window`` are submitted at once, before the
    first result is asked for."""
    import queue

    done: queue.SimpleQueue = queue.SimpleQueue()
    pending = 0
    it = iter(tasks)

    def submit():
        nonlocal pending
        t = next(it, None)
        if t is None:
            return
        pending += 1
        pool.apply_async(_run_shard_star, (t,), callback=lambda r: done.put((True, r)), error_callback=lambda e: done.put((False, e)))

    def results():
        nonlocal pending
        while pending:
            ok, r = done.get()
            pending -= 1
            if not ok:
                raise r
            submit()
            yield r

    for _ in range(window):
        submit()
    return results()


def iter_parts(tasks: list[tuple], jobs: int = 1, scheduler: str | None = None) -> Iterator[tuple[dict, Stats]]:
    """Run shard tasks on local processes (or a Dask scheduler) and yield their results as they
    finish; the merged result does not depend on the order."""
    return _parts(tasks, jobs, scheduler, primed=False)


def start_parts(tasks: list[tuple], jobs: int = 1, scheduler: str | None = None) -> Iterator[tuple[dict, Stats]]:
    """:func:`iter_parts` with its local worker processes started and their first tasks submitted
    before it returns, so that the caller's own set-up (the CLI opens the store) overlaps their
    work; close() it to stop them. With one job, or on Dask, nothing runs before the first result
    is asked for."""
    it = _parts(tasks, jobs, scheduler, primed=True)
    if _local_pool(tasks, jobs, scheduler):
        next(it)  # the pool's one None: up to the first submissions
    return it


def _local_pool(tasks: list[tuple], jobs: int, scheduler: str | None) -> bool:
    return not scheduler and jobs > 1 and len(tasks) > 1


def _parts(tasks: list[tuple], jobs: int, scheduler: str | None, primed: bool) -> Iterator:
    # primed (a local pool only): one None first, yielded once the pool has its first tasks
    if scheduler:
        from .distributed import run_on_dask

        yield from run_on_dask(tasks, scheduler, run_shard)
        return
    if not _local_pool(tasks, jobs, scheduler):
        for t in tasks:
            yield run_shard(*t)
        return
    ctx = mp.get_context("fork" if hasattr(os, "fork") else "spawn")
    pool = None
    try:
        # inside the try: an exception raised as the pool is made (a signal handler's, on the
        # line after) must still terminate it
        pool = ctx.Pool(jobs)
        results = _bounded_unordered(pool, tasks, 2 * jobs)
        if primed:
            yield None
        yield from results
        # all results are in: let the workers exit on their sentinels. Pool.terminate() (what
        # `with Pool()` does) can hang here for good: it races the sentinels against SIGTERM
        # (CPython issues #78178, #96995); seen about once in 12 `--jobs 2` runs on a loaded machine
        pool.close()
    except BaseException:
        if pool is not None:
            pool.terminate()  # an error, Ctrl-C, SIGTERM or the consumer stopping early
        raise
    finally:
        if pool is not None:
            pool.join()


def enumerate_grms(
    dof: int | Sequence[int],
    max_links: int,
    units: str = "published",
    jointed: str = "any",
    jobs: int = 1,
    shards: int | None = None,
    progress: Callable[[int], None] | None = None,
    with_jump_over: bool = True,
    stats_out: Stats | None = None,
    scheduler: str | None = None,
) -> list[GRMRecord]:
    """Every GRM up to ``max_links`` links for the given DOF(s), each once, in a deterministic
    order (dof, links, key). ``jobs`` worker processes share the shard tasks; the result does not
    depend on the number of jobs or shards."""
    dofs = (dof,) if isinstance(dof, int) else tuple(dof)
    params = Params(dofs, max_links, units, jointed)
    tasks = tasks_for(params, jobs, shards, with_jump_over)

    def parts():
        for p in iter_parts(tasks, jobs, scheduler):
            if progress:
                progress(1)
            yield p

    with fewer_collections():
        out, st = merge(parts())
    if stats_out is not None:
        stats_out.merge(st)
    return out
