"""The assembly of a gear-train design along its axes: which solid sits below which.

Works from a saved design (``grm-atlas gears --format json``) alone, with no CAD library, so that
the order can be tested apart from the solids. The reference pose is the schematic's: the base
joint's axis is the z axis, every axis parallel to it is vertical and the arm is straight along +x
(each carrier's axes placed from the design's ``geometry`` positions, turned so that its first
held axis lies along +x). A bevel partner axis meets its carrier's pivot axis at the apex.

Each link turning about an axis is a shaft or a tube on it; coaxial links nest, and since every
tube rises from the plate (or the base) that holds its bearing, a link whose tube is outside
another's must have all its solids on that axis below the inner link's (the inner shaft reaches
past the outer tube's end). The solids that take a slab of height along z are:

- ``("plate", C)``: carrier C's plate, holding the bearings of its axes (below everything of the
  links turning on them, and below C's bevel sets, whose bearing post rises from it);
- ``("mesh", k)``: one spur mesh plane (gears joined by meshing or by being one shared gear);
- ``("bevel", s)``: one bevel set (the gears of one apex), its gears on the vertical axis below
  and above the apex: the link below is outside the link above.

:func:`stack_order` chooses a nesting order for every vertical axis and a side for every bevel
set such that these precedences have no cycle, and returns the slabs bottom to top.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

from ..model import GRM, GRMError


class CadLayoutError(GRMError):
    """The design cannot be laid out as solids (a one-line reason)."""


DEFAULT_HELD_MM = 25.0  # two axes of one carrier with no gear group between them: the schematic's length


@dataclass
class Layout:
    grm: GRM
    parent: dict  # link -> the link it turns on
    pivot: dict  # link -> axis label it turns about
    carrier_of_axis: dict  # axis label -> the link that holds it
    xy: dict  # vertical axis label -> (x, y) in mm
    bevel_axes: dict  # non-vertical axis label -> (carrier, vertical axis it meets)
    links_on: dict  # axis label -> links turning about it (on its carrier)
    meshes: list  # spur components: list of gear refs
    bevels: list  # bevel sets: dict(carrier, axis, partner_axis, gears=[...])
    frames: dict = field(default_factory=dict)  # carrier -> (its geometry anchor, turn, global anchor)
    order: list = field(default_factory=list)  # slabs bottom to top
    nesting: dict = field(default_factory=dict)  # vertical axis -> links outer to inner
    bevel_flip: dict = field(default_factory=dict)  # bevel set index -> True when turned over
    above: dict = field(default_factory=dict)  # carrier -> True when its plate is above what it holds
    web: dict = field(default_factory=dict)  # mesh plane index -> "top" or "bottom": its rings' web


def _tree(grm: GRM):
    nbrs: dict = {}
    for a, b, lab in grm.turning_pairs:
        nbrs.setdefault(a, []).append((b, lab))
        nbrs.setdefault(b, []).append((a, lab))
    primary = list(grm.primary)

    def rank(v):
        return (0, primary.index(v)) if v in primary else (1, v)

    parent, pivot, seen, todo = {}, {}, {grm.base}, [grm.base]
    while todo:
        u = todo.pop(0)
        for w, lab in sorted(nbrs.get(u, []), key=lambda t: rank(t[0])):
            if w not in seen:
                seen.add(w)
                parent[w], pivot[w] = u, lab
                todo.append(w)
    return parent, pivot


def _rotate(p, ang):
    c, s = math.cos(ang), math.sin(ang)
    return (p[0] * c - p[1] * s, p[0] * s + p[1] * c)


def plan(grm: GRM, design: dict, options: dict | None = None) -> Layout:
    """Axis positions, the links on each axis, the spur mesh planes and the bevel sets of one design."""
    parent, pivot = _tree(grm)
    carrier_of_axis: dict = {}
    for w, lab in pivot.items():
        c = parent[w]
        if carrier_of_axis.setdefault(lab, c) != c:
            raise CadLayoutError(f"axis {lab} is a joint axis of two links ({carrier_of_axis[lab]} and {c}): "
                                 "coaxial joints on different carriers are not laid out")
    links_on: dict = {}
    for w in sorted(pivot, key=lambda v: (list(grm.links).index(v))):
        links_on.setdefault(pivot[w], []).append(w)
    geometry = design.get("geometry") or {}
    geo: dict = {}
    for a in geometry.get("axes", []):
        geo.setdefault(a["carrier"], {})[a["axis"]] = tuple(float(v) for v in a["position_mm"])
    pairs = design.get("pairs", [])
    bevel_groups = {(p["carrier"], tuple(sorted(p["axes"]))) for p in pairs if p["kind"] == "bevel"}
    lengths = {(ln.get("carrier"), tuple(sorted(ln.get("axes", [])))): float(ln["mm"])
               for ln in (options or {}).get("lengths") or [] if ln.get("mm") is not None}

    xy: dict = {}
    bevel_axes: dict = {}
    frames: dict = {}
    order = [grm.base] + [w for w in _bfs(parent, grm.base)]
    for c in order:
        held = sorted({lab for lab, k in carrier_of_axis.items() if k == c})
        if not held:
            continue
        own = pivot.get(c)
        if own is None:  # the base: its first axis is the z axis
            own = held[0]
            xy[own] = (0.0, 0.0)
        if own in bevel_axes:
            raise CadLayoutError(f"link {c} turns about axis {own}, a bevel partner axis: carriers on inclined axes "
                                 "are not laid out")
        pts = geo.get(c, {})
        anchor = own if own in pts else None
        turn = None
        for lab in held:
            if lab == own:
                continue
            if (c, tuple(sorted((own, lab)))) in bevel_groups:
                bevel_axes[lab] = (c, own)
                continue
            if lab in pts and anchor is not None:
                rel = (pts[lab][0] - pts[anchor][0], pts[lab][1] - pts[anchor][1])
                if turn is None:
                    turn = -math.atan2(rel[1], rel[0])  # the first held axis along +x
                rel = _rotate(rel, turn)
            else:
                dist = lengths.get((c, tuple(sorted((own, lab)))), DEFAULT_HELD_MM)
                rel = (dist, 0.0)
            xy[lab] = (xy[own][0] + rel[0], xy[own][1] + rel[1])
        if anchor is not None:
            frames[c] = (pts[anchor], turn or 0.0, xy[own])
        for lab in held:
            if lab not in xy and lab not in bevel_axes:
                raise CadLayoutError(f"axis {lab} of carrier {c}: no position")
    for lab, (c, own) in bevel_axes.items():
        if any(pivot.get(w) == lab for w in links_on.get(lab, [])) and any(
                carrier_of_axis.get(x) == w for w in links_on.get(lab, []) for x in carrier_of_axis):
            raise CadLayoutError(f"axis {lab}: a link turning about a bevel partner axis holds further axes; "
                                 "not laid out")
    if int(design.get("planets") or 1) > 1:
        raise CadLayoutError("designs with more than one planet are not laid out as solids")

    gears = design.get("gears", [])
    for g in gears:
        if g["kind"] != "bevel" and g["axis"] in bevel_axes:
            raise CadLayoutError(f"gear on link {g['link']}: a spur gear on the inclined axis {g['axis']} is not laid out")
    meshes = _spur_components(design)
    by_gear = {g["gear"]: g for g in gears}
    for comp in meshes:
        on: dict = {}
        for ref in comp:
            if ref[0] != "gear":
                continue
            g = by_gear[ref[1]]
            on.setdefault(g["axis"], []).append(g)
        for lab, gs in sorted(on.items()):
            ext = [g for g in gs if g["kind"] != "ring"]
            if len(ext) > 1 or len(gs) > 2:
                links = ", ".join(str(g["link"]) for g in gs)
                raise CadLayoutError(f"links {links} each have a gear on axis {lab} in one mesh plane (joined by shared "
                                     "gears): they cannot mesh there side by side; the design cannot be built as given")
    bevels = _bevel_sets(design, bevel_axes)
    return Layout(grm, parent, pivot, carrier_of_axis, xy, bevel_axes, links_on, meshes, bevels, frames)


def carrier_point(L: Layout, carrier: int, p) -> tuple:
    """A point of the design's geometry in ``carrier``'s plane, in the assembly's x, y."""
    anchor, turn, at = L.frames[carrier]
    q = _rotate((p[0] - anchor[0], p[1] - anchor[1]), turn)
    return (at[0] + q[0], at[1] + q[1])


