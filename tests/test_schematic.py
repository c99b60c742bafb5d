"""The functional representation of a gear-train design (atlas/gears/schematic.py): Fig. 3d's
two-module design of the geometry contract (carriers 2 spur, 5 bevel, link 6 one bevel gear)
drawn to scale, and `grm-atlas draw SAVED.json --design N`."""
from __future__ import annotations

import copy
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from atlas.gears.schematic import draw_design_file, saved_parts, schematic_svg
from atlas.model import GRMError
from atlas_helpers import assert_one_line_error, invoke, ok

SAMPLE = Path(__file__).parent / "data" / "fig3_gears_sample.json"
NS = "{http://www.w3.org/2000/svg}"


@pytest.fixture
def saved():
    return json.loads(SAMPLE.read_text())


def parse(svg: str):
    root = ET.fromstring(svg)
    assert root.tag == NS + "svg"
    return root, {e.get("id"): e for e in root.iter() if e.get("id")}


def px_per_mm(ids) -> float:
    bar = ids["scale-bar"]
    line = bar.find(NS + "line")
    return (float(line.get("x2")) - float(line.get("x1"))) / float(bar.get("data-mm"))


def points(el):
    return [tuple(map(float, p.split(","))) for p in el.get("points").split()]


def test_sample_is_valid_svg_with_every_link_and_gear_label(saved):
    svg = draw_design_file(saved, 1)
    root, ids = parse(svg)
    assert "http" not in svg.replace("http://www.w3.org/2000/svg", "")  # self-contained
    grm = saved["grm"]
    links = {v for tp in grm["turning_pairs"] for v in tp[:2]}
    assert links == set(range(1, 10))
    for v in links:
        assert f"link-label-{v}" in ids, v
    texts = {e.get("id"): "".join(e.itertext()) for e in root.iter(NS + "text") if e.get("id")}
    for g in saved["designs"][0]["gears"]:
        label = texts[f"gear-label-{g['gear']}"]
        assert label.startswith(f"{g['link']}: ") and f"z={g['teeth']} " in label, label
        assert f"m={g['module']}" in label, label
    assert ids["gear-3"].get("class") == "gear ring"
    assert "ring z=96" in texts["gear-label-3"]
    for v in (2, 5, 9):
        assert ids[f"actuator-{v}"] is not None and texts[f"input-label-{v}"] == f"input {v}"
    assert "fig3: design 1" in texts["title"]


def test_link_2_bar_is_40_mm_and_gears_to_scale(saved):
    _, ids = parse(draw_design_file(saved, 1))
    k = px_per_mm(ids)
    bar = ids["bar-2"]
    assert abs((float(bar.get("x2")) - float(bar.get("x1"))) / k - 40.0) < 0.01
    bar3 = ids["bar-3"]
    assert abs((float(bar3.get("x2")) - float(bar3.get("x1"))) / k - 18.0) < 0.01
    # spur gear 1 (link 8, 60 teeth, m = 1): 60 mm wide, centred on axis b, 40 mm from axis a
    xs = [x for x, _ in points(ids["gear-1"])]
    assert abs((max(xs) - min(xs)) / k - 60.0) < 0.01
    assert abs(((max(xs) + min(xs)) / 2 - float(bar.get("x1"))) / k - 40.0) < 0.01
    # the ring's opening is its pitch diameter, 1.25 * 96 = 120 mm, centred on b
    ring = points(ids["gear-3"])
    assert len(ring) == 8
    assert abs((ring[4][0] - ring[1][0]) / k - 120.0) < 0.01
    assert abs(((ring[4][0] + ring[1][0]) / 2 - float(bar.get("x2"))) / k) < 0.01
    # the pinion it surrounds (32 teeth, m = 1.25) touches the ring's pitch circle on the far side
    pin = [x for x, _ in points(ids["gear-2"])]
    assert abs((min(pin) - ring[1][0]) / k) < 0.01


