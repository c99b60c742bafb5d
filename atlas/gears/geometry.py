"""Standard involute gear dimensions and the layout of a gear-train design in millimetres.

Works only from a design record of ``grm-atlas gears --format json`` (its ``options``, ``train``
and one element of ``designs``) and the GRM. Dimensions follow the ISO 53 basic rack (addendum
``h_a* m``, dedendum ``h_f* m``) with zero profile shift; bevel gears are straight bevel gears
with the outer (heel) module. :func:`layout` places every spur axis of each carrier in that
carrier's plane, every idler and every planet copy, and chooses the cone directions of the bevel
gears; it raises :class:`LayoutError` when no placement meets the centre distances.

The physical checks (:mod:`atlas.gears.physics`) recompute everything from the positions this
module returns; nothing here decides whether a design passes.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from fractions import Fraction

from ..canonical import analyse
from ..model import GRM, GRMError

# Radial rim of a ring gear outside its root circle, in modules: AGMA 2001's backup ratio 1.2
# times the whole depth 2.25 m gives 2.7 m; rounded up.
RING_RIM_MODULES = Fraction(3)
# A shaft's diameter: half the smallest root diameter of the external gears on it in the carrier,
# at most this many (smallest) modules. A rule of thumb for clearance, not a strength calculation.
SHAFT_CAP_MODULES = Fraction(10)
# Bevel face width: at most a third of the outer cone distance and at most 10 modules (the usual
# straight-bevel limits, e.g. Shigley, Mechanical Engineering Design, ch. 15; AGMA 2005).
BEVEL_FACE_CONE_FRACTION = Fraction(1, 3)
BEVEL_FACE_MODULES = Fraction(10)

ANGLE_STEP_DEG = 15  # free directions (tree edges, idler chains) are tried in these steps
IDLER_FREE_STEP_DEG = 30  # coarser for chains of 3+ idlers (their combinations multiply)
SEARCH_NODES = 2000  # placement search bound; beyond it the best placement found is kept
TOL = 1e-9  # relative tolerance of float distances in the placement search


class LayoutError(GRMError):
    """No placement meets the design's centre distances. ``check`` names the physical check the
    failure belongs to (``planar_closure``, ``idlers``, ``bevel_cones``, ``planets``,
    ``centre_distances``)."""

    def __init__(self, message: str, check: str = "planar_closure"):
        super().__init__(message)
        self.check = check


def frac(x) -> Fraction:
    """An exact number of the JSON record ("5/4", "1.25", 2) as a Fraction."""
    if isinstance(x, Fraction):
        return x
    if isinstance(x, bool):
        raise GRMError(f"not a number: {x!r}")
    if isinstance(x, int):
        return Fraction(x)
    return Fraction(str(x))


@dataclass(frozen=True)
class Options:
    pressure_angle_deg: Fraction
    shaft_angle_deg: Fraction
    addendum: Fraction  # h_a*
    dedendum: Fraction  # h_f*
    clearance_mm: Fraction
    planets: int
    lengths: tuple  # ((carrier, (axis, axis) sorted, mm), ...)

    @property
    def alpha(self) -> float:
        return math.radians(float(self.pressure_angle_deg))


def parse_options(options: dict | None) -> Options:
    """The options of ``grm-atlas gears --format json`` with their defaults (20 degrees, 90 degrees, ISO 53, 0.5 mm)."""
    o = options or {}
    lengths = []
    for ln in o.get("lengths") or []:
        lengths.append((int(ln["carrier"]), tuple(sorted(ln["axes"])), frac(ln["mm"])))
    return Options(
        pressure_angle_deg=frac(o.get("pressure_angle_deg", "20")),
        shaft_angle_deg=frac(o.get("shaft_angle_deg", "90")),
        addendum=frac(o.get("addendum", "1")),
        dedendum=frac(o.get("dedendum", "1.25")),
        clearance_mm=frac(o.get("clearance_mm", "0.5")),
        planets=int(o.get("planets", 1)),
        lengths=tuple(lengths),
    )


# --------------------------------------------------------------------------- gear dimensions


def spur_dimensions(teeth: int, module, ring: bool, alpha_deg, addendum=1, dedendum=Fraction(5, 4)) -> dict:
    """Diameters in mm of a standard spur gear (no profile shift): pitch ``m z``, base
    ``m z cos(alpha)``; external tip ``m (z + 2 h_a*)`` and root ``m (z - 2 h_f*)``; a ring's tip is
    the inner circle ``m (z - 2 h_a*)``, its root ``m (z + 2 h_f*)`` and its rim ``root + 2 * 3 m``.
    Exact values are Fractions (the base diameter is a float)."""
    m, z = frac(module), Fraction(teeth)
    ha, hf = frac(addendum), frac(dedendum)
    d = m * z
    out = {"pitch": d, "base": float(d) * math.cos(math.radians(float(frac(alpha_deg))))}
    if ring:
        out["tip"] = m * (z - 2 * ha)
        out["root"] = m * (z + 2 * hf)
        out["rim"] = out["root"] + 2 * RING_RIM_MODULES * m
    else:
        out["tip"] = m * (z + 2 * ha)
        out["root"] = m * (z - 2 * hf)
    return out


def shaft_angle_of_pair(shaft_angle_deg, sign: int) -> float:
    """The angle in degrees between the two cone axes of a bevel pair of sign ``s``.

    The group's shaft angle is the angle between the two axes' reference directions. A gear's cone
    direction is ``sigma = +-1`` along its axis' reference direction; rolling without slip gives
    ``s = -sigma_j sigma_k`` (module docs), so cones pointing the same way round (``s = -1``)
    make the shaft angle, and ``s = +1`` its supplement."""
    sa = float(frac(shaft_angle_deg))
    return sa if sign < 0 else 180.0 - sa


def bevel_cone_angle(z: int, z_partner: int, cone_axes_angle_deg: float) -> float:
    """Pitch-cone angle (degrees) of a bevel gear of ``z`` teeth meshing ``z_partner``:
    ``tan(gamma) = sin(S) / (z_partner / z + cos(S))`` with ``S`` the angle of the two cone axes."""
    s = math.radians(cone_axes_angle_deg)
    return math.degrees(math.atan2(math.sin(s), z_partner / z + math.cos(s)))


def bevel_dimensions(teeth: int, partner_teeth: int, module, cone_axes_angle_deg: float, addendum=1) -> dict:
    """A straight bevel gear: pitch diameter ``m z`` (outer), pitch-cone angle, outer cone distance
    ``R = m z / (2 sin(gamma))``, face width ``min(R/3, 10 m)``, addendum angle
    ``atan(h_a* m / R)``, face (tip) cone angle and virtual teeth ``z / cos(gamma)``."""
    m = float(frac(module))
    gamma = bevel_cone_angle(teeth, partner_teeth, cone_axes_angle_deg)
    g = math.radians(gamma)
    d = m * teeth
    R = d / (2 * math.sin(g))
    b = min(R * float(BEVEL_FACE_CONE_FRACTION), float(BEVEL_FACE_MODULES) * m)
    theta_a = math.degrees(math.atan(float(frac(addendum)) * m / R))
    return {
        "pitch": d,
        "cone_angle_deg": gamma,
        "outer_cone_distance": R,
        "face_width": b,
        "addendum_angle_deg": theta_a,
        "face_angle_deg": gamma + theta_a,
        "virtual_teeth": teeth / math.cos(g),
    }


def undercut_min_teeth(alpha_deg, addendum=1) -> float:
    """Fewest teeth cut by a standard rack without undercut: ``2 h_a* / sin^2(alpha)``."""
    a = math.radians(float(frac(alpha_deg)))
    return 2 * float(frac(addendum)) / math.sin(a) ** 2


def ring_min_teeth(alpha_deg, addendum=1) -> float:
    """Fewest teeth of a standard internal gear whose tip circle stays outside its base circle:
    ``m (z - 2 h_a*) >= m z cos(alpha)``, so ``z >= 2 h_a* / (1 - cos(alpha))``."""
    a = math.radians(float(frac(alpha_deg)))
    return 2 * float(frac(addendum)) / (1 - math.cos(a))


def shaft_diameter(gears: list[tuple[int, Fraction, bool]]) -> Fraction:
    """A shaft's diameter from the spur gears ``(teeth, module, ring)`` it carries in one carrier."""
    cap = SHAFT_CAP_MODULES * min(m for _, m, _ in gears)
    roots = [m * (z - Fraction(5, 2)) / 2 for z, m, ring in gears if not ring]
    return min([cap] + roots)


