"""The functional representation of a gear-train design (Chen & Huang 2001, Fig. 3d): one SVG in
the conventional symbols of kinematic schematics, drawn to scale in millimetres.

:func:`schematic_svg` draws one design (the JSON of `grm-atlas gears --format json`: its ``train``,
one element of ``designs`` and its ``options``); :func:`draw_design_file` draws design N of a saved
JSON (a path or the parsed dict), taking the GRM from its ``grm`` key or an example ``target``.

Projection (a side view of the arm in a reference pose):

- The base joint's axis is **vertical**. The base (frame) is the hatched band at the bottom; the
  actuators hang below it as boxes ``M`` (coaxial actuators stacked, the inner shafts passing
  through the outer ones, as hollow-shaft motors do).
- An axis parallel to it (a spur group's two axes, the joint axes of a planar arm) is vertical
  too; an axis meeting it in a bevel group is horizontal, in the drawing plane, through the apex.
  Two axes of one link with no gear group between them are taken parallel (a planar arm), at the
  ``options["lengths"]`` distance if one is given, else 25 mm marked "length not set".
- Each carrier's plane is viewed edge-on along the line from the axis it turns about to its first
  child axis, which is drawn to the right (a side carrier is turned half a turn when its axes would
  fall on axes already drawn). Distances along that line are true to the scale bar: every link
  length, centre distance and diameter. With ``design["geometry"]`` the axes, idlers and planets
  are projected from its positions; without it a carrier's axes lie on that line at the groups'
  centre distances, an axis meshing two placed axes where the two distances meet (a triangle),
  one idler of known teeth where it meets both gears, other idlers evenly between. Gears on axes
  off the line of view, and idlers, are dashed.
- Axial positions (heights along the vertical axes) are schematic, not designed. Levels from the
  frame up: the arm links' bars (in the order of the links from the base), the bevel sets, the gear
  planes, the rings (web on top, open towards the pinion's shaft; a link carrying a ring has its
  bar on the web), the end-effector. A gear plane holds the pairs of one carrier joined by a shared
  gear (a planet with its sun and ring) unless two gears would share an axis in it. In a bevel set
  a side gear whose link already reaches down to the frame sits below the apex and the partner of
  a shared gear above it; a pair sharing no gear with the first meshes in the opposite quadrant
  (the set turned half a turn about the apex, which keeps every sign). The drawing does not check
  axial interference.

Symbols: a link turning about an axis is a line along it (coaxial links as nested sleeves, the
innermost reaching farthest); bearings are small squares where a link turns on another; arm links
are heavy bars between their joint axes; spur gears are rectangles as wide as the pitch diameter
(face width 6 modules); rings are open brackets (rim outside the pitch diameter, web across);
bevel gears are trapezoids whose slanted sides lie on the pitch cone, at its cone angle from the
common apex; planets are drawn once, labelled ``xN``. Every gear is labelled with its link number,
teeth and module (and cone angle), every link with its number in the GRM's numbering (circled),
colours are per link.

The SVG is self-contained (no fonts, links or scripts) and written by hand with fixed float
formatting: the same design gives the same bytes.
"""
from __future__ import annotations

import json
import math
from fractions import Fraction
from html import escape
from pathlib import Path

from ..model import GRM, GRMError, example_names, load_example

LINK_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22")
FACE_WIDTH_MODULES = 6  # spur face width drawn, in modules (b/m is commonly 6..12)
LEVEL_GAP = 4.0  # mm between levels
SLEEVE_STEP_PX = 3.0  # radial step between nested coaxial sleeves, in pixels (a symbol, not to scale)
DEFAULT_LINK_MM = 25.0  # a link length no gear group fixes (drawn, labelled as not set)
TOOL_MM = 15.0  # the end-effector's stub, a symbol
TARGET_WIDTH_PX = 760.0
FONT = "DejaVu Sans, Verdana, sans-serif"


def _num(x) -> float:
    return float(Fraction(str(x)))


def _f(v: float) -> str:
    """Fixed formatting: 2 decimals, no trailing zeros, no '-0'."""
    s = f"{v:.2f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _colour(link: int, links: list[int]) -> str:
    return LINK_COLOURS[links.index(link) % len(LINK_COLOURS)] if link in links else "#444444"


# --------------------------------------------------------------------------- the design, normalised


class _Gear:
    def __init__(self, index, link, teeth, kind, axis, module, pairs, role="gear"):
        self.index, self.link, self.teeth, self.kind, self.axis = index, link, teeth, kind, axis
        self.module = module  # str
        self.pairs = pairs  # list of (j, k)
        self.role = role
        m = _num(module)
        self.m = m
        self.d = m * teeth if teeth else None  # pitch diameter
        self.cone = None  # degrees
        self.cone_dir = None
        self.R = None
        self.F = None
        self.rim = None  # ring: rim thickness outside the pitch circle
        self.x = None  # idlers: projected position along the carrier's x


def _gears_of(design: dict) -> list[_Gear]:
    """Every physical gear of the design: the contract's ``gears`` list, or (older JSON) one gear
    per pair end with ``shared`` gears merged."""
    pairs = design.get("pairs", [])
    if design.get("gears"):
        out = []
        for g in design["gears"]:
            out.append(_Gear(g["gear"], g["link"], g["teeth"], g["kind"], g["axis"], str(g.get("module", "1")),
                             [tuple(p) for p in g.get("pairs", [])]))
        return out
    out, seen = [], {}
    for s in design.get("shared", []):
        for p in s["pairs"]:
            seen[(s["link"], tuple(p))] = s
    for p in pairs:
        j, k = p["pair"]
        for side, link in enumerate((j, k)):
            kind = "bevel" if p["kind"] == "bevel" else ("ring" if p.get("ring") == link else "spur")
            sh = seen.get((link, (j, k)))
            if sh is not None:
                done = [g for g in out if g.link == link and g.teeth == sh["teeth"] and g.kind == kind
                        and g.axis == p["axes"][side]]
                if done:
                    done[0].pairs.append((j, k))
                    continue
            out.append(_Gear(len(out), link, p["teeth"][side], kind, p["axes"][side], str(p.get("module", "1")),
                             [(j, k)]))
    return out


def _bevel_cones(gears: list[_Gear], pairs: list[dict], geo: dict) -> None:
    """Cone angles (90-degree shaft angle: tan gamma = N / N_partner), outer cone distances and
    face widths, from the geometry where given."""
    for g in gears:
        gg = geo.get(g.index)
        if gg is not None:
            if gg.get("pitch_diameter_mm") is not None:
                g.d = float(gg["pitch_diameter_mm"])
            if gg.get("cone_angle_deg") is not None:
                g.cone = float(gg["cone_angle_deg"])
            if gg.get("cone_direction") is not None:
                g.cone_dir = int(gg["cone_direction"])
            if gg.get("outer_cone_distance_mm") is not None:
                g.R = float(gg["outer_cone_distance_mm"])
            if gg.get("face_width_mm") is not None:
                g.F = float(gg["face_width_mm"])
            if gg.get("rim_diameter_mm") is not None and g.d is not None:
                g.rim = (float(gg["rim_diameter_mm"]) - g.d) / 2
        if g.kind != "bevel" or g.cone is not None:
            continue
        partner = None
        for p in pairs:
            if tuple(p["pair"]) in g.pairs and p["kind"] == "bevel":
                side = 0 if p["pair"][0] == g.link else 1
                partner = p["teeth"][1 - side]
                break
        g.cone = math.degrees(math.atan2(g.teeth, partner)) if partner else 45.0
    for g in gears:
        if g.kind == "bevel":
            if g.R is None:
                g.R = g.d / (2 * math.sin(math.radians(g.cone)))
            if g.F is None:
                g.F = g.R / 3
        if g.kind == "ring" and g.rim is None:
            g.rim = 3 * g.m


