"""Gear dimensions, the layout and the physical checks of gear-train designs, and the efficiency
estimate: every check passes the sample design of Fig. 3d's geometry (two modules, no idler) and rejects a design built to violate it."""
from __future__ import annotations

import copy
import math
from fractions import Fraction as F
from math import gcd

import pytest

from atlas.model import GRM, load_example
from atlas.gears import geometry as geo
from atlas.gears.efficiency import efficiency, warnings
from atlas.gears.geometry import LayoutError, layout
from atlas.gears.physics import CHECKS, assembly_ok, assess, physical_checks, polygon_inequalities

from gears_samples import SAMPLE_DESIGN, SAMPLE_OPTIONS, SAMPLE_TRAIN, build_design, train_json

FIG3 = load_example("fig3")
PLANET6 = [{"link": 6, "carrier": 5, "axis": "d", "central_axis": "a"}]


def run(grm, train, design, options=SAMPLE_OPTIONS):
    g = layout(grm, train, design, options)
    return g, physical_checks(grm, train, design, g, options)


def failing(checks):
    return sorted(k for k, v in checks.items() if not v)


def gear(geom, gi, role="gear", copy_=0):
    return next(e for e in geom["gears"] if e["gear"] == gi and e["role"] == role and e.get("copy", 0) == copy_)


def fig3_design(changes=None, shares=((6, [[7, 6], [6, 9]]),), centre=None):
    """The sample design as build_design specs (two modules on carrier 2, link 6 one bevel
    gear), with ``changes``: pair -> spec fields replaced."""
    specs = [
        {"pair": [7, 8], "teeth": [20, 60], "kind": "external"},
        {"pair": [9, 3], "teeth": [32, 96], "kind": "internal", "ring": 3, "module": "1.25"},
        {"pair": [7, 6], "teeth": [18, 18], "kind": "bevel", "sign": -1},
        {"pair": [6, 9], "teeth": [18, 18], "kind": "bevel", "sign": 1},
        {"pair": [8, 4], "teeth": [18, 18], "kind": "external"}]
    for sp in specs:
        sp.update((changes or {}).get(tuple(sp["pair"]), {}))
    return build_design(FIG3, specs, shares=list(shares), centre=centre)


# --------------------------------------------------------------------------- dimensions


def test_spur_and_ring_dimensions_follow_iso53():
    d = geo.spur_dimensions(20, "1", False, 20)
    assert (d["pitch"], d["tip"], d["root"]) == (20, 22, F(35, 2))
    assert d["base"] == pytest.approx(20 * math.cos(math.radians(20)))
    r = geo.spur_dimensions(96, "1.25", True, 20)
    assert (r["pitch"], r["tip"], r["root"], r["rim"]) == (120, F(235, 2), F(985, 8), F(985, 8) + F(15, 2))


def test_minimum_teeth_from_the_pressure_angle():
    assert geo.undercut_min_teeth(20) == pytest.approx(2 / math.sin(math.radians(20)) ** 2)
    assert 17 < geo.undercut_min_teeth(20) < 18  # so 18 teeth at 20 degrees
    assert geo.undercut_min_teeth(25) == pytest.approx(11.198, abs=1e-3)
    assert 33 < geo.ring_min_teeth(20) < 34  # a 34-tooth ring at 20 degrees


def test_bevel_cone_angles():
    # 90 degrees: tan(gamma1) = z1/z2
    assert geo.bevel_cone_angle(18, 18, 90) == pytest.approx(45)
    assert geo.bevel_cone_angle(18, 17, 90) == pytest.approx(math.degrees(math.atan(18 / 17)))
    # any shaft angle: the two cones add up to it
    for s in (60, 90, 120):
        assert geo.bevel_cone_angle(20, 37, s) + geo.bevel_cone_angle(37, 20, s) == pytest.approx(s)
    b = geo.bevel_dimensions(18, 18, "1", 90)
    R = 18 / (2 * math.sin(math.radians(45)))
    assert b["outer_cone_distance"] == pytest.approx(R)
    assert b["face_width"] == pytest.approx(R / 3)  # R/3 < 10 m
    assert geo.bevel_dimensions(60, 20, "1", 90)["face_width"] == pytest.approx(10)  # 10 m < R/3
    assert b["virtual_teeth"] == pytest.approx(18 / math.cos(math.radians(45)))
    assert b["face_angle_deg"] == pytest.approx(45 + math.degrees(math.atan(1 / R)))


def test_cone_directions_follow_the_rolling_condition():
    """s = -sigma_j sigma_k, derived from the rolling of two cones about one apex: the relative
    angular velocity w_j u_j - w_k u_k lies along the contact line."""
    for gj, gk, sj, sk in ((30, 50, 1, 1), (30, 50, 1, -1), (25, 40, -1, 1)):
        cj = [sj * 1.0, 0.0]  # cone axes in the plane of the two axes (reference u_j = x, u_k = y)
        ck = [0.0, sk * 1.0]
        # contact line: at gj from cj and gk from ck, between them
        l = [math.sin(math.radians(gk)) * cj[0] + math.sin(math.radians(gj)) * ck[0],
             math.sin(math.radians(gk)) * cj[1] + math.sin(math.radians(gj)) * ck[1]]
        # w_j u_j - w_k u_k parallel to l with u_j = (1,0), u_k = (0,1): w_j / (-w_k) = l_x / l_y
        ratio = -l[0] / l[1]  # w_j / w_k
        want = -sj * sk * math.sin(math.radians(gk)) / math.sin(math.radians(gj))
        assert ratio == pytest.approx(want)
    assert geo.shaft_angle_of_pair(60, -1) == 60 and geo.shaft_angle_of_pair(60, 1) == 120