def pair_sign(pair: dict) -> int:
    return -1 if frac(pair["ratio"]) < 0 else 1


def chain(pair: dict) -> list[tuple[int, bool]]:
    """The meshing chain of a spur pair from j to k: (teeth, ring) of j's gear, the idlers (in the
    order of ``idler_teeth``, from j's side), k's gear."""
    nj, nk = pair["teeth"]
    ring = pair.get("ring") if pair["kind"] == "internal" else None
    j, k = pair["pair"]
    return [(nj, ring == j)] + [(int(z), False) for z in pair.get("idler_teeth") or []] + [(nk, ring == k)]


def mesh_distance(a: tuple[int, bool], b: tuple[int, bool], module) -> Fraction:
    """Centre distance of two meshing members of a chain: ``m (z1 + z2)/2``, or ``m |z1 - z2|/2``
    when one of them is a ring."""
    m = frac(module)
    if a[1] or b[1]:
        return m * abs(a[0] - b[0]) / 2
    return m * (a[0] + b[0]) / 2


# --------------------------------------------------------------------------- plane geometry


def circle_intersection(p0, r0: float, p1, r1: float) -> list[tuple[float, float]]:
    """Points at distance ``r0`` from ``p0`` and ``r1`` from ``p1``: the one left of p0->p1 first;
    one point when the circles touch (within a relative 1e-9), none when they miss."""
    dx, dy = p1[0] - p0[0], p1[1] - p0[1]
    d = math.hypot(dx, dy)
    if d == 0:
        return []
    a = (r0 * r0 - r1 * r1 + d * d) / (2 * d)
    h2 = r0 * r0 - a * a
    scale = max(r0, r1, d) ** 2
    if h2 < -TOL * scale:
        return []
    ux, uy = dx / d, dy / d
    mx, my = p0[0] + a * ux, p0[1] + a * uy
    if h2 <= TOL * scale:
        return [(mx, my)]
    h = math.sqrt(h2)
    return [(mx - h * uy, my + h * ux), (mx + h * uy, my - h * ux)]


