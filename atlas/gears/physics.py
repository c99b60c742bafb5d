"""The physical checks of a gear-train design, apart from the search and from the layout.

:func:`physical_checks` reads a design record of ``grm-atlas gears --format json``, the
``geometry`` that :func:`atlas.gears.geometry.layout` returned for it (or ``None`` when the
layout failed) and the GRM, and recomputes every dimension from teeth, modules and the options
(exact Fractions where the quantity is rational) and every distance from the returned positions.
Each check is named; a design passes when all are true.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction

from ..model import GRM
from .geometry import RING_RIM_MODULES, frac, parse_options, shaft_diameter
from .model import RING_MIN_DIFF

CHECKS = ("undercut", "internal_gears", "centre_distances", "planar_closure", "mesh_planes", "bevel_cones", "planets",
          "idlers")
POS_TOL = 1e-5  # mm: the positions are rounded to 1e-6 mm
ANG_TOL = 1e-9  # degrees


# --------------------------------------------------------------------------- exact dimensions


def _tip_r(z: int, m: Fraction, ring: bool, ha: Fraction) -> Fraction:
    return m * (z - 2 * ha) / 2 if ring else m * (z + 2 * ha) / 2


def _rim_r(z: int, m: Fraction, hf: Fraction) -> Fraction:
    return m * (z + 2 * hf) / 2 + RING_RIM_MODULES * m


def _mesh_cd(z1: int, ring1: bool, z2: int, ring2: bool, m: Fraction) -> Fraction:
    """Centre distance of two meshing spur gears: m (z1 + z2)/2, or m |z1 - z2|/2 with a ring."""
    return m * (abs(z1 - z2) if (ring1 or ring2) else z1 + z2) / 2


def _sign(p: dict) -> int:
    return -1 if frac(p["ratio"]) < 0 else 1


def _cone(z: int, zo: int, cone_axes_deg: float) -> float:
    s = math.radians(cone_axes_deg)
    return math.degrees(math.atan2(math.sin(s), zo / z + math.cos(s)))


def _cone_axes_angle(shaft_deg: float, sign: int) -> float:
    # s = -sigma_j sigma_k: same-way cones (s = -1) make the shaft angle, s = +1 its supplement
    return shaft_deg if sign < 0 else 180.0 - shaft_deg


@dataclass
class _Body:
    """A solid in a carrier plane: a gear (tip circle; a ring is the annulus tip..rim), an idler or
    a shaft."""

    key: tuple
    carrier: int
    plane: int
    layer: object
    centre: tuple
    outer: float
    inner: float = 0.0  # a ring's tip radius (its bore)
    axis: tuple | None = None  # (axis label, copy) of the shaft it turns on
    link: int | None = None


def _clear(a: _Body, b: _Body, c: float) -> bool:
    d = math.hypot(a.centre[0] - b.centre[0], a.centre[1] - b.centre[1])
    if d + 1e-6 >= a.outer + b.outer + c:
        return True
    for big, small in ((a, b), (b, a)):
        if big.inner > 0 and d + small.outer + c <= big.inner + 1e-6:
            return True
    return False


@dataclass
class _Ctx:
    grm: GRM
    train: dict
    design: dict
    geometry: dict | None
    opts: object
    pairs: list = field(default_factory=list)
    gears: dict = field(default_factory=dict)
    groups: dict = field(default_factory=dict)
    n: int = 1
    planet_links: list = field(default_factory=list)
    axis_pos: dict = field(default_factory=dict)  # (carrier, axis) -> (x, y)
    axis_plane: dict = field(default_factory=dict)
    gear_at: dict = field(default_factory=dict)  # (gear, copy, carrier) -> (x, y)
    idler_at: dict = field(default_factory=dict)  # (pair index, t, copy) -> (carrier, (x, y), entry)
    sigma: dict = field(default_factory=dict)  # bevel gear -> cone direction
    geometry_ok: bool = True


def _context(grm, train, design, geometry, options) -> _Ctx:
    ctx = _Ctx(grm, train or {}, design, geometry, parse_options(options))
    ctx.pairs = list(design["pairs"])
    ctx.gears = {g["gear"]: g for g in design["gears"]}
    ctx.groups = {g["group"]: g for g in design.get("groups") or []}
    ctx.n = int(design.get("planets", ctx.opts.planets))
    ctx.planet_links = list(ctx.train.get("planet_links") or [])
    if geometry is None:
        ctx.geometry_ok = False
        return ctx
    try:
        for a in geometry["axes"]:
            ctx.axis_pos[(a["carrier"], a["axis"])] = tuple(float(x) for x in a["position_mm"])
            ctx.axis_plane[(a["carrier"], a["axis"])] = a.get("plane", 0)
        pidx = {tuple(p["pair"]): i for i, p in enumerate(ctx.pairs)}
        for e in geometry["gears"]:
            copy = e.get("copy", 0) or 0
            if e["role"] == "idler":
                pl = e["placements"][0]
                ctx.idler_at[(pidx[tuple(e["pair"])], e["index"], copy)] = (pl["carrier"], tuple(pl["centre_mm"]), e)
                continue
            for pl in e.get("placements") or []:
                ctx.gear_at[(e["gear"], copy, pl["carrier"])] = tuple(float(x) for x in pl["centre_mm"])
            if e["kind"] == "bevel" and copy == 0:
                ctx.sigma[e["gear"]] = e.get("cone_direction")
    except (KeyError, TypeError, ValueError, IndexError):
        ctx.geometry_ok = False
    return ctx


def _planet_of(ctx: _Ctx, p: dict):
    """The planet-link record a pair belongs to (its planet's link on the pair's carrier), or None."""
    for pl in ctx.planet_links:
        if pl["carrier"] == p["carrier"] and pl["link"] in p["pair"]:
            return pl
    return None


def _copies(ctx: _Ctx, p: dict) -> range:
    return range(ctx.n) if ctx.n > 1 and _planet_of(ctx, p) is not None else range(1)


def _chain(ctx: _Ctx, pi: int, copy: int):
    """The bodies of spur pair ``pi`` (copy ``copy`` of a planet pair) from j to k, with their
    teeth and ring flags; None when the geometry lacks a position."""
    p = ctx.pairs[pi]
    o = ctx.opts
    m = frac(p["module"])
    c = p["carrier"]
    pl = _planet_of(ctx, p) if copy else None
    out = []
    for side, gi in enumerate(p["gears"]):
        g = ctx.gears[gi]
        gc = copy if (pl is not None and g["link"] == pl["link"]) else 0
        ctr = ctx.gear_at.get((gi, gc, c))
        if ctr is None:
            return None
        ring = g["kind"] == "ring"
        z, gm = g["teeth"], frac(g["module"])
        body = _Body(("g", gi, gc), c, ctx.axis_plane.get((c, g["axis"]), 0), None, ctr, float(_rim_r(z, gm, o.dedendum) if ring else _tip_r(z, gm, False, o.addendum)),
                     float(_tip_r(z, gm, True, o.addendum)) if ring else 0.0, (g["axis"], gc), g["link"])
        out.append((body, z, ring))
        if side == 0:
            for t, zi in enumerate(p.get("idler_teeth") or []):
                got = ctx.idler_at.get((pi, t, copy))
                if got is None:
                    return None
                _, ctr_i, _ = got
                out.append((_Body(("i", pi, t, copy), c, ctx.axis_plane.get((c, p["axes"][0]), 0), None, ctr_i,
                                  float(_tip_r(int(zi), m, False, o.addendum))), int(zi), False))
    return out


def _dist(a, b) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def _near(d: float, want) -> bool:
    return abs(d - float(want)) <= POS_TOL


# --------------------------------------------------------------------------- the checks


def physical_checks(grm: GRM, train: dict, design: dict, geometry: dict | None, options: dict | None = None) -> dict[str, bool]:
    """Name -> passed for ``undercut``, ``internal_gears``, ``centre_distances``,
    ``planar_closure``, ``bevel_cones``, ``planets`` and ``idlers`` (docs: the physical checks).
    ``geometry`` is layout()'s result, or None when no layout exists (the checks that need
    positions then fail)."""
    ctx = _context(grm, train, design, geometry, options)
    return {
        "undercut": _undercut(ctx),
        "internal_gears": _internal_gears(ctx),
        "centre_distances": _centre_distances(ctx),
        "planar_closure": _planar_closure(ctx),
        "mesh_planes": _mesh_planes(ctx),
        "bevel_cones": _bevel_cones(ctx),
        "planets": _planets(ctx),
        "idlers": _idlers(ctx),
    }


def _zmin(ctx: _Ctx) -> float:
    return 2 * float(ctx.opts.addendum) / math.sin(ctx.opts.alpha) ** 2


def _undercut(ctx: _Ctx) -> bool:
    """External spur gears, idlers (and planets, which are gears of the design) have at least
    ``2 h_a*/sin^2(alpha)`` teeth; bevel gears by their virtual teeth ``z / cos(gamma)``."""
    zmin = _zmin(ctx) - 1e-12
    for g in ctx.gears.values():
        if g["kind"] == "spur" and g["teeth"] < zmin:
            return False
    for p in ctx.pairs:
        if any(int(z) < zmin for z in p.get("idler_teeth") or []):
            return False
        if p["kind"] == "bevel":
            S = _cone_axes_angle(float(_shaft_deg(ctx, p)), _sign(p))
            nj, nk = p["teeth"]
            for z, zo in ((nj, nk), (nk, nj)):
                if z / math.cos(math.radians(_cone(z, zo, S))) < zmin:
                    return False
    return True


def _shaft_deg(ctx: _Ctx, p: dict) -> Fraction:
    return frac(ctx.groups.get(p["group"], {}).get("shaft_angle_deg", ctx.opts.shaft_angle_deg))


def involute_clear(z_ring: int, z_pinion: int, alpha: float, addendum: float) -> bool:
    """The ring's tip circle stays outside the pinion's interference point (where the line of
    action touches the pinion's base circle), at the standard centre distance a = m (z_r - z_p)/2:
    r_a^2 >= r_b^2 + (a sin alpha)^2, in modules (no involute interference)."""
    r_tip = z_ring / 2 - addendum
    r_base = z_ring / 2 * math.cos(alpha)
    a = (z_ring - z_pinion) / 2
    return r_tip * r_tip + 1e-9 >= r_base * r_base + (a * math.sin(alpha)) ** 2


def _internal_gears(ctx: _Ctx) -> bool:
    """Ring teeth >= 2 h_a*/(1 - cos(alpha)); ring - pinion >= 12 (and ring - the idler it meshes);
    no involute interference between the ring and the gear meshing it (:func:`involute_clear`);
    with idlers, the pinion and every idler not meshing the ring lie inside its tip circle."""
    o = ctx.opts
    rmin = 2 * float(o.addendum) / (1 - math.cos(o.alpha)) - 1e-12
    for g in ctx.gears.values():
        if g["kind"] == "ring" and g["teeth"] < rmin:
            return False
    c = float(o.clearance_mm)
    for pi, p in enumerate(ctx.pairs):
        kinds = [ctx.gears[gi]["kind"] for gi in p["gears"]]
        if p["kind"] != "internal":
            if "ring" in kinds:
                return False
            continue
        j, k = p["pair"]
        if p.get("ring") not in (j, k):
            return False
        rs = 0 if p["ring"] == j else 1
        if kinds[rs] != "ring" or kinds[1 - rs] == "ring":
            return False
        zr, zp = p["teeth"][rs], p["teeth"][1 - rs]
        if zr - zp < RING_MIN_DIFF:
            return False
        idl = [int(z) for z in p.get("idler_teeth") or []]
        if not involute_clear(zr, idl[0] if idl and rs == 0 else idl[-1] if idl else zp, o.alpha, float(o.addendum)):
            return False
        if idl:
            adjacent = idl[0] if rs == 0 else idl[-1]
            if zr - adjacent < RING_MIN_DIFF:
                return False
            if not ctx.geometry_ok:
                return False
            for copy in _copies(ctx, p):
                bodies = _chain(ctx, pi, copy)
                if bodies is None:
                    return False
                ring_b = bodies[0][0] if rs == 0 else bodies[-1][0]
                # the pinion and every idler but the ring's neighbour
                members = bodies[2:] if rs == 0 else bodies[:-2]
                for b, _, _ in members:
                    if _dist(b.centre, ring_b.centre) + b.outer + c > ring_b.inner + 1e-6:
                        return False
    return True


def _centre_distances(ctx: _Ctx) -> bool:
    """Idler-free spur pairs at the group's centre distance exactly (m (z1 +- z2)/2 in exact
    numbers); every pair's axes, idler chain link and planet copy at its distance in the returned
    positions; fixed lengths met exactly."""
    for p in ctx.pairs:
        if p["kind"] == "bevel":
            continue
        g = ctx.groups.get(p["group"])
        if g is None or g.get("centre_distance_mm") is None:
            return False
        cd = frac(g["centre_distance_mm"])
        if not p.get("idlers"):
            nj, nk = p["teeth"]
            ring = p["kind"] == "internal"
            if _mesh_cd(nj, ring, nk, False, frac(p["module"])) != cd:
                return False
    for carrier, axes, mm in ctx.opts.lengths:
        hits = [g for p in ctx.pairs if p["carrier"] == carrier and tuple(sorted(p["axes"])) == axes and p["kind"] != "bevel"
                for g in [ctx.groups.get(p["group"])]]
        if not hits or any(g is None or frac(g.get("centre_distance_mm") or -1) != mm for g in hits):
            return False
    if not ctx.geometry_ok:
        return False
    for pi, p in enumerate(ctx.pairs):
        if p["kind"] == "bevel":
            continue
        cd = frac(ctx.groups[p["group"]]["centre_distance_mm"])
        a, b = (ctx.axis_pos.get((p["carrier"], ax)) for ax in p["axes"])
        if a is None or b is None or not _near(_dist(a, b), cd):
            return False
        m = frac(p["module"])
        for copy in _copies(ctx, p):
            bodies = _chain(ctx, pi, copy)
            if bodies is None:
                return False
            for (b1, z1, r1), (b2, z2, r2) in zip(bodies, bodies[1:]):
                if not _near(_dist(b1.centre, b2.centre), _mesh_cd(z1, r1, z2, r2, m)):
                    return False
    return True


def _spur_edges(ctx: _Ctx) -> dict:
    out: dict = {}
    for p in ctx.pairs:
        if p["kind"] == "bevel":
            continue
        g = ctx.groups.get(p["group"])
        if g is None or g.get("centre_distance_mm") is None:
            continue
        out.setdefault(p["carrier"], {})[tuple(sorted(p["axes"]))] = frac(g["centre_distance_mm"])
    return out


def polygon_inequalities(edges: dict) -> bool:
    """Every centre distance is at most the length of every other path between its two axes
    (the triangle and polygon inequalities of the carrier's axis graph), in exact numbers."""
    nodes = sorted({a for e in edges for a in e})
    for (u, v), d in edges.items():
        dist = {a: {b: (Fraction(0) if a == b else None) for b in nodes} for a in nodes}
        for (x, y), w in edges.items():
            if (x, y) != (u, v):
                dist[x][y] = dist[y][x] = w
        for k in nodes:
            for i in nodes:
                if dist[i][k] is None:
                    continue
                for j in nodes:
                    if dist[k][j] is not None and (dist[i][j] is None or dist[i][k] + dist[k][j] < dist[i][j]):
                        dist[i][j] = dist[i][k] + dist[k][j]
        if dist[u][v] is not None and dist[u][v] < d:
            return False
    return True


def _plane_bodies(ctx: _Ctx):
    """Per carrier: the gear and idler bodies of each spur pair's layer (keyed (pair, body)), the
    meshing relation and the shafts; None when the geometry lacks a position. Each pair meshes in
    a layer of its own along the axes; a shared gear is wide enough to reach its pairs' layers."""
    bodies: dict = {}  # carrier -> {(pair, key): body}
    mesh: set = set()
    for pi, p in enumerate(ctx.pairs):
        if p["kind"] == "bevel":
            continue
        for copy in _copies(ctx, p):
            ch = _chain(ctx, pi, copy)
            if ch is None:
                return None
            for b, _, _ in ch:
                b.layer = pi
                b.key = (pi, b.key)
                bodies.setdefault(p["carrier"], {})[b.key] = b
            for (b1, _, _), (b2, _, _) in zip(ch, ch[1:]):
                mesh.add(frozenset((b1.key, b2.key)))
    shafts: dict = {}
    for (c, ax), pos in ctx.axis_pos.items():
        on = sorted({(g["teeth"], frac(g["module"]), g["kind"] == "ring") for g in ctx.gears.values()
                     if g["kind"] != "bevel" and g["axis"] == ax and (g["gear"], 0, c) in ctx.gear_at})
        if not on:
            continue
        r = float(shaft_diameter(on)) / 2
        plane = ctx.axis_plane[(c, ax)]
        shafts.setdefault(c, []).append(_Body(("s", ax, 0), c, plane, None, pos, r, 0.0, (ax, 0)))
        # the planets' pins
        for pl in ctx.planet_links:
            if pl["carrier"] == c and pl["axis"] == ax and ctx.n > 1:
                gi = next((g["gear"] for g in ctx.gears.values() if g["link"] == pl["link"] and g["axis"] == ax
                           and (g["gear"], 0, c) in ctx.gear_at), None)
                for copy in range(1, ctx.n):
                    q = ctx.gear_at.get((gi, copy, c))
                    if q is None:
                        return None
                    shafts[c].append(_Body(("s", ax, copy), c, plane, None, q, r, 0.0, (ax, copy)))
    return bodies, mesh, shafts


def _mesh_planes(ctx: _Ctx) -> bool:
    """Gears joined by meshing or by being one shared gear turn in one plane, whichever carriers
    hold their axes: in one plane an axis line carries at most one external gear and one ring."""
    for members in _planes(ctx):
        on: dict = {}
        for gi in members:
            g = ctx.gears[gi]
            on.setdefault(g["axis"], []).append(g["kind"] == "ring")
        if any(sum(1 for r in v if not r) > 1 or sum(v) > 1 for v in on.values()):
            return False
    return True


def _planes(ctx: _Ctx) -> list[list[int]]:
    parent: dict = {}

    def find(x):
        while parent.setdefault(x, x) != x:
            x = parent[x]
        return x

    for p in ctx.pairs:
        if p["kind"] != "bevel":
            a, b = p["gears"]
            parent[find(a)] = find(b)
    planes: dict = {}
    for g in list(parent):
        planes.setdefault(find(g), []).append(g)
    return [sorted(v) for _k, v in sorted(planes.items())]


def _planar_closure(ctx: _Ctx) -> bool:
    """The centre distances of each carrier close (polygon inequalities; the positions realise
    them), and in each layer every gear clears the shafts it does not mesh at and every gear it
    does not mesh."""
    edges = _spur_edges(ctx)
    if not all(polygon_inequalities(e) for e in edges.values()):
        return False
    if not ctx.geometry_ok:
        return False
    for c, es in edges.items():
        for (u, v), d in es.items():
            a, b = ctx.axis_pos.get((c, u)), ctx.axis_pos.get((c, v))
            if a is None or b is None or ctx.axis_plane[(c, u)] != ctx.axis_plane[(c, v)] or not _near(_dist(a, b), d):
                return False
    for g in ctx.gears.values():
        if g["kind"] == "bevel":
            continue
        for (gi, copy, c), pos in ctx.gear_at.items():
            if gi == g["gear"] and copy == 0 and not (ctx.axis_pos.get((c, g["axis"])) and _dist(pos, ctx.axis_pos[(c, g["axis"])]) <= POS_TOL):
                return False
    got = _plane_bodies(ctx)
    return got is not None and not _plane_conflicts(ctx, *got)


def _plane_conflicts(ctx: _Ctx, bodies: dict, mesh: set, shafts: dict) -> list[tuple]:
    """(carrier, key, key) of every gear-shaft and gear-gear pair of one layer that collides."""
    cl = float(ctx.opts.clearance_mm)
    out = []
    for c, bs in bodies.items():
        items = sorted(bs.values(), key=lambda b: repr(b.key))
        for b in items:
            partners_axes = {o.axis for o in items if frozenset((b.key, o.key)) in mesh and o.axis is not None}
            for s in shafts.get(c, []):
                if s.plane != b.plane or s.axis == b.axis or s.axis in partners_axes:
                    continue
                if not _clear(b, s, cl):
                    out.append((c, b.key, s.key))
        for i, b in enumerate(items):
            for o in items[i + 1:]:
                if o.layer != b.layer or o.plane != b.plane or frozenset((b.key, o.key)) in mesh:
                    continue
                if not _clear(b, o, cl):
                    out.append((c, b.key, o.key))
    return out


def bevel_apexes(pairs: list[dict]) -> list[list[dict]]:
    """The bevel pairs of each apex: the groups of a carrier joined by shared gears (a group's two
    axes meet in one point; a shared gear has one cone, so one apex). Ordered by first group."""
    bev = [p for p in pairs if p["kind"] == "bevel"]
    groups_of: dict = {}  # gear -> its groups
    for p in bev:
        for gi in p["gears"]:
            groups_of.setdefault(gi, set()).add(p["group"])
    root: dict = {}  # group -> the first group of its apex
    for start in sorted({p["group"] for p in bev}):
        if start in root:
            continue
        root[start], todo = start, [start]
        while todo:
            g = todo.pop()
            for gi in sorted({gi for p in bev if p["group"] == g for gi in p["gears"]}):
                for g2 in sorted(groups_of[gi] - set(root)):
                    root[g2] = start
                    todo.append(g2)
    out: dict = {}
    for p in bev:
        out.setdefault(root[p["group"]], []).append(p)
    return sorted(out.values(), key=lambda ps: min(q["group"] for q in ps))


def bevel_cone_data(pairs: list[dict], gears: dict, shaft_deg, addendum) -> dict | None:
    """Bevel gear -> (pitch-cone angle, face-cone angle) in degrees, outer cone distance R and face
    width b in mm, from the teeth of each of its pairs; None when a gear gets two pitch cones.
    ``shaft_deg(pair)`` is the group's shaft angle."""
    ha = float(frac(addendum))
    out: dict = {}
    for p in pairs:
        S = _cone_axes_angle(float(shaft_deg(p)), _sign(p))
        nj, nk = p["teeth"]
        m = float(frac(p["module"]))
        for gi, z, zo in ((p["gears"][0], nj, nk), (p["gears"][1], nk, nj)):
            gam = _cone(z, zo, S)
            R = m * z / (2 * math.sin(math.radians(gam)))
            face = gam + math.degrees(math.atan(ha * m / R))
            if gi in out and abs(out[gi][0] - gam) > ANG_TOL:
                return None
            out.setdefault(gi, (gam, face, R, min(R / 3, 10 * m)))
    return out


def bevel_conflicts(pairs: list[dict], gears: dict, sigma: dict, cone: dict, shaft_deg, clearance) -> list[tuple[int, int]]:
    """The non-meshing bevel gears of one apex (``pairs``: its bevel pairs) that overlap, given the
    cone directions ``sigma`` and ``cone`` from :func:`bevel_cone_data`.

    Gears of one link on one axis with one direction and one cone are one body (a gear the design
    lists twice); other gears of one link on one axis are one rigid body and need not clear each
    other. Two other gears clear when the angle of their cone axes is at least the sum of their
    face-cone half angles, or when one lies nearer the apex than the other's toe (its outer cone
    distance plus the clearance at most the other's inner cone distance ``(R - b) cos`` of its face
    angle) with its shaft along the other's axis or outside the other's face cone. Gears on axes of
    different groups (their angle unknown) are not compared."""
    c = float(frac(clearance))

    def body(g):
        gg = gears[g]
        gam, _, R, _ = cone[g]
        return (gg["link"], gg["axis"], sigma[g], round(gam, 9), round(R, 9))

    rep: dict = {}
    for g in sorted(sigma):
        rep.setdefault(body(g), g)
    canon = {g: rep[body(g)] for g in sigma}
    meshing = {frozenset((canon[p["gears"][0]], canon[p["gears"][1]])) for p in pairs}
    shaft = {frozenset(p["axes"]): float(shaft_deg(p)) for p in pairs}
    gs = sorted(set(canon.values()))
    out = []
    for i, a in enumerate(gs):
        for b in gs[i + 1:]:
            if frozenset((a, b)) in meshing:
                continue
            ga, gb = gears[a], gears[b]
            same = sigma[a] == sigma[b]
            if ga["axis"] == gb["axis"]:
                if ga["link"] == gb["link"]:
                    continue  # two cones of one body
                ang = 0.0 if same else 180.0
            elif frozenset((ga["axis"], gb["axis"])) in shaft:
                sa = shaft[frozenset((ga["axis"], gb["axis"]))]
                ang = sa if same else 180.0 - sa
            else:
                continue
            if ang + ANG_TOL >= cone[a][1] + cone[b][1]:
                continue
            inner, outer = (a, b) if cone[a][2] <= cone[b][2] else (b, a)
            _, face_o, R_o, b_o = cone[outer]
            nested = cone[inner][2] + c <= (R_o - b_o) * math.cos(math.radians(face_o)) + 1e-9
            if nested and (ang < ANG_TOL or ang + ANG_TOL >= face_o):
                continue
            out.append((a, b))
    return out


def _bevel_cones(ctx: _Ctx) -> bool:
    """Cone directions satisfy ``s = -sigma_j sigma_k``; a shared bevel gear has one pitch cone;
    at one apex no two non-meshing gears overlap (:func:`bevel_conflicts`)."""
    bev = [p for p in ctx.pairs if p["kind"] == "bevel"]
    if not bev:
        return True
    if not ctx.geometry_ok:
        return False
    for p in bev:
        if p.get("idlers"):
            return False
        sj, sk = (ctx.sigma.get(gi) for gi in p["gears"])
        if sj not in (1, -1) or sk not in (1, -1) or _sign(p) != -sj * sk:
            return False
    cone = bevel_cone_data(bev, ctx.gears, lambda p: _shaft_deg(ctx, p), ctx.opts.addendum)
    if cone is None:
        return False
    for ps in bevel_apexes(ctx.pairs):
        gs = {gi for p in ps for gi in p["gears"]}
        if bevel_conflicts(ps, ctx.gears, {g: ctx.sigma[g] for g in gs}, cone, lambda p: _shaft_deg(ctx, p), ctx.opts.clearance_mm):
            return False
    return True


def assembly_ok(meshes: list[tuple[int, int, int]], n: int) -> bool:
    """Whether ``n`` equally spaced identical planets assemble. ``meshes``: (s, Z, p) for each mesh
    of the planet body: the pair's sign (``-1`` external spur, ``+1`` internal; bevel by its sign),
    the central gear's teeth and the planet gear's teeth. A planet copy turned ``2 pi/n`` about the
    central axis must find, for one spin ``x`` (in turns) of the planet, every mesh in phase:
    ``p x + s Z / n`` is an integer for every mesh (module docs). For sun Z_s and ring Z_r on
    one planet gear this is the textbook ``(Z_s + Z_r)/n`` integer; for a stepped planet,
    ``n | (Z_A p_B + Z_B p_A)/gcd(p_A, p_B)`` (one mesh internal, one external)."""
    if n == 1 or not meshes:
        return True
    s0, z0, p0 = meshes[0]
    for k in range(p0):
        x = (k - Fraction(s0 * z0, n)) / p0
        if all((p * x + Fraction(s * z, n)).denominator == 1 for s, z, p in meshes):
            return True
    return False


def _planets(ctx: _Ctx) -> bool:
    """N planets: the geometry states N, every planet link's meshes assemble equally spaced and
    neighbouring copies clear (spur: 2 a sin(pi/N) >= tip diameter + clearance; bevel: the copies'
    cone axes at least two face-cone half angles apart)."""
    n = ctx.n
    if n < 1:
        return False
    if ctx.geometry is not None and (ctx.geometry.get("planets") or {}).get("count") != n:
        return False
    if n == 1:
        return True
    if not ctx.planet_links or not ctx.geometry_ok:
        return False
    cl = float(ctx.opts.clearance_mm)
    ha = float(ctx.opts.addendum)
    for pl in ctx.planet_links:
        link, c, cax = pl["link"], pl["carrier"], pl["central_axis"]
        mine = [p for p in ctx.pairs if p["carrier"] == c and link in p["pair"]]
        if not mine:
            return False
        meshes = []
        for p in mine:
            side = p["pair"].index(link)
            if p["axes"][1 - side] != cax or p["axes"][side] != pl["axis"] or p.get("idlers"):
                return False  # planets meshing through idlers are not modelled
            meshes.append((_sign(p), p["teeth"][1 - side], p["teeth"][side]))
            gi = p["gears"][side]
            g = ctx.gears[gi]
            m = frac(g["module"])
            if p["kind"] == "bevel":
                S = float(_shaft_deg(ctx, p))
                gam = _cone(p["teeth"][side], p["teeth"][1 - side], _cone_axes_angle(S, _sign(p)))
                R = float(m) * g["teeth"] / (2 * math.sin(math.radians(gam)))
                face = gam + math.degrees(math.atan(ha * float(m) / R))
                s = math.radians(S)
                cos_psi = math.cos(s) ** 2 + math.sin(s) ** 2 * math.cos(2 * math.pi / n)
                psi = math.degrees(math.acos(max(-1.0, min(1.0, cos_psi))))
                if psi + ANG_TOL < 2 * face:
                    return False
                continue
            a = frac(ctx.groups[p["group"]]["centre_distance_mm"])
            tip = 2 * float(_tip_r(g["teeth"], m, False, ctx.opts.addendum))
            if 2 * float(a) * math.sin(math.pi / n) + 1e-6 < tip + cl:
                return False
            # the copies in the returned positions: equally spaced about the central axis
            o = ctx.axis_pos.get((c, cax))
            p0 = ctx.gear_at.get((gi, 0, c))
            if o is None or p0 is None:
                return False
            for i in range(1, n):
                q = ctx.gear_at.get((gi, i, c))
                if q is None:
                    return False
                ang = 2 * math.pi * i / n
                want = (o[0] + math.cos(ang) * (p0[0] - o[0]) - math.sin(ang) * (p0[1] - o[1]),
                        o[1] + math.sin(ang) * (p0[0] - o[0]) + math.cos(ang) * (p0[1] - o[1]))
                if _dist(q, want) > POS_TOL:
                    return False
        if not assembly_ok(meshes, n):
            return False
    return True


def _idlers(ctx: _Ctx) -> bool:
    """Every idler: teeth >= z_min, the pair's module, in the geometry as many as the pair has,
    meshing exactly its two chain neighbours and clearing every other gear of its layer and the
    carrier's shafts."""
    zmin = _zmin(ctx) - 1e-12
    want: dict = {}
    for pi, p in enumerate(ctx.pairs):
        n = int(p.get("idlers") or 0)
        teeth = [int(z) for z in p.get("idler_teeth") or []]
        if len(teeth) != n or (n and p["kind"] == "bevel") or any(z < zmin for z in teeth):
            return False
        for copy in _copies(ctx, p):
            for t in range(n):
                want[(pi, t, copy)] = teeth[t]
    if not want:
        return ctx.geometry is None or not any(e["role"] == "idler" for e in ctx.geometry.get("gears", []))
    if not ctx.geometry_ok or set(ctx.idler_at) != set(want):
        return False
    for key, (c, _, e) in ctx.idler_at.items():
        p = ctx.pairs[key[0]]
        if e["teeth"] != want[key] or frac(e["module"]) != frac(p["module"]) or c != p["carrier"]:
            return False
    got = _plane_bodies(ctx)
    if got is None:
        return False
    bodies, mesh, shafts = got
    cl = float(ctx.opts.clearance_mm)
    for pi, p in enumerate(ctx.pairs):
        if not p.get("idlers"):
            continue
        m = frac(p["module"])
        for copy in _copies(ctx, p):
            ch = _chain(ctx, pi, copy)
            for i, (b, z, r) in enumerate(ch):
                for j2, (o, z2, r2) in enumerate(ch):
                    if j2 <= i:
                        continue
                    if j2 == i + 1:
                        if not _near(_dist(b.centre, o.centre), _mesh_cd(z, r, z2, r2, m)):
                            return False
                    elif (i > 0 or j2 < len(ch) - 1) and not _clear(b, o, cl):
                        return False  # (the two end gears: planar_closure, internal_gears)
            c = p["carrier"]
            for b, _, _ in ch[1:-1]:
                key = (pi, b.key)
                others = [o for o in bodies[c].values() if o.key != key and o.layer == pi and frozenset((key, o.key)) not in mesh]
                if not all(_clear(b, o, cl) for o in others):
                    return False
                neighbour_axes = {o.axis for o in bodies[c].values() if frozenset((key, o.key)) in mesh}
                for s in shafts.get(c, []):
                    if s.plane == b.plane and s.axis not in neighbour_axes and not _clear(b, s, cl):
                        return False
    return True


def assess(grm: GRM, train: dict, design: dict, options: dict | None = None) -> dict:
    """Layout, physical checks, efficiency and warnings of one design: ``{"geometry": dict | None,
    "checks": {name: bool}, "layout_error": str | None, "efficiency": dict, "warnings": [str]}``.
    A layout that cannot exist leaves ``geometry`` None, names why in ``layout_error`` and fails the
    check it belongs to."""
    from .efficiency import efficiency, warnings
    from .geometry import LayoutError, layout

    try:
        geometry, error = layout(grm, train, design, options), None
    except LayoutError as e:
        geometry, error = None, e
    checks = physical_checks(grm, train, design, geometry, options)
    if error is not None:
        checks[error.check] = False
    eff = efficiency(grm, design, options)
    return {"geometry": geometry, "checks": checks, "layout_error": None if error is None else str(error),
            "efficiency": eff, "warnings": warnings(design, eff, options)}
