"""Atlas commands: enumerate, counts, list, show, export, verify (all over atlas.store)."""
from __future__ import annotations

import os
import signal
import sys
import time

import click

from ..model import GRMError
from ..words import counted
from .common import MAX_LIMIT, bounded, emit_json
from .output import Column, Schema, field, fields_option, format_option, n_of_m, write_records

from ..lazy import lazy_attr, lazy_module
from ..runtime import fewer_collections
from ..store.signals import _restore_in_child

# The store (SQLAlchemy) is imported when first used: enumerate starts its workers before that
A = lazy_module("atlas.store.atlas")
open_store = lazy_attr("atlas.store.db", "open_store")

# The heavy modules (sympy, networkx, the enumerator) are imported inside the commands that use
# them, so that `grm-atlas counts` loads the store only (atlas.cli.main loads commands lazily).

# ------------------------------------------------------------------ shared options


def db_option(f):
    return click.option(
        "--db", "db", default=None, metavar="URL",
        help="SQLAlchemy URL or SQLite path of the atlas (default: $ATLAS_DB, else db/atlas.sqlite).",
    )(f)


def quiet_option(f):
    return click.option("--quiet", "-q", is_flag=True, help="No progress bar on stderr.")(f)


# the links of an atlas GRM: enumerate builds 2..40, so --links and --max-links take that range in
# every command (a filter outside it could only find nothing)
MIN_LINKS, MAX_LINKS = 2, 40
LINKS = bounded(MIN_LINKS, MAX_LINKS)


def filter_options(f):
    opts = [
        click.option("--dof", "dof", default=None, metavar="N|N-M", help="Degrees of freedom."),
        click.option("--links", type=LINKS, default=None, help="Exactly this many links."),
        click.option("--max-links", type=LINKS, default=None, help="At most this many links."),
        click.option("--unit", default=None, metavar="NAME", help="Uses this unit in some decomposition (e.g. JU-3)."),
        click.option("--jointed/--disjointed", "jointed", default=None, help="Only jointed (or only disjointed) GRMs."),
        click.option("--jump-over/--no-jump-over", "jump_over", default=None, help="Only jump-over capable (or not)."),
        click.option("--pattern", default=None, metavar="P",
                     help="Structure-matrix pattern, e.g. 'x x x / 0 * x / 0 x 0'. A 0 matches structural zeros only; "
                          "`design --pattern` also finds the entries that gear-ratio conditions make zero."),
        click.option("--limit", type=bounded(1, MAX_LIMIT), default=None,
                     help="At most this many GRMs (the count line says N of M when it cuts)."),
    ]
    for o in reversed(opts):
        f = o(f)
    return f


def make_filters(dof, links, max_links, unit, jointed, jump_over, pattern, limit):
    """The store's Filters of the filter options (atlas.api.filters)."""
    from ..api import filters

    return filters(dof, links, max_links, unit, jointed, jump_over, pattern, limit, check_unit=False)


def open_filtered(db, f):
    """The atlas of --db, once --unit names a unit of the catalogue or of this atlas (a derived
    unit set's JU-d1 is known only from the atlas's own units table)."""
    store = open_store(db)
    if f.unit is not None:
        from .. import units as catalogue

        catalogue.get(f.unit)  # unknown unit name: a clear error
    return store


def coverage_notes(store, dofs, links: int | None = None) -> list[str]:
    """What the atlas lacks to answer for these DOFs (up to ``links`` links): a DOF no finished
    enumeration covers, or one covered only to fewer links. Each says how to build it."""
    have = A.max_links_by_dof(store)
    out = []
    for d in dofs:
        h = have.get(d)
        if h is None:
            out.append(f"the atlas holds no complete {d}-DOF enumeration: run "
                       f"`grm-atlas enumerate --dof {d} --max-links {links or d + 6}`")
        elif links is not None and links > h:
            out.append(f"the atlas holds {d}-DOF GRMs only up to {h} links: run "
                       f"`grm-atlas enumerate --dof {d} --max-links {links}` to search up to {links}")
    return out