def _dist(p, q) -> float:
    return math.hypot(p[0] - q[0], p[1] - q[1])


def _close(d: float, want: float) -> bool:
    return abs(d - want) <= TOL * max(1.0, want) * 10


def _rot(p, centre, ang: float):
    c, s = math.cos(ang), math.sin(ang)
    x, y = p[0] - centre[0], p[1] - centre[1]
    return (centre[0] + c * x - s * y, centre[1] + s * x + c * y)


def _r6(x: float) -> float:
    v = round(x, 6)
    return 0.0 if v == 0 else v


def _pt(p) -> list[float]:
    return [_r6(p[0]), _r6(p[1])]


# --------------------------------------------------------------------------- layout


@dataclass
class _Disc:
    """A solid in a carrier plane for the placement's clearance score: a circle, or a ring's
    annulus (``inner`` the tip radius, ``outer`` the rim)."""

    centre: tuple
    outer: float
    inner: float = 0.0

    def gap(self, o: "_Disc") -> float:
        d = _dist(self.centre, o.centre)
        g = d - self.outer - o.outer
        for a, b in ((self, o), (o, self)):
            if a.inner > 0:
                g = max(g, a.inner - d - b.outer)  # b wholly inside a's bore
        return g


def _design_index(design: dict):
    pairs = design["pairs"]
    gears = {g["gear"]: g for g in design["gears"]}
    groups = {g["group"]: g for g in design.get("groups") or []}
    return pairs, gears, groups


