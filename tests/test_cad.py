"""The 3D model of a designed gear train (grm-atlas cad): STEP that re-imports with its solids,
centre distances to 1 um, no clash by the CAD kernel, and a clash found when two gears of
different links are put through each other."""
from __future__ import annotations

import json
import math
from fractions import Fraction

import pytest
from atlas_helpers import assert_one_line_error, invoke

from atlas.cad import layout
from atlas.gears.schematic import saved_parts
from atlas.model import load_example

pytest.importorskip("build123d", reason="the cad extra (pip install 'grm-atlas[cad]')")


@pytest.fixture(scope="module")
def fig3(tmp_path_factory):
    """`grm-atlas cad --example fig3 --design 1` as a user runs it: STEP and its JSON summary; the
    saved design and the model built from it for the other tests."""
    d = tmp_path_factory.mktemp("cad")
    step = d / "fig3.step"
    r = invoke("cad", "--example", "fig3", "--design", "1", "-o", step, "-q", "--format", "json")
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout)
    from atlas import cad
    from atlas.gears.run import run

    saved = run(load_example("fig3"), label="fig3", limit=1, **cad.example_request("fig3")).to_json()
    model = cad.build_model(saved, 1)
    glb = d / "fig3.glb"
    model.write(glb)
    return {"dir": d, "step": step, "summary": summary, "saved": saved, "model": model, "glb": glb}


def test_step_reimports_with_every_solid(fig3):
    from build123d import import_step

    model = fig3["model"]
    back = import_step(str(fig3["step"]))
    solids = back.solids()
    gears = [p for p in model.parts if p.gear is not None]
    shafts = [p for p in model.parts if " shaft " in p.name or " pin " in p.name]
    carriers = [p for p in model.parts if p.name.endswith((" plate", " frame"))]
    assert len(gears) == 9 and len(shafts) == 9 and len(carriers) == 4  # 8 gears and 1 idler; links 2..9 and the pin
    assert len(solids) == len(gears) + len(shafts) + len(carriers) == fig3["summary"]["solids"] == 22
    assert all(s.volume > 1.0 for s in solids)
    labels = sorted(c.label for c in back.children)
    assert labels == sorted(p.name.replace(" ", "_") for p in model.parts)


def _design_distance(design, a, b):
    """The design's centre distance of two meshing spur gears from their teeth and module."""
    m = Fraction(a["module"])
    return float(m * (a["teeth"] + b["teeth"]) / 2) if "ring" not in (a["kind"], b["kind"]) else \
        float(m * abs(a["teeth"] - b["teeth"]) / 2)


def test_centre_distances_of_the_step_file_within_1_um(fig3):
    from build123d import import_step

    back = import_step(str(fig3["step"]))
    by_label = {c.label: c for c in back.children}
    model = fig3["model"]
    records = {p.name: p.gear for p in model.parts if p.gear is not None}
    groups = {g["group"]: g for g in fig3["saved"]["designs"][0]["groups"]}
    spur = [(a, b) for a, b, d in model.meshes if d is not None]
    assert len(spur) == 4  # 7-idler, idler-8, 8-4, 9-3
    for a, b in spur:
        ca, cb = by_label[a.replace(" ", "_")].center(), by_label[b.replace(" ", "_")].center()
        measured = math.hypot(ca.X - cb.X, ca.Y - cb.Y)
        assert abs(measured - _design_distance(None, records[a], records[b])) < 1e-3, (a, b, measured)
    # the pair without an idler sits at its group's centre distance, link 2's joint axes
    (a, b), = [(a, b) for a, b in spur if "link 9" in a + b]
    ca, cb = by_label[a.replace(" ", "_")].center(), by_label[b.replace(" ", "_")].center()
    assert abs(math.hypot(ca.X - cb.X, ca.Y - cb.Y) - float(Fraction(groups[0]["centre_distance_mm"]))) < 1e-3


def test_no_clash_and_every_mesh_has_backlash(fig3):
    s = fig3["summary"]
    assert s["clash_check"] is True and s["clashes"] == []
    assert len(s["meshes"]) == 6  # 4 spur meshes and the bevel set's 2


def test_glb_is_binary_gltf(fig3):
    data = fig3["glb"].read_bytes()
    assert data[:4] == b"glTF" and int.from_bytes(data[8:12], "little") == len(data)