def echo_notes(notes) -> None:
    for n in notes:
        click.echo(f"grm-atlas: note: {n}", err=True)


class NullBar:
    def __enter__(self):
        return self

    def __exit__(self, *a):
        return False

    def update(self, n):
        pass


def progress_bar(length, quiet, label):
    if quiet:
        return NullBar()
    return click.progressbar(length=length, label=label, file=sys.stderr, show_pos=True)


# ------------------------------------------------------------------ enumerate


class _Terminated(Exception):
    pass


_MAIN_PID: int | None = None
# signals received while enumerate runs: the handler raises at once, and the loop checks this
# too, because an exception raised inside a weakref callback or __del__ is printed and dropped
_STOP: list[int] = []
# from the first signal, the command has this long to end before the watchdog ends the process
STOP_DEADLINE = 1.6


_RAISED: list[float] = []  # when the handler raised (or set the raise for the next safe line)


def _raise_for(signum, frame):
    """Stop the main process's work: raise KeyboardInterrupt (SIGINT) or _Terminated (SIGTERM),
    once (a second Ctrl-C must not cut the unwinding short), again only if the first seems lost.

    Only where an exception propagates as raised: in the project's own code, or while the main
    thread waits for the workers. A handler runs wherever the interpreter is, and an exception
    raised in a library's code that a C extension called back (pynauty reading an attribute of
    its Graph), in an at-fork hook or in a __del__ is dropped or turned into another error. Then
    the raise waits, through a trace function, for the next line of the project's own code."""
    now = time.monotonic()
    if not _STOP:
        _start_watchdog()
    _STOP.append(signum)
    if _RAISED and now - _RAISED[-1] < 0.3:
        return
    _RAISED.append(now)
    exc = _Terminated if signum == signal.SIGTERM else KeyboardInterrupt
    if frame is None or _safe(frame):
        raise exc()

    def tracer(f, event, arg):
        if os.getpid() != _MAIN_PID:  # a worker forked meanwhile inherited the trace function
            sys.settrace(None)
            return None
        if event in ("call", "line") and _safe(f):
            sys.settrace(None)
            raise exc()
        return tracer

    f = frame
    while f is not None:  # the frames running now, and (settrace) those they call
        f.f_trace = tracer
        f = f.f_back
    sys.settrace(tracer)


def _safe(frame) -> bool:
    """Whether an exception raised in this frame reaches its callers as it is."""
    code = frame.f_code
    if code in _UNSAFE or code.co_name == "__del__":
        return False
    mod = frame.f_globals.get("__name__", "")
    if mod.startswith("atlas."):
        return True
    # the main thread waiting for a worker's result (Pool.imap_unordered, Dask's as_completed),
    # not for a thread that multiprocessing starts: raised in Pool.__init__, the exception leaves
    # a pool that nobody terminates, whose own thread forks new workers for the ones killed
    if mod != "threading" or code.co_name != "wait":
        return False
    f = frame.f_back
    while f is not None and f.f_globals.get("__name__", "") == "threading":
        f = f.f_back
    return f is None or not f.f_globals.get("__name__", "").startswith("multiprocessing")


def _before_fork():
    if os.getpid() == _MAIN_PID:
        import threading

        # the death signal follows the forking thread: only for forks from the main thread (the
        # pool's own thread, which also forks workers, ends before them)
        prctl = _prctl() if threading.current_thread() is threading.main_thread() else None
        line = _LIFELINE[0] if _LIFELINE and _LIFELINE[0][0] == os.getpid() else None
        _FORK[threading.get_ident()] = (os.getpid(), prctl, line)


def _after_fork_in_parent():
    if _FORK:
        import threading

        _FORK.pop(threading.get_ident(), None)