def _bfs(parent, root):
    kids: dict = {}
    for w, u in parent.items():
        kids.setdefault(u, []).append(w)
    out, todo = [], [root]
    while todo:
        u = todo.pop(0)
        for w in kids.get(u, []):
            out.append(w)
            todo.append(w)
    return out


def _spur_components(design: dict) -> list:
    """Spur mesh planes: each a sorted list of refs ``("gear", i)`` and ``("idler", pair, index)``."""
    parent: dict = {}

    def find(x):
        while parent.setdefault(x, x) != x:
            x = parent[x]
        return x

    def join(a, b):
        parent[find(a)] = find(b)

    for p in design.get("pairs", []):
        if p["kind"] == "bevel":
            continue
        g0, g1 = p["gears"]
        chain = [("gear", g0)] + [("idler", tuple(p["pair"]), i) for i in range(p.get("idlers") or 0)] + [("gear", g1)]
        for a, b in zip(chain, chain[1:]):
            join(a, b)
    comps: dict = {}
    for x in list(parent):
        comps.setdefault(find(x), []).append(x)
    return sorted((sorted(c, key=repr) for c in comps.values()), key=repr)


def _bevel_sets(design: dict, bevel_axes: dict) -> list:
    gears = {g["gear"]: g for g in design.get("gears", [])}
    cone = {g["gear"]: g.get("cone_direction") for g in (design.get("geometry") or {}).get("gears", [])
            if g.get("role", "gear") == "gear" and g.get("kind") == "bevel"}
    sets: dict = {}
    for p in design.get("pairs", []):
        if p["kind"] != "bevel":
            continue
        c = p["carrier"]
        vertical = [a for a in p["axes"] if a not in bevel_axes]
        if len(vertical) != 1:
            raise CadLayoutError(f"bevel pair {p['pair']} of carrier {c}: needs one axis parallel to the base axis")
        s = sets.setdefault((c, vertical[0]), {"carrier": c, "axis": vertical[0], "partners": set(), "gears": set(), "pairs": []})
        s["partners"].update(a for a in p["axes"] if a in bevel_axes)
        s["gears"].update(p["gears"])
        s["pairs"].append(p)
    out = []
    for (c, ax), s in sorted(sets.items(), key=lambda kv: (kv[0][0], kv[0][1])):
        out.append({"carrier": c, "axis": ax, "partners": sorted(s["partners"]), "gears": sorted(s["gears"]),
                    "pairs": s["pairs"], "below": sorted(g for g in s["gears"] if gears[g]["axis"] == ax and (cone.get(g) or 1) < 0),
                    "above": sorted(g for g in s["gears"] if gears[g]["axis"] == ax and (cone.get(g) or 1) > 0)})
    return out