def _spur_graph(pairs, groups) -> dict:
    """carrier -> {(axis, axis) sorted: centre distance Fraction}."""
    out: dict = {}
    for p in pairs:
        if p["kind"] == "bevel":
            continue
        key = tuple(sorted(p["axes"]))
        g = groups.get(p["group"])
        if g is None or g.get("centre_distance_mm") is None:
            raise LayoutError(f"spur group {p['group']} (carrier {p['carrier']}, axes {key[0]},{key[1]}) has no centre_distance_mm",
                              "centre_distances")
        cd = frac(g["centre_distance_mm"])
        if cd <= 0:
            raise LayoutError(f"spur group {p['group']} has centre distance {cd} mm", "centre_distances")
        if key[0] == key[1]:
            raise LayoutError(f"spur pair {p['pair']} has both gears on axis {key[0]}", "centre_distances")
        have = out.setdefault(p["carrier"], {}).setdefault(key, cd)
        if have != cd:
            raise LayoutError(f"carrier {p['carrier']} axes {key[0]},{key[1]}: two centre distances {have} and {cd} mm",
                              "centre_distances")
    return out


def _axis_extent(pairs, gears, carrier) -> dict:
    """axis -> (largest tip radius of its gears in the carrier, shaft radius), for scoring."""
    tips: dict = {}
    members: dict = {}
    for p in pairs:
        if p["kind"] == "bevel" or p["carrier"] != carrier:
            continue
        for side, gi in enumerate(p["gears"]):
            g = gears[gi]
            ring = g["kind"] == "ring"
            dims = spur_dimensions(g["teeth"], g["module"], ring, 20)
            r = float(dims["rim"] if ring else dims["tip"]) / 2
            ax = p["axes"][side]
            tips[ax] = max(tips.get(ax, 0.0), r)
            members.setdefault(ax, set()).add((g["teeth"], frac(g["module"]), ring))
    return {ax: (tips[ax], float(shaft_diameter(sorted(members[ax]))) / 2) for ax in tips}