def test_circle_intersection():
    pts = geo.circle_intersection((0, 0), 5, (8, 0), 5)
    assert pts == [pytest.approx((4, 3)), pytest.approx((4, -3))]
    assert geo.circle_intersection((0, 0), 1, (8, 0), 1) == []
    assert len(geo.circle_intersection((0, 0), 4, (8, 0), 4)) == 1


# --------------------------------------------------------------------------- the sample design


def test_sample_fig3_design_passes_every_check():
    g, checks = run(FIG3, SAMPLE_TRAIN, SAMPLE_DESIGN)
    assert set(checks) == set(CHECKS)
    assert failing(checks) == []
    pos = {(a["carrier"], a["axis"]): a["position_mm"] for a in g["axes"]}
    assert pos == {(2, "a"): [0.0, 0.0], (2, "b"): [40.0, 0.0], (3, "b"): [0.0, 0.0], (3, "c"): [18.0, 0.0]}
    ring = gear(g, 3)
    assert (ring["tip_diameter_mm"], ring["root_diameter_mm"], ring["rim_diameter_mm"]) == (117.5, 123.125, 130.625)
    assert gear(g, 0)["placements"] == [{"carrier": 2, "centre_mm": [0.0, 0.0]}]
    b7, b6, b9 = gear(g, 4), gear(g, 5), gear(g, 6)
    assert b7["cone_angle_deg"] == b6["cone_angle_deg"] == b9["cone_angle_deg"] == 45.0
    # e_6_7 = -1: same way; e_9_6 = +1: 9 points the other way from 6 (a differential)
    assert b7["cone_direction"] * b6["cone_direction"] == 1 and b6["cone_direction"] * b9["cone_direction"] == -1
    assert g["planets"] == {"count": 1, "links": [6]}


def test_layout_is_deterministic():
    a = layout(FIG3, SAMPLE_TRAIN, SAMPLE_DESIGN, SAMPLE_OPTIONS)
    b = layout(FIG3, copy.deepcopy(SAMPLE_TRAIN), copy.deepcopy(SAMPLE_DESIGN), dict(SAMPLE_OPTIONS))
    assert a == b


# --------------------------------------------------------------------------- undercut


def test_undercut_rejects_a_17_tooth_pinion():
    d = copy.deepcopy(SAMPLE_DESIGN)
    d["pairs"][4]["teeth"] = [17, 17]
    d["gears"][7]["teeth"] = d["gears"][8]["teeth"] = 17
    d["groups"][2]["centre_distance_mm"] = "17"
    _, checks = run(FIG3, SAMPLE_TRAIN, d)
    assert failing(checks) == ["undercut"]


def test_undercut_rejects_a_bevel_gear_by_its_virtual_teeth():
    # 12:40 at 90 degrees: z_v = 12 / cos(atan(12/40)) = 12.5 < 17.1, though 40 teeth are plenty
    d = fig3_design({(7, 6): {"teeth": [12, 40]}, (6, 9): {"teeth": [40, 12]}})
    _, checks = run(FIG3, train_json(FIG3, PLANET6), d)
    assert failing(checks) == ["undercut"]


# --------------------------------------------------------------------------- internal gears


def _ring_variant(ring_teeth, pinion_teeth, module):
    d = copy.deepcopy(SAMPLE_DESIGN)
    d["pairs"][1].update({"teeth": [pinion_teeth, ring_teeth], "module": module,
                          "ratio": str(F(ring_teeth, pinion_teeth))})
    d["gears"][2].update({"teeth": pinion_teeth, "module": module})
    d["gears"][3].update({"teeth": ring_teeth, "module": module})
    return d


def test_internal_gears_rejects_a_30_tooth_ring():
    d = _ring_variant(30, 18, "20/3")  # 20/3 (30 - 18)/2 = 40 mm, the group's centre distance
    _, checks = run(FIG3, SAMPLE_TRAIN, d)
    assert failing(checks) == ["internal_gears"]
    ok = _ring_variant(40, 24, "5")  # 5 (40 - 24)/2 = 40; a pinion of 24 clears a 40-tooth ring's tip
    assert failing(run(FIG3, SAMPLE_TRAIN, ok)[1]) == []


