"""Process-wide settings for long computations."""
from __future__ import annotations

import gc
from contextlib import contextmanager

_GC_DEPTH = [0]


@contextmanager
def fewer_collections():
    """Run the cyclic garbage collector less often: an enumeration allocates millions of
    short-lived containers and almost no cycles, and with the default thresholds the collector's
    passes over the long-lived caches took about a tenth of a run (measured: 7.9 against 7.1 CPU s
    on 3 DOF up to 13 links). What exists on entry (modules, caches) is frozen out of the passes.
    Nested uses act at the outermost level only; the previous settings come back on exit."""
    if _GC_DEPTH[0]:
        _GC_DEPTH[0] += 1
        try:
            yield
        finally:
            _GC_DEPTH[0] -= 1
        return
    old = gc.get_threshold()
    _GC_DEPTH[0] = 1
    gc.freeze()
    gc.set_threshold(50_000, 50, 100)
    try:
        yield
    finally:
        gc.set_threshold(*old)
        gc.unfreeze()
        _GC_DEPTH[0] = 0
