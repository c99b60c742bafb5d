"""Stage 2, generation: the candidate stream, multisets of items of total width n within the link
budget, with the repeated direct drives and the structurally singular multisets cut while they are
built (``Generator``, ``candidates``), visiting only what is kept; the size of any subtree of the stream
without walking it (``Completions``), which counts what is cut and balances the shards
(``Generator.partition``)."""
from __future__ import annotations

import copy
import heapq
from bisect import bisect_left, bisect_right
from math import comb
from typing import Iterator, Sequence

from .items import _INF, DIRECT_DRIVE, ItemInfo, table_of_cheapest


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


class Generator:
    """The candidate stream: multisets (non-decreasing index tuples) of items of total width n and
    cost <= budget, with two kinds of multiset cut while they are built, never composed:

    * ``cut_repeated_input``: the direct drive (IU-1 alone) twice: two equal columns (1, 0, ..., 0);
    * ``cut_singular``: the columns' reaches (``ItemInfo.supports``) violate Hall's condition (more
      than t columns confined to joints 1..t), so det A = 0 for every ratio value.

    The walk never visits what it cuts: a node's children are found per class of items of equal
    reaches by bisection (:meth:`_moves`), and what is cut is counted from the sizes of the
    pieces (:class:`Completions`) less what is kept."""

    def __init__(self, n: int, items: Sequence[ItemInfo], budget: int, rest: Sequence[float] | None = None):
        self.n, self.items, self.budget = n, items, budget
        self.rest = rest  # completion_table: cut a prefix whose cheapest Hall-admissible completion is over budget
        self.widths = [it.item.width for it in items]
        self.costs = [it.cost for it in items]
        self.sups = [it.supports for it in items]
        self.dd = next((i for i, it in enumerate(items) if it.item == DIRECT_DRIVE), -1)
        # the direct drive is the only item of cost 0, so the first: every other item comes after
        # it, and a prefix ending in one has no extension repeating the direct drive
        assert self.dd <= 0, "the direct drive must be the first item"
        self._completions = None
        # the items by reaches, in index order (so in cost order), the direct drive apart: per
        # class its indices, its distinct costs and how many of its items cost at most each
        groups: dict[tuple[int, ...], list[int]] = {}
        for i, sups in enumerate(self.sups):
            if i != self.dd:
                groups.setdefault(sups, []).append(i)
        self._classes = []
        for sups, idx in sorted(groups.items()):
            levels = sorted({self.costs[i] for i in idx})
            ends = [bisect_right([self.costs[i] for i in idx], c) for c in levels]
            self._classes.append((sups, idx, levels, ends))
        self._level_rest = self._tables_by_cost() if rest is not None else None
        self._move_memo: dict[tuple[int, ...], list] = {}
        self.cut_repeated_input = 0
        self.cut_singular = 0

    def sibling(self) -> "Generator":
        """A generator of the same stream sharing this one's tables, with its own cut counts."""
        g = copy.copy(self)
        g.cut_repeated_input = g.cut_singular = 0
        return g

    def _tables_by_cost(self) -> dict[int, tuple]:
        """cost c -> the cheapest Hall-admissible completion of each set of joints by items of
        cost >= c (``table_of_cheapest``), no cheaper than ``rest``: the items after an item of
        cost c are those, so a prefix ending in it is cut unless its completion fits."""
        one: dict[int, float] = {}
        two: dict[tuple[int, int], float] = {}
        by_cost: dict[int, tuple] = {}
        order = sorted((i for i in range(len(self.costs)) if i != self.dd), key=lambda i: -self.costs[i])
        k = 0
        while k < len(order):
            c = self.costs[order[k]]
            while k < len(order) and self.costs[order[k]] == c:
                i = order[k]
                sups = self.sups[i]
                d = one if len(sups) == 1 else two
                key = sups[0] if len(sups) == 1 else sups
                d[key] = min(d.get(key, _INF), c)
                k += 1
            g = table_of_cheapest(self.n, one, two)
            by_cost[c] = tuple(max(a, b) for a, b in zip(g, self.rest))
        return by_cost

    @property
    def completions(self) -> Completions:
        if self._completions is None:
            self._completions = Completions(self.items, self.n, self.budget)
        return self._completions

    def _why_cut(self, prev: int, i: int, reach: list[int]) -> str | None:
        """reach[t] = columns confined to joints 1..t so far; updated in place unless cut."""
        if i == self.dd and prev == self.dd:
            return "repeated_input"
        return "singular" if self._hall_fails(self.sups[i], reach) else None

    def _cut(self, why: str, i: int, width: int, cost: int) -> None:
        k = self.completions.count(i, self.n - width, self.budget - cost)
        if why == "repeated_input":
            self.cut_repeated_input += k
        else:
            self.cut_singular += k

    def _moves(self, reach: tuple[int, ...]) -> list[tuple[list[int], list[float], list[int], tuple[int, ...]]]:
        """The item classes (items of equal reaches, the direct drive apart) that a prefix of
        reaches ``reach`` may take next without violating Hall's condition or the width, each as
        (indices, keys, ends, the reaches after it): a child of cost c at a node of cost so far
        C is kept when it fits with the cheapest completion after it, C + key <= budget, key
        being c plus that completion's cost (non-decreasing in c); ``ends[j]`` of the class's
        items cost at most its j-th cost. Made once per reach state, so that a node finds its
        children by bisection instead of testing every item."""
        out = self._move_memo.get(reach)
        if out is None:
            out = []
            n = self.n
            for cls_sups, idx, levels, ends in self._classes:
                r = list(reach)
                if self._hall_fails(cls_sups, r):
                    continue
                if self._level_rest is None:
                    keys = levels
                else:
                    free = free_joints(r, n)
                    keys = [c + self._level_rest[c][free] for c in levels]
                out.append((idx, keys, ends, tuple(r)))
            self._move_memo[reach] = out
        return out

    def _hall_fails(self, sups: tuple[int, ...], reach: list[int]) -> bool:
        """Adding columns of these reaches breaks Hall's condition; else ``reach`` is updated."""
        n = self.n
        for t in range(min(sups), n + 1):
            if reach[t] + sum(1 for s in sups if s <= t) > t:
                return True
        for s in sups:
            for t in range(s, n + 1):
                reach[t] += 1
        return False

    def _size(self, prefix: tuple[int, ...], width: int, cost: int, lo: int | None, step: int) -> int:
        """How many multisets of width n within the budget the piece (prefix, lo, step) holds."""
        comp = self.completions
        if lo is None:
            return comp.count(prefix[-1] if prefix else 0, self.n - width, self.budget - cost)
        total = 0
        for j in range(lo, len(self.costs), step):
            c = cost + self.costs[j]
            if c > self.budget:
                break
            total += comp.count(j, self.n - width - self.widths[j], self.budget - c)
        return total

    def subtree(self, prefix: tuple[int, ...] = (), lo: int | None = None, step: int = 1) -> Iterator[tuple[int, ...]]:
        """Every uncut candidate that extends ``prefix`` (a non-decreasing tuple that fits); with
        ``lo``, only those whose next item index is one of lo, lo + step, lo + 2 step, ... (the
        prefix then is not complete).

        The walk visits only what it keeps: every multiset of the piece is either kept or below
        exactly one cut prefix, and those with a repeated direct drive are below the one prefix
        (dd, dd), so the structurally singular ones are counted as the piece's size minus the
        others, once the piece is walked."""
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
        size = self._size(prefix, width, cost, lo, step)
        repeated = self.cut_repeated_input
        kept = 0
        if width == n and lo is None:
            walk = iter([tuple(prefix)])
        else:
            start = lo if lo is not None else (prefix[-1] if prefix else 0)
            walk = self._rec(list(prefix), start, width, cost, tuple(reach), step if lo is not None else 1)
        for idx in walk:
            kept += 1
            yield idx
        self.cut_singular += size - kept - (self.cut_repeated_input - repeated)

    def _rec(self, chosen, start, width, cost, reach, step=1):
        """The kept extensions of ``chosen`` (width < n) by items from ``start`` on (every
        ``step``-th); the children are found per item class, by bisection on the class's indices
        and costs (a child is kept when its cheapest Hall-admissible completion fits)."""
        n, room = self.n, self.budget - cost
        dd = self.dd
        prev = chosen[-1] if chosen else -1
        kids = []
        if 0 <= dd and start <= dd and (step == 1 or (dd - start) % step == 0):
            if prev == dd:  # the direct drive twice: counted whole, never walked
                self.cut_repeated_input += self.completions.count(dd, n - width - 1, room - self.costs[dd])
            else:
                r = list(reach)
                # no completion bound here: an extension may repeat the direct drive
                if width + 1 <= n and not self._hall_fails(self.sups[dd], r):
                    kids.append((dd, tuple(r)))
        for idx, keys, ends, r in self._moves(reach):
            t = bisect_right(keys, room)
            if not t:
                continue
            j1, j0 = ends[t - 1], bisect_left(idx, start)
            if step == 1:
                kids.extend((i, r) for i in idx[j0:j1])
            else:
                kids.extend((i, r) for i in idx[j0:j1] if (i - start) % step == 0)
        if len(kids) > 1:
            kids.sort()
        widths, costs = self.widths, self.costs
        for i, r in kids:
            w = width + widths[i]
            chosen.append(i)
            if w == n:
                yield tuple(chosen)
            else:
                yield from self._rec(chosen, i, w, cost + costs[i], r)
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


def _piece_order(piece: tuple) -> tuple:  # the order in which a part's pieces are walked
    return (piece[0], -1 if piece[1] is None else piece[1])