# --------------------------------------------------------------------------- layout


class _Layout:
    def __init__(self, grm: GRM, train: dict, design: dict, options: dict):
        self.grm = grm
        self.links = list(grm.links)
        self.base = grm.base
        self.design = design
        self.options = options or {}
        self.geometry = design.get("geometry") or {}
        self._tree()
        self.pairs = design.get("pairs", [])
        tg = {g["group"]: g for g in train.get("groups", [])}
        self.groups = {}
        for i, g in enumerate(design.get("groups", [])):
            gi = g.get("group", i)
            t = tg.get(gi, {})
            merged = dict(t)
            merged.update(g)
            self.groups[gi] = merged
        for p in self.pairs:  # groups the design lists nowhere (older JSON): from the pairs
            gi = p.get("group")
            if gi is None:
                gi = next((k for k, g in self.groups.items() if g.get("carrier") == p["carrier"]
                           and sorted(g.get("axes", [])) == sorted(p["axes"])), None)
                if gi is None:
                    gi = len(self.groups)
                    self.groups[gi] = {"group": gi, "carrier": p["carrier"], "axes": sorted(p["axes"]),
                                       "kind": "bevel" if p["kind"] == "bevel" else "spur"}
                p = dict(p, group=gi)
            g = self.groups[gi]
            g.setdefault("carrier", p["carrier"])
            g.setdefault("axes", sorted(p["axes"]))
            g.setdefault("kind", "bevel" if p["kind"] == "bevel" else "spur")
            g.setdefault("pair_list", []).append(p)
        geo_gears = {}
        self.idler_geo = {}
        self.planet_geo = {}
        for gg in self.geometry.get("gears", []):
            if gg.get("role") == "idler":
                self.idler_geo.setdefault(tuple(gg.get("pair") or ()), []).append(gg)
            elif gg.get("role") == "planet":
                self.planet_geo.setdefault(gg.get("gear"), []).append(gg)
            elif gg.get("gear") is not None:
                geo_gears[gg["gear"]] = gg
        self.gears = _gears_of(design)
        _bevel_cones(self.gears, self.pairs, geo_gears)
        self.geo_axes = {}
        for a in self.geometry.get("axes", []):
            self.geo_axes.setdefault(a["carrier"], {})[a["axis"]] = tuple(float(v) for v in a["position_mm"])
        self.view = {}  # carrier -> (axis at the origin, its layout position, unit +x in the layout, mirror)
        self.depth = {}  # (carrier, axis) -> distance out of the drawing plane in that carrier's plane
        self.planets = int(design.get("planets") or (self.geometry.get("planets") or {}).get("count") or 1)
        self.planet_links = {p["link"] for p in train.get("planet_links", [])}
        planets_geo = self.geometry.get("planets") or {}
        self.planet_links |= set(planets_geo.get("links", []))

    def _tree(self):
        nbrs = {}
        for a, b, lab in self.grm.turning_pairs:
            nbrs.setdefault(a, []).append((b, lab))
            nbrs.setdefault(b, []).append((a, lab))
        primary = list(self.grm.primary)

        def order(v):
            return (0, primary.index(v)) if v in primary else (1, v)

        self.parent, self.pivot, self.children = {}, {}, {v: [] for v in self.links}
        self.order = [self.base]
        seen = {self.base}
        i = 0
        while i < len(self.order):
            u = self.order[i]
            i += 1
            for w, lab in sorted(nbrs.get(u, []), key=lambda t: order(t[0])):
                if w not in seen:
                    seen.add(w)
                    self.parent[w], self.pivot[w] = u, lab
                    self.children[u].append(w)
                    self.order.append(w)

    def labels_of(self, c: int) -> list[str]:
        """The axis labels fixed in link c: its own pivot axis first, then its children's."""
        out = [self.pivot[c]] if c in self.pivot else []
        for w in self.children[c]:
            if self.pivot[w] not in out:
                out.append(self.pivot[w])
        for g in self.groups.values():
            if g["carrier"] == c:
                for a in g["axes"]:
                    if a not in out:
                        out.append(a)
        return out

    def centre_distance(self, g: dict) -> float:
        if g.get("centre_distance_mm") is not None:
            return _num(g["centre_distance_mm"])
        best = None
        for p in g.get("pair_list", []):
            m = _num(p.get("module", "1"))
            a, b = p["teeth"]
            cd = m * (a + b) / 2 if p["kind"] == "external" else m * abs(a - b) / 2
            if p.get("idlers"):
                cd = m * (a + b) / 2 + m * max(p.get("idler_teeth") or [min(a, b)])
                if best is None:
                    best = cd
                continue
            return cd
        return best if best is not None else DEFAULT_LINK_MM

    def link_length(self, c: int, a: str, b: str):
        for ln in self.options.get("lengths", []) or []:
            if ln.get("carrier") == c and sorted(ln.get("axes", [])) == sorted([a, b]):
                return _num(ln["mm"])
        return None


