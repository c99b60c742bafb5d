"""`grm-atlas report --out DIR [filters]`: a static HTML atlas to browse."""
from __future__ import annotations

from pathlib import Path

import click

from ..report import write_report
from ..store import atlas as A
from .atlas_cmd import count_note, db_option, filter_options, make_filters, open_filtered, progress_bar, quiet_option


@click.command("report")
@click.option("--out", "out", required=True, type=click.Path(file_okay=False), help="Folder to write index.html, data.js and svg/ into.")
@click.option("--full-layout", is_flag=True, help="Draw with draw's full layout search (~8x slower) instead of the quick one.")
@click.option("--jobs", "-j", type=click.IntRange(min=1, max=256), default=1, show_default=True,
              help="Processes laying out the drawings (the output does not depend on it).")
@filter_options
@db_option
@quiet_option
def report_command(out, full_layout, jobs, dof, links, max_links, unit, jointed, jump_over, pattern, limit, db, quiet):
    """Write a self-contained HTML atlas (counts, cards loaded as you scroll, filters, pattern
    search, sorting, downloads, one anchor per GRM: index.html#KEY)."""
    f = make_filters(dof, links, max_links, unit, jointed, jump_over, pattern, limit)
    store = open_filtered(db, f)
    try:
        Path(out).parent.mkdir(parents=True, exist_ok=True)  # the report is written beside --out first
    except OSError as exc:
        from ..model import GRMError

        raise GRMError(f"cannot create --out folder {out}: {exc.strerror}") from None
    recs = (A.row_to_record(r) for r in A.query(store, f))  # streamed: the atlas is never all in memory
    with progress_bar(A.count(store, f), quiet, "drawing") as bar:
        n = write_report(Path(out), _ticking(recs, bar), full_layout=full_layout, jobs=jobs)
    click.echo(f"wrote {count_note(store, f, n)} to {Path(out) / 'index.html'}")


def _ticking(items, bar):
    for it in items:
        yield it
        bar.update(1)

COMMANDS = [report_command]