def test_internal_gears_rejects_involute_interference():
    """A standard 36-tooth ring with an 18-tooth pinion at 20 degrees: the ring's tip circle
    (r 17 m) passes inside the pinion's interference point (r 17.19 m), KHK's condition
    z_p/z_r >= 1 - tan(alpha_a)/tan(alpha) fails (0.5 < 0.723); the difference of 18 teeth
    meets the tooth-difference rule, so involute interference alone rejects it."""
    from atlas.gears.model import min_pinion_teeth
    from atlas.gears.physics import involute_clear

    a = math.radians(20)
    assert not involute_clear(36, 18, a, 1.0) and involute_clear(40, 24, a, 1.0)
    # the search's table (KHK's ratio form) and the check's geometric form agree on every pair
    for zr in range(34, 101):
        for zp in range(18, zr - 11):
            assert involute_clear(zr, zp, a, 1.0) == (zp >= min_pinion_teeth(zr, F(20))), (zr, zp)
    d = _ring_variant(36, 18, "40/9")  # 40/9 (36 - 18)/2 = 40 mm
    assert failing(run(FIG3, SAMPLE_TRAIN, d)[1]) == ["internal_gears"]


def test_internal_gears_rejects_a_tooth_difference_below_12():
    d = _ring_variant(40, 30, "8")  # 8 (40 - 30)/2 = 40 mm
    assert failing(run(FIG3, SAMPLE_TRAIN, d)[1]) == ["internal_gears"]


def _ring_with_idler(ring_teeth):
    return fig3_design({(9, 3): {"teeth": [18, ring_teeth], "idler_teeth": [20]}})


def test_internal_gears_rejects_a_pinion_that_leaves_its_ring():
    tr = train_json(FIG3, PLANET6)
    good = _ring_with_idler(96)  # ring tip radius 58.75 mm: pinion at 40 mm reaches 52.5 (+0.5)
    g, checks = run(FIG3, tr, good)
    assert failing(checks) == []
    idler = next(e for e in g["gears"] if e["role"] == "idler")
    a, b = (0.0, 0.0), (40.0, 0.0)
    c = idler["placements"][0]["centre_mm"]
    assert math.dist(a, c) == pytest.approx(1.25 * (18 + 20) / 2, abs=1e-6)
    assert math.dist(b, c) == pytest.approx(1.25 * (96 - 20) / 2, abs=1e-6)
    bad = _ring_with_idler(60)  # ring tip radius 36.25 mm: the pinion reaches 52.5 mm
    _, checks = run(FIG3, tr, bad)
    assert "internal_gears" in failing(checks)
    assert checks["centre_distances"] and checks["idlers"] and checks["undercut"]


# --------------------------------------------------------------------------- centre distances


def test_centre_distances_rejects_a_group_distance_the_pairs_do_not_make():
    d = copy.deepcopy(SAMPLE_DESIGN)
    d["groups"][0]["centre_distance_mm"] = "41"
    _, checks = run(FIG3, SAMPLE_TRAIN, d)
    assert failing(checks) == ["centre_distances"]


def test_centre_distances_checks_fixed_lengths_exactly():
    opts = dict(SAMPLE_OPTIONS, lengths=[{"carrier": 2, "axes": ["b", "a"], "mm": "40"}])
    assert run(FIG3, SAMPLE_TRAIN, SAMPLE_DESIGN, opts)[1]["centre_distances"]
    opts = dict(SAMPLE_OPTIONS, lengths=[{"carrier": 2, "axes": ["a", "b"], "mm": "40.001"}])
    assert failing(run(FIG3, SAMPLE_TRAIN, SAMPLE_DESIGN, opts)[1]) == ["centre_distances"]


def test_centre_distances_recomputes_from_the_positions():
    g = layout(FIG3, SAMPLE_TRAIN, SAMPLE_DESIGN, SAMPLE_OPTIONS)
    g["axes"][3]["position_mm"] = [18.5, 0.0]  # carrier 3, axis c moved
    for e in g["gears"]:
        if e["gear"] == 8:
            e["placements"][0]["centre_mm"] = [18.5, 0.0]
    checks = physical_checks(FIG3, SAMPLE_TRAIN, SAMPLE_DESIGN, g, SAMPLE_OPTIONS)
    assert not checks["centre_distances"] and not checks["planar_closure"]


# --------------------------------------------------------------------------- planar closure

# A 2-DOF GRM whose carrier 2 holds three parallel axes a, b, e meshed pairwise: [5,8] a-e,
# [8,3] e-b, [7,3] a-b.
TRIANGLE = GRM((1, 2, 3), (2, 5), ((1, 2, "a"), (2, 3, "b"), (1, 5, "a"), (2, 8, "e"), (1, 7, "a")),
               ((5, 8), (8, 3), (7, 3)), "triangle")


def _externals(grm, teeth: dict):
    """A design of external spur pairs, module 1: pair -> teeth."""
    return build_design(grm, [{"pair": list(pr), "teeth": list(t), "kind": "external"} for pr, t in teeth.items()])


def _triangle(ab_teeth):
    return _externals(TRIANGLE, {(5, 8): (30, 20), (8, 3): (20, 30), (7, 3): ab_teeth})


