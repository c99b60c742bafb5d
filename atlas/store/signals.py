"""Stop signals held back while a write transaction runs (:func:`deferred_signals`).

Apart from the store's SQLAlchemy code, so that a command can fork worker processes before it
imports SQLAlchemy (the CLI's ``enumerate`` starts its workers, then opens the store)."""
from __future__ import annotations

import os
import signal
import threading
from contextlib import contextmanager

_DEFERRED = (signal.SIGINT, signal.SIGTERM)
# the handlers that deferred_signals() replaced, outermost first (for a process forked meanwhile)
_HELD: list[dict] = []


@contextmanager
def deferred_signals():
    """SIGINT and SIGTERM received inside the block are delivered when it ends, as if they came
    then (to whatever handler was in place before, Python's defaults included).

    A write transaction runs inside this: a handler that raises (KeyboardInterrupt, or the CLI's
    SIGTERM handler) must never fire in the middle of SQLAlchemy's or the driver's bookkeeping.
    If it does, the rollback or the return of the connection to the pool can be skipped, the
    connection keeps SQLite's write lock, and the next write of the same process (marking the
    run interrupted) waits the whole busy timeout and fails with `database is locked`.
    Python runs signal handlers in the main thread only, so elsewhere this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []

    def hold(signum, frame):
        got.append(signum)

    old = {}
    for sig in _DEFERRED:
        prev = signal.getsignal(sig)
        if prev is None:  # a handler not installed from Python: leave it alone
            continue
        old[sig] = prev
        signal.signal(sig, hold)
    _HELD.append(old)
    try:
        yield
    finally:
        _HELD.pop()
        for sig, prev in old.items():
            signal.signal(sig, prev)
        for sig in dict.fromkeys(got):
            signal.raise_signal(sig)


def _restore_in_child():
    """A process forked inside deferred_signals() (a pool restarting a worker from its thread)
    gets the handlers of before, not the one that only records."""
    if _HELD:
        for sig, prev in _HELD[0].items():
            try:
                signal.signal(sig, prev)
            except (ValueError, OSError):  # pragma: no cover
                pass
        _HELD.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_restore_in_child)
