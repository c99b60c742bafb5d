"""`grm-atlas report --out DIR [filters]`: a static HTML atlas to browse."""
from __future__ import annotations

from pathlib import Path

import click

from ..report import write_report
from ..store import atlas as A
from ..store.db import open_store
from .atlas_cmd import count_note, db_option, filter_options, make_filters, progress_bar, quiet_option


@click.command("report")
@click.option("--out", "out", required=True, type=click.Path(file_okay=False), help="Folder to write index.html and svg/ into.")
@filter_options
@db_option
@quiet_option
def report_command(out, dof, links, max_links, unit, jointed, jump_over, pattern, limit, db, quiet):
    """Write a self-contained HTML atlas (counts, one card per GRM, filters and search)."""
    f = make_filters(dof, links, max_links, unit, jointed, jump_over, pattern, limit)
    store = open_store(db)
    recs = [A.row_to_record(r) for r in A.query(store, f)]
    counts = A.counts(store)
    try:
        Path(out).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        from ..model import GRMError

        raise GRMError(f"cannot create --out folder {out}: {exc.strerror}") from None
    with progress_bar(len(recs), quiet, "drawing") as bar:
        n = write_report(Path(out), recs, counts, progress=bar.update)
    click.echo(f"wrote {count_note(store, f, n)} to {Path(out) / 'index.html'}")


COMMANDS = [report_command]