def _place_component(carrier, comp: list[str], edges: dict, root: str, extent: dict) -> dict:
    """Positions of one connected set of parallel axes meeting every centre distance exactly."""
    nb: dict = {a: [] for a in comp}
    for (u, v), d in edges.items():
        if u in nb:
            nb[u].append((v, float(d)))
            nb[v].append((u, float(d)))
    for a in nb:
        nb[a].sort()
    best: list = [None, -math.inf]
    nodes = [0]

    def score(pos: dict) -> float:
        s = math.inf
        items = sorted(pos.items())
        adj = {(u, v) for u, v in edges} | {(v, u) for u, v in edges}
        for i, (a, pa) in enumerate(items):
            for b, pb in items[i + 1:]:
                if (a, b) in adj:
                    continue
                d = _dist(pa, pb)
                s = min(s, d - extent[a][0] - extent[b][1], d - extent[b][0] - extent[a][1])
        return s

    def rec(pos: dict, order: list):
        nodes[0] += 1
        if nodes[0] > SEARCH_NODES and best[0] is not None:
            return True
        if len(pos) == len(comp):
            sc = score(pos)
            if sc > best[1] + 1e-9:
                best[0], best[1] = dict(pos), sc
            return sc >= 0  # a clear placement: stop at the first (the preferred order)
        # the unplaced axis with the most placed neighbours, then by label
        cand = sorted((a for a in comp if a not in pos), key=lambda a: (-sum(1 for b, _ in nb[a] if b in pos), a))
        a = cand[0]
        placed = [(b, d) for b, d in nb[a] if b in pos]
        placed.sort(key=lambda t: order.index(t[0]))
        if len(placed) >= 2:
            (b0, d0), (b1, d1) = placed[0], placed[1]
            pts = circle_intersection(pos[b0], d0, pos[b1], d1)
        elif len(pos) == 1:
            b0, d0 = placed[0]
            pts = [(pos[b0][0] + d0, pos[b0][1])]
        else:
            b0, d0 = placed[0]
            pts = [(pos[b0][0] + d0 * math.cos(math.radians(t)), pos[b0][1] + d0 * math.sin(math.radians(t)))
                   for t in range(0, 360, ANGLE_STEP_DEG)]
        ok = [p for p in pts if all(_close(_dist(p, pos[b]), d) for b, d in placed)]
        # prefer the candidate that keeps the other axes' gears and shafts furthest apart
        scored = []
        for i, p in enumerate(ok):
            trial = dict(pos)
            trial[a] = p
            scored.append((-score(trial), i, p))
        scored.sort()
        for _, _, p in scored:
            pos[a] = p
            order.append(a)
            if rec(pos, order):
                return True
            order.pop()
            del pos[a]
        return False

    rec({root: (0.0, 0.0)}, [root])
    if best[0] is None:
        names = ", ".join(f"{u}-{v} {edges[(u, v)]} mm" for u, v in sorted(edges) if u in nb)
        raise LayoutError(f"carrier {carrier}: the centre distances {names} cannot close in a plane", "planar_closure")
    return best[0]


def _place_chain(ends: tuple[_Disc, _Disc], dists: list[float], idlers: list[float], others: list[_Disc], step: int):
    """Idler centres between the two end gears ``ends`` with consecutive centre distances
    ``dists`` and idler tip radii ``idlers``: of the placements tried (free directions in ``step``
    degrees, the last idler by circle intersection), the one whose idlers keep the largest gap to
    the chain members they do not mesh and to ``others`` (the carrier's
    shafts). None when the chain cannot reach."""
    n = len(idlers)
    p0, p1 = ends[0].centre, ends[1].centre
    best: list = [None, -math.inf]
    nodes = [0]

    def clearance(pts):
        discs = [ends[0]] + [_Disc(q, r) for q, r in zip(pts, idlers)] + [ends[1]]
        s = math.inf
        for i in range(1, n + 1):
            for j in range(n + 2):
                if abs(i - j) > 1:
                    s = min(s, discs[i].gap(discs[j]))
            for o in others:
                s = min(s, discs[i].gap(o))
        return s

    def rec(pts):
        nodes[0] += 1
        if nodes[0] > SEARCH_NODES and best[0] is not None:
            return
        prev = pts[-1] if pts else p0
        i = len(pts)
        if i == n - 1:
            for q in circle_intersection(prev, dists[i], p1, dists[i + 1]):
                cand = pts + [q]
                c = clearance(cand)
                if c > best[1] + 1e-9:
                    best[0], best[1] = cand, c
            return
        for t in range(0, 360, step):
            q = (prev[0] + dists[i] * math.cos(math.radians(t)), prev[1] + dists[i] * math.sin(math.radians(t)))
            rec(pts + [q])

    rec([])
    return best[0]