def test_bevel_gears_at_their_cone_angles(saved):
    d = saved["designs"][0]
    for p in d["pairs"]:
        if p["kind"] == "bevel":
            p["teeth"] = [18, 24] if p["pair"][0] == 7 else [24, 18]
    for g in d["gears"]:
        if g["kind"] == "bevel":
            g["teeth"] = 24 if g["link"] == 6 else 18
    _, ids = parse(draw_design_file(saved, 1))
    k = px_per_mm(ids)
    side = math.degrees(math.atan2(18, 24))  # 36.87 degrees for gears 7 and 9 on axis a
    for gear in (4, 6):  # 7's and 9's bevel gears, axis a vertical
        pts = points(ids[f"gear-{gear}"])
        (x1, y1), (x2, y2) = pts[1], pts[2]
        assert abs(math.degrees(math.atan2(abs(x1 - x2), abs(y1 - y2))) - side) < 0.05
        assert abs((pts[1][0] - pts[0][0]) / k - 18.0) < 0.01  # outer pitch diameter
    pts = points(ids["gear-5"])  # link 6 on the horizontal axis d: cone angle 53.13 from d
    (x1, y1), (x2, y2) = pts[1], pts[2]
    assert abs(math.degrees(math.atan2(abs(y1 - y2), abs(x1 - x2))) - (90 - side)) < 0.05
    assert abs((pts[1][1] - pts[0][1]) / k + 24.0) < 0.01 or abs((pts[0][1] - pts[1][1]) / k - 24.0) < 0.01
    # the two side gears mesh 6 from opposite sides of the apex (on the line of axis d)
    apex_y = float(ids["pin-5-d"].get("y1"))
    ys4 = [y for _, y in points(ids["gear-4"])]
    ys6 = [y for _, y in points(ids["gear-6"])]
    assert (max(ys4) < apex_y < min(ys6)) or (max(ys6) < apex_y < min(ys4))


def test_idler_drawn_with_its_teeth(saved):
    p = saved["designs"][0]["pairs"][1]
    p.update(kind="external", idlers=1, idler_teeth=[20], ratio="-3")
    p.pop("ring")
    saved["designs"][0]["gears"][3]["kind"] = "spur"
    saved["designs"][0]["idlers"] = 1
    root, ids = parse(draw_design_file(saved, 1))
    k = px_per_mm(ids)
    idler = points(ids["idler-9-3-1"])
    xs = [x for x, _ in idler]
    assert abs((max(xs) - min(xs)) / k - 1.25 * 20) < 0.01
    assert ids["idler-9-3-1"].get("stroke-dasharray")
    texts = ["".join(e.itertext()) for e in root.iter(NS + "text")]
    assert "idler z=20 m=1.25" in texts
    assert "idler-9-3-1" not in parse(draw_design_file(json.loads(SAMPLE.read_text()), 1))[1]


def test_geometry_positions_are_used(saved):
    d = saved["designs"][0]
    d["geometry"] = {"axes": [{"carrier": 2, "axis": "a", "position_mm": [0.0, 0.0]},
                              {"carrier": 2, "axis": "b", "position_mm": [24.0, 32.0]},
                              {"carrier": 3, "axis": "b", "position_mm": [0.0, 0.0]},
                              {"carrier": 3, "axis": "c", "position_mm": [0.0, 18.0]}],
                     "gears": [{"gear": 0, "role": "gear", "link": 7, "pitch_diameter_mm": 20.0}],
                     "planets": {"count": 1, "links": [6]}}
    _, ids = parse(draw_design_file(saved, 1))
    k = px_per_mm(ids)
    bar = ids["bar-2"]  # the true distance of a and b in carrier 2's plane: 40 mm
    assert abs((float(bar.get("x2")) - float(bar.get("x1"))) / k - 40.0) < 0.01


def test_planets_labelled_with_their_number(saved):
    saved["designs"][0]["planets"] = 3
    root, ids = parse(draw_design_file(saved, 1))
    assert "".join(ids["gear-label-5"].itertext()).endswith("\u00d73")
    assert "3 planets" in "".join(ids["subtitle"].itertext())


def test_deterministic_bytes(saved):
    a = draw_design_file(saved, 1)
    b = draw_design_file(copy.deepcopy(saved), 1)
    assert a == b
    grm, train, design, options, title = saved_parts(saved, 1)
    assert schematic_svg(grm, train, design, options, title=title) == a


def test_saved_parts_errors(saved):
    with pytest.raises(GRMError, match="no design of that rank"):
        saved_parts(saved, 2)
    with pytest.raises(GRMError, match="no 'designs' key"):
        saved_parts({"primary": [1, 2]}, 1)
    bad = dict(saved, target="nowhere")
    bad.pop("grm")
    with pytest.raises(GRMError, match="no 'grm' key"):
        saved_parts(bad, 1)


