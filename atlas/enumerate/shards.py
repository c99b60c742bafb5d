"""Stage 4, run and merge: the shard tasks of a run (``tasks_for``), one shard (``run_shard``: a
part of the candidate stream walked, evaluated and recorded), the local process pool or a Dask
scheduler that runs them (``iter_parts``, ``start_parts``), and the merge into one record per key
with the run's ``Stats`` (``merge``, ``enumerate_grms``)."""
from __future__ import annotations

import multiprocessing as mp
import os
from collections import Counter
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Callable, Iterable, Iterator, Sequence

from ..compose import Disjointed
from ..jsontext import record_dumps
from ..runtime import fewer_collections
from .evaluate import evaluate_candidate
from .generate import Completions, Generator, _piece_order
from .items import DIRECT_DRIVE, ItemInfo, completion_table, item_levels, mtl_items
from .params import Params, _clock, unit_names
from .records import GRMRecord, PackedRecords, decomposition_json, pack_record, symbolic_record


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


@lru_cache(maxsize=8)
def _generator(n: int, budget: int, units: str, jointed: str) -> Generator:
    """The walk's tables (item classes, completion bounds, the moves per reach state), once per
    process: each shard walks a sibling of it."""
    gen = Generator(n, _items(n, budget, units, jointed), budget, completion_table(n, units, jointed))
    _ = gen.completions  # made now, so that the siblings share it
    return gen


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
    gen = _generator(n, budget, params.units, kind).sibling()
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
            # the order of their JSON texts with sorted keys; the compact text (record_dumps) sorts
            # alike: json's spaced text only adds a space after each ',' and ':' outside strings,
            # at the same places in two texts up to where they first differ
            r.decompositions.sort(key=record_dumps)
        found += len(r.decompositions)
        total.by_size[(r.dof, r.links, "jointed" if r.jointed else "disjointed")] += 1
    total.stored = len(out)
    total.duplicates = found - len(out)
    return out, total


def tasks_for(params: Params, jobs: int = 1, shards: int | None = None, with_jump_over: bool = True, pack: bool = False) -> list[tuple]:
    """Independent shard tasks: (params, dof, shard index, shard count, with_jump_over, pack);
    ``shards`` per DOF, by default 8 for one job and 18 per job for more (see _partition): a
    worker holds one shard's records until they are written, and 6 DOF up to 26 links with two
    jobs took 2.2 GiB for all processes with 9 shards a job, 1.7 GiB with 18."""
    k = shards or (8 if jobs <= 1 else 18 * jobs)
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
        from ..distributed import run_on_dask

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