# by forking thread (two threads of the main process may fork at once): (pid, prctl or None,
# lifeline) of the main process while it forks
_FORK: dict = {}
_LIFELINE: list = []  # (pid, read fd, write fd) of the main process's lifeline pipe
# a process forked by the main process checks this often that the main process is still its parent
LIFELINE_POLL = 0.5
_DONE: list = []  # the run marked done by this process's enumerate, once it is
_RECORDED: list = []  # the run this process's enumerate started, once its row is stored
AFTER_DONE = "grm-atlas: interrupted after the run had finished; the atlas is complete for it"


def interrupted_after_done() -> bool:
    """Whether a Ctrl-C that reached the CLI group (as click's Abort) came once this process's
    enumerate had marked its run done: the group then says so instead of 'aborted'."""
    return bool(_DONE)


def _prctl():
    """libc's prctl on Linux (to tie a worker's life to the main process), else None."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        import ctypes

        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):  # pragma: no cover
        return None


def _on_term(signum, frame):
    if os.getpid() != _MAIN_PID:
        # a forked worker inherited this handler: die as SIGTERM says (the pool's terminate()
        # sends it; an exception raised here would leave the worker, and the pool, hanging)
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
        return
    _raise_for(signum, frame)


def _check_stop():
    if _STOP:
        raise _Terminated() if _STOP[0] == signal.SIGTERM else KeyboardInterrupt()


def _kill_children():
    """Worker processes still alive (a pool cut short while it was starting them)."""
    import multiprocessing

    for ch in multiprocessing.active_children():
        ch.kill()


def _start_watchdog():
    """The guarantee that a stop signal ends the process within about 2 s: if the orderly way
    (mark the run, stop the workers, exit 130) has not finished by STOP_DEADLINE, end the worker
    processes and the process itself. Every committed transaction is whole (SQLite and
    PostgreSQL commit atomically); the run then stays `running`, and the next enumerate marks it
    interrupted."""
    import threading

    def fire():
        try:
            _kill_children()
            sys.stderr.write(_forced_stop_message() + "\n")
            sys.stderr.flush()
        finally:
            os._exit(130)

    t = threading.Timer(STOP_DEADLINE, fire)
    t.daemon = True
    t.start()


def _forced_stop_message() -> str:
    if not _RECORDED:  # the database may not even be open yet: nothing of this run is stored
        return NOT_RECORDED
    return ("grm-atlas: interrupted; stopped forcibly; what was written is whole; "
            "run the same command again to complete it")


NOT_RECORDED = ("grm-atlas: interrupted before the run was recorded; no GRM was written; "
                "run the same command again to complete it")


def _after_fork_in_child():
    """A process forked by the main process (by any of its threads) ends when the main process
    ends (_follow_main; at once by PR_SET_PDEATHSIG if its main thread forked it). A worker
    process forked while enumerate runs gets SIGTERM's default action and ignores SIGINT. A
    Python-level handler in a pool worker can lose the signal (it arrives just before the worker
    blocks on the task queue's lock, and the handler never runs), and Pool.terminate() then
    waits for that worker for ever."""
    import threading

    fork = _FORK.pop(threading.get_ident(), None)  # the forking thread goes on in the child
    _FORK.clear()
    stopping = False
    if fork is not None:
        # a process forked by the main process dies with it, however that ends (SIGKILL
        # included): else an orphan holds the output pipes open and waits for a task for ever,
        # e.g. a worker that the pool's thread forked for one the watchdog killed, blocked on
        # the task queue's lock that the killed one held
        pid, prctl, line = fork
        _LIFELINE.clear()
        if line is not None:
            os.close(line[2])  # the main process must be the only holder of the write end
        if prctl is not None:
            prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG: at once, from the kernel
        if os.getppid() != pid:  # the main process is already gone
            os._exit(1)
        _follow_main(pid, line[1] if line is not None else None)
        stopping = bool(_STOP)
    try:
        term = signal.getsignal(signal.SIGTERM)
        # forked while the main process stops (SIGTERM ignored there): Pool.terminate() sends it
        if term is _on_term or term is _after_done or (stopping and term == signal.SIG_IGN):
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
        if signal.getsignal(signal.SIGINT) in (_on_int, _after_done):
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C: the main process stops the workers
    except (ValueError, OSError):  # pragma: no cover
        pass


def _lifeline():
    """The main process's lifeline pipe, made once per process before it forks. Nothing is ever
    written to it, and each forked process closes its copy of the write end at once, so the read
    end reaches end-of-file the moment the main process ends, however it ends."""
    if not _LIFELINE or _LIFELINE[0][0] != os.getpid():
        _LIFELINE.clear()
        r, w = os.pipe()
        _LIFELINE.append((os.getpid(), r, w))


def _follow_main(pid: int, fd: int | None) -> None:
    """In a process that the main process forked (from any of its threads): a thread that
    ends this process when the main process has ended (the lifeline pipe's end-of-file, or a new
    parent: the pipe alone misses it if a process forked without these hooks holds the write
    end). It waits in poll(): no CPU in between."""
    import _thread
    import select

    def watch():
        p = select.poll()
        if fd is not None:
            p.register(fd, select.POLLIN)
        while True:
            if p.poll(LIFELINE_POLL * 1000) or os.getppid() != pid:
                os._exit(1)

    # a bare thread: threading's start() would wait until it runs, a delay for each new worker
    # on a loaded machine (and nothing waits for it at exit)
    _thread.start_new_thread(watch, ())


if hasattr(os, "register_at_fork"):
    os.register_at_fork(before=_before_fork, after_in_parent=_after_fork_in_parent, after_in_child=_after_fork_in_child)


def _set_signal(signum, handler):
    """signal.signal, or nothing where signals cannot be set (not the main thread)."""
    try:
        return signal.signal(signum, handler)
    except (ValueError, TypeError):
        return None


def _on_int(signum, frame):
    if os.getpid() != _MAIN_PID:
        return  # workers ignore Ctrl-C: the main process stops them
    _raise_for(signum, frame)


# code where a raise would be dropped (at-fork hooks, the watchdog's thread), or would leave
# process-wide state half restored (the collector's settings: fewer_collections' depth counter
# stayed above 0 when a deferred raise landed in its exit, and later uses in the process did nothing)
_UNSAFE = {f.__code__ for f in (_before_fork, _after_fork_in_parent, _after_fork_in_child, _prctl, _lifeline, _follow_main, _kill_children,
                                 _start_watchdog, _restore_in_child, fewer_collections.__wrapped__)}


def _owns_process() -> bool:
    """Whether the command runs as the process's own program (not inside another one, e.g. a
    test's CliRunner, whose streams replace the standard ones)."""
    return sys.stdout is sys.__stdout__ and sys.stderr is sys.__stderr__


def _after_done(signum, frame):
    """A stop signal once the run is marked done and the command is ending: say so, exit 130."""
    if os.getpid() != _MAIN_PID:
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
        return
    sys.stderr.write(AFTER_DONE + "\n")
    sys.stderr.flush()
    os._exit(130)


def _end_interrupted(store, run_id, stats, parts, done: bool, keys=()) -> None:
    """After SIGINT / SIGTERM: mark the run, stop the workers, say so, exit 130. Write
    transactions defer the signals (Store.session), so nothing is half-written here; the mark
    waits at most 1 s for another writer, else the run stays `running` for the next run to mark."""
    _set_signal(signal.SIGTERM, signal.SIG_IGN)  # a second signal must not cut the bookkeeping short
    _set_signal(signal.SIGINT, signal.SIG_IGN)
    marked = done
    if run_id is not None and not done:
        written = {}
        try:
            # what the run wrote, counted in the atlas: the workers' statistics know nothing of the store
            written = A.run_written(store, run_id, keys)
        except GRMError:
            pass
        try:
            A.finish_run(store, run_id, "interrupted", {**stats.to_json(), **written}, timeout=1.0)
            marked = True
        except GRMError:
            pass
    if parts is not None:
        parts.close()  # a suspended local pool: terminate its workers now, not at exit
    if done:
        msg = AFTER_DONE
    elif run_id is None:  # (the workers start before the store is opened)
        msg = NOT_RECORDED
    elif marked:
        msg = "grm-atlas: interrupted; what was written is whole; run the same command again to complete it"
    else:
        msg = ("grm-atlas: interrupted; what was written is whole, but another process holds the database, so "
               "the run stays 'running'; run the same command again to complete it")
    click.echo(msg, err=True)
    sys.stdout.flush()
    sys.stderr.flush()
    _kill_children()
    if _owns_process():
        # the command owns the process (it is not run inside another program, e.g. a test's
        # CliRunner): everything is committed and the workers are stopped, so skip the
        # interpreter's teardown, which alone can take most of the 2 s on a loaded machine
        os._exit(130)
    sys.exit(130)


@click.command("enumerate")
@click.option("--dof", "dof", required=True, metavar="N|N-M", help="Degrees of freedom (a number or a range).")
@click.option("--max-links", type=LINKS, required=True, help="Largest number of links.")
@click.option("--units", "unit_set", type=click.Choice(["published", "extended", "derived", "derived-extended"]), default="published", show_default=True,
              help="Unit set: the published tables, with the extended units, or derived from the rules.")
@click.option("--jointed", type=click.Choice(["any", "none", "only"]), default="any", show_default=True,  # enumerate.JOINTED_CHOICES
              help="Keep all GRMs, only disjointed (none) or only jointed ones.")
@click.option("--jobs", "-j", type=bounded(1, 256), default=1, show_default=True, help="Worker processes.")
@click.option("--scheduler", default=None, metavar="ADDRESS", help="Run the shards on a Dask scheduler (tcp://host:port).")
@click.option("--shards", type=bounded(1, 100000), default=None, metavar="K",
              help="Shard tasks per DOF (default: 8, or 9 x jobs; the last quarter half the size); the atlas does not depend on it.")
@db_option
@quiet_option
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True)
def enumerate_command(dof, max_links, unit_set, jointed, jobs, scheduler, shards, db, quiet, fmt):
    """Enumerate every GRM up to --max-links links and store it in the atlas (new ones only).

    SIGINT (Ctrl-C) and SIGTERM end it within about 2 s with exit status 130 and the run marked
    interrupted; every transaction is whole, and running the same command again completes it."""
    from ..api import Enumeration
    from ..enumerate import Params, parse_dof

    params = Params(parse_dof(dof), max_links, unit_set, jointed)
    global _MAIN_PID
    _MAIN_PID = os.getpid()
    for state in (_STOP, _RAISED, _FORK, _DONE, _RECORDED):
        state.clear()
    _lifeline()  # before the first fork
    # installed before the database is opened: from here on a signal always ends in exit 130
    old_term = _set_signal(signal.SIGTERM, _on_term)
    old_int = _set_signal(signal.SIGINT, _on_int)
    run = Enumeration(params, jobs, shards, scheduler, db)
    try:
        # the workers fork inside: they inherit its frozen heap, and their shards run nested in it
        with fewer_collections():
            run.start()
            with progress_bar(run.total, quiet, f"enumerating {dof} DOF, <= {max_links} links") as bar:
                for _ in run.shards():
                    bar.update(1)
                    _check_stop()
        run.write_held()
        _check_stop()
        summary = run.finish()
        _DONE.append(run.run_id)
        elapsed = run.elapsed
        if fmt == "json":
            emit_json(summary)
        else:
            click.echo(
                f"{counted(summary['cut_repeated_input'] + summary['cut_singular'], 'multiset')} cut while generated "
                f"({summary['cut_repeated_input']} repeat a direct drive, {summary['cut_singular']} structurally singular); "
                f"{counted(summary['candidates'], 'candidate')}, {summary['invalid_singular']} singular, "
                f"{summary['invalid_repeated_input']} with a repeated input, {counted(summary['duplicates_removed'], 'duplicate')} removed: "
                f"{counted(summary['distinct'], 'distinct GRM')} ({summary['new']} new, {summary['already_present']} already present) "
                f"in {elapsed:.1f} s -> {summary['database']}"
            )
    except (KeyboardInterrupt, _Terminated):
        _end_interrupted(run.store, run.run_id, run.stats, run.parts, run.status == "done", run.keys)
    finally:
        try:
            if run.status == "failed" and run.parts is not None:
                run.parts.close()  # workers started before an error (e.g. a database that cannot be opened)
            if not _STOP:  # after a stop signal they stay ignored until the process has exited
                if run.status == "failed" and run.run_id is not None:
                    try:
                        A.finish_run(run.store, run.run_id, "failed", None, timeout=5.0)
                    except Exception:
                        pass
                if run.status == "done" and _owns_process():
                    # the process ends next: a signal from here on finds the run complete (with
                    # the old handlers back, a Ctrl-C now would end as an unexplained "aborted")
                    _set_signal(signal.SIGTERM, _after_done)
                    _set_signal(signal.SIGINT, _after_done)
                else:
                    _set_signal(signal.SIGTERM, old_term)
                    _set_signal(signal.SIGINT, old_int)
        except (KeyboardInterrupt, _Terminated):  # a stop signal while this block ran
            _end_interrupted(run.store, run.run_id, run.stats, run.parts, run.status == "done", run.keys)