def test_planar_closure_places_a_triangle_of_centre_distances():
    tr = train_json(TRIANGLE)
    g, checks = run(TRIANGLE, tr, _triangle([20, 30]))
    assert failing(checks) == []
    pos = {a["axis"]: a["position_mm"] for a in g["axes"]}
    assert pos["a"] == [0.0, 0.0] and pos["b"] == [25.0, 0.0]  # a the carrier's own axis, b on +x
    assert math.dist(pos["a"], pos["e"]) == pytest.approx(25, abs=1e-6)
    assert math.dist(pos["b"], pos["e"]) == pytest.approx(25, abs=1e-6)


def test_planar_closure_rejects_a_triangle_that_cannot_close():
    tr = train_json(TRIANGLE)
    d = _triangle([40, 62])  # a-b 51 mm > a-e 25 + e-b 25
    with pytest.raises(LayoutError) as err:
        layout(TRIANGLE, tr, d, SAMPLE_OPTIONS)
    assert err.value.check == "planar_closure" and "cannot close" in str(err.value)
    checks = physical_checks(TRIANGLE, tr, d, None, SAMPLE_OPTIONS)
    assert not checks["planar_closure"]
    # with the positions of a triangle that closes, the distances do not match
    forged = layout(TRIANGLE, tr, _triangle([20, 30]), SAMPLE_OPTIONS)
    assert not physical_checks(TRIANGLE, tr, d, forged, SAMPLE_OPTIONS)["planar_closure"]


def test_polygon_inequalities():
    assert polygon_inequalities({("a", "b"): F(5), ("b", "c"): F(3), ("a", "c"): F(4)})
    assert polygon_inequalities({("a", "b"): F(7), ("b", "c"): F(3), ("a", "c"): F(4)})  # degenerate: collinear
    assert not polygon_inequalities({("a", "b"): F(15, 2), ("b", "c"): F(3), ("a", "c"): F(4)})
    quad = {("a", "b"): F(10), ("b", "c"): F(3), ("c", "d"): F(3), ("a", "d"): F(3)}
    assert not polygon_inequalities(quad)
    quad[("a", "b")] = F(9)
    assert polygon_inequalities(quad)


def test_planar_closure_rejects_a_gear_that_hits_another_shaft():
    # [7,3] 10:40 at 25 mm with a 40-tooth gear 3 (tip radius 21) on b: the shaft on e (25 mm
    # away in the equilateral triangle) is within reach of gear 3's tip circle
    d = _triangle([10, 40])
    g, checks = run(TRIANGLE, train_json(TRIANGLE), d)
    assert not checks["planar_closure"]


# --------------------------------------------------------------------------- idlers


def _two_idlers(cd="23", idlers=(20, 20)):
    return fig3_design({(8, 4): {"teeth": [20, 20], "idler_teeth": list(idlers)}}, centre={2: cd})


def test_idlers_are_placed_meshing_their_neighbours():
    tr = train_json(FIG3, PLANET6)
    d = _two_idlers()
    g, checks = run(FIG3, tr, d)
    assert failing(checks) == []
    i0, i1 = (e["placements"][0]["centre_mm"] for e in g["gears"] if e["role"] == "idler")
    b, c = (0.0, 0.0), (23.0, 0.0)
    assert math.dist(b, i0) == pytest.approx(20, abs=1e-6)
    assert math.dist(i0, i1) == pytest.approx(20, abs=1e-6)
    assert math.dist(i1, c) == pytest.approx(20, abs=1e-6)
    assert math.dist(i0, c) >= 11 + 11 + 0.5  # idler 0 clears gear 4


def test_idlers_rejects_an_idler_that_touches_the_far_gear():
    tr = train_json(FIG3, PLANET6)
    d = _two_idlers()
    g = layout(FIG3, tr, d, SAMPLE_OPTIONS)
    # idler 0 meshes gear 8 (on b) and idler 1, and just touches gear 4 (on c): the chain's
    # distances stay exact
    b, c = (0.0, 0.0), (23.0, 0.0)
    i0 = geo.circle_intersection(b, 20.0, c, 22.0)[0]
    i1 = geo.circle_intersection(i0, 20.0, c, 20.0)[0]
    idl = [e for e in g["gears"] if e["role"] == "idler"]
    idl[0]["placements"][0]["centre_mm"] = [round(i0[0], 6), round(i0[1], 6)]
    idl[1]["placements"][0]["centre_mm"] = [round(i1[0], 6), round(i1[1], 6)]
    checks = physical_checks(FIG3, tr, d, g, SAMPLE_OPTIONS)
    assert not checks["idlers"] and checks["centre_distances"]


def test_idlers_rejects_a_17_tooth_idler_and_missing_idlers():
    tr = train_json(FIG3, PLANET6)
    d = _two_idlers(idlers=(17, 20))
    g, checks = run(FIG3, tr, d)
    assert not checks["idlers"] and not checks["undercut"]
    d = _two_idlers()
    g = layout(FIG3, tr, d, SAMPLE_OPTIONS)
    g["gears"] = [e for e in g["gears"] if not (e["role"] == "idler" and e["index"] == 1)]
    assert not physical_checks(FIG3, tr, d, g, SAMPLE_OPTIONS)["idlers"]


