"""`grm-atlas gears`: tooth numbers, gear kinds, idlers and shared gears that make a GRM's structure
matrix meet a pattern or jump-over exactly (docs/GEARS.md)."""
from __future__ import annotations

import sys
import time

import click

from ..gears.model import DEFAULT_LIMIT, DEFAULT_MAX_IDLERS, MAX_IDLERS, MAX_LIMIT, MAX_PLANETS, fr, mm
from ..gears.run import geometry_json, run
from ..gears.solve import DEFAULT_WORK, MAX_GEOMETRIES
from ..model import example_names
from .atlas_cmd import db_option
from ..exprs import MAX_NUMBER_CHARS
from .common import bounded, emit_json, short_text
from .draw_cmd import looks_like_key, resolve_grm


class Progress:
    """The search's work on stderr, once it has run a few seconds (a carriage-return line)."""

    AFTER = 3.0

    def __init__(self, label: str):
        self.label, self.t0, self.shown = label, time.monotonic(), False
        # like click's progress bars: a line that redraws itself is for a terminal only
        self.live = sys.stderr.isatty()

    def __call__(self, used: float, total: float) -> None:
        if not self.live or time.monotonic() - self.t0 < self.AFTER:
            return
        self.shown = True
        click.echo(f"\r{self.label}: searching, work {used:.1f} of {total:g} deterministic s", err=True, nl=False)

    def close(self) -> None:
        if self.shown:
            click.echo("", err=True)


class NullProgress:
    """-q: no progress."""

    def __call__(self, used: float, total: float) -> None:
        return None

    def close(self) -> None:
        return None


def key_of(grm) -> str:
    from ..canonical import analyse, canonicalize

    return canonicalize(analyse(grm)).key


def search_options(f):
    """The gear search's options (gears, cad)."""
    for deco in reversed(SEARCH_OPTIONS):
        f = deco(f)
    return f


SEARCH_OPTIONS = [
    click.option("--example", type=click.Choice(example_names()), help="One of the paper's GRMs shipped with the package."),
    click.option("--pattern", default=None, metavar="P", help="Wanted structure-matrix pattern, e.g. 'x x x / 0 0 x / 0 x 0'."),
    click.option("--jump-over", "jump_over", multiple=True, metavar="JOINT:INPUT",
                 help="Make entry (joint, input link) zero by its jump-over condition; repeatable."),
    click.option("--teeth", type=short_text(24), default=None, metavar="MIN-MAX",
                 help="Teeth of every gear [default: the fewest without undercut at the pressure angle (18 at 20 degrees) to 100]."),
    click.option("--modules", type=short_text(40), default=None, metavar="SERIES|M,M,...",
                 help="Modules in mm: iso54 (ISO 54 first choice, the default), iso54-2, iso54-all, or a list such as 0.5,0.8,1."),
    click.option("--pressure-angle", type=short_text(40), default=None, metavar="DEG", help="Pressure angle of every spur and bevel gear [default: 20]."),
    click.option("--shaft-angle", type=short_text(40), default=None, metavar="DEG", help="Shaft angle of every bevel pair [default: 90]."),
    click.option("--length", multiple=True, type=short_text(80), metavar="LINK=MM|CARRIER:AXIS,AXIS=MM",
                 help="Fix a link's length (the centre distance between its joint axes) or a gear set's centre distance, in mm; repeatable."),
    click.option("--planets", type=click.IntRange(1, MAX_PLANETS), default=1, show_default=True,
                 help="Copies of every planet (a link repeated about its carrier's central axis)."),
    click.option("--max-idlers", type=bounded(0, MAX_IDLERS), default=DEFAULT_MAX_IDLERS, show_default=True,
                 help="Idlers per spur pair."),
    click.option("--share", multiple=True, metavar="auto|none|LINK:PARTNER,PARTNER",
                 help="Shared gears: auto (search chooses), none, or force one gear on LINK for these partners."),
    click.option("--spur", multiple=True, metavar="CARRIER:AXIS,AXIS", help="These two axes of the carrier are parallel (spur)."),
    click.option("--bevel", multiple=True, metavar="CARRIER:AXIS,AXIS", help="These two axes of the carrier intersect (bevel)."),
    click.option("--gain", "gains", multiple=True, type=short_text(80), metavar="ROW,COL=VALUE",
                 help="Wanted torque gain A[joint, input link] (exact); repeatable."),
    click.option("--gain-tolerance", type=short_text(MAX_NUMBER_CHARS), default="0", metavar="REL",
                 help="Accept gains within this relative error, ranked by it [default: 0, exact]."),
    click.option("--limit", type=bounded(1, MAX_LIMIT), default=DEFAULT_LIMIT, show_default=True, help="Designs to show."),
    click.option("--per-geometry/--no-per-geometry", default=False, show_default=True,
                 help=f"Also give the best design of every geometry (each group spur or bevel) left open, "
                      f"when there are at most {MAX_GEOMETRIES} (within its own --work bound)."),
    click.option("--max-gain", type=short_text(40), default=None, metavar="G",
                 help="Designs with a torque gain |A entry| above G, or a near-locked differential, get a warning and rank last [default: 20]."),
    click.option("--work", type=click.FloatRange(0.1, 3600), default=DEFAULT_WORK, show_default=True,
                 help="Bound on the search's work, in CP-SAT deterministic seconds (the same on any machine)."),
]


