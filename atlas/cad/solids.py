"""The solids of a gear-train design (build123d on OCP; involute gears by py_gearworks).

Every gear is an involute solid with its teeth (spur, internal, straight bevel), its module, the
design's tooth numbers and the ISO 53 basic rack of the design's options, a bore and a hub; each
link turning about an axis is a shaft (innermost) or a tube on it; each carrier is a plate holding
the bearings of its axes (with a post and a bearing block for a bevel partner axis); idlers turn
on pins fixed in their carrier's plate. Positions come from the design's geometry (centre
distances, idler positions) and the stacking order of :mod:`atlas.cad.layout`.

Assumptions (also in docs/CAD.md): face width ``FACE_WIDTH_MODULES`` modules unless
``face_width`` is given; backlash by thinning every tooth by ``BACKLASH_MODULES`` modules of arc
(py_gearworks' ``backlash``), at the design's exact centre distances; shafts and tubes of
``WALL_MM`` wall with ``CLEARANCE_MM`` radial clearance between nested members; plates
``PLATE_MM`` thick; slabs ``GAP_MM`` apart along the axes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..gears.schematic import _colour, saved_parts
from .layout import CadLayoutError, carrier_point, plan, stack_order

FACE_WIDTH_MODULES = 8  # spur face width b = 8 m (Shigley: 3p..5p, i.e. 9.4..15.7 m, for power gears; 8 m is compact)
BACKLASH_MODULES = 0.05  # circumferential backlash per gear, in modules
SHAFT_MM = 2.0  # radius of the innermost shaft on an axis
WALL_MM = 1.0  # tube wall
CLEARANCE_MM = 0.5  # radial clearance between nested shafts, tubes, holes and pins
PLATE_MM = 4.0
PLATE_RIM_MM = 3.0  # plate material around a hole
GAP_MM = 2.0  # between slabs along the axes
HUB_MM = 1.0  # a hub below each gear's face (inside the gap)
WEB_MM = 3.0  # a ring gear's web across its top
PIN_MM = 1.5  # idler pin radius
BLOCK_MM = 4.0  # bearing block of a bevel partner axis, along that axis
# meshes for glTF and STL: chordal deviation in mm and angle in radians of the kernel's
# tessellation (0.02 mm is under 2% of a module-1 tooth; finer files grow tenfold for no visible gain)
MESH_DEFLECTION_MM = 0.02
MESH_ANGLE_RAD = 0.3


@dataclass
class Part:
    name: str
    link: object  # a link number, or "idler 7-8/0"
    solid: object  # build123d Solid / Part
    colour: str
    gear: dict | None = None  # the gear's record (teeth, module, kind) for gears


@dataclass
class Model:
    title: str
    parts: list
    meshes: list  # (part name, part name, centre distance in mm or None for bevel pairs)
    layout: object
    notes: list = field(default_factory=list)

    def compound(self):
        from build123d import Color, Compound

        kids = []
        for p in self.parts:
            s = p.solid
            s.label = p.name
            s.color = Color(p.colour)
            kids.append(s)
        return Compound(label=self.title, children=kids)

    def write(self, path) -> None:
        """STEP (.step/.stp), binary glTF (.glb) or STL (.stl), by the path's suffix."""
        from build123d import export_gltf, export_step, export_stl

        path = str(path)
        low = path.lower()
        c = self.compound()
        if low.endswith((".step", ".stp")):
            ok = export_step(c, path)
        elif low.endswith(".glb"):
            ok = export_gltf(c, path, binary=True, linear_deflection=MESH_DEFLECTION_MM,
                             angular_deflection=MESH_ANGLE_RAD)
        elif low.endswith(".stl"):
            ok = export_stl(c, path, tolerance=MESH_DEFLECTION_MM, angular_tolerance=MESH_ANGLE_RAD)
        else:
            raise CadLayoutError(f"-o {path}: give a .step, .glb or .stl file")
        if ok is False:
            raise CadLayoutError(f"-o {path}: the CAD kernel could not write it")