def test_an_idler_chain_that_cannot_reach_raises():
    tr = train_json(FIG3, PLANET6)
    d = _two_idlers(cd="70")  # 20 + 20 + 20 mm of chain < 70
    with pytest.raises(LayoutError) as err:
        layout(FIG3, tr, d, SAMPLE_OPTIONS)
    assert err.value.check == "idlers"


# --------------------------------------------------------------------------- bevel cones


def test_bevel_cones_rejects_overlapping_cones_at_one_apex():
    # link 6 two bevel gears: [7,6] 17:18 and [6,9] 17:18; gear 6' (18, 46.6 degrees, axis d) and
    # gear 9 (18, 46.6 degrees, axis a) do not mesh, and 46.6 + 46.6 > 90
    tr = train_json(FIG3, PLANET6)
    d = fig3_design({(7, 6): {"teeth": [17, 18]}, (6, 9): {"teeth": [17, 18], "sign": -1}}, shares=())
    g, checks = run(FIG3, tr, d)
    assert gear(g, 5)["cone_angle_deg"] == gear(g, 7)["cone_angle_deg"] == pytest.approx(math.degrees(math.atan(18 / 17)), abs=1e-6)
    assert "bevel_cones" in failing(checks)


def test_bevel_cones_rejects_directions_against_the_signs():
    g = layout(FIG3, SAMPLE_TRAIN, SAMPLE_DESIGN, SAMPLE_OPTIONS)
    for e in g["gears"]:
        if e["gear"] == 6:
            e["cone_direction"] = -e["cone_direction"]  # now 7 and 9 point the same way
    assert failing(physical_checks(FIG3, SAMPLE_TRAIN, SAMPLE_DESIGN, g, SAMPLE_OPTIONS)) == ["bevel_cones"]


def test_bevel_cones_rejects_one_gear_with_two_pitch_cones():
    d = copy.deepcopy(SAMPLE_DESIGN)
    # gear 5 (link 6, 18 teeth) meshing an 18 and a 30: two cone angles for one gear
    d["pairs"][3].update({"teeth": [18, 30], "ratio": "5/3"})
    d["gears"][6]["teeth"] = 30
    g = layout(FIG3, SAMPLE_TRAIN, d, SAMPLE_OPTIONS)
    assert not physical_checks(FIG3, SAMPLE_TRAIN, d, g, SAMPLE_OPTIONS)["bevel_cones"]


# --------------------------------------------------------------------------- planets


def _planetary(sun, planet, ring, planets):
    """fig3 with carrier 5 spur: link 6 a planet meshing sun 7 and ring 9; link 9 also has a
    second ring, meshing link 3 on carrier 2 at the centre distance of [7,8] (one ring for both
    would put carrier 2's pinion and carrier 5's planet in one plane at one radius: mesh_planes)."""
    cd = (sun + planet) // 2
    return build_design(FIG3, [
        {"pair": [7, 8], "teeth": [cd, cd], "kind": "external"},
        {"pair": [7, 6], "teeth": [sun, planet], "kind": "external"},
        {"pair": [6, 9], "teeth": [planet, ring], "kind": "internal", "ring": 9},
        {"pair": [9, 3], "teeth": [ring, ring - 2 * cd], "kind": "internal", "ring": 9},
        {"pair": [8, 4], "teeth": [18, 18], "kind": "external"}],
        shares=[(6, [[7, 6], [6, 9]])], planets=planets)


@pytest.mark.parametrize("n,ok", [(1, True), (2, True), (3, True), (4, True), (5, False), (6, False)])
def test_planets_assembly_and_neighbour_clearance(n, ok):
    # sun 18, planet 24, ring 66 (a planet of 24 clears the ring's tip: no involute interference):
    # 84/n integer for 1,2,3,4,6; 5 or 6 planets of tip diameter 26 mm do not fit on a radius of
    # 21 mm (2 * 21 * sin 36 = 24.7 < 26.5)
    tr = train_json(FIG3, PLANET6)
    g, checks = run(FIG3, tr, _planetary(18, 24, 66, n))
    assert checks["planets"] is ok
    assert [k for k in failing(checks) if k != "planets"] == ([] if n < 5 else ["planar_closure"])
    copies = [e for e in g["gears"] if e["role"] == "planet"]
    assert len(copies) == n - 1
    planet = next(e for e in g["gears"] if e["role"] == "gear" and e["link"] == 6)
    centres = [planet["placements"][0]["centre_mm"]] + [e["placements"][0]["centre_mm"] for e in copies]
    for c in centres:
        assert math.hypot(*c) == pytest.approx(21, abs=1e-6)


def test_planets_rejects_sun_17_ring_51_with_3_planets():
    tr = train_json(FIG3, PLANET6)
    checks = run(FIG3, tr, _planetary(17, 17, 51, 3))[1]
    assert not checks["planets"]  # 68 / 3 is no integer
    assert run(FIG3, tr, _planetary(17, 17, 51, 4))[1]["planets"]  # 68 / 4 = 17