@click.command("gears")
@click.argument("target", metavar="KEY|FILE", required=False)
@search_options
@click.option("--draw", "draw_dir", default=None, metavar="DIR", help="Write each design's functional representation as DIR/design-N.svg.")
@click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True)
@db_option
def gears_command(target, example, pattern, jump_over, teeth, modules, pressure_angle, shaft_angle, length, planets,
                  max_idlers, share, spur, bevel, gains, gain_tolerance, limit, per_geometry, max_gain, work, draw_dir, quiet,
                  fmt, db):
    """Gear trains (teeth, kinds, idlers, shared gears) that make the structure matrix of KEY|FILE
    meet --pattern or --jump-over exactly, ranked, each checked exactly."""
    if (target is None) == (example is None):
        raise click.UsageError("give a KEY or FILE, or --example NAME (one of them)")
    if (pattern is None) == (not jump_over):
        raise click.UsageError("give --pattern P or --jump-over JOINT:INPUT (one of them)")
    grm = resolve_grm(target, example, db)
    label = example or (target if target in ("-",) or not looks_like_key(target) else key_of(grm))
    progress = NullProgress() if quiet else Progress("gears")
    try:
        r = run(grm, label=label, pattern=pattern, jump_over=jump_over, teeth=teeth, max_idlers=max_idlers,
                share=share, spur=spur, bevel=bevel, gains=gains, gain_tolerance=gain_tolerance, limit=limit,
                per_geometry=per_geometry, modules=modules, pressure_angle=pressure_angle, shaft_angle=shaft_angle,
                length=length, planets=planets, max_gain=max_gain, work=work, progress=progress)
    finally:
        progress.close()
    for n in r.notes:
        click.echo(f"grm-atlas: note: {n}", err=True)
    out = r.to_json()
    if draw_dir is not None:
        from ..gears.schematic import write_schematics

        paths = write_schematics(out, draw_dir)
        click.echo(f"grm-atlas: wrote {len(paths)} drawing{'s' if len(paths) != 1 else ''} to {draw_dir}", err=True)
    if fmt == "json":
        emit_json(out)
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


def _plural(n: int, word: str, many: str | None = None) -> str:
    return f"{n} {word if n == 1 else (many or word + 's')}"


