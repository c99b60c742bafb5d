"""`grm-atlas units`: the unit catalogue with gains derived by the solver; `--derive` derives the
atlas from the structural rules (atlas.derive) and compares it with the catalogue."""
from __future__ import annotations

import click

from .common import bounded, emit_json
from ..words import counted
from .output import Schema, field, fields_option, format_option, write_records


def _gain_text(gain) -> str:
    return gain if isinstance(gain, str) else "[[{}, {}], [{}, {}]]".format(*gain)


# one row per unit, from Unit.to_json(); a JU's gain is its 2x2 matrix
UNITS = Schema([
    field("name"), field("kind"), field("links"), field("provenance"), field("gain", flat=_gain_text),
    field("source"), field("thin"), field("gears"),
], default=["name", "kind", "links", "provenance", "gain"])


@click.command("units")
@format_option()
@fields_option(UNITS)
@click.option("--extended", is_flag=True, help="Include the extended units (IU-3y, IU-5y, TU-10y); with --derive: drop the rule 'the output y carries nothing'.")
@click.option("--derive", "derive_", is_flag=True, help="Derive the units from the structural rules (docs/THEORY.md section 8) and match them to the catalogue.")
@click.option("--max-links", type=bounded(2, 40), default=None, help="With --derive: most links of a derived IU/TU (default 5).")
@click.option("--jointed", is_flag=True, help="With --derive: also derive the jointed units (7 links, 2 DOF).")
def units_command(fmt, fields, extended, derive_, max_links, jointed):
    """List the units: links, forward gain (matrix for JUs) and provenance.

    With --derive it prints a report (--format table or json), not records."""
    from .. import units as catalogue

    if not derive_:
        if max_links is not None or jointed:
            raise click.UsageError("--max-links and --jointed need --derive")
        cols = UNITS.select(fields)
        write_records([u.to_json() for u in catalogue.units(extended=extended)], cols, fmt)
        return
    if fmt not in ("table", "json") or fields is not None:
        raise click.UsageError("--derive prints a report: use --format table or json, without --fields")
    from .. import derive as derivation

    kinds = ["IU", "TU"] + (["JU"] if jointed else [])
    results = [derivation.derive(k, max_links if k != "JU" else None, extended) for k in kinds]
    if fmt == "json":
        emit_json([r.to_json() for r in results])
        return
    for r in results:
        rules = "JU rules" if r.kind == "JU" else ("extended rules" if r.extended else "published rules")
        click.echo(f"{r.kind}, up to {r.max_links} links, {rules}: {counted(r.candidates, 'candidate gear set')}, "
                   f"{counted(len(r.derived), 'unit')} derived")
        click.echo("  matched: " + (", ".join(r.matched) or "none"))
        if r.missing:
            click.echo("  catalogue units not derived: " + ", ".join(r.missing))
        if not r.new:
            click.echo("  new: none")
            continue
        click.echo("  new:")
        for d in r.new:
            j = d.unit.to_json()
            click.echo(f"    {d.unit.name}  {d.unit.n_links} links  thin: {derivation.thin_text(d.unit)}"
                       f"  gears: {derivation.gears_text(d.unit)}  gain: {_gain_text(j['gain'])}")


COMMANDS = [units_command]
