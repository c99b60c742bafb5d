"""`grm-atlas report --out DIR [filters]`: a static HTML atlas to browse."""
from __future__ import annotations

from pathlib import Path

import click

from ..model import GRMError
from ..report import write_report
from ..store import atlas as A
from .atlas_cmd import count_note, db_option, filter_options, make_filters, open_filtered, progress_bar, quiet_option


@click.command("report")
@click.option("--out", "out", required=True, type=click.Path(file_okay=False), help="Folder to write index.html, data.js and svg/ into.")
@click.option("--full-layout", is_flag=True, help="Draw with draw's full layout search (~8x slower) instead of the quick one.")
@click.option("--jobs", "-j", type=click.IntRange(min=1, max=256), default=1, show_default=True,
              help="Processes laying out the drawings (the output does not depend on it).")
@click.option("--design", "designs", multiple=True, metavar="SAVED.json[#N]",
              help="Show the 3D models of a saved `gears --format json` on its GRM's card: every design, "
                   "or design N with #N (repeatable; needs pip install 'grm-atlas[cad]'). A GRM the filters "
                   "leave out is added; one missing from the atlas is an error.")
@filter_options
@db_option
@quiet_option
def report_command(out, full_layout, jobs, designs, dof, links, max_links, unit, jointed, jump_over, pattern, limit, db, quiet):
    """Write a self-contained HTML atlas (counts, cards loaded as you scroll, filters, pattern
    search, sorting, downloads, one anchor per GRM: index.html#KEY)."""
    from ..view3d import build_models, read_designs

    f = make_filters(dof, links, max_links, unit, jointed, jump_over, pattern, limit)
    store = open_filtered(db, f)
    refs = read_designs(designs)
    design_recs = {}  # key -> record: each design's GRM must be in the atlas
    for ref in refs:
        if ref.key not in design_recs:
            try:
                design_recs[ref.key] = A.by_prefix(store, ref.key)
            except GRMError:
                raise GRMError(f"--design {ref.source}: its GRM {ref.key} is not in the atlas "
                               f"(enumerate its DOF and links first)") from None
    with progress_bar(len(refs), quiet or not refs, "3D models") as bar:
        models = build_models(refs, progress=lambda ref: bar.update(1))
    try:
        Path(out).parent.mkdir(parents=True, exist_ok=True)  # the report is written beside --out first
    except OSError as exc:
        raise GRMError(f"cannot create --out folder {out}: {exc.strerror}") from None
    recs = (A.row_to_record(r) for r in A.query(store, f))  # streamed: the atlas is never all in memory
    added: list = []
    with progress_bar(A.count(store, f) + len(design_recs), quiet, "drawing") as bar:
        n = write_report(Path(out), _ticking(_with_designs(recs, design_recs, added, bar), bar),
                         full_layout=full_layout, jobs=jobs, models=models)
    more = f" (+{len(added)} of --design)" if added else ""
    shown = f"; {len(models)} 3D model{'s' if len(models) != 1 else ''}" if models else ""
    click.echo(f"wrote {count_note(store, f, n - len(added))}{more}{shown} to {Path(out) / 'index.html'}")


def _with_designs(recs, design_recs: dict, added: list, bar):
    """The filtered records, then those of --design GRMs the filters left out (added to
    ``added``); one tick per --design GRM either way."""
    seen = set()
    for rec in recs:
        seen.add(rec.key)
        yield rec
    for key, rec in design_recs.items():
        if key in seen:
            bar.update(1)
        else:
            added.append(key)
            yield rec


def _ticking(items, bar):
    for it in items:
        yield it
        bar.update(1)

COMMANDS = [report_command]
