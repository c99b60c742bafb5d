"""`grm-atlas design` (GRMs realising a structure-matrix pattern) and `grm-atlas evaluate`
(numeric A, torques and jump-over conditions for given gear ratios)."""
from __future__ import annotations

import os

import click

from ..exprs import NUMBER_HELP, shown
from ..model import GRMError, example_names, load_example
from ..words import counted
from .atlas_cmd import LINKS, db_option
from .common import MAX_LIMIT, bounded, emit_json, read_grm
from .output import Schema, field, fields_option, format_option, n_of_m, write_records

DECOMPOSITIONS_SHOWN = 3  # per match, in the text format

# one row per match, from design.Match.to_json()
DESIGN = Schema([
    field("key"), field("dof"), field("links"), field("jointed"), field("columns"),
    field("conditions", join="; "), field("side_conditions", join="; "),
    field("decompositions", join=" | "), field("jump_over"),
], default=["key", "dof", "links", "jointed", "columns", "conditions", "side_conditions"])


@click.command("design")
@click.option("--pattern", required=True, metavar="P", help="Target pattern, e.g. 'x x x / 0 0 x / 0 x 0'.")
@click.option("--max-links", type=LINKS, default=None, help="Largest GRM to consider.")
@click.option("--dof", default=None, metavar="N|N-M", help="Degrees of freedom, as for enumerate and list (must hold the pattern's rows).")
@click.option("--limit", type=bounded(1, MAX_LIMIT), default=None, help="At most this many GRMs (the count line says N of M).")
@db_option
@format_option(default="text", extra=("text",))
@fields_option(DESIGN)
def design_command(pattern, max_links, dof, limit, db, fmt, fields):
    """GRMs of the atlas that can realise the pattern, with the gear-ratio conditions to impose.

    --format text (the default) prints each match with its conditions and decompositions; the
    record formats print one row per match (the count line goes to stderr)."""
    from ..api import design
    from ..enumerate import parse_dof
    from ..pattern import parse_pattern

    pat = parse_pattern(pattern)
    if dof is not None and pat.dof not in parse_dof(dof):
        raise GRMError(f"--pattern has {counted(pat.dof, 'row')} but --dof is {dof}")
    cols = DESIGN.select(fields) if fmt != "text" else None
    if fmt == "text" and fields is not None:
        raise click.UsageError("--fields chooses the columns of a record format: add --format table, json, jsonl, csv or tsv")
    found = design(pat, max_links=max_links, limit=limit, db=db)
    matches, total, have, note = [m.match for m in found], found.total, found.complete_up_to, found.note
    if note:
        click.echo(f"grm-atlas: note: {note}", err=True)
    if found.complete:
        summary = f"{n_of_m(len(matches), total, 'GRM')} {'realises' if total == 1 else 'realise'} {pat}"
    elif total > len(matches):  # --limit stopped the search: how many there are is not known
        summary = f"{len(matches)} of at least {counted(total, 'GRM')} realise {pat}"
    else:
        summary = (f"{counted(len(matches), 'GRM')} {'realises' if total == 1 else 'realise'} {pat} "
                   f"(--limit {limit} stopped the search: there may be more)")
    summary += f" (atlas complete up to {have} links)" if have else ""
    if fmt != "text":
        write_records((m.to_json() for m in matches), cols, fmt)
        click.echo(summary, err=True)
        return
    click.echo(summary)
    for m in matches:
        d = m.to_json()
        click.echo(f"{d['key']}  {d['links']} links  {'jointed' if d['jointed'] else 'disjointed'}  columns (inputs): {d['columns']}")
        for c in m.conditions:
            click.echo(f"    impose {c.condition}" + (f"   with {'; '.join(c.side_conditions)}" if c.side_conditions else ""))
        for t in d["decompositions"][:DECOMPOSITIONS_SHOWN]:
            click.echo(f"    {t}")
        if len(d["decompositions"]) > DECOMPOSITIONS_SHOWN:
            click.echo(f"    ({DECOMPOSITIONS_SHOWN} of {len(d['decompositions'])} decompositions shown; "
                       f"--format json --fields key,decompositions lists them all)")


def _resolve(arg: str | None, db, example: str | None = None):
    """A GRM file (or '-'), an atlas key prefix or a shipped example -> the GRM (atlas.api.GRM),
    named as given for a file or an example and by its key for an atlas GRM."""
    from ..api import GRM, open_atlas

    if example is not None:
        grm = GRM(load_example(example), label=example)
    elif arg == "-" or os.path.exists(arg):
        grm = GRM(read_grm(arg), label=arg)
    elif arg.endswith(".json"):
        raise GRMError(f"no such file: {arg}")
    else:
        grm = open_atlas(db)[arg]
    grm.A  # an unsolvable GRM fails before the ratios are read
    return grm


def _ratio_pairs(items) -> dict:
    out = {}
    for it in items:
        if "=" not in it:
            raise GRMError(f"--ratio {shown(it)}: write NAME=VALUE, e.g. e_8_7=3/2")
        name, val = (x.strip() for x in it.split("=", 1))
        if name in out:
            raise GRMError(f"--ratio {shown(name)} is given twice")
        out[name] = val
    return out


def _fr(x) -> str:
    return str(x.numerator) if x.denominator == 1 else f"{x.numerator}/{x.denominator}"


@click.command("evaluate")
@click.argument("target", metavar="KEY|FILE", required=False)
@click.option("--example", type=click.Choice(example_names()), help="Evaluate one of the paper's GRMs shipped with the package.")
@click.option("--ratio", "ratios", multiple=True, metavar="e_K_J=VALUE", help=f"A gear ratio ({NUMBER_HELP}); repeat for each.")
@click.option("--torque", default=None, metavar="XI1,XI2,...", help="Actuator torques, in column order (numbers as for --ratio): prints tau = A xi.")
@db_option
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True)
def evaluate_command(target, example, ratios, torque, db, fmt):
    """Numeric A for given gear ratios, tau = A xi, and whether each jump-over condition holds."""
    if (target is None) == (example is None):
        raise click.UsageError("give a KEY or FILE (or '-' for stdin), or --example NAME" + ("" if target is None else ", not both"))
    out = _resolve(target, db, example).evaluate(_ratio_pairs(ratios), torque=torque).to_json()
    tau, holds, inputs, label = out["torques"], out["jump_over"], out["inputs"], out["target"]
    if fmt == "json":
        emit_json(out)
        return
    from ..analysis import pretty_matrix

    click.echo(f"{label}: A at the given ratios (columns: inputs {inputs})")
    click.echo(pretty_matrix(out["structure_matrix"]))
    if tau is not None:
        click.echo("tau = A xi: " + ", ".join(f"tau_{i + 1} = {t}" for i, t in enumerate(out["torques"])))
    for h in holds:
        click.echo(f"jump-over joint {h['joint']}, input {h['input']}: {h['condition']}: {'holds' if h['holds'] else 'does not hold'}")


COMMANDS = [design_command, evaluate_command]
