"""`grm-atlas units`: the unit catalogue with gains derived by the solver; `--derive` derives the
atlas from the structural rules (atlas.derive) and compares it with the catalogue."""
from __future__ import annotations

import click

from .. import derive as derivation
from .. import units as catalogue
from .common import emit_json, format_option


def _gain_text(d: dict) -> str:
    return d["gain"] if isinstance(d["gain"], str) else "[[{}, {}], [{}, {}]]".format(*d["gain"])


@click.command("units")
@format_option(("table", "json"))
@click.option("--extended", is_flag=True, help="Include the extended units (IU-3y, IU-5y, TU-10y); with --derive: drop the rule 'the output y carries nothing'.")
@click.option("--derive", "derive_", is_flag=True, help="Derive the units from the structural rules (docs/THEORY.md section 8) and match them to the catalogue.")
@click.option("--max-links", type=int, default=None, help="With --derive: most links of a derived IU/TU (default 5).")
@click.option("--jointed", is_flag=True, help="With --derive: also derive the jointed units (7 links, 2 DOF).")
def units_command(fmt, extended, derive_, max_links, jointed):
    """List the units: links, forward gain (matrix for JUs) and provenance."""
    if not derive_:
        if max_links is not None or jointed:
            raise click.UsageError("--max-links and --jointed need --derive")
        _list(fmt, extended)
        return
    kinds = ["IU", "TU"] + (["JU"] if jointed else [])
    results = [derivation.derive(k, max_links if k != "JU" else None, extended) for k in kinds]
    if fmt == "json":
        emit_json([r.to_json() for r in results])
        return
    for r in results:
        rules = "JU rules" if r.kind == "JU" else ("extended rules" if r.extended else "published rules")
        click.echo(f"{r.kind}, up to {r.max_links} links, {rules}: {r.candidates} candidate gear sets, "
                   f"{len(r.derived)} units derived")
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
                       f"  gears: {derivation.gears_text(d.unit)}  gain: {_gain_text(j)}")


def _list(fmt, extended):
    us = catalogue.units(extended=extended)
    if fmt == "json":
        emit_json([u.to_json() for u in us])
        return
    rows = [("unit", "kind", "links", "provenance", "gain")]
    for u in us:
        rows.append((u.name, u.kind, str(u.n_links), u.provenance, _gain_text(u.to_json())))
    w = [max(len(r[i]) for r in rows) for i in range(4)]
    for r in rows:
        click.echo("  ".join(c.ljust(w[i]) for i, c in enumerate(r[:4])) + "  " + r[4])


COMMANDS = [units_command]