def _place(L: _Layout):
    """Orientation (V or H) and coordinates of every axis label, then the levels of every bar,
    gear plane and bevel set (see the module docstring for the order)."""
    orient, coord, anchor, root = {}, {}, {}, {}
    base_labels = L.labels_of(L.base)
    first = L.pivot[L.grm.primary[1]] if len(L.grm.primary) > 1 else (base_labels[0] if base_labels else None)
    unset_lengths = []
    if first is not None:
        orient[first], coord[first] = "V", 0.0
    bars, bevels, spurs, rings = [], [], [], []

    def perp(o):
        return "H" if o == "V" else "V"

    def frame_of(lab):
        return "V" if orient[lab] == "V" else ("H", root.get(lab, lab))

    for c in L.order:
        labs = L.labels_of(c)
        if not labs:
            continue
        ref = labs[0] if labs[0] in orient else next((a for a in labs if a in orient), labs[0])
        if ref not in orient:
            orient[ref], coord[ref] = "V", 0.0
        my_groups = sorted((g for g in L.groups.values() if g["carrier"] == c), key=lambda g: g["group"])
        bevel_pairs = {frozenset(g["axes"]) for g in my_groups if g["kind"] == "bevel"}
        geo = L.geo_axes.get(c, {})
        dirn = None
        placed, todo, new = [ref], [ref], []
        plane = {ref: (0.0, 0.0)}  # the carrier's plane: ref at the origin, its first child on +x
        while todo:  # the carrier's spur axes, breadth first from the axis it turns about
            p = todo.pop(0)
            for g in my_groups:
                if g["kind"] == "bevel" or p not in g["axes"]:
                    continue
                q = g["axes"][1] if g["axes"][0] == p else g["axes"][0]
                if q in placed:
                    continue
                placed.append(q)
                todo.append(q)
                if q in orient:
                    continue
                orient[q] = orient[p]
                if p in root:
                    root[q] = root[p]
                if ref in geo and q in geo:
                    if dirn is None:
                        dx, dy = geo[q][0] - geo[ref][0], geo[q][1] - geo[ref][1]
                        n = math.hypot(dx, dy) or 1.0
                        dirn = (dx / n, dy / n)
                    rx, ry = geo[q][0] - geo[ref][0], geo[q][1] - geo[ref][1]
                    plane[q] = (rx * dirn[0] + ry * dirn[1], -rx * dirn[1] + ry * dirn[0])
                else:
                    plane[q] = _closing_position(L, my_groups, g, p, q, plane)
                coord[q] = coord[ref] + plane[q][0]
                L.depth[(c, q)] = plane[q][1]
                anchor[q] = anchor.get(p)
                new.append(q)
        sign = -1 if c not in L.grm.primary and new and _mirror_if_clashing(coord, orient, new, ref) else 1
        if dirn is not None:
            L.view[c] = (ref, geo[ref], dirn, sign)
        for q in labs:  # axes of c with no gear group to the others: parallel, length as given
            if q in orient or any(frozenset((q, r)) in bevel_pairs for r in labs):
                continue
            orient[q] = orient[ref]
            if ref in root:
                root[q] = root[ref]
            ln = L.link_length(c, ref, q)
            if ln is None:
                ln = DEFAULT_LINK_MM
                unset_lengths.append((c, ref, q))
            coord[q] = coord[ref] + ln
            anchor[q] = anchor.get(ref)
        for g in my_groups:  # bevel sets: the other axis crosses at the apex
            if g["kind"] != "bevel":
                continue
            p_ax, q_ax = g["axes"]
            if p_ax not in orient and q_ax in orient:
                p_ax, q_ax = q_ax, p_ax
            if p_ax not in orient:
                orient[p_ax], coord[p_ax] = orient[ref], coord[ref]
            if q_ax not in orient:
                orient[q_ax] = perp(orient[p_ax])
                coord[q_ax] = 0.0  # the apex level, set when the levels are allocated
                root[q_ax] = q_ax
                anchor[q_ax] = coord[p_ax]
            gears = [x for x in L.gears if x.kind == "bevel" and any(tuple(pp["pair"]) in x.pairs
                                                                     for pp in g.get("pair_list", []))]
            bevels.append({"kind": "bevel", "carrier": c, "frame": frame_of(p_ax), "p": p_ax, "q": q_ax,
                           "on_p": [x for x in gears if x.axis == p_ax], "on_q": [x for x in gears if x.axis == q_ax],
                           "group": g})
        comps = _spur_components(L, my_groups)
        ring_here = False
        for gears, pairs in comps:
            b = max(FACE_WIDTH_MODULES * x.m for x in gears)
            has_ring = any(x.kind == "ring" for x in gears)
            item = {"kind": "spur", "carrier": c, "frame": frame_of(ref), "gears": gears, "pairs": pairs, "b": b,
                    "ring": has_ring, "ref": ref}
            (rings if has_ring else spurs).append(item)
            ring_here |= has_ring
        same = [q for q in labs if q in orient and orient[q] == orient[ref]]
        if c != L.base and (len(same) > 1 or c == L.grm.end_effector):
            bar = {"kind": "bar", "carrier": c, "frame": frame_of(ref), "axes": same, "tool": len(same) == 1}
            bars.append(bar)
    # a link carrying a ring has its bar on the ring's web (the web is its arm)
    ring_links = {x.link for item in rings for x in item["gears"] if x.kind == "ring"}
    late_bars = [b for b in bars if b["carrier"] in ring_links or b["tool"]]  # the end-effector on top
    bars = [b for b in bars if b not in late_bars]
    cursor = {}
    layers = []
    below = {}  # link -> lowest level it reaches so far (inputs on the base reach the frame)
    for v in L.grm.inputs:
        below[v] = 0.0

    def take(f, h):
        lo = cursor.get(f, LEVEL_GAP)
        cursor[f] = lo + h + LEVEL_GAP
        return lo

    for bv in bevels:  # a horizontal axis's own levels start beyond the bevel gears on it
        reach = max([x.R * math.cos(math.radians(x.cone)) for x in bv["on_q"]] + [0.0])
        cursor.setdefault(("H", bv["q"]), reach + 2 * LEVEL_GAP)
    for b in bars:
        b["lo"] = b["hi"] = take(b["frame"], 1.0)
        layers.append(b)
        below.setdefault(b["carrier"], b["lo"])
    for bv in bevels:
        # a side gear whose link already reaches below sits below the apex, its partner (meshing a
        # shared gear from the other side) above; a pair sharing no gear with the first meshes in
        # the opposite quadrant (the set turned half a turn about the apex keeps every sign)
        first = None
        for ci, comp in enumerate(_bevel_components(bv)):
            sides = []
            flip = -1 if ci % 2 else 1
            for x in (g for g in comp if g.axis == bv["p"]):
                if x.cone_dir is None:
                    if first is None:
                        first = -1 if x.link in below else 1
                    x.cone_dir = flip * first
                    if x.cone_dir in sides:
                        x.cone_dir = -x.cone_dir
                sides.append(x.cone_dir)
            for x in (g for g in comp if g.axis == bv["q"]):
                if x.cone_dir is None:
                    x.cone_dir = flip
        rel = [0.0]
        for x in bv["on_p"]:
            rel += [x.cone_dir * x.R * math.cos(math.radians(x.cone)),
                    x.cone_dir * (x.R - x.F) * math.cos(math.radians(x.cone))]
        for x in bv["on_q"]:
            rel += [x.d / 2 + 1.25 * x.m, -(x.d / 2 + 1.25 * x.m)]
        lo = take(bv["frame"], max(rel) - min(rel))
        bv["lo"], bv["apex"], bv["hi"] = lo, lo - min(rel), lo - min(rel) + max(rel)
        layers.append(bv)
        for x in bv["on_p"] + bv["on_q"]:
            below.setdefault(x.link, bv["lo"])
        below.setdefault(bv["carrier"], bv["lo"])
    for item in spurs:
        item["lo"] = take(item["frame"], item["b"])
        item["hi"] = item["lo"] + item["b"]
        layers.append(item)
    for item in rings:
        web = max(1.5 * x.m for x in item["gears"])
        item["web"] = web
        item["lo"] = take(item["frame"], item["b"] + web)
        item["hi"] = item["lo"] + item["b"]
        layers.append(item)
        for b in late_bars:
            if any(x.link == b["carrier"] for x in item["gears"]) and "lo" not in b:
                b["lo"] = b["hi"] = item["hi"] + web / 2
                b["on_web"] = True
                layers.append(b)
    for b in late_bars:
        if "lo" not in b:
            b["lo"] = b["hi"] = take(b["frame"], 1.0)
            layers.append(b)
    for lab, r in root.items():  # horizontal axes: at the apex of the bevel set that made them
        bv = next((x for x in bevels if x["q"] == r), None)
        if bv is not None and orient[lab] != orient[bv["p"]]:
            f = bv["frame"]
            coord[lab] += bv["apex"] + (0.0 if f == "V" else anchor.get(f[1]) or 0.0)
    return orient, coord, anchor, layers, unset_lengths


def _closing_position(L: _Layout, groups: list[dict], g: dict, p: str, q: str, plane: dict):
    """Where axis q lies in its carrier's plane, with no layout given: at its centre distance from
    p, and, when it meshes another placed axis too, where the two distances meet (a triangle;
    the positive side); else on the line through p."""
    cd = L.centre_distance(g)
    px, py = plane[p]
    for g2 in groups:
        if g2 is g or g2["kind"] == "bevel" or q not in g2["axes"]:
            continue
        o = g2["axes"][1] if g2["axes"][0] == q else g2["axes"][0]
        if o == p or o not in plane:
            continue
        hit = _circles(plane[p], cd, plane[o], L.centre_distance(g2))
        if hit is not None:
            return hit
    return (px + cd, py)


def _circles(c1, r1, c2, r2):
    """An intersection of two circles (the one left of c1 -> c2), or None."""
    dx, dy = c2[0] - c1[0], c2[1] - c1[1]
    d = math.hypot(dx, dy)
    if d == 0 or d > r1 + r2 or d < abs(r1 - r2):
        return None
    a = (r1 * r1 - r2 * r2 + d * d) / (2 * d)
    h = math.sqrt(max(r1 * r1 - a * a, 0.0))
    mx, my = c1[0] + a * dx / d, c1[1] + a * dy / d
    return (mx - h * dy / d, my + h * dx / d)


