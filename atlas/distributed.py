"""Running the enumerator's shard tasks on an existing Dask distributed cluster (optional extra
``grm-atlas[dist]``).

``run_on_dask(tasks, address, run)`` submits ``run`` (:func:`atlas.enumerate.run_shard`, passed in
so that this module and the enumerator do not import each other) once per task to the scheduler at
``address`` and yields each ``(records by key, Stats)`` as it completes, exactly what
:func:`atlas.enumerate.iter_parts` yields for local processes; the merged result does not depend on
the completion order. The workers need grm-atlas installed (the same version as the client: the
records are pickled between them).

Start a cluster with, for example::

    dask scheduler                     # prints tcp://HOST:8786
    dask worker tcp://HOST:8786 --nthreads 1 --nworkers 2     # on every machine

and run ``grm-atlas enumerate --dof 3 --max-links 12 --scheduler tcp://HOST:8786``.
"""
from __future__ import annotations

from typing import Callable, Iterator

from .model import GRMError

def _client(address: str):
    try:
        from dask.distributed import Client
    except ImportError:
        raise GRMError(
            "--scheduler needs Dask distributed, which is not installed (pip install 'grm-atlas[dist]' "
            "or pip install 'dask[distributed]')"
        ) from None
    try:
        # the connect timeout is Dask's distributed.comm.timeouts.connect (30 s; env
        # DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT)
        return Client(address, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise GRMError(f"cannot reach the Dask scheduler at {address}: {msg}") from None


def run_on_dask(tasks: list[tuple], address: str, run: Callable | None = None) -> Iterator[tuple[dict, object]]:
    """Run every shard task (the tuples of :func:`atlas.enumerate.tasks_for`) on the Dask
    scheduler at ``address``; yield ``(records by key, Stats)`` in completion order.

    A task's result is released on the cluster as soon as it has been handed over, so the
    cluster holds at most the results not yet consumed. If the consumer stops early (an error,
    Ctrl-C, SIGTERM), the remaining tasks are cancelled."""
    if not tasks:
        return
    if run is None:
        raise TypeError("run_on_dask needs the task function (atlas.enumerate.run_shard)")
    client = _client(address)
    futures = []
    try:
        # fresh task keys on every run: a re-run must not pick up a stale result
        futures = [client.submit(run, *t, key=_task_key(t)) for t in tasks]
        from dask.distributed import as_completed

        for fut in as_completed(futures, loop=client.loop):
            result = _result(fut, address)
            fut.release()  # the cluster forgets it before the consumer writes it out
            yield result
    finally:
        pending = [f for f in futures if not f.done()]
        if pending:
            try:
                client.cancel(pending)
            except Exception:  # pragma: no cover - the scheduler went away
                pass
        client.close()


def _result(fut, address: str):
    """A shard's result; an exception raised by run_shard itself (a bug such as MismatchError)
    comes through unchanged, a failure of the cluster becomes a one-line GRMError."""
    from concurrent.futures import CancelledError

    try:
        from distributed.scheduler import KilledWorker
    except ImportError:  # pragma: no cover - moved in some future version
        KilledWorker = ()
    try:
        return fut.result()
    except ModuleNotFoundError as exc:
        if (exc.name or "").split(".")[0] != "atlas":
            raise
        raise GRMError(
            f"the Dask workers of {address} cannot import grm-atlas ({exc}): install the same grm-atlas on every worker"
        ) from None
    except (KilledWorker, CancelledError, OSError) as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        raise GRMError(f"the Dask cluster at {address} lost shard task {fut.key}: {type(exc).__name__}{': ' + msg if msg else ''}") from None


def _task_key(task: tuple) -> str:
    import uuid

    params, dof, index, count = task[:4]
    return f"grm-atlas-shard-{dof}-{index}-of-{count}-{uuid.uuid4().hex[:12]}"
