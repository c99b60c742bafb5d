"""The candidate stream: what generation cuts is what composing would reject, the
counts add up to every multiset, and the shard parts partition the stream exactly."""
from __future__ import annotations

import itertools
from collections import Counter

import pytest

from atlas.enumerate import (
    Completions,
    Generator,
    Params,
    _hall_ok,
    _item_sort,
    _items,
    _partition,
    evaluate_candidate,
    completion_table,
    item_levels,
    mtl_items,
    pruned_cuts,
    run_shard,
    tasks_for,
)

CASES = [(2, 8), (3, 10), (4, 12)]


def _all_multisets(n, items, budget):
    """Brute force: every non-decreasing index tuple of total width n and cost <= budget."""
    out = []

    def rec(start, width, cost, chosen):
        if width == n:
            out.append(tuple(chosen))
            return
        for i in range(start, len(items)):
            c = cost + items[i].cost
            w = width + items[i].item.width
            if c <= budget and w <= n:
                rec(i, w, c, chosen + [i])

    rec(0, 0, 0, [])
    return out


@pytest.mark.parametrize("n,links", CASES)
def test_cuts_are_exactly_the_rejected(n, links):
    budget = links - (n + 1)
    items = mtl_items(n, budget)
    every = _all_multisets(n, items, budget)
    gen = Generator(n, items, budget)
    kept = list(gen.subtree())
    assert Completions(items, n, budget).count(0, n, budget) == len(every)
    assert gen.cut_repeated_input + gen.cut_singular + len(kept) == len(every)
    assert len(set(kept)) == len(kept) and set(kept) <= set(every)
    why = Counter()
    for idx in set(every) - set(kept):
        its = [items[i].item for i in idx]
        sup = [s for i in idx for s in items[i].supports]
        # a cut multiset is refused by the checks that run after composing, too
        status = evaluate_candidate(n, its, sup).status
        assert status in ("singular", "repeated_input"), (idx, status)
        why[status] += 1
    assert why["repeated_input"] == gen.cut_repeated_input
    # every kept multiset satisfies Hall's condition on the reaches
    assert all(_hall_ok([s for i in idx for s in items[i].supports], n) for idx in kept)


@pytest.mark.parametrize("n,links", CASES + [(3, 12)])
@pytest.mark.parametrize("count", [1, 3, 8, 64])
def test_parts_partition_the_stream(n, links, count):
    budget = links - (n + 1)
    items = mtl_items(n, budget)
    whole = Generator(n, items, budget)
    ref = list(whole.subtree())
    seen = []
    cut_r = cut_s = 0
    for part in whole.partition(count):
        g = Generator(n, items, budget)
        for piece in part:
            seen += list(g.subtree(*piece))
        cut_r += g.cut_repeated_input
        cut_s += g.cut_singular
    assert sorted(seen) == sorted(ref)
    assert (cut_r, cut_s) == (whole.cut_repeated_input, whole.cut_singular)


@pytest.mark.parametrize("count", [1, 4, 8, 18, 27])
def test_shard_parts_end_with_half_size_ones(count):
    """The shard tasks partition the stream; the last count // 4 are about half the size of the
    others (the tasks that may run while other workers have nothing left must be short)."""
    n, links = 3, 12
    budget = links - (n + 1)
    items = _items(n, budget, "published", "any")
    whole = Generator(n, items, budget)
    ref = sorted(whole.subtree())
    parts = _partition(n, budget, "published", "any", count)
    assert len(parts) == count
    sizes, seen = [], []
    for part in parts:
        g = Generator(n, items, budget)
        got = [idx for piece in part for idx in g.subtree(*piece)]
        sizes.append(len(got))
        seen += got
    assert sorted(seen) == ref
    half = count // 4
    if half:  # (parts are equal in all multisets counted ahead, so in kept ones only about)
        full, short = sizes[: count - half], sizes[count - half :]
        assert 0.3 <= (sum(short) / half) / (sum(full) / (count - half)) <= 0.7, sizes


def test_default_shard_counts():
    p = Params((2, 3), 10)
    assert [(t[1], t[2], t[3]) for t in tasks_for(p, 1)] == [(n, k, 8) for n in (2, 3) for k in range(8)]
    assert [(t[1], t[2], t[3]) for t in tasks_for(p, 2)] == [(n, k, 36) for n in (2, 3) for k in range(36)]
    assert {t[3] for t in tasks_for(p, 2, 5)} == {5}