def _bevel_components(bv) -> list[list]:
    """The gears of a bevel set joined by pairs (a shared gear joins its partners), in pair order."""
    comps: list[list] = []
    for p in bv["group"].get("pair_list", []):
        mine = [x for x in bv["on_p"] + bv["on_q"] if tuple(p["pair"]) in x.pairs]
        hit = [c for c in comps if any(x in c for x in mine)]
        if hit:
            target = hit[0]
            for other in hit[1:]:
                target.extend(x for x in other if x not in target)
                comps.remove(other)
        else:
            target = []
            comps.append(target)
        target.extend(x for x in mine if x not in target)
    return comps


def _mirror_if_clashing(coord, orient, new, ref, near=2.0) -> bool:
    """Turn a side carrier's plane half a turn about its axis when its axes would fall on axes
    already drawn (a planet carrier's arm beside the arm link it shares an axis with)."""
    others = [coord[o] for o in coord if o not in new and o != ref and orient.get(o) == orient[ref]]

    def clashes(xs):
        return sum(1 for x in xs for o in others if abs(x - o) < near)

    here = [coord[q] for q in new]
    there = [2 * coord[ref] - x for x in here]
    if clashes(there) < clashes(here):
        for q, x in zip(new, there):
            coord[q] = x
        return True
    return False


def _spur_components(L: _Layout, groups: list[dict]):
    """The gear planes of one carrier's spur pairs: pairs joined by a shared gear share a plane
    (a planet meshing its sun and ring), unless that would put two gears on one axis in it; then
    the shared gear is a long one that meshes its partners in two planes."""
    pairs = [p for g in groups if g["kind"] != "bevel" for p in g.get("pair_list", [])]
    gears = [x for x in L.gears if x.kind != "bevel" and any(tuple(p["pair"]) in x.pairs for p in pairs)]
    planes: list[tuple[list, list]] = []
    for p in pairs:
        mine = [x for x in gears if tuple(p["pair"]) in x.pairs]
        home = None
        for gs, ps in planes:
            if not any(x in gs for x in mine):
                continue
            taken = {x.axis for x in gs if x not in mine}
            if not any(x.axis in taken for x in mine if x not in gs):
                home = (gs, ps)
                break
        if home is None:
            home = ([], [])
            planes.append(home)
        home[0].extend(x for x in mine if x not in home[0])
        home[1].append(p)
    return planes


# --------------------------------------------------------------------------- drawing


class _Canvas:
    """Shapes in world millimetres (x right, z up), emitted as SVG once the extent is known."""

    def __init__(self):
        self.items = []  # (kind, id, data)
        self.used: dict[str, int] = {}

    def _id(self, gid):
        """Unique ids: a gear drawn in two planes (a long shared gear) gets gear-N, then gear-N-2."""
        if gid is None:
            return None
        n = self.used.get(gid, 0) + 1
        self.used[gid] = n
        return gid if n == 1 else f"{gid}-{n}"

    def line(self, x1, z1, x2, z2, gid=None, stroke="black", width=1.2, dash=None, cls=None):
        self.items.append(("line", self._id(gid), (x1, z1, x2, z2, stroke, width, dash, cls)))

    def poly(self, pts, gid=None, fill="none", stroke="black", width=1.0, dash=None, cls=None):
        self.items.append(("poly", self._id(gid), (tuple(pts), fill, stroke, width, dash, cls)))

    def rect(self, x1, z1, x2, z2, **kw):
        self.poly([(x1, z1), (x2, z1), (x2, z2), (x1, z2)], **kw)

    def text(self, x, z, s, gid=None, anchor="start", size=10.0, dx=0.0, dy=0.0, weight=None, fill="black",
             cls=None):
        self.items.append(("text", self._id(gid), (x, z, s, anchor, size, dx, dy, weight, fill, cls)))

    def circle_px(self, x, z, r_px, gid=None, fill="white", stroke="black", dx=0.0, dy=0.0):
        self.items.append(("circle", self._id(gid), (x, z, r_px, fill, stroke, dx, dy)))

    def extent(self):
        xs, zs = [], []
        for kind, _, d in self.items:
            if kind == "line":
                xs += [d[0], d[2]]
                zs += [d[1], d[3]]
            elif kind == "poly":
                xs += [p[0] for p in d[0]]
                zs += [p[1] for p in d[0]]
        return min(xs), max(xs), min(zs), max(zs)