def _items_on_axis(L: Layout, design: dict, flip: dict) -> dict:
    """(axis, link) -> set of slabs of that link on that vertical axis; and which gear refs are where."""
    gears = {g["gear"]: g for g in design.get("gears", [])}
    where: dict = {}
    for k, comp in enumerate(L.meshes):
        for ref in comp:
            if ref[0] == "gear":
                g = gears[ref[1]]
                where.setdefault((g["axis"], g["link"]), set()).add(("mesh", k, "ring" if g["kind"] == "ring" else "gear"))
    for s_i, s in enumerate(L.bevels):
        lo, hi = (s["above"], s["below"]) if flip.get(s_i) else (s["below"], s["above"])
        for g in lo:
            where.setdefault((s["axis"], gears[g]["link"]), set()).add(("bevel", s_i, "below"))
        for g in hi:
            where.setdefault((s["axis"], gears[g]["link"]), set()).add(("bevel", s_i, "above"))
    for c in L.grm.links:
        if any(k == c for k in L.carrier_of_axis.values()) and c != L.grm.base:
            where.setdefault((L.pivot[c], c), set()).add(("plate", c))
    return where


def _slab(item):
    return item[:2]


def stack_order(L: Layout, design: dict) -> Layout:
    """Choose nesting orders, bevel sides, the side of each carrier's plate and each ring's web
    with acyclic precedences; fill ``L.order`` (slabs bottom to top), ``L.nesting``,
    ``L.bevel_flip``, ``L.above`` and ``L.web``. Raises CadLayoutError when none exists.

    A tube rises from the plate that holds it (or from the base), or hangs from a plate above
    (``above``): along the tubes' direction the outer link's slabs come first. Two coaxial links
    may share a mesh plane only as a ring and a gear inside it: the ring's web is then on the
    side its own tube comes from when it is the outer link, on the far side when it is the inner."""
    vertical = sorted(lab for lab in L.links_on if lab not in L.bevel_axes)
    perms = [list(itertools.permutations(L.links_on[lab])) for lab in vertical]
    bevel_carriers = {s["carrier"] for s in L.bevels}
    free = sorted(c for c in set(L.carrier_of_axis.values())
                  if c != L.grm.base and c not in bevel_carriers
                  and any(k == c and lab not in L.bevel_axes for lab, k in L.carrier_of_axis.items()))
    tried = 0
    for ups in itertools.product((False, True), repeat=len(free)):
        above = dict(zip(free, ups))
        for flips in itertools.product((False, True), repeat=len(L.bevels)):
            flip = dict(enumerate(flips))
            where = _items_on_axis(L, design, flip)
            base_edges = _fixed_edges(L, design, where, above)
            for choice in itertools.product(*perms):
                tried += 1
                if tried > 200000:
                    raise CadLayoutError("no stacking order of the solids found within the search bound")
                edges = set(base_edges)
                web: dict = {}
                ok = True
                for lab, order in zip(vertical, choice):
                    down = above.get(L.carrier_of_axis.get(lab), False)  # tubes hang from a plate above
                    for i, outer in enumerate(order):
                        for inner in order[i + 1:]:
                            for a in where.get((lab, outer), ()):
                                for b in where.get((lab, inner), ()):
                                    if _slab(a) != _slab(b):
                                        edges.add((_slab(b), _slab(a)) if down else (_slab(a), _slab(b)))
                                        continue
                                    if a[0] == "bevel" and a[2] == "below" and b[2] == "above" and not down:
                                        continue
                                    if a[0] == "mesh" and {a[2], b[2]} == {"ring", "gear"}:
                                        # outer ring: web where its tube comes from; inner ring: the far side
                                        side = ("top" if down else "bottom") if a[2] == "ring" else ("bottom" if down else "top")
                                        if web.setdefault(a[1], side) == side:
                                            continue
                                    ok = False
                if not ok or not _webs_reachable(L, design, web, above):
                    continue
                order = _topo(_all_slabs(L), edges)
                if order is not None:
                    L.order, L.bevel_flip, L.above = order, flip, above
                    L.nesting = {lab: list(o) for lab, o in zip(vertical, choice)}
                    L.web = _webs(L, design, web)
                    return L
    raise CadLayoutError("no stacking order: the coaxial shafts would have to pass through one another")


