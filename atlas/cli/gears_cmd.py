"""`grm-atlas gears`: tooth numbers, gear kinds, idlers and shared gears that make a GRM's structure
matrix meet a pattern or jump-over exactly (docs/GEARS.md)."""
from __future__ import annotations

import click

from ..gears.model import DEFAULT_LIMIT, DEFAULT_MAX_IDLERS, MAX_IDLERS, MAX_LIMIT, fr
from ..gears.run import geometry_json, run
from ..gears.solve import MAX_GEOMETRIES
from ..model import example_names
from .atlas_cmd import db_option
from .common import emit_json
from .draw_cmd import resolve_grm


@click.command("gears")
@click.argument("target", metavar="KEY|FILE", required=False)
@click.option("--example", type=click.Choice(example_names()), help="One of the paper's GRMs shipped with the package.")
@click.option("--pattern", default=None, metavar="P", help="Wanted structure-matrix pattern, e.g. 'x x x / 0 0 x / 0 x 0'.")
@click.option("--jump-over", "jump_over", multiple=True, metavar="JOINT:INPUT",
              help="Make entry (joint, input link) zero by its jump-over condition; repeatable.")
@click.option("--teeth", default=None, metavar="MIN-MAX", help="Teeth of every gear [default: 17-100].")
@click.option("--max-idlers", type=click.IntRange(0, MAX_IDLERS), default=DEFAULT_MAX_IDLERS, show_default=True,
              help="Idlers per spur pair.")
@click.option("--share", multiple=True, metavar="auto|none|LINK:PARTNER,PARTNER",
              help="Shared gears: auto (search chooses), none, or force one gear on LINK for these partners.")
@click.option("--spur", multiple=True, metavar="CARRIER:AXIS,AXIS", help="These two axes of the carrier are parallel (spur).")
@click.option("--bevel", multiple=True, metavar="CARRIER:AXIS,AXIS", help="These two axes of the carrier intersect (bevel).")
@click.option("--gain", "gains", multiple=True, metavar="ROW,COL=VALUE",
              help="Wanted torque gain A[joint, input link] (exact); repeatable.")
@click.option("--gain-tolerance", default="0", metavar="REL",
              help="Accept gains within this relative error, ranked by it [default: 0, exact].")
@click.option("--limit", type=click.IntRange(1, MAX_LIMIT), default=DEFAULT_LIMIT, show_default=True, help="Designs to show.")
@click.option("--per-geometry/--no-per-geometry", default=True, show_default=True,
              help=f"Also give the best design of every geometry (each group spur or bevel) left open, "
                   f"when there are at most {MAX_GEOMETRIES}.")
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True)
@db_option
def gears_command(target, example, pattern, jump_over, teeth, max_idlers, share, spur, bevel, gains, gain_tolerance, limit,
                  per_geometry, fmt, db):
    """Gear trains (teeth, kinds, idlers, shared gears) that make the structure matrix of KEY|FILE
    meet --pattern or --jump-over exactly, ranked, each checked exactly."""
    if (target is None) == (example is None):
        raise click.UsageError("give a KEY or FILE, or --example NAME (one of them)")
    if (pattern is None) == (not jump_over):
        raise click.UsageError("give --pattern P or --jump-over JOINT:INPUT (one of them)")
    grm = resolve_grm(target, example, db)
    r = run(grm, label=example or target, pattern=pattern, jump_over=jump_over, teeth=teeth, max_idlers=max_idlers,
            share=share, spur=spur, bevel=bevel, gains=gains, gain_tolerance=gain_tolerance, limit=limit,
            per_geometry=per_geometry)
    for n in r.notes:
        click.echo(f"grm-atlas: note: {n}", err=True)
    if fmt == "json":
        emit_json(r.to_json())
        return
    _print_text(r.label, grm, r.train, r.what, r.specs, r.opts, r.result, r.count_text())
    if r.geometry_note:
        click.echo(f"grm-atlas: note: {r.geometry_note}", err=True)
    if r.per_geometry:
        train = r.train
        click.echo("")
        click.echo(f"Best design of each geometry ({len(r.per_geometry)} open; spur = parallel axes, bevel = intersecting):")
        for b, f in r.per_geometry:
            geo = ", ".join(f"{g['carrier']}:{','.join(g['axes'])} {g['kind']}" for g in geometry_json(train, b))
            click.echo("")
            if f is None:
                click.echo(f"[{geo}]  no design within the bounds")
                continue
            click.echo(f"[{geo}]")
            _print_design(train, r.specs, f, numbered=False)


def _print_text(label, grm, train, what, specs, opts, res, count):
    lo, hi = opts.teeth
    click.echo(f"{label}: {grm.dof}-DOF GRM, {len(train.pairs)} gear pairs in {len(train.groups)} groups; {what}")
    for s in specs:
        conds = "; ".join(f"{jo.condition} (joint {jo.joint}, input {jo.input})" + (f" with {', '.join(jo.side_conditions)}" if jo.side_conditions else "") for jo in s.zeros)
        click.echo(f"  columns (inputs) {list(s.columns)}: {conds or 'no condition needed'}")
    click.echo("  groups (carrier: axes: pairs): " + "; ".join(
        f"{g.carrier}: {','.join(g.axes)}: " + " ".join(f"[{train.pairs[i].j},{train.pairs[i].k}]" for i in g.pairs) for g in train.groups))
    click.echo(f"{count} designs (teeth {lo}-{hi}, at most {opts.max_idlers} idlers per pair, sharing {opts.share}), "
               "ranked by " + ("gain error, " if specs[0].gains else "") + "idlers, distinct gears, total teeth:")
    for f in res.found:
        click.echo("")
        _print_design(train, specs, f)


def _print_design(train, specs, f, numbered=True):
    d = f.design
    head = (f"#{d.rank}  " if numbered else "    ") + f"{d.idlers} idler{'s' if d.idlers != 1 else ''}, {len(d.gears)} gears, {d.total_teeth} teeth"
    if f.spec.gains:
        head += f", gain error {fr(d.gain_error)}" + (f" (~{float(d.gain_error):.3g})" if d.gain_error else "")
    if len(specs) > 1:
        head += f", columns {list(f.spec.columns)}"
    click.echo(head)
    for pd in d.pairs:
        p = pd.pair
        kind = pd.kind + (f" (ring on {pd.ring})" if pd.ring is not None else "")
        click.echo(f"    [{p.j},{p.k}]  {pd.teeth[0]:>3}:{pd.teeth[1]:<3}  {kind:<19} idlers {pd.idlers}  "
                   f"carrier {p.carrier} axes {p.axis_j},{p.axis_k}  {p.ratio} = {fr(pd.ratio)}")
    for g in d.shared(train):
        partners = [train.ends[e].partner for e in g.ends]
        click.echo(f"    shared: one gear on link {g.link} ({g.teeth} teeth) meshes {', '.join(map(str, partners))}")
    click.echo("    A = [" + "; ".join(", ".join(fr(x) for x in row) for row in d.matrix) + "]")
    zeros = ", ".join(f"A[{jo.joint},{jo.input}]" for jo in f.spec.zeros)
    click.echo(f"    exact check passed: {zeros + ' = 0, ' if zeros else ''}x entries non-zero, det A = {fr(d.det)}; "
               "teeth, signs, ring clearance, centre distances, shared gears")

COMMANDS = [gears_command]