def schematic_svg(grm: GRM, train: dict, design: dict, options: dict | None = None,
                  title: str | None = None) -> str:
    """The design as a functional representation (SVG text; see the module docstring)."""
    L = _Layout(grm, train, design, options or {})
    orient, coord, anchor, layers, unset = _place(L)
    cv = _Canvas()
    links = L.links
    colour = {v: _colour(v, links) for v in links}
    # frame transforms: (d, a) -> (x, z)
    def T(frame, d, a):
        return (d, a) if frame == "V" else (a, d)

    def frame_start(frame):
        if frame == "V":
            return 0.0
        lab = frame[1]
        return (anchor.get(lab) or 0.0)

    # H frames: levels measured from the apex outwards along the horizontal axis
    shaft_ext = {}  # (link, label) -> [lo, hi] along the axis (frame level coordinate)

    def extend(link, lab, *vals):
        e = shaft_ext.setdefault((link, lab), [min(vals), max(vals)])
        e[0], e[1] = min(e[0], *vals), max(e[1], *vals)

    def lvl(frame, a):
        return a if frame == "V" else frame_start(frame) + a

    gear_labels = []
    # --- gear planes, bars and bevel sets
    for li, ly in enumerate(layers):
        fr = ly["frame"]
        if ly["kind"] == "bar":
            c = ly["carrier"]
            a = lvl(fr, ly["lo"])
            ends = [coord[q] for q in ly["axes"]]  # now that horizontal axes sit at their apexes
            d1, d2 = (min(ends), max(ends)) if not ly["tool"] else (ends[0], ends[0] + TOOL_MM)
            (x1, z1), (x2, z2) = T(fr, d1, a), T(fr, d2, a)
            cv.line(x1, z1, x2, z2, gid=f"bar-{c}", stroke=colour[c], width=5.0, cls="bar")
            for q in ly["axes"]:
                extend(c, q, a)
            if ly["tool"]:
                xt, zt = T(fr, d2, a)
                cv.line(*T(fr, d2, a - 3), *T(fr, d2, a + 3), gid=f"tool-{c}", stroke=colour[c], width=3.0)
                cv.line(*T(fr, d2, a - 3), *T(fr, d2 + 4, a - 3), stroke=colour[c], width=3.0)
                cv.line(*T(fr, d2, a + 3), *T(fr, d2 + 4, a + 3), stroke=colour[c], width=3.0)
                cv.text(xt, zt, "end-effector", dx=14, dy=4, size=9, fill="#333333")
            ly["label_at"] = T(fr, (d1 + d2) / 2, a)
        elif ly["kind"] == "spur":
            a0 = lvl(fr, ly["lo"])
            b = ly["b"]
            for x in ly["gears"]:
                dcen = coord[x.axis]
                r = x.d / 2
                gid = f"gear-{x.index}"
                col = colour[x.link]
                if x.kind == "ring":
                    rim = x.rim
                    w = ly["web"]
                    cv.poly([T(fr, dcen - r - rim, a0), T(fr, dcen - r, a0), T(fr, dcen - r, a0 + b),
                             T(fr, dcen + r, a0 + b), T(fr, dcen + r, a0), T(fr, dcen + r + rim, a0),
                             T(fr, dcen + r + rim, a0 + b + w), T(fr, dcen - r - rim, a0 + b + w)],
                            gid=gid, fill=col + "40", stroke=col, width=1.4, cls="gear ring")
                    extend(x.link, x.axis, a0 + b + w)
                    gear_labels.append((x, T(fr, dcen + r + rim, a0 + b + w), "start", 4, -2))
                else:
                    behind = abs(L.depth.get((ly["carrier"], x.axis), 0.0)) > 0.5  # off the line of the view
                    cv.rect(*T(fr, dcen - r, a0), *T(fr, dcen + r, a0 + b), gid=gid, fill=col + "40", stroke=col,
                            width=1.4, cls="gear spur", dash="5 3" if behind else None)
                    extend(x.link, x.axis, a0, a0 + b)
                    if fr == "V":
                        right = dcen >= max(coord[y.axis] for y in ly["gears"]) - 1e-9
                        xx, zz = T(fr, dcen + r if right else dcen - r, a0 + b / 2)
                        gear_labels.append((x, (xx, zz), "start" if right else "end", 4 if right else -4, 0.5))
                    else:  # a horizontal axis: the label right of the gear plane, level with the axis
                        xx, zz = T(fr, dcen, a0 + b)
                        gear_labels.append((x, (xx, zz), "start", 4, 0.5))
            for p in ly["pairs"]:
                n = p.get("idlers", 0)
                if not n:
                    continue
                j, k = p["pair"]
                gj = next(x for x in ly["gears"] if x.link == j and tuple(p["pair"]) in x.pairs)
                gk = next(x for x in ly["gears"] if x.link == k and tuple(p["pair"]) in x.pairs)
                m = _num(p.get("module", "1"))
                teeth = list(p.get("idler_teeth") or [])
                geo = L.idler_geo.get(tuple(p["pair"]), [])
                for i in range(n):
                    z = teeth[i] if i < len(teeth) else None
                    dd = m * z if z else min(gj.d, gk.d) * 0.6
                    pos = None
                    if i < len(geo):
                        g_ = geo[i]
                        if g_.get("pitch_diameter_mm") is not None:
                            dd = float(g_["pitch_diameter_mm"])
                        pl = [q for q in g_.get("placements", []) if q.get("carrier") == ly["carrier"]]
                        view = L.view.get(ly["carrier"])
                        if pl and view is not None:  # projected onto the carrier's line of view
                            ref, (ox, oy), (ux, uy), sign = view
                            cx, cy = (float(v) for v in pl[0]["centre_mm"])
                            pos = coord[ref] + sign * ((cx - ox) * ux + (cy - oy) * uy)
                    if pos is None and n == 1 and z:
                        # one idler of known size: where it meets both gears in the carrier's plane
                        cj = (coord[gj.axis], L.depth.get((ly["carrier"], gj.axis), 0.0))
                        ck = (coord[gk.axis], L.depth.get((ly["carrier"], gk.axis), 0.0))
                        rk = gk.d / 2 - dd / 2 if gk.kind == "ring" else gk.d / 2 + dd / 2
                        hit = _circles(cj, gj.d / 2 + dd / 2, ck, rk)
                        pos = hit[0] if hit is not None else None
                    if pos is None:
                        pos = coord[gj.axis] + (i + 1) / (n + 1) * (coord[gk.axis] - coord[gj.axis])
                    r = dd / 2
                    gid = f"idler-{j}-{k}-{i + 1}"
                    inset = 0.15 * b
                    cv.rect(*T(fr, pos - r, a0 + inset), *T(fr, pos + r, a0 + b - inset), gid=gid, fill="#ffffff",
                            stroke="#555555", width=1.1, dash="4 2", cls="gear idler")
                    cv.line(*T(fr, pos, a0 + inset), *T(fr, pos, a0 + b - inset), stroke="#555555", width=1.0,
                            dash="4 2")
                    lab = f"idler z={z} m={_f(m)}" if z else "idler"
                    xx, zz = T(fr, pos, a0)
                    cv.text(xx, zz, lab, gid=f"idler-label-{j}-{k}-{i + 1}", anchor="middle", size=8.5, dy=11,
                            fill="#333333", cls="gear-label")
        elif ly["kind"] == "bevel":
            apex = lvl(fr, ly["apex"])
            dp = coord[ly["p"]]
            for x in ly["on_p"]:
                ro, ri, to, ti = _frustum(x)
                ao, ai = apex + to, apex + ti
                col = colour[x.link]
                cv.poly([T(fr, dp - ro, ao), T(fr, dp + ro, ao), T(fr, dp + ri, ai), T(fr, dp - ri, ai)],
                        gid=f"gear-{x.index}", fill=col + "40", stroke=col, width=1.4, cls="gear bevel")
                extend(x.link, x.axis, ao, ai)
                gear_labels.append((x, T(fr, dp - ro, ao), "end", -4, 4 if x.cone_dir < 0 else -2))
            for x in ly["on_q"]:
                ro, ri, to, ti = _frustum(x)
                do, di = dp + to, dp + ti
                col = colour[x.link]
                # the q axis runs across the frame: its points are (along q, across) = (level, d) swapped
                P = (lambda u, v: T(fr, u, apex + v))
                cv.poly([P(do, -ro), P(do, ro), P(di, ri), P(di, -ri)], gid=f"gear-{x.index}", fill=col + "40",
                        stroke=col, width=1.4, cls="gear bevel")
                extend(x.link, x.axis, di, do)
                if x.cone_dir > 0:
                    gear_labels.append((x, P(do, ro), "start", 4, -3))
                else:
                    gear_labels.append((x, P(do, ro), "end", -4, -3))
            c = ly["carrier"]
            reach = max([dp + x.cone_dir * x.R * math.cos(math.radians(x.cone)) for x in ly["on_q"]] + [dp])
            (x1, z1), (x2, z2) = T(fr, dp, apex), T(fr, reach + 3, apex)
            cv.line(x1, z1, x2, z2, gid=f"pin-{c}-{ly['q']}", stroke=colour[c], width=2.0, cls="shaft")
            cv.text(x2, z2, ly["q"], dx=3, dy=3, size=9, fill="#555555", cls="axis-label")
            extend(c, ly["p"], apex)
            ly["label_at"] = None
            ly["pin_end"] = (x2, z2)

    # --- shafts: each link's extent along each axis it turns about or carries a gear on
    attach_at = {}
    for c in L.order:
        if c == L.base:
            continue
        p = L.pivot[c]
        par = L.parent[c]
        if (c, p) not in shaft_ext:
            continue
        e = shaft_ext[(c, p)]
        if par == L.base and c in L.grm.inputs:
            e[0] = min(e[0], 0.0)
        elif (par, p) in shaft_ext:
            pe = shaft_ext[(par, p)]
            # the link turns on its parent where the parent's element on this axis is nearest
            if pe[1] <= e[0]:
                attach = pe[1]
            elif pe[0] >= e[1]:
                attach = pe[0]
            else:
                attach = max(pe[0], e[0])
            e[0], e[1] = min(e[0], attach), max(e[1], attach)
            attach_at[c] = attach
        if orient.get(p) == "V" and par == L.base and c in L.grm.inputs:
            e[0] = min(e[0], 0.0)
    # ground stubs for gears fixed to the base
    by_axis = {}
    for (c, lab), e in sorted(shaft_ext.items(), key=lambda t: (str(t[0][1]), t[0][0])):
        by_axis.setdefault(lab, []).append((c, e))
    rank = {}
    for lab, items in by_axis.items():
        items.sort(key=lambda t: (-t[1][1], t[1][0], t[0]))
        for r, (c, e) in enumerate(items):
            rank[(c, lab)] = r
    shaft_draw = []
    for lab, items in sorted(by_axis.items()):
        for c, e in items:
            shaft_draw.append((c, lab, e, rank[(c, lab)]))

    # --- scale (px per mm) from the geometric extent so far
    x_lo, x_hi, _, _ = cv.extent()
    width_mm = max(max(x_hi, 0.0) - min(x_lo, 0.0), 20.0)
    s = max(1.5, min(8.0, TARGET_WIDTH_PX / width_mm))
    s = math.floor(s * 4) / 4  # a round scale
    step = SLEEVE_STEP_PX / s

    def sleeve_dx(c, lab):
        return rank.get((c, lab), 0) * step

    for c, lab, e, r in shaft_draw:
        col = colour.get(c, "#444444")
        lo, hi = e
        if orient.get(lab) == "V":
            x0 = coord[lab]
            if c == L.base:
                cv.rect(x0 - 1.5, 0, x0 + 1.5, hi, gid=f"post-{c}-{lab}", fill="#dddddd", stroke="black", width=1.0)
                continue
            if r == 0:
                cv.line(x0, lo, x0, hi, gid=f"shaft-{c}-{lab}", stroke=col, width=1.8, cls="shaft")
            else:
                cv.line(x0 - r * step, lo, x0 - r * step, hi, gid=f"shaft-{c}-{lab}", stroke=col, width=1.4, cls="shaft")
                cv.line(x0 + r * step, lo, x0 + r * step, hi, stroke=col, width=1.4)
        else:
            z0 = coord[lab]
            if r == 0:
                cv.line(lo, z0, hi, z0, gid=f"shaft-{c}-{lab}", stroke=col, width=1.8, cls="shaft")
            else:
                cv.line(lo, z0 - r * step, hi, z0 - r * step, gid=f"shaft-{c}-{lab}", stroke=col, width=1.4,
                        cls="shaft")
                cv.line(lo, z0 + r * step, hi, z0 + r * step, stroke=col, width=1.4)

    # --- bearings where a link turns on another: at the low end of its shaft on its pivot axis;
    # links meeting their parents at one place share one bearing symbol around the outermost
    bearing_px = 3.0
    spots = {}
    for c in L.order:
        if c == L.base or (c, L.pivot[c]) not in shaft_ext:
            continue
        lab = L.pivot[c]
        e = shaft_ext[(c, lab)]
        if L.parent[c] == L.base and c in L.grm.inputs:
            pos = 6 / s  # in the frame
        else:
            pos = attach_at.get(c, e[0])
        pos = round(pos, 6)
        key = (lab, pos)
        spots[key] = max(spots.get(key, (-1, c)), (rank[(c, lab)], c))
    for (lab, pos), (r, c) in sorted(spots.items(), key=lambda t: (t[0][0], t[0][1])):
        rr = r * SLEEVE_STEP_PX + 1.5
        for sgn in (-1, 1):
            off = sgn * (rr + bearing_px) / s
            h = bearing_px / s
            if orient.get(lab) == "V":
                xc, zc = coord[lab] + off, pos
            else:
                xc, zc = pos, coord[lab] + off
            cv.rect(xc - h, zc - h, xc + h, zc + h, gid=f"bearing-{c}-{lab}" if sgn < 0 else None, fill="white",
                    stroke="black", width=0.9, cls="bearing")

    # --- frame and actuators
    ground_axes = [lab for lab in L.labels_of(L.base) if orient.get(lab) == "V"]
    gx = [coord[a] for a in ground_axes] or [0.0]
    xs_all = [q for kind, _, d in cv.items if kind == "poly" for q in (p[0] for p in d[0])] + gx
    g_lo, g_hi = min(gx) - 12 / s * 4, max(gx) + 12 / s * 4
    g_lo = min(g_lo, min(xs_all) - 2)
    g_hi = max(g_hi, min(max(xs_all), max(gx) + 30))
    band = 10 / s
    cv.line(g_lo, 0, g_hi, 0, gid=f"frame-{L.base}", stroke="black", width=2.0, cls="frame")
    xh = g_lo
    while xh < g_hi - 1e-9:
        cv.line(xh, 0, max(g_lo, xh - band), -band, stroke="black", width=0.8)
        xh += 6 / s
    inputs = [c for c in L.order if c in L.grm.inputs and L.parent.get(c) == L.base]
    motors = {}
    for lab in ground_axes:
        on = [c for c in inputs if L.pivot[c] == lab]
        on.sort(key=lambda c: -rank.get((c, lab), 0))  # outermost sleeve: first motor below the frame
        zc = -band - 3 / s
        for i, c in enumerate(on):
            h = 22 / s
            w = 56 / s  # wide enough for the letter beside four nested sleeves
            top, bot = zc, zc - h
            x0 = coord[lab]
            cv.rect(x0 - w / 2, bot, x0 + w / 2, top, gid=f"actuator-{c}", fill="#f4f4f4", stroke="black", width=1.2,
                    cls="actuator")
            cv.text(x0 - w / 2, (top + bot) / 2, "M", anchor="start", size=10, dx=4, dy=4, weight="bold")
            cv.text(x0 + w / 2, (top + bot) / 2, f"input {c}", anchor="start", size=9.5, dx=5, dy=4,
                    gid=f"input-label-{c}", fill=colour[c])
            motors[c] = bot
            zc = bot - 3 / s
    # inner shafts run through the outer motors down to their own
    for c, bot in motors.items():
        lab = L.pivot[c]
        r = rank[(c, lab)]
        x0 = coord[lab]
        col = colour[c]
        mid = bot + 11 / s
        if r == 0:
            cv.line(x0, 0, x0, mid, stroke=col, width=1.8)
        else:
            cv.line(x0 - r * step, 0, x0 - r * step, mid, stroke=col, width=1.4)
            cv.line(x0 + r * step, 0, x0 + r * step, mid, stroke=col, width=1.4)
    cv.text(g_lo, -band, str(L.base), gid=f"link-label-{L.base}", anchor="start", size=10, dx=2, dy=14,
            weight="bold")
    cv.text(g_lo, -band, "frame", anchor="start", size=9, dx=16, dy=14, fill="#333333")

    # --- axis letters at the top of each vertical axis
    top_of = {}
    for (c, lab), e in shaft_ext.items():
        top_of[lab] = max(top_of.get(lab, -1e9), e[1])
    for lab in sorted(top_of):
        if orient.get(lab) == "V":
            cv.line(coord[lab], top_of[lab], coord[lab], top_of[lab] + 3, stroke="#888888", width=0.8, dash="6 2 1 2")
            cv.text(coord[lab], top_of[lab] + 3, lab, gid=f"axis-{lab}", anchor="middle", size=10, dy=-3,
                    fill="#555555", cls="axis-label")

    # --- gear labels
    planets = L.planets
    for entry in gear_labels:
        x = entry[0]
        if x.kind == "bevel":
            txt = f"{x.link}: z={x.teeth} m={_f(x.m)} \u03b4={_f(x.cone)}\u00b0"
        elif x.kind == "ring":
            txt = f"{x.link}: ring z={x.teeth} m={_f(x.m)}"
        else:
            txt = f"{x.link}: z={x.teeth} m={_f(x.m)}"
        if x.link in L.planet_links and planets > 1:
            txt += f" \u00d7{planets}"
        if True:
            (xx, zz), anc, ddx, ddy = entry[1], entry[2], entry[3], entry[4]
            cv.text(xx, zz, txt, gid=f"gear-label-{x.index}", anchor=anc, size=9, dx=ddx, dy=ddy + 3,
                    cls="gear-label")

    _separate_labels(cv, s)

    # --- link numbers (circled)
    placed_links = set()
    for ly in layers:
        if ly["kind"] == "bar":
            c = ly["carrier"]
            xx, zz = ly["label_at"]
            cv.circle_px(xx, zz, 8, gid=f"link-label-{c}", stroke=colour[c], dy=-13)
            cv.text(xx, zz, str(c), anchor="middle", size=9.5, dy=-9.5, weight="bold", fill=colour[c])
            if (c, None) not in unset and any(u[0] == c for u in unset):
                cv.text(xx, zz, "length not set", anchor="middle", size=8, dy=12, fill="#aa0000")
            placed_links.add(c)
        elif ly["kind"] == "bevel":
            c = ly["carrier"]
            if c not in placed_links:
                xx, zz = ly["pin_end"]
                cv.circle_px(xx, zz, 8, gid=f"link-label-{c}", stroke=colour[c], dx=22, dy=0)
                cv.text(xx, zz, str(c), anchor="middle", size=9.5, dx=22, dy=3.5, weight="bold", fill=colour[c])
                placed_links.add(c)
    for c, lab, e, r in shaft_draw:
        if c in placed_links or c == L.base or lab != L.pivot.get(c):
            continue
        placed_links.add(c)
        if orient.get(lab) == "V":
            xx = coord[lab]
            # beside the shaft, in a gap between levels, clear of the labels written so far
            zz, dx = _free_spot(cv, s, _gaps(layers, e[0], e[1]), xx, 10 + 3 * r)
            cv.circle_px(xx, zz, 7, gid=f"link-label-{c}", stroke=colour[c], dx=dx, dy=0)
            cv.text(xx, zz, str(c), anchor="middle", size=9, dx=dx, dy=3.2, weight="bold", fill=colour[c])
        else:
            xx, zz = e[1], coord[lab] + r * step
            cv.circle_px(xx, zz, 7, gid=f"link-label-{c}", stroke=colour[c], dx=10, dy=-10)
            cv.text(xx, zz, str(c), anchor="middle", size=9, dx=10, dy=-6.8, weight="bold", fill=colour[c])

    return _emit(cv, s, L, title, design)


