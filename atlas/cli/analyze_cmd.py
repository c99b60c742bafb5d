"""`grm-atlas analyze FILE`: a user's GRM, analysed (and placed in the atlas with --db)."""
from __future__ import annotations

import click

from ..analysis import pretty_matrix
from ..api import analyze
from ..model import example_names, load_example
from ..words import counted
from .common import emit_json, format_option, read_grm


SAME_PATTERN_LIMIT = 200  # keys listed in the JSON report; the count is of all of them


@click.command("analyze")
@click.argument("file", type=str, required=False)
@click.option("--example", type=click.Choice(example_names()), help="Analyse one of the paper's GRMs shipped with the package.")
@click.option("--db", default=None, metavar="URL", help="Also look the GRM up in this atlas (key, GRMs with its pattern).")
@click.option("--published-only", is_flag=True, help="Decompose with the published units only (default: extended too).")
@format_option(("text", "json"))
def analyze_command(file, example, db, published_only, fmt):
    """Analyse the GRM in FILE (JSON; '-' reads stdin): validation, canonical form, key,
    decomposition into units, structure matrix unit by unit and by Tsai's method, torques,
    jump-over."""
    if file is None and example is None:
        raise click.UsageError("give a FILE (or '-' for stdin) or --example NAME")
    if file is not None and example is not None:
        raise click.UsageError("give a FILE or --example NAME, not both")
    grm = load_example(example) if example else read_grm(file)
    file = file or example
    rep = analyze(grm, extended=not published_only, db=db, same_pattern_limit=SAME_PATTERN_LIMIT).to_json()
    if db is not None:
        from ..store.db import open_store
        from .atlas_cmd import coverage_notes, echo_notes

        echo_notes(coverage_notes(open_store(db), (rep["dof"],), rep["links"]))  # a DOF or size the atlas lacks
    if fmt == "json":
        emit_json(rep)
        return
    click.echo(f"{rep['name'] or file}: valid {rep['dof']}-DOF GRM, {rep['links']} links, {counted(rep['gear_pairs'], 'gear pair')}")
    click.echo(f"key: {rep['key']}")
    click.echo("canonical form: " + ", ".join(f"{a}-{b} ({lab})" for a, b, lab in rep["canonical_form"]["turning_pairs"]))
    click.echo(f"inputs (columns): {', '.join(map(str, rep['inputs']))}")
    if rep["decompositions"]:
        n = len(rep["decompositions"])
        if not rep["decompositions_truncated"]:
            click.echo(f"decompositions ({n}):")
        elif rep["note"]:  # the search's budget ran out
            click.echo(f"decompositions ({n} found before the search ran out of budget; there may be more):")
        else:
            click.echo(f"decompositions (the first {n}: the search stops at {n}; there may be more):")
        for i, d in enumerate(rep["decompositions"], 1):
            click.echo(f"  {i}. {d['describe']}")
        click.echo("structure matrix A, unit by unit (rows joints, columns inputs):")
        click.echo(pretty_matrix(rep["structure_matrix"]))
        click.echo("Tsai's simultaneous method gives the same matrix." if rep["agree"] else "WARNING: Tsai's method disagrees")
    else:
        if rep["decomposable"] is None:
            click.echo(f"decomposition into catalogue units not settled: {rep['note']}")
        else:
            click.echo(rep["note"])  # "no decomposition into catalogue units: <what does not fit>"
        click.echo("structure matrix A by Tsai's method (rows joints, columns inputs):")
        click.echo(pretty_matrix(rep["tsai_structure_matrix"]))
    click.echo("torques: " + "; ".join(rep["torque_relation"]))
    if rep["jump_over"]:
        for j in rep["jump_over"]:
            side = "; ".join(j["side_conditions"])
            click.echo(f"jump-over: joint {j['joint']} free of input {j['input']} when {j['condition']}" + (f" (with {side})" if side else ""))
    else:
        click.echo("jump-over: none")
    if "atlas" in rep:
        a = rep["atlas"]
        listed = len(a["same_pattern"])
        more = f" ({listed} of {a['same_pattern_total']} listed by --format json)" if listed < a["same_pattern_total"] else ""
        click.echo(f"atlas: {'in the atlas as ' + a['atlas_key'] if a['in_atlas'] else 'not in the atlas'}; "
                   f"{counted(a['same_pattern_total'], 'atlas GRM')} {'shares' if a['same_pattern_total'] == 1 else 'share'} its pattern {rep['pattern']}{more}")


COMMANDS = [analyze_command]