def _print_text(label, grm, train, what, specs, opts, res, count):
    lo, hi = opts.teeth
    click.echo(f"{label}: {grm.dof}-DOF GRM, {_plural(len(train.pairs), 'gear pair')} in {_plural(len(train.groups), 'group')}; {what}")
    for s in specs:
        conds = "; ".join(f"{jo.condition} (joint {jo.joint}, input {jo.input})" + (f" with {', '.join(jo.side_conditions)}" if jo.side_conditions else "") for jo in s.zeros)
        click.echo(f"  columns (inputs) {list(s.columns)}: {conds or 'no condition needed'}")
    click.echo("  groups (carrier: axes: pairs): " + "; ".join(
        f"{g.carrier}: {','.join(g.axes)}: " + " ".join(f"[{train.pairs[i].j},{train.pairs[i].k}]" for i in g.pairs)
        + (f" (link {g.link_length}'s joint axes)" if g.link_length is not None else "") for g in train.groups))
    mods = ", ".join(mm(m) for m in opts.modules)
    click.echo(f"  pressure angle {mm(opts.pressure_angle)} deg, bevel shaft angle {mm(opts.shaft_angle)} deg, modules {mods} mm, "
               f"{_plural(opts.planets, 'planet')} per planet link"
               + ("; lengths " + ", ".join(f"{train.groups[g].carrier}:{','.join(train.groups[g].axes)} = {mm(a)} mm"
                                          for g, a in opts.lengths) if opts.lengths else ""))
    click.echo(f"{count} {'design' if count.endswith(' 1') else 'designs'} (teeth {lo}-{hi}, at most {opts.max_idlers} idlers per pair, sharing {opts.share}), "
               "ranked by " + ("gain error, " if specs[0].gains else "") + "idlers, distinct gears, total teeth, size:")
    for f in res.found:
        click.echo("")
        _print_design(train, specs, f)


def _print_design(train, specs, f, numbered=True):
    d = f.design
    head = (f"#{d.rank}  " if numbered else "    ") + f"{_plural(d.idlers, 'idler')}, {_plural(len(d.gears), 'gear')}, {d.total_teeth} teeth"
    if f.spec.gains:
        head += f", gain error {fr(d.gain_error)}" + (f" (~{float(d.gain_error):.3g})" if d.gain_error else "")
    if len(specs) > 1:
        head += f", columns {list(f.spec.columns)}"
    click.echo(head)
    for pd in d.pairs:
        p = pd.pair
        kind = pd.kind + (f" (ring on {pd.ring})" if pd.ring is not None else "")
        idl = f"idlers {pd.idlers}" + (f" x {pd.idler_teeth[0]}" if pd.idlers else "")
        click.echo(f"    [{p.j},{p.k}]  {pd.teeth[0]:>3}:{pd.teeth[1]:<3}  m {mm(pd.module):<5} {kind:<19} {idl:<13} "
                   f"carrier {p.carrier} axes {p.axis_j},{p.axis_k}  {p.ratio} = {fr(pd.ratio)}")
    for g in d.shared(train):
        partners = [train.ends[e].partner for e in g.ends]
        click.echo(f"    shared: one gear on link {g.link} ({g.teeth} teeth) meshes {', '.join(map(str, partners))}")
    for grp in train.groups:
        a = d.centre_distances.get(grp.index)
        if a is not None:
            what = f"link {grp.link_length} length" if grp.link_length is not None else "centre distance"
            click.echo(f"    carrier {grp.carrier} axes {','.join(grp.axes)}: {what} {mm(a)} mm")
    if d.efficiency:
        click.echo("    efficiency estimate per actuator: " + ", ".join(
            f"input {e['input']} {e['efficiency']:.3f}" for e in d.efficiency.get("inputs", [])))
    for w in d.warnings:
        click.echo(f"    warning: {w}")
    click.echo("    A = [" + "; ".join(", ".join(fr(x) for x in row) for row in d.matrix) + "]")
    zeros = ", ".join(f"A[{jo.joint},{jo.input}]" for jo in f.spec.zeros)
    names = ", ".join(k.replace("_", " ") for k in (d.checks or {}))
    click.echo(f"    checks passed: {zeros + ' = 0, ' if zeros else ''}det A = {fr(d.det)}; {names}")


COMMANDS = [gears_command]