def _frustum(x: _Gear) -> tuple[float, float, float, float]:
    """A bevel gear's outer and inner pitch radii and their distances from the apex along its axis
    (signed by the side of the apex it is on): the pitch cone between R - F and R."""
    g = math.radians(x.cone)
    return (x.R * math.sin(g), (x.R - x.F) * math.sin(g), x.cone_dir * x.R * math.cos(g),
            x.cone_dir * (x.R - x.F) * math.cos(g))


def _gaps(layers, lo, hi) -> list[float]:
    """Levels between lo and hi in the gaps between layers, widest gap first."""
    occupied = sorted((ly["lo"], ly["hi"] + (ly.get("web") or 0)) for ly in layers if ly["frame"] == "V")
    out, prev = [], lo
    for a, b in occupied + [(hi, hi)]:
        a2 = min(max(a, lo), hi)
        if a2 > prev + 1e-9:
            out.append((-(a2 - prev), (prev + a2) / 2))
        if b >= lo:
            prev = max(prev, min(b, hi))
    return [m for _, m in sorted(out)] or [(lo + hi) / 2]


def _text_box(d, s):
    """Estimated box (x0, z0, x1, z1) in mm of a text item (0.6 em per character)."""
    x, z, txt, anchor, size, dx, dy = d[:7]
    w = len(txt) * 0.6 * size / s
    x0 = x + dx / s - (w if anchor == "end" else w / 2 if anchor == "middle" else 0)
    return x0, z - (dy + 3) / s, x0 + w, z - (dy - size) / s