# ------------------------------------------------------------------ counts

COUNT_SUMS = ("total", "disjointed", "jointed", "jump_over_capable")
COUNTS = Schema([field(c) for c in ("dof", "links") + COUNT_SUMS])


@click.command("counts")
@db_option
@format_option()
@fields_option(COUNTS)
def counts_command(db, fmt, fields):
    """Table of the atlas: GRMs per DOF and number of links (total, disjointed, jointed, jump-over capable)."""
    from ..api import open_atlas

    atlas = open_atlas(db)
    warn_incomplete(atlas.store)
    rows = atlas.counts()
    cols = COUNTS.select(fields)
    write_records(rows, cols, fmt, footer=counts_footer(rows, [c.name for c in cols]))


def counts_footer(rows, names) -> list[str]:
    """The table's last row: 'all' under dof (or links), the sums under the count columns."""
    label = next((n for n in names if n in ("dof", "links")), None)
    return ["all" if n == label else (str(sum(r[n] for r in rows)) if n in COUNT_SUMS else "") for n in names]


# ------------------------------------------------------------------ list / export


# list: one row per GRM; the record is an atlas.enumerate.GRMRecord
LIST = Schema([
    Column("key", lambda r: r.key),
    Column("dof", lambda r: r.dof),
    Column("links", lambda r: r.links),
    Column("gear_pairs", lambda r: r.gear_pairs),
    Column("jointed", lambda r: r.jointed),
    Column("jump_over_capable", lambda r: r.jump_over_capable),
    Column("pattern", lambda r: r.pattern),
    Column("units", lambda r: r.unit_names),
    Column("decompositions", lambda r: [d["text"] for d in r.decompositions], join=" | "),
    Column("structure_matrix", lambda r: r.structure_matrix),
], default=["key", "dof", "links", "gear_pairs", "jointed", "jump_over_capable", "pattern", "units"])


