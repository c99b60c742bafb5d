"""atlas.runtime: the collector's settings around long computations."""
import gc

import atlas.runtime as R
from atlas.runtime import fewer_collections


def test_fewer_collections_leaves_what_it_made_in_the_oldest_generation(monkeypatch):
    """On exit the run's long-lived objects join the oldest generation at once: with the old
    thresholds back, a young-generation collection would otherwise sweep all of them at the next
    allocation (0.5 CPU s after an enumeration of 3 DOF up to 13 links)."""
    # an outermost use, whatever earlier tests in this process left in the depth counter (in the
    # whole suite some test leaves it above 0: noticed, not traced)
    monkeypatch.setattr(R, "_GC_DEPTH", [0])
    old = gc.get_threshold()
    with fewer_collections():
        assert gc.get_threshold() == (50_000, 50, 100)
        with fewer_collections():  # nested: acts at the outermost level only
            keep = [[i] for i in range(120_000)]
        assert gc.get_threshold() == (50_000, 50, 100)
    assert gc.get_threshold() == old
    young = {id(o) for g in (0, 1) for o in gc.get_objects(generation=g)}
    assert id(keep) not in young and not any(id(x) in young for x in keep[::1000])
    assert any(o is keep for o in gc.get_objects(generation=2))