def test_gears_put_through_each_other_clash_with_both_links_named(fig3):
    """A design violated on purpose: link 4's gear moved onto link 8's, in the same plane."""
    from build123d import Location

    from atlas.cad.clash import clashes

    model = fig3["model"]
    parts = {p.name: p for p in model.parts}
    g4 = next(p for n, p in parts.items() if n.startswith("link 4 spur gear"))
    g8 = next(p for n, p in parts.items() if n.startswith("link 8 spur gear"))
    dx = g8.solid.center().X - g4.solid.center().X + 6.0
    moved = type(g4)(g4.name, g4.link, g4.solid.moved(Location((dx, 0, 0))), g4.colour, g4.gear)
    near = [moved] + [p for p in model.parts if p is not g4 and p.link != 4]
    found = clashes(near, model.meshes)
    assert found, "the moved gear must clash"
    pairs = {frozenset((c.link_a, c.link_b)) for c in found}
    assert frozenset((4, 8)) in pairs
    text = next(c.text() for c in found if {c.link_a, c.link_b} == {4, 8})
    assert "link 4" in text and "link 8" in text and "intersect" in text


def test_meshing_gears_with_no_backlash_are_reported(fig3):
    """Two meshing gears pushed together: their common part is positive, reported as a clash."""
    from build123d import Location

    from atlas.cad.clash import clashes

    model = fig3["model"]
    a, b, dist = next(m for m in model.meshes if m[2] is not None and "link 3" in m[0] + m[1])
    parts = {p.name: p for p in model.parts}
    pa, pb = parts[a], parts[b]
    ca, cb = pa.solid.center(), pb.solid.center()
    ux, uy = (cb.X - ca.X) / dist, (cb.Y - ca.Y) / dist
    closer = type(pb)(pb.name, pb.link, pb.solid.moved(Location((-ux * 0.5, -uy * 0.5, 0))), pb.colour, pb.gear)
    found = clashes([pa, closer], model.meshes)
    assert len(found) == 1 and found[0].meshing and found[0].volume_mm3 > 0


def test_stack_order_puts_outer_tubes_below_inner_ones():
    """The layout alone: on axis a the nesting is outer 2, 5, 9, 7 inner, and every slab of an
    outer link lies below every slab of an inner one."""
    from atlas.gears.run import run
    from atlas import cad

    saved = run(load_example("fig3"), label="fig3", limit=1, **cad.example_request("fig3")).to_json()
    grm, _train, design, options, _t = saved_parts(saved, 1)
    L = layout.stack_order(layout.plan(grm, design, options), design)
    assert L.nesting["a"] == [2, 5, 9, 7]
    pos = {s: i for i, s in enumerate(L.order)}
    where = layout._items_on_axis(L, design, L.bevel_flip)
    for lab, order in L.nesting.items():
        for i, outer in enumerate(order):
            for inner in order[i + 1:]:
                for x in where.get((lab, outer), ()):
                    for y in where.get((lab, inner), ()):
                        if x[:2] != y[:2]:
                            assert pos[x[:2]] < pos[y[:2]], (lab, outer, inner, x, y)
    assert L.xy == {"a": (0.0, 0.0), "b": (21.0, 0.0), "c": (39.0, 0.0)}


def test_cli_errors_are_one_line(tmp_path, fig3):
    saved = tmp_path / "saved.json"
    saved.write_text(json.dumps(fig3["saved"]))
    assert_one_line_error(invoke("cad", saved, "--design", "7", "-o", tmp_path / "x.step"), "no design of that rank")
    assert_one_line_error(invoke("cad", saved, "-o", tmp_path / "x.obj"), "give a .step, .glb or .stl file")
    assert not (tmp_path / "x.step").exists()


def test_missing_extra_is_one_line(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "py_gearworks", None)
    assert_one_line_error(invoke("cad", "--example", "fig3", "-o", tmp_path / "x.step"), "pip install 'grm-atlas[cad]'")


def test_fig3_glb_in_the_report_viewer_of_headless_chromium(fig3, tmp_path_factory, tmp_path, monkeypatch):
    """The real model's GLB (the fixture's, from atlas.cad) on its GRM's card of the static report,
    opened from disk: <model-viewer> loads it with no console error and turns with the mouse."""
    from test_report import _need_browser, chrome, severe
    from test_view3d import _check_viewer

    _need_browser()
    import atlas.view3d as V
    from atlas_helpers import built_db, example_key
    from selenium.webdriver.common.by import By

    glb = fig3["glb"].read_bytes()
    monkeypatch.setattr(V, "default_glb", lambda saved, rank: glb)
    db = built_db(tmp_path_factory, 3, 9)
    saved = tmp_path / "fig3-saved.json"
    saved.write_text(json.dumps(fig3["saved"]))
    out = tmp_path / "site"
    assert invoke("report", "--out", out, "--db", db, "-q", "--design", f"{saved}#1").exit_code == 0
    key = example_key("fig3")
    assert (out / "3d" / f"{key}-1.glb").read_bytes() == glb
    drv = chrome(tmp_path)
    try:
        drv.get((out / "index.html").resolve().as_uri() + "#" + key)
        mv, = drv.find_element(By.ID, key).find_elements(By.CSS_SELECTOR, "figure.model3d model-viewer")
        _check_viewer(drv, mv, timeout_s=90)
        assert severe(drv) == []
    finally:
        drv.quit()