def count_note(store, f, shown: int, noun: str = "GRM") -> str:
    """'N GRMs', or 'N of M GRMs' when --limit cut the list (M counted without the limit)."""
    from ..store import atlas as A

    if f.limit is None or shown < f.limit:
        return n_of_m(shown, shown, noun)
    return n_of_m(shown, A.count(store, f), noun)


@click.command("list")
@filter_options
@db_option
@format_option()
@fields_option(LIST)
def list_command(dof, links, max_links, unit, jointed, jump_over, pattern, limit, db, fmt, fields):
    """List GRMs of the atlas that pass the filters."""
    from ..api import open_atlas

    f = make_filters(dof, links, max_links, unit, jointed, jump_over, pattern, limit)
    cols = LIST.select(fields)
    atlas = open_atlas(db)
    if f.unit is not None:
        from .. import units as catalogue

        catalogue.get(f.unit)  # after the atlas is open: its own units (JU-d1) are known
    warn_incomplete(atlas.store)
    echo_notes(coverage_notes(atlas.store, f.dof or (), links or max_links))
    if f.pattern is not None and any("0" in row for row in f.pattern.rows):
        echo_notes([f"--pattern matches structural zeros only: `grm-atlas design --pattern '{f.pattern}'` also "
                    "finds the GRMs whose entries gear-ratio conditions make zero"])
    n = write_records((g.record for g in atlas.query(f)), cols, fmt)
    click.echo(count_note(atlas.store, f, n), err=True)


