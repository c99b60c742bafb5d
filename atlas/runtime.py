"""Process-wide settings for long computations."""
from __future__ import annotations

import gc
from contextlib import contextmanager

_GC_DEPTH = [0]
_YOUNG = 1_000_000  # net new containers between young-generation passes in fewer_collections


@contextmanager
def fewer_collections():
    """Run the cyclic garbage collector less often: an enumeration allocates millions of
    short-lived containers and almost no cycles, and with the default thresholds the collector's
    passes over the long-lived caches took about a tenth of a run (measured: 7.9 against 7.1 CPU s
    on 3 DOF up to 13 links). What exists on entry (modules, caches) is frozen out of the passes.
    The young generation is collected once a million more containers are alive: a shard's
    records are written and freed before that, so no pass walks them (measured on 3 DOF up to 13
    links: the collector's CPU 0.6-0.9 s with 50,000, 0.003 s with a million, the peak RSS the
    same).
    Nested uses act at the outermost level only; the previous settings come back on exit."""
    if _GC_DEPTH[0]:
        _GC_DEPTH[0] += 1
        try:
            yield
        finally:
            # (never below 0: an inner use in a generator closed after the outer one ended)
            _GC_DEPTH[0] = max(0, _GC_DEPTH[0] - 1)
        return
    old = gc.get_threshold()
    _GC_DEPTH[0] = 1
    gc.freeze()
    gc.set_threshold(_YOUNG, 50, 100)
    try:
        yield
    finally:
        _GC_DEPTH[0] = 0  # first: whatever happens below, a later use is an outermost one
        gc.set_threshold(*old)
        # what the run made (caches, records) is long-lived too: freezing it first moves it into
        # the oldest generation with the rest, without the young-generation collection that the
        # restored thresholds would otherwise run over all of it at the next allocation (0.5 CPU s
        # for the ~10^6 objects of 3 DOF up to 13 links)
        gc.freeze()
        gc.unfreeze()


def freeze_long_lived() -> None:
    """Inside fewer_collections: what exists now (e.g. modules imported since it was entered)
    joins what it froze, out of the collector's passes; its exit unfreezes all of it."""
    gc.freeze()


@contextmanager
def process_collections():
    """For a whole short-lived process (the CLI's entry point): the collector's passes seldom from
    the start, and what is alive at the end frozen out of the interpreter's final collection. The
    imports (sympy, SQLAlchemy) and an enumeration's caches are long-lived objects without cycles
    that each pass sweeps again: measured on 3 DOF up to 13 links, 0.4 CPU s of collector
    passes, 0.1 s of them during the imports and 0.08 s right after the enumeration."""
    gc.set_threshold(_YOUNG, 50, 100)
    try:
        yield
    finally:
        gc.freeze()