def test_assembly_condition_matches_the_textbook_formulas():
    for zs in range(12, 40):
        for zr in range(zs + 12, zs + 60, 7):
            for n in range(1, 7):
                assert assembly_ok([(-1, zs, 17), (1, zr, 17)], n) == ((zs + zr) % n == 0)
    # stepped planet: n | (Z_A p_B + Z_B p_A) / gcd(p_A, p_B), one mesh external, one internal
    for za, pa, pb, zb in ((20, 18, 24, 70), (21, 16, 20, 80), (30, 20, 18, 75), (17, 19, 23, 91)):
        for n in range(1, 8):
            want = ((za * pb + zb * pa) // gcd(pa, pb)) % n == 0
            assert assembly_ok([(-1, za, pa), (1, zb, pb)], n) == want
    # both external (two suns): the difference
    for za, pa, pb, zb in ((20, 18, 24, 14), (30, 20, 18, 33)):
        for n in range(1, 8):
            want = (abs(za * pb - zb * pa) // gcd(pa, pb)) % n == 0
            assert assembly_ok([(-1, za, pa), (-1, zb, pb)], n) == want


def test_planets_without_a_planet_link_raise():
    with pytest.raises(LayoutError) as err:
        layout(FIG3, dict(SAMPLE_TRAIN, planet_links=[]), dict(SAMPLE_DESIGN, planets=3), SAMPLE_OPTIONS)
    assert err.value.check == "planets"


def test_bevel_planets_need_room_on_the_cone():
    # sample (bevel differential, sides 18 + 18 = 36): 2, 3, 4 planets assemble, 5 do not; face
    # cone 49.5 degrees: copies 180 and 120 degrees apart fit (2 * 49.5 = 99), 90 do not
    tr = SAMPLE_TRAIN
    for n, ok in ((2, True), (3, True), (4, False), (5, False)):
        d = dict(SAMPLE_DESIGN, planets=n)
        g, checks = run(FIG3, tr, d)
        assert checks["planets"] is ok, n
    assert assembly_ok([(-1, 18, 18), (1, 18, 18)], 4)
    assert not assembly_ok([(-1, 18, 18), (1, 18, 18)], 5)


# --------------------------------------------------------------------------- efficiency

# A simple planetary as a 1-DOF GRM: sun 3 (input) and carrier 2 (joint 1) on the base's axis a,
# planet 4 on the carrier (axis b), the ring on the base 1.
PLANETARY = GRM((1, 2), (3,), ((1, 2, "a"), (1, 3, "a"), (2, 4, "b")), ((3, 4), (4, 1)), "planetary")


@pytest.mark.parametrize("zs,zp,zr", [(18, 36, 90), (20, 25, 70), (30, 18, 66)])
def test_efficiency_of_a_simple_planetary_matches_the_textbook(zs, zp, zr):
    d = {"pairs": [{"pair": [3, 4], "kind": "external", "idlers": 0}, {"pair": [4, 1], "kind": "internal", "idlers": 0}],
         "ratios": {"e_4_3": str(F(-zp, zs)), "e_1_4": str(F(zr, zp))}}
    e = efficiency(PLANETARY, d)["inputs"][0]
    i0 = F(zr, zs)  # |basic ratio|
    assert e["joint_torques"] == [str(1 + i0)]  # the torque ratio sun -> carrier, ring fixed
    eta1, eta2 = F(98, 100), F(99, 100)
    # first order: (1 + |i0| eta0') / (1 + |i0|) with eta0' = 1 - (1 - eta1) - (1 - eta2)
    assert F(e["efficiency_exact"]) == (1 + i0 * (eta1 + eta2 - 1)) / (1 + i0)
    # the exact textbook value with eta0 = eta1 eta2 differs by a second-order term only
    book = (1 + i0 * eta1 * eta2) / (1 + i0)
    assert book - F(e["efficiency_exact"]) == i0 / (1 + i0) * (1 - eta1) * (1 - eta2)
    # both meshes carry the latent power |i0|/(1+|i0|) of the input
    assert [F(m["power_ratio"]) for m in e["meshes"]] == [i0 / (1 + i0)] * 2


def test_efficiency_of_the_sample_and_its_joint_torques():
    e = efficiency(FIG3, SAMPLE_DESIGN, SAMPLE_OPTIONS)
    by = {x["input"]: x for x in e["inputs"]}
    # the joint torques of a unit input torque are the columns of the design's structure matrix
    A = SAMPLE_DESIGN["structure_matrix"]
    for c, link in enumerate(FIG3.inputs):
        assert by[link]["joint_torques"] == [row[c] for row in A]
    assert by[2]["efficiency_exact"] == "1"  # link 2 is joint 1: no mesh
    assert by[9]["efficiency_exact"] == "99/100"  # one internal mesh [9,3]
    # input 5: [7,8] and [8,4] carry all the power, the two bevel meshes half each (a differential)
    assert F(by[5]["efficiency_exact"]) == 1 - F(2, 100) - F(2, 100) - 2 * F(1, 2) * F(3, 100)
    assert warnings(SAMPLE_DESIGN, e, SAMPLE_OPTIONS) == []
    # other mesh efficiencies: input 9's one internal mesh
    e = efficiency(FIG3, SAMPLE_DESIGN, dict(SAMPLE_OPTIONS, mesh_efficiency={"internal": "0.995"}))
    assert e["mesh_efficiency"]["internal"] == "199/200"
    assert next(x for x in e["inputs"] if x["input"] == 9)["efficiency_exact"] == "199/200"


def test_each_idler_is_one_mesh_more():
    d = copy.deepcopy(SAMPLE_DESIGN)
    d["pairs"][4].update({"idlers": 2, "idler_teeth": [20, 20]})  # same ratio -1 with two idlers
    e = {x["input"]: x for x in efficiency(FIG3, d, SAMPLE_OPTIONS)["inputs"]}
    assert F(e[5]["efficiency_exact"]) == 1 - F(2, 100) - 3 * F(2, 100) - 2 * F(1, 2) * F(3, 100)


def test_warnings_flag_a_near_locked_differential():
    d = copy.deepcopy(SAMPLE_DESIGN)
    d["ratios"] = {"e_8_7": "-1", "e_3_9": "-1", "e_6_7": "51/56", "e_9_6": "11/10", "e_4_8": "-1"}  # e_6_7 e_9_6 = 561/560
    for p in d["pairs"]:
        p["ratio"] = d["ratios"]["e_%d_%d" % (p["pair"][1], p["pair"][0])]
    e = efficiency(FIG3, d, SAMPLE_OPTIONS)
    col5 = next(x for x in e["inputs"] if x["input"] == 5)
    # A[joint 3][input 5] = e_8_7 e_4_8 / (1 - e_6_7 e_9_6) = -560
    assert col5["joint_torques"][2] == "-560"
    assert F(col5["largest_power_ratio"]) > 100
    d["structure_matrix"] = [[t[c] for t in (x["joint_torques"] for x in e["inputs"])] for c in range(3)]
    w = warnings(d, e, SAMPLE_OPTIONS)
    assert any(line.startswith("input 5: mesh") and "near-locked" in line for line in w)
    assert any(line.startswith("joint 3, input 5: torque gain -560") for line in w)
    assert all("\n" not in line for line in w)
    assert warnings(d, e, dict(SAMPLE_OPTIONS, gain_bound="1000", power_bound="100000", min_efficiency="-1e9")) == []


def test_layout_checks_and_efficiency_are_fast():
    import time

    t = time.process_time()
    for _ in range(20):
        g = layout(FIG3, SAMPLE_TRAIN, SAMPLE_DESIGN, SAMPLE_OPTIONS)
        physical_checks(FIG3, SAMPLE_TRAIN, SAMPLE_DESIGN, g, SAMPLE_OPTIONS)
        efficiency(FIG3, SAMPLE_DESIGN, SAMPLE_OPTIONS)
    assert (time.process_time() - t) / 20 < 0.1  # measured: a few ms


# --------------------------------------------------------------------------- designs of the search

from gears_samples import SEARCH_DESIGNS, search_design  # noqa: E402


@pytest.mark.parametrize("i", range(len(SEARCH_DESIGNS)))
def test_search_designs_statics_match_their_structure_matrix(i):
    grm, d = search_design(SEARCH_DESIGNS[i])
    e = efficiency(grm, d)
    for c, x in enumerate(e["inputs"]):
        assert x["joint_torques"] == [row[c] for row in d["structure_matrix"]]
        assert 0 < x["efficiency"] <= 1
    tr = train_json(grm)
    g = layout(grm, tr, d, {})
    assert layout(grm, tr, d, {}) == g
    checks = physical_checks(grm, tr, d, g, {})
    # the old default admitted 17 teeth: too few for a spur gear; a 17:17 bevel gear has 24 virtual teeth
    spur_teeth = {z for p in d["pairs"] if p["kind"] != "bevel" for z in p["teeth"]}
    assert checks["undercut"] is (min(spur_teeth, default=18) >= 18)


def test_two_equal_bevel_pairs_of_one_group_collide():
    # fig3 carrier 2 bevel: [7,8] and [9,3] 18:18 between the same axes a, b share the apex, and
    # equal cones at equal cone distances: 7 and 9 (coaxial, on a) or 8 and 3 (on b) point the same
    # way whichever flip
    grm, d = search_design(SEARCH_DESIGNS[2])
    checks = physical_checks(grm, train_json(grm), d, layout(grm, train_json(grm), d, {}), {})
    assert failing(checks) == ["bevel_cones"]
    grm, d = search_design(SEARCH_DESIGNS[3])  # all spur, 18 and 19 teeth
    assert failing(physical_checks(grm, train_json(grm), d, layout(grm, train_json(grm), d, {}), {})) == []


def test_assess_gives_geometry_checks_efficiency_and_warnings():
    a = assess(FIG3, SAMPLE_TRAIN, SAMPLE_DESIGN, SAMPLE_OPTIONS)
    assert a["layout_error"] is None and failing(a["checks"]) == [] and a["warnings"] == []
    assert a["geometry"] == layout(FIG3, SAMPLE_TRAIN, SAMPLE_DESIGN, SAMPLE_OPTIONS)
    assert [x["efficiency_exact"] for x in a["efficiency"]["inputs"]] == ["1", "93/100", "99/100"]
    b = assess(TRIANGLE, train_json(TRIANGLE), _triangle([40, 62]), SAMPLE_OPTIONS)
    assert b["geometry"] is None and "cannot close" in b["layout_error"] and "\n" not in b["layout_error"]
    assert not b["checks"]["planar_closure"]
    c = assess(FIG3, train_json(FIG3, PLANET6), _two_idlers(cd="70"), SAMPLE_OPTIONS)
    # no geometry: the checks that need positions (or cone directions) are not shown to hold
    assert c["geometry"] is None and "idlers" in c["layout_error"] or "bridge" in c["layout_error"]
    assert failing(c["checks"]) == ["bevel_cones", "centre_distances", "idlers", "planar_closure"]


def test_a_shared_bevel_gear_at_another_shaft_angle():
    # shaft angle 60: link 6 (18) meshes 7 (18) with s = -1 (cone axes 60 apart) and 9 with s = +1
    # (120 apart): one pitch cone of 30 degrees needs cos 60 = (N9 - N7) / (2 N6), N9 = 36
    d = copy.deepcopy(SAMPLE_DESIGN)
    d["groups"][1]["shaft_angle_deg"] = "60"
    d["pairs"][3].update({"teeth": [18, 36], "ratio": "2"})
    d["gears"][6]["teeth"] = 36
    opts = dict(SAMPLE_OPTIONS, shaft_angle_deg="60")
    g, checks = run(FIG3, SAMPLE_TRAIN, d, opts)
    assert failing(checks) == []
    assert gear(g, 5)["cone_angle_deg"] == pytest.approx(30, abs=1e-6)
    assert gear(g, 4)["cone_angle_deg"] == pytest.approx(30, abs=1e-6)
    assert gear(g, 6)["cone_angle_deg"] == pytest.approx(90, abs=1e-6)  # 36 teeth against 18 at 120: a crown gear
    d["pairs"][3].update({"teeth": [18, 35], "ratio": "35/18"})
    d["gears"][6]["teeth"] = 35
    assert not run(FIG3, SAMPLE_TRAIN, d, opts)[1]["bevel_cones"]


# A 2-DOF GRM whose carrier 2 holds a quadrilateral of parallel axes a-c-b-e-a: [5,8] a-c,
# [8,3] c-b, [3,9] b-e, [9,7] e-a (a flexible polygon: one free direction).
QUAD = GRM((1, 2, 3), (2, 5), ((1, 2, "a"), (2, 3, "b"), (1, 5, "a"), (2, 8, "c"), (2, 9, "e"), (1, 7, "a")),
           ((5, 8), (8, 3), (3, 9), (9, 7)), "quadrilateral")


def _quad(teeth_97):
    return _externals(QUAD, {(5, 8): (30, 20), (8, 3): (20, 30), (3, 9): (30, 20), (9, 7): teeth_97})


def test_planar_closure_closes_a_quadrilateral():
    tr = train_json(QUAD)
    g, checks = run(QUAD, tr, _quad([20, 30]))
    assert failing(checks) == []
    pos = {a["axis"]: a["position_mm"] for a in g["axes"]}
    for u, v in (("a", "c"), ("c", "b"), ("b", "e"), ("e", "a")):
        assert math.dist(pos[u], pos[v]) == pytest.approx(25, abs=1e-6)
    # a-b is no pair: its gears keep clear of each other's shafts (a rhombus, not folded flat)
    assert math.dist(pos["a"], pos["b"]) > 16 + 5 + 0.5
    with pytest.raises(LayoutError):  # e-a 80 mm > 25 + 25 + 25
        layout(QUAD, tr, _quad([60, 100]), SAMPLE_OPTIONS)
    assert not physical_checks(QUAD, tr, _quad([60, 100]), None, SAMPLE_OPTIONS)["planar_closure"]


def test_mesh_planes_rejects_two_gears_on_one_axis_in_one_plane():
    """Sun 7 shared by [7,8] and [7,6], ring 9 shared by [6,9] and [9,3], planet 6 one gear: the
    gears of 8 and of 3, both on axis b, fall in one plane."""
    tr = train_json(FIG3, PLANET6)
    d = build_design(FIG3, [
        {"pair": [7, 8], "teeth": [18, 24], "kind": "external"},
        {"pair": [7, 6], "teeth": [18, 24], "kind": "external"},
        {"pair": [6, 9], "teeth": [24, 66], "kind": "internal", "ring": 9},
        {"pair": [9, 3], "teeth": [66, 24], "kind": "internal", "ring": 9},
        {"pair": [8, 4], "teeth": [18, 18], "kind": "external"}],
        shares=[(7, [[7, 8], [7, 6]]), (6, [[7, 6], [6, 9]]), (9, [[6, 9], [9, 3]])], planets=1)
    _, checks = run(FIG3, tr, d)
    assert "mesh_planes" in failing(checks)