def _frac(x) -> float:
    from fractions import Fraction

    return float(Fraction(str(x)))


def _cyl(r, z0, z1, x=0.0, y=0.0, r_in=0.0):
    from build123d import Cylinder, Pos, Align

    h = z1 - z0
    s = Pos(x, y, z0) * Cylinder(r, h, align=(Align.CENTER, Align.CENTER, Align.MIN))
    if r_in > 0:
        s = s - Pos(x, y, z0 - 1) * Cylinder(r_in, h + 2, align=(Align.CENTER, Align.CENTER, Align.MIN))
    return s


def build(saved: dict, rank: int = 1, face_width: float | None = None) -> Model:
    """The solids of design ``rank`` of a saved ``grm-atlas gears --format json``."""
    import py_gearworks as gw
    from build123d import Align, Box, Cylinder, Location

    grm, train, design, options, title = saved_parts(saved, rank)
    L = stack_order(plan(grm, design, options), design)
    links = list(grm.links)
    opts = options or {}
    alpha = math.radians(_frac(opts.get("pressure_angle_deg", 20)))
    ha = _frac(opts.get("addendum", 1))
    hf = _frac(opts.get("dedendum", "5/4"))
    geo = design.get("geometry") or {}
    geo_gears = [g for g in geo.get("gears", []) if g.get("role", "gear") == "gear"]
    by_gear = {g["gear"]: g for g in geo_gears}
    idlers = {(tuple(g["pair"]), g["index"]): g for g in geo.get("gears", []) if g.get("role") == "idler"}
    pairs = design.get("pairs", [])

    # radii of the nested members of every axis: innermost shaft first
    r_out: dict = {}
    r_in: dict = {}
    for lab, order in list(L.nesting.items()) + [(d, L.links_on.get(d, [])) for d in L.bevel_axes]:
        r = SHAFT_MM
        for i, w in enumerate(reversed(order)):
            r_in[(lab, w)] = 0.0 if i == 0 else r + CLEARANCE_MM
            r = r if i == 0 else r + CLEARANCE_MM + WALL_MM
            r_out[(lab, w)] = r

    def hole(lab):  # the hole a carrier needs for every member on a held axis
        ws = L.links_on.get(lab, [])
        return max((r_out[(lab, w)] for w in ws), default=SHAFT_MM) + CLEARANCE_MM

    def face(m):
        return face_width if face_width is not None else FACE_WIDTH_MODULES * m

    def spur_obj(teeth, m, ring, height, z0, xy):
        kw = dict(module=m, height=height, backlash=BACKLASH_MODULES, pressure_angle=alpha,
                  center=np.array([xy[0], xy[1], z0]))
        if ring:  # py_gearworks names a ring's outward depth its addendum
            return gw.SpurRingGear(teeth, addendum_coefficient=hf, dedendum_coefficient=ha,
                                   outside_ring_coefficient=hf + 3.0, **kw)
        return gw.SpurGear(teeth, addendum_coefficient=ha, dedendum_coefficient=hf, **kw)

    # ---- slab heights (bevel sets measured from their solids, built first at the origin)
    bevel_solids = [_bevel_set(gw, L, s_i, by_gear, pairs, alpha, ha, hf, r_out) for s_i in range(len(L.bevels))]
    height = {}
    for slab in L.order:
        kind, k = slab
        if kind == "plate":
            height[slab] = PLATE_MM
        elif kind == "mesh":
            ms = [_mesh_module(ref, by_gear, idlers) for ref in L.meshes[k]]
            has_ring = any(ref[0] == "gear" and by_gear[ref[1]]["kind"] == "ring" for ref in L.meshes[k])
            height[slab] = max(face(m) for m in ms) + (WEB_MM if has_ring else 0.0)
        else:
            height[slab] = bevel_solids[k]["zmax"] - bevel_solids[k]["zmin"]
    z0 = {}
    z = GAP_MM
    for slab in L.order:
        z0[slab] = z
        z += height[slab] + GAP_MM

    parts: list = []
    meshes: list = []
    used: dict = {}

    def uniq(name: str) -> str:  # two like gears of one link in two planes: numbered in build order
        used[name] = used.get(name, 0) + 1
        return name if used[name] == 1 else f"{name} #{used[name]}"

    top: dict = {}  # (axis, link) -> highest z of that link's solids on the axis
    low: dict = {}

    def reach(lab, link, zlo, zhi):
        top[(lab, link)] = max(top.get((lab, link), -1e9), zhi)
        low[(lab, link)] = min(low.get((lab, link), 1e9), zlo)

    def hangs(lab) -> bool:  # the axis's tubes hang from a plate above them
        return L.above.get(L.carrier_of_axis.get(lab), False)

    def bored(solid, lab, link, x, y, zlo, zhi, root_r, name, hub_up=False):
        """The gear bored for its shaft, with its hub on the side the shaft comes from (or on top,
        over a ring's web)."""
        b = r_out.get((lab, link), SHAFT_MM)
        if b >= root_r - 0.25:
            raise CadLayoutError(f"{name}: its shaft (radius {b:g} mm) reaches its root circle ({root_r:.3g} mm)")
        hub_r = min(b + max(1.0, 0.5 * (root_r - b)), root_r - 0.25)
        h0, h1 = (zlo, zhi + HUB_MM) if hub_up else (zlo - HUB_MM, zhi)
        return solid.fuse(_cyl(hub_r, h0, h1, x, y)) - _cyl(b, h0 - 1, h1 + 1, x, y)

    # ---- spur mesh planes: the first gear at phase 0, the others meshed to a placed partner
    for k, comp in enumerate(L.meshes):
        slab = ("mesh", k)
        web_below = L.web.get(k) == "bottom"
        zb = z0[slab] + (WEB_MM if web_below else 0.0)  # the teeth's lowest face
        objs = {}
        info = {}
        for ref in comp:
            if ref[0] == "gear":
                g = by_gear[ref[1]]
                xy = L.xy[g["axis"]]
                info[ref] = (g, xy, g["link"], g["axis"])
            else:
                g = idlers[(ref[1], ref[2])]
                pl = g["placements"][0]
                info[ref] = (g, carrier_point(L, pl["carrier"], pl["centre_mm"]), f"idler {ref[1][0]}-{ref[1][1]} no {ref[2] + 1}", None)
        edges = _mesh_edges(pairs, comp)
        names = {ref: uniq(_name(info[ref])) for ref in comp}
        placed = []
        for ref in comp:
            if ref in objs:
                continue
            todo = [ref]
            g, xy, _, _ = info[ref]
            m = _frac(g["module"])
            objs[ref] = spur_obj(g["teeth"], m, g["kind"] == "ring", face(m), zb, xy)
            while todo:
                a = todo.pop(0)
                placed.append(a)
                for b in sorted(edges.get(a, ()), key=repr):
                    if b in objs:
                        continue
                    gb, xyb, _, _ = info[b]
                    mb = _frac(gb["module"])
                    ob = spur_obj(gb["teeth"], mb, gb["kind"] == "ring", face(mb), zb, xyb)
                    xya = info[a][1]
                    direction = np.array([xyb[0] - xya[0], xyb[1] - xya[1], 0.0])
                    if np.linalg.norm(direction) < 1e-9:  # a pinion coaxial with its ring cannot be
                        raise CadLayoutError(f"gears {a} and {b} of one mesh plane share an axis")
                    if info[b][0]["kind"] == "ring":  # a ring is placed from its pinion: turn the view round
                        ob.mesh_to(objs[a], target_dir=-direction)
                    else:
                        ob.mesh_to(objs[a], target_dir=direction)
                    err = math.hypot(ob.center[0] - xyb[0], ob.center[1] - xyb[1])
                    if err > 1e-6:
                        raise CadLayoutError(f"gear {b}: py_gearworks meshes it {err:.3g} mm off the design's position")
                    ob.center = np.array([xyb[0], xyb[1], zb])
                    objs[b] = ob
                    meshes.append((names[a], names[b], math.hypot(xyb[0] - xya[0], xyb[1] - xya[1])))
                    todo.append(b)
        for ref in placed:
            g, xy, link, lab = info[ref]
            m = _frac(g["module"])
            ztop = zb + face(m)
            solid = objs[ref].build_part()
            name = names[ref]
            if g["kind"] == "ring":
                outer = m * (g["teeth"] / 2 + hf + 3.0)
                w0 = zb - WEB_MM if web_below else ztop
                web = _cyl(outer, w0, w0 + WEB_MM, xy[0], xy[1], r_in=r_out[(lab, link)] - 1e-3)
                solid = solid.fuse(web)
                # the ring's tube ends at its web: below the teeth, it leaves the plane to what is inside
                reach(lab, link, w0, w0 + WEB_MM) if web_below else reach(lab, link, zb, w0 + WEB_MM)
            elif lab is None:  # an idler on its carrier's pin
                carrier = g["placements"][0]["carrier"]
                root = m * (g["teeth"] / 2 - hf)
                if PIN_MM + CLEARANCE_MM >= root - 0.25:
                    raise CadLayoutError(f"{name}: its pin reaches its root circle")
                solid = solid - _cyl(PIN_MM + CLEARANCE_MM, zb - 1, ztop + 1, xy[0], xy[1])
                plate = ("plate", carrier)
                if L.above.get(carrier):  # the pin hangs from the plate above
                    pz, p0, p1 = z0[plate], zb, z0[plate]
                else:
                    pz = z0[plate] + PLATE_MM if plate in z0 else 0.0
                    p0, p1 = pz, ztop
                parts.append(Part(f"link {carrier} pin of {name}", carrier, _cyl(PIN_MM, p0, p1, xy[0], xy[1]),
                                  _colour(carrier, links)))
                L.__dict__.setdefault("pins", []).append((carrier, xy, pz, ztop))
            else:
                up = hangs(lab) or web_below
                solid = bored(solid, lab, link, xy[0], xy[1], zb, ztop, m * (g["teeth"] / 2 - hf), name, hub_up=up)
                reach(lab, link, zb - (0.0 if up else HUB_MM), ztop + (HUB_MM if up else 0.0))
            parts.append(Part(name, link, solid, "#999999" if lab is None else _colour(link, links), g))

    # ---- bevel sets at their slabs, with their carriers' posts
    posts = {}
    for s_i, bs in enumerate(bevel_solids):
        slab = ("bevel", s_i)
        s = L.bevels[s_i]
        ax = s["axis"]
        apex_z = z0[slab] - bs["zmin"]
        x0, y0 = L.xy[ax]
        U = _post_direction(L, s, (x0, y0))
        rot = _rotation_to(U)
        bnames = {gi: uniq(_gear_name(gear)) for gi, (_s, gear, _d, _l) in bs["gears"].items()}
        for gi, (solid, gear, axis_dir, lab) in bs["gears"].items():
            solid = solid.rotate(_z_axis(), rot).moved(Location((x0, y0, apex_z)))
            name = bnames[gi]
            parts.append(Part(name, gear["link"], solid, _colour(gear["link"], links), gear))
            if lab == ax:
                lo, hi = bs["extent"][gi]
                reach(ax, gear["link"], apex_z + lo - HUB_MM, apex_z + hi)
        for a, b in bs["meshes"]:
            meshes.append((bnames[a], bnames[b], None))
        posts[s_i] = (U, apex_z, bs)

    # ---- shafts and tubes of every link on every vertical axis
    for lab, order in L.nesting.items():
        x, y = L.xy[lab]
        c = L.carrier_of_axis[lab]
        for depth, w in enumerate(order):
            if c == grm.base:
                start = -PLATE_MM - 2.0 * (depth + 1)  # inner shafts reach lower, to their actuators
            elif L.above.get(c):  # hanging from the plate above, down to the link's lowest solid
                start = low.get((lab, w), z0[("plate", c)] - 6.0)
            else:
                start = z0[("plate", c)]
            if L.above.get(c):
                end = z0[("plate", c)] + PLATE_MM
            else:
                end = top.get((lab, w), start + PLATE_MM + 6.0)
            if ("plate", w) in z0 and L.pivot.get(w) == lab:
                start = min(start, z0[("plate", w)])
                end = max(end, z0[("plate", w)] + PLATE_MM)
            parts.append(Part(f"link {w} shaft axis {lab}", w,
                              _cyl(r_out[(lab, w)], start, end, x, y, r_in=r_in[(lab, w)]), _colour(w, links)))

    # ---- plates (the base's at z < 0)
    for slab in [("plate", grm.base)] + [s for s in L.order if s[0] == "plate"]:
        c = slab[1]
        zp = -PLATE_MM if c == grm.base else z0[slab]
        held = [lab for lab, k in L.carrier_of_axis.items() if k == c and lab not in L.bevel_axes]
        own = L.pivot.get(c)
        pts = []
        if own is not None:
            pts.append((L.xy[own], r_out[(own, c)] + PLATE_RIM_MM, r_in[(own, c)]))
        for lab in held:
            pts.append((L.xy[lab], hole(lab) + PLATE_RIM_MM, hole(lab)))
        for (pc, xy, _pz, _zt) in getattr(L, "pins", []):
            if pc == c:
                pts.append((xy, PIN_MM + PLATE_RIM_MM, 0.0))
        post = [(s_i, v) for s_i, v in posts.items() if L.bevels[s_i]["carrier"] == c]
        solids = []
        for s_i, (U, apex_z, bs) in post:
            s = L.bevels[s_i]
            d_lab = s["partners"][0]
            hr = hole(d_lab)
            side = 2 * (hr + PLATE_RIM_MM)
            reach_d = bs["reach"] + GAP_MM
            ax_xy = L.xy[s["axis"]]
            cx, cy = ax_xy[0] + U[0] * (reach_d + BLOCK_MM / 2), ax_xy[1] + U[1] * (reach_d + BLOCK_MM / 2)
            rot = _rotation_to(U)
            block = Box(BLOCK_MM, side, side).rotate(_z_axis(), rot).moved(Location((cx, cy, apex_z)))
            col_h = apex_z - side / 2 - (zp + PLATE_MM)
            column = Box(BLOCK_MM, side, col_h + 1e-3, align=(Align.CENTER, Align.CENTER, Align.MIN)).rotate(
                _z_axis(), rot).moved(Location((cx, cy, zp + PLATE_MM - 1e-3)))
            hole_cyl = Cylinder(hr, BLOCK_MM + 2, rotation=(0, 90, 0)).rotate(_z_axis(), rot).moved(Location((cx, cy, apex_z)))
            solids.append(block.fuse(column) - hole_cyl)
            pts.append(((cx, cy), side / 2, 0.0))
            for w in L.links_on.get(d_lab, []):  # the partner links' shafts along U, through the block
                r0 = bs["inner"].get(w, reach_d - 4.0)
                length = reach_d + BLOCK_MM + 1.0 - r0
                mid = r0 + length / 2
                sh = Cylinder(r_out[(d_lab, w)], length, rotation=(0, 90, 0))
                if r_in[(d_lab, w)] > 0:
                    sh = sh - Cylinder(r_in[(d_lab, w)], length + 2, rotation=(0, 90, 0))
                sh = sh.rotate(_z_axis(), rot).moved(Location((ax_xy[0] + U[0] * mid, ax_xy[1] + U[1] * mid, apex_z)))
                parts.append(Part(f"link {w} shaft axis {d_lab}", w, sh, _colour(w, links)))
        if not pts:
            continue
        plate = _plate(pts, zp)
        for sld in solids:
            plate = plate.fuse(sld)
        parts.append(Part(f"link {c} {'frame' if c == grm.base else 'plate'}", c, plate, _colour(c, links)))
    return Model(title, parts, meshes, L)