def layout(grm: GRM, train: dict, design: dict, options: dict | None = None) -> dict:
    """The ``geometry`` object of a design in ``grm-atlas gears --format json``: axis positions per carrier
    plane, every gear with its diameters and placements, idlers, planet copies, bevel cone angles
    and directions. Deterministic. Raises :class:`LayoutError` when no layout exists."""
    opts = parse_options(options)
    st = analyse(grm)
    pairs, gears, groups = _design_index(design)
    n_planets = int(design.get("planets", opts.planets))
    graph = _spur_graph(pairs, groups)

    # ---- spur axes, per carrier, per connected set of parallel axes
    positions: dict = {}  # (carrier, axis) -> (x, y)
    plane_of: dict = {}
    axes_out = []
    for carrier in sorted(graph):
        edges = graph[carrier]
        extent = _axis_extent(pairs, gears, carrier)
        labels = sorted({a for e in edges for a in e})
        seen: set = set()
        plane = 0
        own = st.plabel.get(carrier)
        for start in ([own] if own in labels else []) + labels:
            if start in seen:
                continue
            comp, todo = [], [start]
            while todo:
                a = todo.pop()
                if a in seen:
                    continue
                seen.add(a)
                comp.append(a)
                todo += [v if u == a else u for u, v in edges if a in (u, v)]
            comp.sort()
            pos = _place_component(carrier, comp, edges, start, extent)
            for a in comp:
                positions[(carrier, a)] = pos[a]
                plane_of[(carrier, a)] = plane
                axes_out.append({"carrier": carrier, "axis": a, "plane": plane, "position_mm": _pt(pos[a])})
            plane += 1
    axes_out.sort(key=lambda e: (e["carrier"], e["plane"], e["axis"]))

    # ---- gears with their dimensions
    alpha = opts.pressure_angle_deg
    gear_out = []
    disc_of: dict = {}  # (gear, carrier) -> its solid in the plane, for the idler placement
    on_axis: dict = {}  # (carrier, axis) -> spur gears (teeth, module, ring) on it
    for gi in sorted(gears):
        g = gears[gi]
        entry = {"gear": gi, "role": "gear", "link": g["link"], "kind": g["kind"], "teeth": g["teeth"],
                 "module": g["module"], "axis": g["axis"]}
        if g["kind"] != "bevel":
            ring = g["kind"] == "ring"
            dims = spur_dimensions(g["teeth"], g["module"], ring, alpha, opts.addendum, opts.dedendum)
            carriers = sorted({p["carrier"] for p in pairs if gi in p["gears"]})
            entry["placements"] = []
            for c in carriers:
                if (c, g["axis"]) not in positions:
                    raise LayoutError(f"gear {gi} (link {g['link']}): axis {g['axis']} has no place on carrier {c}", "planar_closure")
                ctr = positions[(c, g["axis"])]
                entry["placements"].append({"carrier": c, "centre_mm": _pt(ctr)})
                disc_of[(gi, c)] = _Disc(ctr, float(dims["rim"] if ring else dims["tip"]) / 2, float(dims["tip"]) / 2 if ring else 0.0)
                on_axis.setdefault((c, g["axis"]), set()).add((g["teeth"], frac(g["module"]), ring))
            entry.update({"pitch_diameter_mm": _r6(float(dims["pitch"])), "tip_diameter_mm": _r6(float(dims["tip"])),
                          "root_diameter_mm": _r6(float(dims["root"])), "base_diameter_mm": _r6(dims["base"])})
            if ring:
                entry["rim_diameter_mm"] = _r6(float(dims["rim"]))
        gear_out.append(entry)

    # ---- idlers
    shafts = {key: float(shaft_diameter(sorted(gs))) / 2 for key, gs in on_axis.items()}
    idler_out = []
    idler_pos: dict = {}  # (pair index, t) -> centre
    for pi, p in enumerate(pairs):
        if p["kind"] == "bevel" or not p.get("idlers"):
            continue
        if len(p.get("idler_teeth") or []) != p["idlers"]:
            raise LayoutError(f"pair {p['pair']}: {p['idlers']} idlers but idler_teeth {p.get('idler_teeth')}", "idlers")
        c = p["carrier"]
        members = chain(p)
        m = frac(p["module"])
        dists = [float(mesh_distance(members[t], members[t + 1], m)) for t in range(len(members) - 1)]
        idl = [float(spur_dimensions(z, m, False, alpha, opts.addendum, opts.dedendum)["tip"]) / 2 for z, _ in members[1:-1]]
        end_discs = tuple(disc_of[(gi, c)] for gi in p["gears"])
        # each pair meshes in a layer of its own: only the carrier's shafts cross it
        others = [_Disc(q, shafts[(cc, ax)]) for (cc, ax), q in sorted(positions.items()) if cc == c and ax not in p["axes"]]
        step = ANGLE_STEP_DEG if p["idlers"] <= 2 else IDLER_FREE_STEP_DEG
        pts = _place_chain(end_discs, dists, idl, others, step)
        if pts is None:
            raise LayoutError(
                f"pair {p['pair']}: idlers {p['idler_teeth']} cannot bridge the centre distance "
                f"{float(groups[p['group']]['centre_distance_mm']):g} mm", "idlers")
        for t, q in enumerate(pts):
            idler_pos[(pi, t)] = q
            z = members[t + 1][0]
            dd = spur_dimensions(z, m, False, alpha, opts.addendum, opts.dedendum)
            idler_out.append({"gear": None, "role": "idler", "link": None, "pair": list(p["pair"]), "index": t,
                              "kind": "spur", "teeth": z, "module": p["module"], "axis": None,
                              "placements": [{"carrier": c, "centre_mm": _pt(q)}],
                              "pitch_diameter_mm": _r6(float(dd["pitch"])), "tip_diameter_mm": _r6(float(dd["tip"])),
                              "root_diameter_mm": _r6(float(dd["root"])), "base_diameter_mm": _r6(dd["base"])})

    # ---- bevel gears: cone angles and directions
    _bevels(pairs, gears, groups, opts, gear_out)

    # ---- planets
    planet_links = [pl for pl in (train or {}).get("planet_links") or []]
    copies = []
    if n_planets < 1:
        raise LayoutError(f"{n_planets} planets: at least 1", "planets")
    if n_planets > 1:
        if not planet_links:
            raise LayoutError(f"{n_planets} planets asked for, but no link of this train can be a planet", "planets")
        for pl in planet_links:
            c, link, ax, cax = pl["carrier"], pl["link"], pl["axis"], pl["central_axis"]
            spur = (c, ax) in positions
            if spur and (c, cax) not in positions:
                raise LayoutError(f"planet link {link}: central axis {cax} has no place on carrier {c}", "planets")
            for i in range(1, n_planets):
                ang = 2 * math.pi * i / n_planets
                for e in gear_out:
                    if e["link"] != link or e["role"] != "gear":
                        continue
                    cp = copy.deepcopy(e)
                    cp.update({"role": "planet", "copy": i})
                    if e["kind"] == "bevel":
                        cp["rotation_deg"] = _r6(360.0 * i / n_planets)
                        cp["central_axis"] = cax
                    else:
                        cp["placements"] = [
                            {"carrier": pc["carrier"], "centre_mm": _pt(_rot(positions[(pc["carrier"], e["axis"])],
                                                                             positions[(pc["carrier"], cax)], ang))}
                            for pc in e["placements"] if pc["carrier"] == c]
                    copies.append(cp)
                for ie in idler_out:
                    pr = tuple(ie["pair"])
                    if link in pr and ie.get("copy") is None and ie["placements"][0]["carrier"] == c:
                        pi = next(q for q, p in enumerate(pairs) if tuple(p["pair"]) == pr)
                        cp = copy.deepcopy(ie)
                        cp["copy"] = i
                        cp["placements"] = [{"carrier": c, "centre_mm": _pt(_rot(idler_pos[(pi, ie["index"])],
                                                                                 positions[(c, cax)], ang))}]
                        copies.append(cp)
    return {
        "axes": axes_out,
        "gears": gear_out + idler_out + copies,
        "planets": {"count": n_planets, "links": sorted(pl["link"] for pl in planet_links)},
    }


