"""`grm-atlas gears`: tooth numbers, gear kinds, idlers and shared gears that make a GRM's structure
matrix meet a pattern or jump-over exactly (docs/GEARS.md)."""
from __future__ import annotations

import re
from fractions import Fraction

import click

from ..canonical import analyse
from ..exprs import MAX_NUMBER_CHARS, parse_number
from ..gears.model import DEFAULT_LIMIT, DEFAULT_MAX_IDLERS, MAX_IDLERS, MAX_LIMIT, fr, parse_teeth, train_of
from ..gears.solve import MAX_GEOMETRIES, Options, best_per_geometry, diagnose, geometries, search, spec_for_jump_overs, specs_for_pattern
from ..kinematics import check_solvable, tsai_matrix
from ..model import GRMError, example_names
from ..pattern import parse_pattern
from .atlas_cmd import db_option
from .common import bounded, emit_json, short_text
from .draw_cmd import resolve_grm

_NUMBER = re.compile(r"-?\d{1,12}(/\d{1,12}|\.\d{1,12})?")


def _jump_over(items) -> list[tuple[int, int]]:
    out = []
    for it in items:
        m = re.fullmatch(r"\s*(\d{1,4})\s*:\s*(-?\d{1,9})\s*", it)
        if not m:
            raise GRMError(f"--jump-over {it!r}: write JOINT:INPUT, e.g. 2:5 (joint 2, input link 5)")
        out.append((int(m.group(1)), int(m.group(2))))
    if len(set(out)) != len(out):
        raise GRMError("--jump-over: the same entry is given twice")
    return out


def _share(items) -> tuple[str, tuple]:
    mode, forced = "auto", []
    for it in items:
        t = it.strip()
        if t in ("auto", "none"):
            mode = t
            continue
        m = re.fullmatch(r"(-?\d{1,9})\s*:\s*(-?\d{1,9}(?:\s*,\s*-?\d{1,9})+)", t)
        if not m:
            raise GRMError(f"--share {it!r}: write auto, none or LINK:PARTNER,PARTNER (e.g. 6:7,9)")
        partners = tuple(int(x) for x in m.group(2).split(","))
        if len(set(partners)) != len(partners):
            raise GRMError(f"--share {it!r}: a partner is repeated")
        forced.append((int(m.group(1)), partners))
    return mode, tuple(forced)


def _gains(items, inputs, n) -> tuple:
    out = []
    for it in items:
        m = re.fullmatch(r"\s*(\d{1,4})\s*,\s*(-?\d{1,9})\s*=\s*(\S+)\s*", it)
        if not m:
            raise GRMError(f"--gain {it!r}: write ROW,COL=VALUE: joint, input link, exact value (e.g. 3,5=-1/2)")
        row, col, val = int(m.group(1)), int(m.group(2)), m.group(3)
        if not 1 <= row <= n:
            raise GRMError(f"--gain {it!r}: joint {row} is not 1..{n}")
        if col not in inputs:
            raise GRMError(f"--gain {it!r}: link {col} is not an input (inputs: {', '.join(map(str, inputs))})")
        if not _NUMBER.fullmatch(val):
            raise GRMError(f"--gain {it!r}: {val!r} is not an exact number such as 3/2 or -0.5 (at most 12 digits a part)")
        v = parse_number(val, f"--gain {it}")
        if v == 0:
            raise GRMError(f"--gain {it!r}: a zero gain is a jump-over: use --pattern or --jump-over")
        out.append((row - 1, inputs.index(col), v))
    if len({(r, c) for r, c, _ in out}) != len(out):
        raise GRMError("--gain: the same entry is given twice")
    return tuple(out)


