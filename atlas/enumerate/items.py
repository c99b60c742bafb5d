"""Stage 1, items: every admissible MTL (one column) or jointed pair (two columns) within the link
budget (``mtl_items``), the cheapest Hall-admissible completion of a set of joints
(``completion_table``, ``completion_costs``, which prune the items) and the items counted per cost
without building them (``item_levels``)."""
from __future__ import annotations

import json
from bisect import bisect_right
from dataclasses import dataclass
from functools import lru_cache
from typing import Iterator

from .. import units as catalogue
from ..compose import Disjointed, Item, Jointed, item_to_json
from .params import unit_names

DIRECT_DRIVE = Disjointed(("IU-1",))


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
        # the chains of each length once, cheapest first: the loops below take the ones within
        # what is left of the budget (a prefix of the list) instead of building them again
        # (no chain of a pair costs more than the largest cap of a pair less the cheapest JU)
        most = max((cap((ku, kl)) for ku in range(1, n + 1) for kl in range(1, n + 1) if ku + kl > 2), default=budget)
        most = min(budget, most) - min((cost[ju] for ju in jus), default=0)
        most = int(most) if most >= 0 else -1  # (caps are infinite for pairs no multiset holds)
        pre_of = [sorted(_chains(ius, tus, m, most, cost), key=lambda p: p[1]) for m in range(n)]
        post_of = [sorted(_chains(tus, tus, k, most, cost), key=lambda p: p[1]) for k in range(n)]
        post_costs = [[c for _, c in ps] for ps in post_of]
        for m in range(0, n):
            for ju in jus:
                cj = cost[ju]
                if cj > budget:
                    continue
                pres = pre_of[m]
                for ku in range(m + 1, n + 1):
                    for kl in range(m + 1, n + 1):
                        if ku == m + 1 and kl == m + 1:
                            continue  # yU and yL would both be primary link m+1
                        top = cap((ku, kl)) - cj
                        ups, lps = post_of[ku - m - 1], post_of[kl - m - 1]
                        up_costs, lp_costs = post_costs[ku - m - 1], post_costs[kl - m - 1]
                        for up, cu in pres:
                            if cu > top:
                                break
                            for lp, cl in pres:
                                rem = top - cu - cl
                                if rem < 0:
                                    break
                                for upost, cpu in ups[: bisect_right(up_costs, rem)]:
                                    for lpost, cpl in lps[: bisect_right(lp_costs, rem - cpu)]:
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
    return table_of_cheapest(n, one, two)


def table_of_cheapest(n: int, one: dict, two: dict) -> tuple:
    """``completion_table`` from the cheapest item of each reach: {k: cost} for one column
    reaching joint k, {(kU, kL): cost} for a jointed pair (missing reaches: no such item)."""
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
