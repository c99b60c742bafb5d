"""`grm-atlas draw KEY|FILE -o OUT.svg`: the graph of a GRM drawn in the paper's style."""
from __future__ import annotations

import os
import sys

import click

from ..model import GRM, GRMError, example_names, load_example
from .common import read_grm


def resolve_grm(ref: str | None, example: str | None = None, db: str | None = None) -> GRM:
    """The GRM a command argument names: ``--example NAME``, '-' (stdin), a JSON file, or an
    atlas key (a unique prefix is enough) looked up in the database."""
    return resolve(ref, example, db)[0]


def resolve(ref: str | None, example: str | None = None, db: str | None = None):
    """resolve_grm's GRM, and the atlas record when ``ref`` is a key (else None)."""
    if example is not None:
        return load_example(example), None
    if ref == "-" or os.path.exists(ref) or ref.lower().endswith(".json"):
        return read_grm(ref), None
    if looks_like_key(ref):
        rec = lookup_record(ref, db)
        return GRM.from_json(rec.graph), rec
    return read_grm(ref), None  # "no such file: ..."


def looks_like_key(ref: str) -> bool:
    """A key or key prefix: hexadecimal, at least 4 digits."""
    return len(ref) >= 4 and all(c in "0123456789abcdef" for c in ref.lower())


def lookup_record(key: str, db: str | None = None):
    from ..store import atlas as A
    from ..store.db import open_store

    return A.by_prefix(open_store(db), key)


def decomposition_units(grm: GRM, stored=()):
    """The placements of the first decomposition of ``grm`` into units (for shading); else those
    of the first of ``stored`` (an atlas record's decompositions: a derived unit set's units, such
    as JU-d1, are not the catalogue's)."""
    from ..decompose import decompose

    decomps = decompose(grm, limit=1)
    if decomps:
        return list(_flatten(decomps[0].placements))
    if stored:
        return [p for m in stored[0]["mtls"] for p in m["placements"]]
    raise GRMError("--units: this GRM has no decomposition into the catalogue's units")


def _flatten(placements):
    for p in placements:
        if isinstance(p, (list, tuple)) and not (len(p) == 2 and isinstance(p[0], str)):
            yield from _flatten(p)  # per-item tuples of placements, as in atlas.compose
        else:
            yield p


@click.command("draw")
@click.argument("file", metavar="KEY|FILE", type=str, required=False)
@click.option("--example", type=click.Choice(example_names()), help="Draw one of the paper's GRMs shipped with the package.")
@click.option("-o", "--output", "output", required=True, metavar="OUT", help="Output file: .svg, .png or .pdf; '-' writes to stdout.")
@click.option("--format", "fmt", type=click.Choice(["svg", "png", "pdf"]), default=None,
              help="Drawing format (default: OUT's suffix; svg for '-o -').")
@click.option("--units", "units", is_flag=True, help="Shade each unit of the GRM's decomposition.")
@click.option("--db", default=None, metavar="URL", help="Atlas to look KEY up in (default: $ATLAS_DB, else db/atlas.sqlite).")
@click.option("--design", "design", type=int, default=None, metavar="N",
              help="FILE is a saved `gears --format json`: draw its design of rank N (default 1) as a gear-train schematic (.svg).")
def draw_command(file, example, output, fmt, units, db, design):
    """Draw the GRM stored under KEY, or given in FILE (JSON; '-' reads stdin), in the paper's style.

    Primary links are solid circles in a row from the base, input links solid rectangles, other
    links hollow circles; turning pairs are thin lines labelled with their axis, gear pairs heavy
    lines.

    A FILE saved from `grm-atlas gears --format json` (it has a 'designs' key) is drawn as the
    functional representation of one design (--design N, default 1): frame, shafts, bearings,
    links as bars and the gears to scale (docs/GEARS.md)."""
    if file is None and example is None:
        raise click.UsageError("give a KEY, a FILE (or '-' for stdin) or --example NAME")
    if file is not None and example is not None:
        raise click.UsageError("give a KEY or FILE, or --example NAME, not both")
    from ..draw import draw, output_format, render

    saved = _saved_gears(file) if file is not None else None
    if saved is not None:
        _draw_saved_design(saved, design, output, units)
        return
    if design is not None:
        if file is not None and file != "-" and not os.path.exists(file):
            raise GRMError(f"no such file: {file}")
        raise GRMError("--design: FILE is not a saved `gears --format json` (it has no 'designs' key)")
    to_stdout = output == "-"
    if not to_stdout:
        output_format(output, fmt)  # a bad suffix fails before any work
    grm, rec = resolve(file, example, db)
    groups = decomposition_units(grm, rec.decompositions if rec is not None else ()) if units else None
    if to_stdout:  # the drawing is the output: nothing else on stdout
        out = sys.stdout.buffer
        out.write(render(grm, fmt or "svg", units=groups))
        out.flush()
        return
    draw(grm, output, fmt=fmt, units=groups)
    click.echo(f"wrote {output}")


def _saved_gears(ref: str):
    """The parsed JSON when FILE is a saved gears result (a 'designs' key), else None."""
    import json

    if ref == "-" or not os.path.isfile(ref):
        return None  # stdin and keys go the GRM way
    try:
        with open(ref, encoding="utf-8") as fh:
            obj = json.load(fh)
    except (OSError, UnicodeDecodeError, ValueError):
        return None  # read_grm names the problem
    return obj if isinstance(obj, dict) and "designs" in obj else None


def _draw_saved_design(obj: dict, rank, output: str, units: bool) -> None:
    from ..gears.schematic import draw_design_file

    if units:
        raise GRMError("--units draws a GRM's graph, not a saved gear-train design")
    if output != "-" and not output.lower().endswith(".svg"):
        raise GRMError(f"output {output}: a gear-train schematic is written as .svg")
    svg = draw_design_file(obj, 1 if rank is None else rank)
    if output == "-":
        click.echo(svg, nl=False)
        return
    try:
        with open(output, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(svg)
    except OSError as exc:
        raise GRMError(f"cannot write {output}: {exc.strerror or exc}") from None
    click.echo(f"wrote {output}")


COMMANDS = [draw_command]