def export_object(rec) -> dict:
    return {
        "key": rec.key,
        "dof": rec.dof,
        "links": rec.links,
        "jointed": rec.jointed,
        "jump_over_capable": rec.jump_over_capable,
        "pattern": rec.pattern,
        "units": rec.unit_names,
        "graph": rec.graph,
        "structure_matrix": rec.structure_matrix,
        "decompositions": rec.decompositions,
        "jump_over": rec.jump_over,
    }


# export: every field of export_object; table/csv/tsv show decompositions and jump-over conditions
# as text joined by ' | ' (the JSON formats keep the whole objects)
EXPORT = Schema([
    field("key"), field("dof"), field("links"), field("jointed"), field("jump_over_capable"), field("pattern"),
    field("units"), field("graph"), field("structure_matrix"),
    field("decompositions", flat=lambda ds: " | ".join(d["text"] for d in ds)),
    field("jump_over", flat=lambda js: " | ".join(j["condition"] for j in js)),
], sort_keys=True)


# atlas.interchange.FORMATS, named here so that loading this module does not load networkx
# (tests/test_interchange.py checks that the two agree)
GRAPH_FORMATS = ("graphml", "gml", "dot", "graph6")


@click.command("export")
@filter_options
@db_option
@format_option(default="json", after=GRAPH_FORMATS)
@fields_option(EXPORT)
def export_command(dof, links, max_links, unit, jointed, jump_over, pattern, limit, db, fmt, fields):
    """Export GRMs (graph in canonical numbering, structure matrix, decompositions, jump-over).

    graphml, gml, dot and graph6 write the underlying graphs instead of records (docs/BROWSE.md)."""
    from ..store import atlas as A

    f = make_filters(dof, links, max_links, unit, jointed, jump_over, pattern, limit)
    store = open_filtered(db, f)
    if fmt in GRAPH_FORMATS:
        import json

        from ..interchange import write as write_graphs
        from ..model import GRM

        if fields:
            raise GRMError(f"--fields goes with the record formats, not --format {fmt}")
        from .output import HeldOutput

        held = HeldOutput(sys.stdout)
        n = write_graphs(fmt, ((row.key, GRM.from_json(json.loads(row.graph))) for row in A.query(store, f)), held)
        held.release()
        sys.stdout.flush()
    else:
        n = write_records((export_object(A.row_to_record(r)) for r in A.query(store, f)), EXPORT.select(fields), fmt)
    if f.limit is not None and n == f.limit:  # silent otherwise: the output is the data
        click.echo(f"exported {count_note(store, f, n)}", err=True)