def _separate_labels(cv: _Canvas, s: float) -> None:
    """Move each gear label that overlaps an earlier text up or down by whole lines until free."""
    done = []
    for i, (kind, gid, d) in enumerate(cv.items):
        if kind != "text":
            continue
        if d[-1] == "gear-label":
            for shift in (0, -12, 12, -24, 24, -36, 36):
                dd = d[:6] + (d[6] + shift,) + d[7:]
                box = _text_box(dd, s)
                if not any(box[0] < b[2] and b[0] < box[2] and box[1] < b[3] and b[1] < box[3] for b in done):
                    break
            else:
                dd = d
            cv.items[i] = (kind, gid, dd)
            d = dd
        done.append(_text_box(d, s))


def _free_spot(cv: _Canvas, s: float, levels: list[float], x: float, dx: float):
    """The first (level, dx) for a link number at x (right of the shaft, else left) that overlaps
    no text nor link number written so far; the first candidate when none is free."""
    boxes = [_text_box(d, s) for kind, _, d in cv.items if kind == "text"]
    for kind, _, d in cv.items:
        if kind == "circle":
            cx, cz, r, _fill, _stroke, ddx, ddy = d
            boxes.append((cx + (ddx - r) / s, cz - (ddy + r) / s, cx + (ddx + r) / s, cz - (ddy - r) / s))
    for z in levels:
        for side in (dx, -dx):
            c0, c1 = (x + (side - 8) / s, z - 8 / s), (x + (side + 8) / s, z + 8 / s)
            if not any(c0[0] < b[2] and b[0] < c1[0] and c0[1] < b[3] and b[1] < c1[1] for b in boxes):
                return z, side
    return levels[0], dx