def _webs_reachable(L: Layout, design: dict, web: dict, above: dict) -> bool:
    """A ring's web closes one side of its plane: the shafts and pins of the other gears in it
    must come from the open side (a web below: their plates above; a web on top: below)."""
    gears = {g["gear"]: g for g in design.get("gears", [])}
    for k, side in web.items():
        comp = L.meshes[k]
        ring_axes = {gears[r[1]]["axis"] for r in comp if r[0] == "gear" and gears[r[1]]["kind"] == "ring"}
        for ref in comp:
            if ref[0] == "gear":
                lab = gears[ref[1]]["axis"]
                if lab in ring_axes:
                    continue
                c = L.carrier_of_axis.get(lab)
            else:
                c = next((p["carrier"] for p in design.get("pairs", []) if tuple(p["pair"]) == ref[1]), None)
            from_above = c is not None and c != L.grm.base and above.get(c, False)
            if from_above != (side == "bottom"):
                return False
    return True


def _webs(L: Layout, design: dict, forced: dict) -> dict:
    """Each ring's web side: as the nesting forces it, else on the side away from where the
    shafts of the gear meshing it come from (a plate below: the web on top)."""
    gears = {g["gear"]: g for g in design.get("gears", [])}
    out = dict(forced)
    for k, comp in enumerate(L.meshes):
        rings = [r for r in comp if r[0] == "gear" and gears[r[1]]["kind"] == "ring"]
        if not rings or k in out:
            continue
        others = [gears[r[1]]["axis"] for r in comp if r[0] == "gear" and gears[r[1]]["kind"] != "ring"]
        hangs = any(L.above.get(L.carrier_of_axis.get(ax), False) for ax in others)
        out[k] = "bottom" if hangs else "top"
    return out


def _all_slabs(L: Layout) -> list:
    out = [("plate", c) for c in L.grm.links if c != L.grm.base and c in L.carrier_of_axis.values()]
    out += [("mesh", k) for k in range(len(L.meshes))]
    out += [("bevel", s) for s in range(len(L.bevels))]
    return out


def _fixed_edges(L: Layout, design: dict, where: dict, above: dict) -> set:
    """A carrier's plate is below every slab of the links turning on its held axes (above them
    all when ``above``), and below its bevel sets (the post rises from the plate); a plate on a
    bevel partner axis does not exist."""
    edges = set()
    for (lab, link), items in where.items():
        c = L.carrier_of_axis.get(lab)
        if c is None or c == L.grm.base:
            continue
        for it in items:
            if _slab(it) != ("plate", c):
                edges.add((_slab(it), ("plate", c)) if above.get(c) else (("plate", c), _slab(it)))
    for s_i, s in enumerate(L.bevels):
        if s["carrier"] != L.grm.base:
            edges.add((("plate", s["carrier"]), ("bevel", s_i)))
    return edges


def _topo(nodes: list, edges: set):
    """Kahn's order, gear slabs before plates when both are free (a plate as high as it can go)."""
    succ = {n: set() for n in nodes}
    indeg = {n: 0 for n in nodes}
    for a, b in edges:
        if a == b:
            return None
        if b not in succ[a]:
            succ[a].add(b)
            indeg[b] += 1
    out = []
    free = [n for n in nodes if indeg[n] == 0]
    while free:
        free.sort(key=lambda n: (n[0] == "plate", n))
        n = free.pop(0)
        out.append(n)
        for m in sorted(succ[n]):
            indeg[m] -= 1
            if indeg[m] == 0:
                free.append(m)
    return out if len(out) == len(nodes) else None