# ------------------------------------------------------------------ show


@click.command("show")
@click.argument("key")
@db_option
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True)
def show_command(key, db, fmt):
    """One GRM by key (a unique prefix is enough): graph, decompositions, A (and LaTeX), jump-over."""
    from ..api import open_atlas

    rec = open_atlas(db)[key].record
    if fmt == "json":
        obj = export_object(rec)
        obj["gear_pairs"] = rec.gear_pairs  # (as list and analyze give it; the graph lists the pairs)
        obj["latex"] = latex_matrix(rec.structure_matrix)
        emit_json(obj)
        return
    g = rec.graph
    click.echo(f"GRM {rec.key}: {rec.dof} DOF, {rec.links} links, {counted(rec.gear_pairs, 'gear pair')}, "
               f"{'jointed' if rec.jointed else 'disjointed'}{', jump-over capable' if rec.jump_over_capable else ''}")
    click.echo(f"primary chain: {g['primary']}   inputs (columns): {g['inputs']}")
    click.echo("turning pairs: " + ", ".join(f"{a}-{b} ({lab})" for a, b, lab in g["turning_pairs"]))
    click.echo("gear pairs:    " + ", ".join(f"[{j}, {k}] e_{k}_{j}" for j, k in g["gear_pairs"]))
    click.echo(f"decompositions ({len(rec.decompositions)}):")
    for i, d in enumerate(rec.decompositions, 1):
        click.echo(f"  {i}. {d['text']}")
        for m in d["mtls"]:
            for p in m["placements"]:
                links = ", ".join(f"{k}={v}" for k, v in sorted(p["links"].items()))
                click.echo(f"       {p['unit']} on link {p['link']}: {links}")
    from ..analysis import pretty_matrix

    click.echo("structure matrix A (rows joints, columns inputs):")
    click.echo(pretty_matrix(rec.structure_matrix))
    click.echo("LaTeX: " + latex_matrix(rec.structure_matrix))
    if rec.jump_over:
        click.echo("jump-over:")
        for j in rec.jump_over:
            side = "; ".join(j.get("side_conditions", []))
            click.echo(f"  joint {j['joint']}, input {j['input']}: {j['condition']}" + (f"  (with {side})" if side else ""))
    else:
        click.echo("jump-over: none")


