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
    if example is not None:
        return load_example(example)
    if ref == "-" or os.path.exists(ref) or ref.lower().endswith(".json"):
        return read_grm(ref)
    if looks_like_key(ref):
        return lookup_key(ref, db)
    return read_grm(ref)  # "no such file: ..."


def looks_like_key(ref: str) -> bool:
    """A key or key prefix: hexadecimal, at least 4 digits."""
    return len(ref) >= 4 and all(c in "0123456789abcdef" for c in ref.lower())


def lookup_key(key: str, db: str | None = None) -> GRM:
    from ..store import atlas as A
    from ..store.db import open_store

    rec = A.by_prefix(open_store(db), key)
    return GRM.from_json(rec.graph)


def decomposition_units(grm: GRM):
    """The placements of the first decomposition of ``grm`` into units (for shading)."""
    from ..decompose import decompose

    decomps = decompose(grm, limit=1)
    if not decomps:
        raise GRMError("--units: this GRM has no decomposition into the catalogue's units")
    return list(_flatten(decomps[0].placements))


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
def draw_command(file, example, output, fmt, units, db):
    """Draw the GRM stored under KEY, or given in FILE (JSON; '-' reads stdin), in the paper's style.

    Primary links are solid circles in a row from the base, input links solid rectangles, other
    links hollow circles; turning pairs are thin lines labelled with their axis, gear pairs heavy
    lines."""
    if file is None and example is None:
        raise click.UsageError("give a KEY, a FILE (or '-' for stdin) or --example NAME")
    if file is not None and example is not None:
        raise click.UsageError("give a KEY or FILE, or --example NAME, not both")
    from ..draw import draw, output_format, render

    to_stdout = output == "-"
    if not to_stdout:
        output_format(output, fmt)  # a bad suffix fails before any work
    grm = resolve_grm(file, example, db)
    groups = decomposition_units(grm) if units else None
    if to_stdout:  # the drawing is the output: nothing else on stdout
        out = sys.stdout.buffer
        out.write(render(grm, fmt or "svg", units=groups))
        out.flush()
        return
    draw(grm, output, fmt=fmt, units=groups)
    click.echo(f"wrote {output}")


COMMANDS = [draw_command]