def _gear_name(g) -> str:
    return f"link {g['link']} {g['kind']} gear {g['teeth']}T axis {g['axis']}"


def _name(info) -> str:
    g, _xy, link, lab = info
    if lab is not None:
        return _gear_name(g)
    return f"idler {g['teeth']}T of pair {g['pair'][0]}-{g['pair'][1]} no {g['index'] + 1}"


def _mesh_module(ref, by_gear, idlers) -> float:
    g = by_gear[ref[1]] if ref[0] == "gear" else idlers[(ref[1], ref[2])]
    return _frac(g["module"])


def _mesh_edges(pairs, comp) -> dict:
    """Which refs of a mesh plane mesh which (a pair's chain through its idlers)."""
    edges: dict = {}
    members = set(comp)
    for p in pairs:
        if p["kind"] == "bevel":
            continue
        g0, g1 = p["gears"]
        chain = [("gear", g0)] + [("idler", tuple(p["pair"]), i) for i in range(p.get("idlers") or 0)] + [("gear", g1)]
        for a, b in zip(chain, chain[1:]):
            if a in members:
                edges.setdefault(a, set()).add(b)
                edges.setdefault(b, set()).add(a)
    return edges


def _z_axis():
    from build123d import Axis

    return Axis.Z


def _rotation_to(U) -> float:
    """Degrees about z that take +x to the horizontal direction U."""
    return math.degrees(math.atan2(U[1], U[0]))


