"""`grm-atlas cad`: one designed gear train as a 3D model (STEP, binary glTF or STL), with the CAD
kernel's clash check (docs/CAD.md)."""
from __future__ import annotations

import json
import os

import click

from .atlas_cmd import db_option
from .common import emit_json
from .draw_cmd import looks_like_key, resolve_grm
from .gears_cmd import NullProgress, Progress, key_of, search_options


def _saved_json(target):
    """The parsed file when TARGET is a saved `gears --format json` (it has 'designs'), else None."""
    if target is None or target == "-" or not os.path.isfile(target):
        return None
    try:
        with open(target, encoding="utf-8") as f:
            obj = json.load(f)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    return obj if isinstance(obj, dict) and "designs" in obj else None


@click.command("cad")
@click.argument("target", metavar="SAVED.json|KEY|FILE", required=False)
@search_options
@click.option("--design", "rank", type=click.IntRange(1, 1000), default=1, show_default=True, help="The design's rank.")
@click.option("-o", "--output", required=True, metavar="OUT.step|.glb|.stl", help="The model's file (by its suffix).")
@click.option("--face-width", type=click.FloatRange(0.1, 1000), default=None, metavar="MM",
              help="Face width of every spur gear [default: 8 modules].")
@click.option("--clash-check/--no-clash-check", default=True, show_default=True,
              help="Check every pair of links' solids with the CAD kernel; exit 1 on a clash.")
@click.option("-q", "--quiet", is_flag=True, help="No progress on stderr.")
@click.option("--format", "fmt", type=click.Choice(["text", "json"]), default="text", show_default=True)
@db_option
def cad_command(target, example, pattern, jump_over, teeth, modules, pressure_angle, shaft_angle, length, planets,
                max_idlers, share, spur, bevel, gains, gain_tolerance, limit, per_geometry, max_gain, work, rank, output,
                face_width, clash_check, quiet, fmt, db):
    """Write design N of a gear train as a 3D model (STEP, glTF or STL): involute gears with bores
    and hubs, shafts, carrier plates; then check it for clashes with the CAD kernel (pip install
    'grm-atlas[cad]')."""
    from .. import cad

    low = output.lower()
    if not low.endswith((".step", ".stp", ".glb", ".stl")):
        raise click.UsageError(f"-o {output}: give a .step, .glb or .stl file")
    cad._require()
    saved = _saved_json(target)
    if saved is None:
        if (target is None) == (example is None):
            raise click.UsageError("give a SAVED.json, a KEY or FILE, or --example NAME (one of them)")
        grm = resolve_grm(target, example, db)  # first: a missing file or key is named as such
        req = {}
        if pattern is None and not jump_over and example is not None:
            req = cad.example_request(example)
        if not req:
            if (pattern is None) == (not jump_over):
                raise click.UsageError("give --pattern P or --jump-over JOINT:INPUT (one of them)")
            req = dict(pattern=pattern, jump_over=jump_over, share=share, spur=spur, bevel=bevel, modules=modules,
                       length=length, teeth=teeth, max_idlers=max_idlers)
        from ..gears.run import run

        label = example or (target if not looks_like_key(target) else key_of(grm))
        progress = NullProgress() if quiet else Progress("cad")
        try:
            r = run(grm, label=label, gains=gains, gain_tolerance=gain_tolerance, limit=max(limit, rank),
                    pressure_angle=pressure_angle, shaft_angle=shaft_angle, planets=planets, max_gain=max_gain,
                    work=work, progress=progress, **req)
        finally:
            progress.close()
        for n in r.notes:
            click.echo(f"grm-atlas: note: {n}", err=True)
        saved = r.to_json()
    model = cad.build_model(saved, rank, face_width=face_width)
    found = []
    if clash_check:
        found = cad.check_clashes(model)
    model.write(output)
    gears = [p for p in model.parts if p.gear is not None]
    summary = {
        "output": output, "design": rank, "title": model.title, "solids": len(model.parts), "gears": len(gears),
        "parts": [{"name": p.name, "link": p.link, "volume_mm3": round(p.solid.volume, 3)} for p in model.parts],
        "meshes": [{"a": a, "b": b, "centre_distance_mm": None if d is None else round(d, 6)} for a, b, d in model.meshes],
        "clash_check": clash_check, "clashes": [c.to_json() for c in found],
    }
    if fmt == "json":
        emit_json(summary)
    else:
        click.echo(f"{model.title}: {len(model.parts)} solids ({len(gears)} gears) written to {output}")
        if clash_check:
            if found:
                for c in found:
                    click.echo(f"  clash: {c.text()}")
            else:
                click.echo(f"  no clash: {len(model.parts)} solids of "
                           f"{len({p.link for p in model.parts})} bodies checked pairwise by the CAD kernel")
    if found:
        raise SystemExit(1)


COMMANDS = [cad_command]