def test_cli_draw_saved_design(tmp_path, saved):
    path = tmp_path / "saved.json"
    path.write_text(json.dumps(saved))
    out = tmp_path / "out.svg"
    r = ok("draw", path, "--design", "1", "-o", out)
    assert r.stdout == f"wrote {out}\n"
    assert out.read_text() == draw_design_file(saved, 1)
    ok("draw", path, "-o", tmp_path / "default.svg")  # rank 1 by default
    assert (tmp_path / "default.svg").read_text() == out.read_text()
    # the GRM named by target when the JSON has no grm key
    no_grm = dict(saved)
    no_grm.pop("grm")
    p2 = tmp_path / "target.json"
    p2.write_text(json.dumps(no_grm))
    ok("draw", p2, "--design", "1", "-o", tmp_path / "t.svg")
    assert (tmp_path / "t.svg").read_text() == out.read_text()


def test_cli_draw_saved_design_errors(tmp_path, saved):
    path = tmp_path / "saved.json"
    path.write_text(json.dumps(saved))
    assert_one_line_error(invoke("draw", path, "--design", "7", "-o", tmp_path / "x.svg"), "--design 7", "rank")
    assert_one_line_error(invoke("draw", path, "--design", "1", "-o", tmp_path / "x.png"), ".svg")
    neither = tmp_path / "neither.json"
    neither.write_text(json.dumps({"designs_not": []}))
    assert_one_line_error(invoke("draw", neither, "-o", tmp_path / "x.svg"), "primary")
    grm_file = Path(__file__).resolve().parent.parent / "atlas" / "data" / "examples" / "fig3.json"
    assert_one_line_error(invoke("draw", grm_file, "--design", "1", "-o", tmp_path / "x.svg"), "--design", "designs")
    assert not (tmp_path / "x.svg").exists()
    # a GRM file still draws its graph
    ok("draw", grm_file, "-o", tmp_path / "graph.svg")
    assert 'class="node primary"' in (tmp_path / "graph.svg").read_text()


def test_cli_draws_what_gears_prints(tmp_path):
    """The JSON `gears --format json` prints today draws (the paper's geometry, one idler)."""
    r = ok("gears", "--example", "fig3", "--pattern", "x x x / 0 0 x / 0 x 0", "--share", "6:7,9",
           "--bevel", "5:a,d", "--spur", "2:a,b", "--spur", "3:b,c", "--limit", "1", "--no-per-geometry",
           "--format", "json")
    saved = tmp_path / "gears.json"
    saved.write_text(r.stdout)
    ok("draw", saved, "--design", "1", "-o", tmp_path / "d.svg")
    root, ids = parse((tmp_path / "d.svg").read_text())
    design = json.loads(r.stdout)["designs"][0]
    for p in design["pairs"]:
        if p["idlers"]:
            j, k = p["pair"]
            assert f"idler-{j}-{k}-1" in ids
    for v in range(1, 10):
        assert f"link-label-{v}" in ids


def test_gear_figures_script_draws_a_saved_design(tmp_path):
    import subprocess
    import sys

    root = Path(__file__).resolve().parent.parent
    r = subprocess.run([sys.executable, str(root / "scripts" / "gear_figures.py"), str(tmp_path), "--from", str(SAMPLE)],
                       capture_output=True, text=True, cwd=root, env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "fig3-gears.svg").read_text() == draw_design_file(str(SAMPLE), 1)


def test_idler_at_its_layout_position(saved):
    d = saved["designs"][0]
    p = d["pairs"][1]
    p.update(kind="external", idlers=1, idler_teeth=[20], ratio="-3")
    p.pop("ring")
    d["gears"][3]["kind"] = "spur"
    d["geometry"] = {"axes": [{"carrier": 2, "axis": "a", "position_mm": [0.0, 0.0]},
                              {"carrier": 2, "axis": "b", "position_mm": [40.0, 0.0]}],
                     "gears": [{"gear": None, "role": "idler", "link": None, "pair": [9, 3], "kind": "spur",
                                "teeth": 20, "module": "1.25", "axis": None, "pitch_diameter_mm": 25.0,
                                "placements": [{"carrier": 2, "centre_mm": [12.3, 20.1]}]}]}
    _, ids = parse(draw_design_file(saved, 1))
    k = px_per_mm(ids)
    xs = [x for x, _ in points(ids["idler-9-3-1"])]
    assert abs(((max(xs) + min(xs)) / 2 - float(ids["bar-2"].get("x1"))) / k - 12.3) < 0.01