def _post_direction(L, s, apex_xy):
    """The horizontal direction of a bevel set's partner axis: of -y, +y, -x, +x, the first that
    keeps farthest from the other vertical axes (a point behind the direction does not count; the
    arm lies along +x)."""
    best, best_d = None, -1.0
    for U in ((0.0, -1.0), (0.0, 1.0), (-1.0, 0.0), (1.0, 0.0)):
        d = math.inf
        for lab, (x, y) in L.xy.items():
            dx, dy = x - apex_xy[0], y - apex_xy[1]
            if lab == s["axis"] or dx * U[0] + dy * U[1] <= 0:
                continue
            d = min(d, abs(dx * U[1] - dy * U[0]))  # distance of the axis from the post's line
        if d > best_d:
            best, best_d = U, d
    return best


def _bevel_set(gw, L, s_i, by_gear, pairs, alpha, ha, hf, r_out) -> dict:
    """The gears of one bevel set in an apex frame (apex at the origin, the vertical axis along z,
    the partner axis along +x), bored; their z extent, each gear's extent along its axis, the
    partner gears' reach along +x and the meshing pairs."""
    s = L.bevels[s_i]
    flip = L.bevel_flip.get(s_i, False)
    ax = s["axis"]
    geo = {gi: by_gear[gi] for gi in s["gears"]}
    objs = {}
    sides = {}
    for gi, g in geo.items():
        sigma = g.get("cone_direction") or 1
        sides[gi] = -sigma if flip else sigma
    order = sorted(s["gears"], key=lambda gi: (geo[gi]["axis"] != ax, gi))
    meshes = []
    for p in s["pairs"]:
        meshes.append(tuple(p["gears"]))

    def make(gi):
        g = geo[gi]
        delta = math.radians(g["cone_angle_deg"])
        return gw.BevelGear(g["teeth"], cone_angle=2 * delta, module=_frac(g["module"]), height=g["face_width_mm"],
                            backlash=BACKLASH_MODULES, pressure_angle=alpha, addendum_coefficient=ha,
                            dedendum_coefficient=hf)

    root = order[0]
    o = make(root)
    # py_gearworks' bevel gear has its apex on +z above its body: turn it over for a gear above the apex
    objs[root] = o
    done = [root]
    todo = [root]
    while todo:
        a = todo.pop(0)
        for p in s["pairs"]:
            if a not in p["gears"]:
                continue
            b = p["gears"][1] if p["gears"][0] == a else p["gears"][0]
            if b in objs:
                continue
            ob = make(b)
            if geo[b]["axis"] == ax:  # on the vertical axis: below or above the apex, relative to the root
                target = np.array([0.0, 0.0, 1.0 if sides[b] != sides[root] else -1.0])
            else:
                target = np.array([1.0, 0.0, 0.0])
            ob.mesh_to(objs[a], target_dir=target)
            objs[b] = ob
            done.append(b)
            todo.append(b)
    apex = np.array(o.center_spherical, dtype=float)
    out = {}
    zmin, zmax, reach = 1e9, -1e9, 0.0
    extent = {}
    inner = {}
    for gi in done:
        g = geo[gi]
        part = objs[gi].build_part()
        part = part.moved(_loc(-apex))
        lab = g["axis"]
        axis_dir = np.array([0.0, 0.0, 1.0]) if lab == ax else np.array([1.0, 0.0, 0.0])
        bb = part.bounding_box()
        if lab == ax:
            lo, hi = bb.min.Z, bb.max.Z
        else:
            lo, hi = bb.min.X, bb.max.X
        b = r_out.get((lab, g["link"]), SHAFT_MM)
        from build123d import Cylinder, Pos

        if lab == ax:
            bore = Pos(0, 0, (lo + hi) / 2) * Cylinder(b, hi - lo + 2)
        else:
            bore = Pos((lo + hi) / 2, 0, 0) * Cylinder(b, hi - lo + 2, rotation=(0, 90, 0))
            reach = max(reach, hi)
            inner[g["link"]] = min(inner.get(g["link"], 1e9), lo + 0.5)
        part = part - bore
        out[gi] = (part, g, axis_dir, lab)
        extent[gi] = (lo, hi)
        bz = part.bounding_box()
        zmin, zmax = min(zmin, bz.min.Z), max(zmax, bz.max.Z)
    # the global frame turns the vertical axis over when the root gear belongs above the apex
    if sides[root] > 0:
        from build123d import Axis

        out = {gi: (pt.rotate(Axis.X, 180), g, d, lab) for gi, (pt, g, d, lab) in out.items()}
        extent = {gi: ((-hi, -lo) if out[gi][3] == ax else (lo, hi)) for gi, (lo, hi) in extent.items()}
        zmin, zmax = -zmax, -zmin
    half = max(hole_r for hole_r in [r_out.get((p, w), SHAFT_MM) for p in s["partners"] for w in L.links_on.get(p, [])] + [SHAFT_MM])
    zmin = min(zmin, -(half + CLEARANCE_MM + PLATE_RIM_MM))
    zmax = max(zmax, half + CLEARANCE_MM + PLATE_RIM_MM)
    return {"gears": out, "zmin": zmin, "zmax": zmax, "extent": extent, "reach": reach, "inner": inner,
            "meshes": meshes}


def _loc(v):
    from build123d import Location

    return Location((float(v[0]), float(v[1]), float(v[2])))


def _plate(pts, z):
    """A plate: a disc round each point joined to the first by a bar, with the holes cut."""
    from build123d import Box, Location

    (x0, y0), r0, _h0 = pts[0]
    s = _cyl(r0, z, z + PLATE_MM, x0, y0)
    for (x, y), r, _h in pts[1:]:
        s = s.fuse(_cyl(r, z, z + PLATE_MM, x, y))
        length = math.hypot(x - x0, y - y0)
        if length > 1e-9:
            w = 2 * min(r, r0)
            bar = Box(length, w, PLATE_MM).rotate(_z_axis(), math.degrees(math.atan2(y - y0, x - x0))).moved(
                Location(((x + x0) / 2, (y + y0) / 2, z + PLATE_MM / 2)))
            s = s.fuse(bar)
    for (x, y), _r, h in pts:
        if h > 0:
            s = s - _cyl(h, z - 1, z + PLATE_MM + 1, x, y)
    return s
