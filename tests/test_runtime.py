"""atlas.runtime: the collector's settings around long computations."""
import gc
import os
import signal
import sys

import pytest

import atlas.cli.atlas_cmd as AC
import atlas.runtime as R
from atlas.runtime import fewer_collections, freeze_long_lived


def test_fewer_collections_leaves_what_it_made_in_the_oldest_generation(monkeypatch):
    """On exit the run's long-lived objects join the oldest generation at once: with the old
    thresholds back, a young-generation collection would otherwise sweep all of them at the next
    allocation (0.5 CPU s after an enumeration of 3 DOF up to 13 links)."""
    monkeypatch.setattr(R, "_GC_DEPTH", [0])  # an outermost use, whatever ran before in this process
    old = gc.get_threshold()
    with fewer_collections():
        assert gc.get_threshold() == (R._YOUNG, 50, 100)
        with fewer_collections():  # nested: acts at the outermost level only
            keep = [[i] for i in range(120_000)]
        assert gc.get_threshold() == (R._YOUNG, 50, 100)
    assert gc.get_threshold() == old
    young = {id(o) for g in (0, 1) for o in gc.get_objects(generation=g)}
    assert id(keep) not in young and not any(id(x) in young for x in keep[::1000])
    assert any(o is keep for o in gc.get_objects(generation=2))


def test_a_stop_signal_in_its_exit_waits_until_the_settings_are_restored(monkeypatch):
    """enumerate's SIGINT / SIGTERM handler defers its raise out of library code to the next line
    of the project's own code; that line must not be in fewer_collections' own exit. Raised there,
    it left the depth counter at 1 (every later use in the process did nothing) or the whole heap
    frozen. Here the signal arrives as the exit restores the thresholds."""
    monkeypatch.setattr(R, "_GC_DEPTH", [0])
    # a stop already under way: no watchdog (it would end this process), one raise allowed
    monkeypatch.setattr(AC, "_STOP", [signal.SIGINT])
    monkeypatch.setattr(AC, "_RAISED", [])
    monkeypatch.setattr(AC, "_MAIN_PID", os.getpid())
    set_threshold = gc.set_threshold
    old = gc.get_threshold()

    def signal_on_restore(*t):
        set_threshold(*t)
        if t == old:
            AC._raise_for(signal.SIGINT, sys._getframe(1))  # the frame running: fewer_collections' exit

    monkeypatch.setattr(gc, "set_threshold", signal_on_restore)
    try:
        with pytest.raises(KeyboardInterrupt):
            with fewer_collections():
                pass
            freeze_long_lived()  # the next line of the project's code after the exit: raised as it is called
    finally:
        sys.settrace(None)
    assert R._GC_DEPTH == [0] and gc.get_threshold() == old and gc.get_freeze_count() == 0


def test_an_inner_use_closed_after_the_outer_one_leaves_the_counter_at_0(monkeypatch):
    monkeypatch.setattr(R, "_GC_DEPTH", [0])

    def inner():
        with fewer_collections():
            yield

    with fewer_collections():
        g = inner()
        next(g)  # suspended inside a nested use
    g.close()  # its exit runs after the outer one's
    assert R._GC_DEPTH == [0]
    with fewer_collections():  # an outermost use again
        assert gc.get_threshold() == (R._YOUNG, 50, 100)