def _geometry(train, spur, bevel) -> tuple:
    fixed = {}
    names = {(g.carrier, g.axes): g.index for g in train.groups}
    have = "; ".join(f"{g.carrier}:{','.join(g.axes)}" for g in train.groups)
    for opt, items, is_bevel in (("--spur", spur, False), ("--bevel", bevel, True)):
        for it in items:
            m = re.fullmatch(r"\s*(-?\d{1,9})\s*:\s*(\w{1,64})\s*,\s*(\w{1,64})\s*", it)
            if not m:
                raise GRMError(f"{opt} {it!r}: write CARRIER:AXIS,AXIS, e.g. 5:a,d")
            key = (int(m.group(1)), tuple(sorted((m.group(2), m.group(3)))))
            if key not in names:
                raise GRMError(f"{opt} {it!r}: no gear pairs between these axes on this carrier (groups: {have})")
            g = names[key]
            if fixed.get(g, is_bevel) != is_bevel:
                raise GRMError(f"{opt} {it!r}: the group is also given the other geometry")
            fixed[g] = is_bevel
    return tuple(sorted(fixed.items()))


@click.command("gears")
@click.argument("target", metavar="KEY|FILE", required=False)
@click.option("--example", type=click.Choice(example_names()), help="One of the paper's GRMs shipped with the package.")
@click.option("--pattern", default=None, metavar="P", help="Wanted structure-matrix pattern, e.g. 'x x x / 0 0 x / 0 x 0'.")
@click.option("--jump-over", "jump_over", multiple=True, metavar="JOINT:INPUT",
              help="Make entry (joint, input link) zero by its jump-over condition; repeatable.")
@click.option("--teeth", type=short_text(24), default=None, metavar="MIN-MAX", help="Teeth of every gear [default: 17-100].")
@click.option("--max-idlers", type=bounded(0, MAX_IDLERS), default=DEFAULT_MAX_IDLERS, show_default=True,
              help="Idlers per spur pair.")
@click.option("--share", multiple=True, metavar="auto|none|LINK:PARTNER,PARTNER",
              help="Shared gears: auto (search chooses), none, or force one gear on LINK for these partners.")
@click.option("--spur", multiple=True, metavar="CARRIER:AXIS,AXIS", help="These two axes of the carrier are parallel (spur).")
@click.option("--bevel", multiple=True, metavar="CARRIER:AXIS,AXIS", help="These two axes of the carrier intersect (bevel).")
@click.option("--gain", "gains", multiple=True, type=short_text(80), metavar="ROW,COL=VALUE",
              help="Wanted torque gain A[joint, input link] (exact); repeatable.")
@click.option("--gain-tolerance", type=short_text(MAX_NUMBER_CHARS), default="0", metavar="REL",
              help="Accept gains within this relative error, ranked by it [default: 0, exact].")