def _bevels(pairs, gears, groups, opts: Options, gear_out: list) -> None:
    """Cone angles and directions of the bevel gears, written into their ``gear_out`` entries.

    Directions: each pair ties its two gears by ``sigma_j sigma_k = -s``; the gears of one apex
    (the groups of a carrier joined by shared gears) split into sets tied this way, and each set
    but the first may be flipped as a whole. The flips are tried in a fixed order and the first
    without a cone overlap is kept (else the first); an inconsistent cycle raises."""
    bev = [p for p in pairs if p["kind"] == "bevel"]
    if not bev:
        return
    by_gear = {e["gear"]: e for e in gear_out}
    # pitch-cone angle of each gear in each of its pairs (the first pair names it)
    cone: dict = {}
    info: dict = {}
    for p in bev:
        sa = groups.get(p["group"], {}).get("shaft_angle_deg", opts.shaft_angle_deg)
        S = shaft_angle_of_pair(sa, pair_sign(p))
        nj, nk = p["teeth"]
        for side, gi in enumerate(p["gears"]):
            z, zo = (nj, nk) if side == 0 else (nk, nj)
            if gi not in cone:
                cone[gi] = bevel_dimensions(z, zo, p["module"], S, opts.addendum)
                info[gi] = (p["carrier"], tuple(sorted(p["axes"])))
    from .physics import bevel_apexes  # physics imports this module

    sigma: dict = {}
    for ps in bevel_apexes(pairs):
        gs = sorted({gi for p in ps for gi in p["gears"]})
        # sets tied by pairs, with relative signs
        rel: dict = {}
        sets = []
        for g0 in gs:
            if g0 in rel:
                continue
            rel[g0] = 1
            members, todo = [g0], [g0]
            while todo:
                a = todo.pop()
                for p in ps:
                    if a not in p["gears"]:
                        continue
                    b = p["gears"][1] if p["gears"][0] == a else p["gears"][0]
                    want = -pair_sign(p) * rel[a]
                    if b in rel:
                        if rel[b] != want:
                            raise LayoutError(f"bevel pairs around gear {a} (link {gears[a]['link']}): their signs need a cone "
                                              f"pointing both ways", "bevel_cones")
                        continue
                    rel[b] = want
                    members.append(b)
                    todo.append(b)
            sets.append(sorted(members))
        chosen = None
        for mask in range(2 ** (len(sets) - 1)):
            trial = {}
            for si, members in enumerate(sets):
                f = -1 if si > 0 and mask >> (si - 1) & 1 else 1
                for g in members:
                    trial[g] = f * rel[g]
            if chosen is None:
                chosen = trial
            if not _cones_overlap(ps, gears, cone, trial, groups, opts):
                chosen = trial
                break
        sigma.update(chosen)
        for g in gs:
            c, axes = info[g]
            e = by_gear[g]
            dims = cone[g]
            e.update({"cone_angle_deg": _r6(dims["cone_angle_deg"]), "face_angle_deg": _r6(dims["face_angle_deg"]),
                      "cone_direction": sigma[g], "apex": {"carrier": c, "axes": list(axes)},
                      "pitch_diameter_mm": _r6(dims["pitch"]), "outer_cone_distance_mm": _r6(dims["outer_cone_distance"]),
                      "face_width_mm": _r6(dims["face_width"]), "virtual_teeth": _r6(dims["virtual_teeth"]),
                      "placements": []})


def _cones_overlap(ps, gears, cone, sigma, groups, opts) -> bool:
    """Whether two non-meshing bevel gears of one apex overlap (the rule of the physical check)."""
    from .physics import bevel_cone_data, bevel_conflicts  # physics imports this module

    def shaft(p):
        return frac(groups.get(p["group"], {}).get("shaft_angle_deg", opts.shaft_angle_deg))

    data = bevel_cone_data(ps, gears, shaft, opts.addendum)
    if data is None:
        return True
    return bool(bevel_conflicts(ps, gears, sigma, data, shaft, opts.clearance_mm))