def test_completions_match_brute_force_on_suffixes():
    n, budget = 3, 4
    items = mtl_items(n, budget)
    comp = Completions(items, n, budget)
    for i, w, b in itertools.product(range(0, len(items), max(1, len(items) // 12)), range(n + 1), range(budget + 1)):
        brute = 0
        for k in range(w + 1):
            for combo in itertools.combinations_with_replacement(range(i, len(items)), k):
                if sum(items[j].item.width for j in combo) == w and sum(items[j].cost for j in combo) <= b:
                    brute += 1
        assert comp.count(i, w, b) == brute, (i, w, b)


@pytest.mark.parametrize("n,links", CASES + [(3, 12), (5, 17)])
def test_pruned_items_give_the_same_multisets(n, links):
    """Items no Hall-admissible multiset within the budget can hold are never built: the
    candidate stream is the same multisets of items, and the cut counts (those of the pruned
    walk plus pruned_cuts) are those of the walk over every item."""
    budget = links - (n + 1)
    full = mtl_items(n, budget)
    pruned = mtl_items(n, budget, prune=True)
    assert {_item_sort(i.item) for i in pruned} <= {_item_sort(i.item) for i in full}
    if (n, links) == (5, 17):  # only the cheapest items of their reach are left
        assert (len(full), len(pruned)) == (44525, 15)
    levels = {}
    for it in full:
        levels.setdefault(it.cost, [0, 0])[it.item.width - 1] += 1
    assert item_levels(n, budget) == levels
    whole, mine = Generator(n, full, budget), Generator(n, pruned, budget)

    def stream(gen, items):
        return sorted(tuple(_item_sort(items[i].item) for i in idx) for idx in gen.subtree())

    assert stream(mine, pruned) == stream(whole, full)
    rep, sing = pruned_cuts(n, budget, pruned, "published", "any")
    assert (mine.cut_repeated_input + rep, mine.cut_singular + sing) == (whole.cut_repeated_input, whole.cut_singular)
    # the walk also cuts a prefix whose cheapest Hall-admissible completion is over the budget
    bounded = Generator(n, pruned, budget, completion_table(n))
    assert stream(bounded, pruned) == stream(whole, full)
    assert (bounded.cut_repeated_input, bounded.cut_singular) == (mine.cut_repeated_input, mine.cut_singular)


def test_shards_on_pruned_items_count_every_multiset():
    n, links, count = 4, 13, 5
    budget = links - (n + 1)
    whole = Generator(n, mtl_items(n, budget), budget)
    kept = sum(1 for _ in whole.subtree())
    params = Params((n,), links)
    cand = rep = sing = 0
    for k in range(count):
        _recs, st = run_shard(params, n, k, count, with_jump_over=False)
        cand, rep, sing = cand + st.candidates, rep + st.cut_repeated_input, sing + st.cut_singular
    assert (cand, rep, sing) == (kept, whole.cut_repeated_input, whole.cut_singular) == (133, 5170, 3418)


def _brute_counts(n, links, units="published", jointed="any"):
    """Every multiset of items of width n within the budget, by brute force over the unpruned
    items, sorted as the stats line counts it: (candidates, repeated direct drive, structurally
    singular). A multiset holding the direct drive twice counts as repeated whatever its reaches;
    with --jointed only the all-disjointed multisets are walked (their keys are needed) but are
    not candidates."""
    budget = links - (n + 1)
    items = mtl_items(n, budget, units, "any" if jointed == "only" else jointed)
    dd = next((i for i, it in enumerate(items) if it.item.width == 1 and it.cost == 0), None)
    kept = rep = sing = 0
    for idx in _all_multisets(n, items, budget):
        if idx.count(dd) > 1:
            rep += 1
        elif not _hall_ok([s for i in idx for s in items[i].supports], n):
            sing += 1
        elif jointed != "only" or any(items[i].item.width == 2 for i in idx):
            kept += 1
    return kept, rep, sing


def _shard_counts(params, n, count):
    cand = rep = sing = 0
    for k in range(count):
        _recs, st = run_shard(params, n, k, count, with_jump_over=False)
        cand, rep, sing = cand + st.candidates, rep + st.cut_repeated_input, sing + st.cut_singular
    return cand, rep, sing


@pytest.mark.parametrize("n,links", [(1, 6), (2, 8), (3, 9), (3, 11), (4, 10), (4, 12), (5, 12), (6, 14)])
@pytest.mark.parametrize("count", [1, 5])
def test_stats_counts_equal_a_brute_count(n, links, count):
    """The walk visits only what it keeps and counts the cut multisets from totals: the stats
    of the shards (pruned items, the completion bound, the cut counts) equal a brute count."""
    cand, rep, sing = _shard_counts(Params((n,), links), n, count)
    assert (cand, rep, sing) == _brute_counts(n, links)
    assert n == 1 or (rep > 0 and sing > 0)  # (one column: the direct drive at most once)


@pytest.mark.parametrize("n,links", [(2, 8), (3, 9), (4, 10)])
@pytest.mark.parametrize("units,jointed", [("extended", "any"), ("published", "none"), ("published", "only")])
def test_stats_counts_equal_a_brute_count_for_other_streams(n, links, units, jointed):
    params = Params((n,), links, units, jointed)
    assert _shard_counts(params, n, 3) == _brute_counts(n, links, units, jointed)