@click.option("--limit", type=bounded(1, MAX_LIMIT), default=DEFAULT_LIMIT, show_default=True, help="Designs to show.")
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
    label = example or target
    st = analyse(grm)
    check_solvable(st)
    A = tsai_matrix(st)
    inputs = list(grm.inputs)
    train = train_of(st)
    tol_text = gain_tolerance.strip()
    if not _NUMBER.fullmatch(tol_text):
        raise GRMError(f"--gain-tolerance {gain_tolerance!r} is not an exact number such as 0.01")
    tol = parse_number(tol_text, "--gain-tolerance")
    if tol < 0 or tol > 1000:
        raise GRMError("--gain-tolerance must be between 0 and 1000")
    mode, forced = _share(share)
    for link, partners in forced:
        mesh = {e.partner for e in train.ends_of(link)}
        if not mesh:
            raise GRMError(f"--share {link}:...: link {link} carries no gear")
        bad = [p for p in partners if p not in mesh]
        if bad:
            raise GRMError(f"--share {link}:{','.join(map(str, partners))}: link {link} does not mesh with {bad[0]} (it meshes {', '.join(map(str, sorted(mesh)))})")
        if len({e.axis for e in train.ends_of(link) if e.partner in partners}) > 1:
            raise GRMError(f"--share {link}:{','.join(map(str, partners))}: these gears of link {link} turn about different axes")
    opts = Options(parse_teeth(teeth), max_idlers, mode, forced, tol, limit, _geometry(train, spur, bevel))
    if pattern is not None:
        pat = parse_pattern(pattern, grm.dof)
        specs = specs_for_pattern(A, inputs, pat)
        if not specs:
            raise GRMError(f"{label} cannot realise the pattern {pat}: no column assignment meets it (structural zeros and jump-over conditions)")
        what = f"pattern {pat}"
    else:
        specs = [spec_for_jump_overs(A, inputs, _jump_over(jump_over))]
        what = "jump-over " + ", ".join(jump_over)
    gains_t = _gains(gains, inputs, grm.dof)
    specs = [type(s)(s.zeros, s.nonzero, gains_t, s.columns) for s in specs]
    for r, c, v in gains_t:
        if any(jo.joint - 1 == r and jo.column == c for s in specs for jo in s.zeros):
            raise GRMError(f"--gain {r + 1},{inputs[c]}: that entry is made zero by the jump-over")
        if A[r, c] == 0:
            raise GRMError(f"--gain {r + 1},{inputs[c]}: entry A[{r + 1}, input {inputs[c]}] is zero for every gear train")
        if A[r, c].is_number and Fraction(str(A[r, c])) != v and tol == 0:
            raise GRMError(f"--gain {r + 1},{inputs[c]}={fr(v)}: entry A[{r + 1}, input {inputs[c]}] is {A[r, c]} for every gear train")
    res = search(train, A, specs, opts)
    if not res.found:
        if res.discarded:
            raise GRMError(f"no design passed the exact check ({res.discarded} solver designs failed it)")
        raise GRMError(diagnose(train, A, specs, opts))
    count = f"{len(res.found)} of {res.total}" if res.exhausted else f"{len(res.found)} of at least {res.total}"
    geo_note = None
    per_geo = []
    if per_geometry:
        n_geo = len(geometries(train, opts))
        if n_geo > MAX_GEOMETRIES:
            geo_note = (f"{n_geo} geometries are open, more than the {MAX_GEOMETRIES} summarised: "
                        "fix some groups with --spur/--bevel")
        elif n_geo > 1:
            per_geo = best_per_geometry(train, A, specs, opts)
    for n in res.notes:
        click.echo(f"grm-atlas: note: {n}", err=True)
    # models a solver could not settle leave the count a lower bound

    if fmt == "json":
        emit_json({
            "target": label,
            "inputs": inputs,
            "request": what,
            "options": {"teeth": list(opts.teeth), "max_idlers": max_idlers, "share": mode,
                        "forced_shares": [[l, list(p)] for l, p in forced], "gain_tolerance": fr(tol)},
            "groups": [{"carrier": g.carrier, "axes": list(g.axes), "pairs": [list(train.pairs[i].links) for i in g.pairs]} for g in train.groups],
            "count": {"shown": len(res.found), "at_least": res.total, "exact": res.exhausted,
                      "arrangements": res.arrangements, "unsettled_arrangements": res.unsettled},
            "designs": [_design_json(train, f) for f in res.found],
            "best_per_geometry": [{"geometry": _geometry_json(train, b),
                                   "design": _design_json(train, f) if f else None} for b, f in per_geo],
            **({"per_geometry_note": geo_note} if geo_note else {}),
        })
        return
    _print_text(label, grm, train, what, specs, opts, res, count)
    if geo_note:
        click.echo(f"grm-atlas: note: {geo_note}", err=True)
    if per_geo:
        click.echo("")
        click.echo(f"Best design of each geometry ({len(per_geo)} open; spur = parallel axes, bevel = intersecting):")
        for b, f in per_geo:
            geo = ", ".join(f"{g['carrier']}:{','.join(g['axes'])} {g['kind']}" for g in _geometry_json(train, b))
            click.echo("")
            if f is None:
                click.echo(f"[{geo}]  no design within the bounds")
                continue
            click.echo(f"[{geo}]")
            _print_design(train, specs, f, numbered=False)


def _design_json(train, f) -> dict:
    return dict(f.design.to_json(train), columns=list(f.spec.columns), conditions=[jo.condition for jo in f.spec.zeros])


def _geometry_json(train, bevel) -> list[dict]:
    return [{"carrier": g.carrier, "axes": list(g.axes), "kind": "bevel" if bevel[g.index] else "spur"} for g in train.groups]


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