def latex_matrix(rows) -> str:
    from ..ratfun import matrix_latex

    return matrix_latex(rows)


# ------------------------------------------------------------------ verify


def warn_incomplete(store) -> None:
    """A warning on stderr when the atlas holds an interrupted (or still running) run."""
    msg = A.incomplete_warning(store)
    if msg:
        click.echo(msg, err=True)


@click.command("verify")
@filter_options
@db_option
@quiet_option
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True)
def verify_command(dof, links, max_links, unit, jointed, jump_over, pattern, limit, db, quiet, fmt):
    """Re-derive everything stored and compare; exit 1 on any difference.

    Per GRM: the key from the graph, the matrix (Tsai's solution, each decomposition's unit-by-unit
    evaluation, entry classes), each decomposition (recomposed: the same GRM and link mapping),
    no decomposition missing for the finished runs that cover it, the jointed and jump-over flags
    and records. Without filters also each finished run's counts. Joints and inputs are numbered
    as in the paper: joint 2, input 5 (the input link)."""
    from ..store.verify import verify_atlas

    f = make_filters(dof, links, max_links, unit, jointed, jump_over, pattern, limit)
    store = open_filtered(db, f)
    warn_incomplete(store)
    with progress_bar(A.count(store, f), quiet, "verifying") as bar:
        rep = verify_atlas(store, f, bar.update)
    problems, n = rep.problems, rep.checked
    if fmt == "json":
        emit_json({"checked": n, "problems": problems, "ok": not problems})
    else:
        for p in problems:
            click.echo(p)
        click.echo(f"verified {counted(n, 'GRM')}: {'everything stored re-derives' if not problems else f'{len(problems)} with differences'}")
    if problems:
        sys.exit(1)


COMMANDS = [enumerate_command, counts_command, list_command, show_command, export_command, verify_command]