# a 2-DOF atlas GRM whose base carries three axes meshed pairwise (a triangle), in the JSON that
# `gears --format json` printed before designs carried gears and modules
TRIANGLE = {
    "target": "721534495bb9e660402e9b05",
    "grm": {"primary": [0, 1, 2], "inputs": [1, 3],
            "turning_pairs": [[0, 1, "a"], [0, 3, "a"], [0, 4, "c"], [0, 5, "d"], [0, 6, "a"], [1, 2, "b"]],
            "gear_pairs": [[3, 4], [4, 5], [5, 6], [6, 2]]},
    "groups": [{"carrier": 0, "axes": ["a", "c"], "pairs": [[3, 4]]}, {"carrier": 0, "axes": ["c", "d"], "pairs": [[4, 5]]},
               {"carrier": 0, "axes": ["a", "d"], "pairs": [[5, 6]]}, {"carrier": 1, "axes": ["a", "b"], "pairs": [[6, 2]]}],
    "designs": [{"rank": 1, "pairs": [
        {"pair": [3, 4], "teeth": [17, 17], "kind": "external", "idlers": 0, "carrier": 0, "axes": ["a", "c"], "ratio": "-1"},
        {"pair": [4, 5], "teeth": [17, 17], "kind": "external", "idlers": 0, "carrier": 0, "axes": ["c", "d"], "ratio": "-1"},
        {"pair": [5, 6], "teeth": [17, 17], "kind": "external", "idlers": 0, "carrier": 0, "axes": ["d", "a"], "ratio": "-1"},
        {"pair": [6, 2], "teeth": [17, 17], "kind": "external", "idlers": 0, "carrier": 1, "axes": ["a", "b"], "ratio": "-1"}],
        "shared": [{"link": 4, "teeth": 17, "pairs": [[3, 4], [4, 5]]}, {"link": 5, "teeth": 17, "pairs": [[4, 5], [5, 6]]},
                   {"link": 6, "teeth": 17, "pairs": [[5, 6], [6, 2]]}],
        "structure_matrix": [["1", "-1"], ["0", "1"]], "idlers": 0, "distinct_gears": 5}]}


def test_triangle_of_axes_closed_and_coaxial_gears_in_separate_planes():
    root, ids = parse(draw_design_file(TRIANGLE, 1))
    k = px_per_mm(ids)
    gears = {}
    for el in root.iter(NS + "polygon"):
        if (el.get("class") or "").startswith("gear"):
            label = "".join(ids[f"gear-label-{el.get('id')[5:]}"].itertext())
            gears.setdefault(int(label.split(":")[0]), []).append(el)
    assert sorted(gears) == [2, 3, 4, 5, 6] and len(gears[5]) == 2 and len(gears[6]) == 2  # long shared gears
    x_a = float(ids["bar-1"].get("x1"))

    def centre(el):
        xs = [x for x, _ in points(el)]
        return ((max(xs) + min(xs)) / 2 - x_a) / k

    # c at 17 mm on the line of view, d where 17 mm from a and from c meet: 8.5 mm along, off the line
    assert abs(centre(gears[4][0]) - 17.0) < 0.01
    for el in gears[5]:
        assert abs(centre(el) - 8.5) < 0.01 and el.get("stroke-dasharray")
    assert not gears[4][0].get("stroke-dasharray")
    # 3 and 6 both turn about a: never in one gear plane
    ys3 = [y for _, y in points(gears[3][0])]
    for el in gears[6]:
        ys6 = [y for _, y in points(el)]
        assert max(ys6) <= min(ys3) or max(ys3) <= min(ys6)


def test_ids_are_unique():
    for obj in (json.loads(SAMPLE.read_text()), TRIANGLE):
        root = ET.fromstring(draw_design_file(obj, 1))
        found = [e.get("id") for e in root.iter() if e.get("id")]
        assert len(found) == len(set(found))


def test_write_schematics_one_file_per_design(tmp_path, saved):
    from atlas.gears.schematic import write_schematics

    second = dict(copy.deepcopy(saved["designs"][0]), rank=2)
    obj = dict(saved, designs=[saved["designs"][0], second],
               best_per_geometry=[{"geometry": [{"carrier": 2, "axes": ["a", "b"], "kind": "spur"}],
                                   "design": saved["designs"][0]},
                                  {"geometry": [{"carrier": 2, "axes": ["a", "b"], "kind": "bevel"}], "design": None}])
    paths = write_schematics(obj, tmp_path / "out")
    assert [p.name for p in paths] == ["design-1.svg", "design-2.svg", "geometry-1.svg"]
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["design-1.svg", "design-2.svg", "geometry-1.svg"]
    assert paths[0].read_text() == draw_design_file(saved, 1)
    assert "fig3: design 2" in paths[1].read_text()
    assert "best of geometry 2:a,b spur" in paths[2].read_text()