def _emit(cv: _Canvas, s: float, L: _Layout, title: str | None, design: dict) -> str:
    x_lo, x_hi, z_lo, z_hi = cv.extent()
    # text extents, estimated (0.6 em per character)
    for kind, _, d in cv.items:
        if kind == "text":
            x0, z0, x1, z1 = _text_box(d, s)
            x_lo, x_hi, z_lo, z_hi = min(x_lo, x0), max(x_hi, x1), min(z_lo, z0), max(z_hi, z1)
        elif kind == "circle":
            x, z, r, _, _, dx, dy = d
            x_lo, x_hi = min(x_lo, x + (dx - r) / s), max(x_hi, x + (dx + r) / s)
            z_hi = max(z_hi, z - (dy - r) / s)
            z_lo = min(z_lo, z - (dy + r) / s)
    margin = 16.0
    head = 40.0
    foot = 34.0
    W = (x_hi - x_lo) * s + 2 * margin
    H = (z_hi - z_lo) * s + 2 * margin + head + foot
    W = max(W, 420.0)

    def X(x):
        return _f((x - x_lo) * s + margin)

    def Y(z):
        return _f((z_hi - z) * s + margin + head)

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{_f(W)}" height="{_f(H)}" viewBox="0 0 {_f(W)} {_f(H)}" '
           f'font-family="{FONT}" data-px-per-mm="{_f(s)}">',
           f'<rect width="{_f(W)}" height="{_f(H)}" fill="white"/>']
    if title is None:
        title = f"design {design.get('rank', 1)}"
    out.append(f'<text id="title" x="{_f(margin)}" y="20" font-size="13" font-weight="bold">{escape(title)}</text>')
    sub = _subtitle(L, design)
    out.append(f'<text id="subtitle" x="{_f(margin)}" y="36" font-size="10" fill="#333333">{escape(sub)}</text>')
    for kind, gid, d in cv.items:
        ida = f' id="{escape(gid)}"' if gid else ""
        if kind == "line":
            x1, z1, x2, z2, stroke, width, dash, cls = d
            extra = f' stroke-dasharray="{dash}"' if dash else ""
            ca = f' class="{cls}"' if cls else ""
            out.append(f'<line{ida}{ca} x1="{X(x1)}" y1="{Y(z1)}" x2="{X(x2)}" y2="{Y(z2)}" stroke="{stroke}" '
                       f'stroke-width="{_f(width)}" stroke-linecap="butt"{extra}/>')
        elif kind == "poly":
            pts, fill, stroke, width, dash, cls = d
            extra = f' stroke-dasharray="{dash}"' if dash else ""
            ca = f' class="{cls}"' if cls else ""
            ptxt = " ".join(f"{X(x)},{Y(z)}" for x, z in pts)
            if fill.startswith("#") and len(fill) == 9:
                fa = f'fill="{fill[:7]}" fill-opacity="{_f(int(fill[7:], 16) / 255)}"'
            else:
                fa = f'fill="{fill}"'
            out.append(f'<polygon{ida}{ca} points="{ptxt}" {fa} stroke="{stroke}" stroke-width="{_f(width)}" '
                       f'stroke-linejoin="miter"{extra}/>')
        elif kind == "circle":
            x, z, r, fill, stroke, dx, dy = d
            out.append(f'<circle{ida} class="link-label" cx="{_f(float(X(x)) + dx)}" cy="{_f(float(Y(z)) + dy)}" '
                       f'r="{_f(r)}" fill="{fill}" stroke="{stroke}" stroke-width="1.4"/>')
        elif kind == "text":
            x, z, txt, anchor, size, dx, dy, weight, fill, cls = d
            wa = f' font-weight="{weight}"' if weight else ""
            ca = f' class="{cls}"' if cls else ""
            out.append(f'<text{ida}{ca} x="{_f(float(X(x)) + dx)}" y="{_f(float(Y(z)) + dy)}" text-anchor="{anchor}" '
                       f'font-size="{_f(size)}" fill="{fill}"{wa}>{escape(txt)}</text>')
    # scale bar
    nice = [1, 2, 5, 10, 20, 25, 50, 100, 200, 250, 500, 1000]
    want = (x_hi - x_lo) / 5
    mm = max([n for n in nice if n <= want] or [1])
    yb = H - 18
    xb = margin
    out.append(f'<g id="scale-bar" data-mm="{mm}"><line x1="{_f(xb)}" y1="{_f(yb)}" x2="{_f(xb + mm * s)}" '
               f'y2="{_f(yb)}" stroke="black" stroke-width="2"/>'
               f'<line x1="{_f(xb)}" y1="{_f(yb - 4)}" x2="{_f(xb)}" y2="{_f(yb + 4)}" stroke="black" stroke-width="1"/>'
               f'<line x1="{_f(xb + mm * s)}" y1="{_f(yb - 4)}" x2="{_f(xb + mm * s)}" y2="{_f(yb + 4)}" stroke="black" '
               f'stroke-width="1"/><text x="{_f(xb + mm * s + 6)}" y="{_f(yb + 4)}" font-size="10">{mm} mm</text></g>')
    out.append(f'<text id="legend" x="{_f(W - margin)}" y="{_f(yb + 4)}" text-anchor="end" font-size="8.5" '
               f'fill="#555555">side view; axial spacing schematic; dashed: idlers and gears off the line of view</text>')
    out.append("</svg>")
    return "\n".join(out) + "\n"


def _subtitle(L: _Layout, design: dict) -> str:
    parts = []
    if design.get("structure_matrix"):
        rows = "; ".join(" ".join(str(v) for v in row) for row in design["structure_matrix"])
        parts.append(f"A = [{rows}]")
    n_gears = design.get("distinct_gears", len(L.gears))
    parts.append(f"{n_gears} gears")
    parts.append(f"{design.get('idlers', 0)} idlers")
    if L.planets > 1:
        parts.append(f"{L.planets} planets")
    inputs = ", ".join(str(v) for v in L.grm.inputs)
    parts.append(f"inputs {inputs}; frame {L.base}")
    return ", ".join(parts)


# --------------------------------------------------------------------------- saved `gears --format json`


def saved_parts(obj: dict, rank: int = 1):
    """(grm, train, design, options, title) of design ``rank`` of a saved `gears --format json`.
    The GRM comes from the ``grm`` key (a GRM file's JSON) or from ``target`` naming an example."""
    if not isinstance(obj, dict) or "designs" not in obj:
        raise GRMError("not a saved gears design: the JSON has no 'designs' key")
    if obj.get("grm") is not None:
        grm = GRM.from_json(obj["grm"])
    elif obj.get("target") in example_names():
        grm = load_example(obj["target"])
    else:
        raise GRMError("saved gears JSON has no 'grm' key and its target is not an example "
                       f"({', '.join(example_names())})")
    designs = obj.get("designs") or []
    if isinstance(rank, bool) or not isinstance(rank, int):
        raise GRMError(f"--design must be a number, got {rank!r}")
    chosen = [d for d in designs if d.get("rank") == rank]
    if not chosen:
        ranks = [d.get("rank") for d in designs]
        span = f"{min(ranks)}..{max(ranks)}" if ranks else "none"
        raise GRMError(f"--design {rank}: the saved JSON has no design of that rank (ranks {span})")
    design = chosen[0]
    train = obj.get("train") or {"groups": [dict(g, group=i) for i, g in enumerate(obj.get("groups", []))]}
    target = obj.get("target") or (grm.name or "GRM")
    request = obj.get("request")
    title = f"{target}: design {rank}" + (f" ({request})" if request else "")
    return grm, train, design, obj.get("options") or {}, title


def read_json(path) -> object:
    """The parsed JSON file at ``path``; a missing, unreadable or malformed file is a GRMError
    naming it."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise GRMError(f"no such file: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise GRMError(f"cannot read {path}: {exc}") from None
    except json.JSONDecodeError as exc:
        raise GRMError(f"{path}: not JSON ({exc.msg} at line {exc.lineno})") from None


def draw_design_file(path_or_dict, rank: int = 1) -> str:
    """The SVG of design ``rank`` of a saved `grm-atlas gears --format json` (a path or the dict)."""
    obj = path_or_dict if isinstance(path_or_dict, dict) else read_json(path_or_dict)
    grm, train, design, options, title = saved_parts(obj, rank)
    return schematic_svg(grm, train, design, options, title=title)


def write_schematics(obj: dict, outdir) -> list[Path]:
    """One SVG per design of a `gears --format json` result (``design-<rank>.svg``), and one per
    best design of each geometry (``geometry-<i>.svg``, 1-based, in the JSON's order). Each file
    is written whole (a temporary name, then renamed). Returns the paths written."""
    out = Path(outdir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise GRMError(f"cannot create {out}: {exc.strerror or exc}") from None
    jobs = [(f"design-{d.get('rank', i + 1)}.svg", dict(obj, designs=[dict(d, rank=d.get("rank", i + 1))]),
             d.get("rank", i + 1)) for i, d in enumerate(obj.get("designs", []))]
    for i, b in enumerate(obj.get("best_per_geometry", []) or []):
        if b.get("design") is not None:
            geo = ", ".join(f"{g['carrier']}:{','.join(g['axes'])} {g['kind']}" for g in b.get("geometry", []))
            d = dict(b["design"], rank=1)
            sub = dict(obj, designs=[d], request=f"best of geometry {geo}" if geo else obj.get("request"))
            jobs.append((f"geometry-{i + 1}.svg", sub, 1))
    paths = []
    for name, sub, rank in jobs:
        svg = draw_design_file(sub, rank)
        path = out / name
        tmp = out / f".{name}.tmp"
        try:
            tmp.write_text(svg, encoding="utf-8")
            tmp.replace(path)
        except OSError as exc:
            raise GRMError(f"cannot write {path}: {exc.strerror or exc}") from None
        paths.append(path)
    return paths
