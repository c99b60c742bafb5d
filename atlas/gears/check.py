"""The exact check of a gear-train design, independent of the solver that found it.

Every returned design passes all of these, in exact rational arithmetic; the structure matrix goes
through :func:`atlas.jumpover.evaluate`, the evaluation `grm-atlas evaluate` uses.
"""
from __future__ import annotations

from fractions import Fraction

import sympy

from ..exprs import parse
from ..jumpover import _ev, condition_holds, evaluate
from ..kinematics import det_numeric
from ..model import GRMError
from .model import RING_MIN_DIFF, Design, Train, geometry_ok, two_cos

CHECKS = (
    "teeth_in_bounds", "kinds_follow_geometry", "signs_follow_kinds", "ring_clearance", "modules", "centre_distances",
    "lengths", "shared_gears", "required_zeros", "conditions_hold", "side_conditions", "nonzero_entries", "det_nonzero",
    "gains", "gain_rank",
)


def _side_holds(text: str, ratios) -> bool:
    """A side condition 'lhs != rhs' at exact ratios."""
    lhs, rhs = text.split("!=")
    p = {k: Fraction(v) for k, v in ratios.items()}
    try:
        return _ev(parse(lhs.strip()), p) != _ev(parse(rhs.strip()), p)
    except ZeroDivisionError:
        return False


def check_design(train: Train, A: sympy.Matrix, spec, opts, d: Design) -> dict[str, bool]:
    """Name -> passed, for every check of docs/GEARS.md; fills ``d.matrix`` with the exact A."""
    lo, hi = opts.teeth
    out = {}
    pds = d.pairs
    gears_teeth = [g.teeth for g in d.gears]
    out["teeth_in_bounds"] = all(lo <= n <= hi for pd in pds for n in pd.teeth) and all(lo <= n <= hi for n in gears_teeth) and all(
        0 <= pd.idlers <= opts.max_idlers and len(pd.idler_teeth) == pd.idlers and all(lo <= n <= hi for n in pd.idler_teeth)
        for pd in pds
    )
    # one geometry per group, and parallelism transitive across groups
    bevel = []
    ok = True
    for g in train.groups:
        kinds = {pds[i].kind == "bevel" for i in g.pairs}
        ok &= len(kinds) == 1
        bevel.append(kinds.pop())
    out["kinds_follow_geometry"] = bool(ok and geometry_ok(train, tuple(bevel)) and all(
        pd.idlers == 0 for pd in pds if pd.kind == "bevel"))
    sgn = True
    for pd in pds:
        if pd.kind == "external":
            sgn &= pd.sign == (-1) ** (pd.idlers + 1)
        elif pd.kind == "internal":
            sgn &= pd.sign == (-1) ** pd.idlers
        sgn &= pd.sign in (-1, 1)
    out["signs_follow_kinds"] = sgn
    ring = True
    for pd in pds:
        if pd.kind == "internal":
            nj, nk = pd.teeth
            big, small = (nj, nk) if pd.ring == pd.pair.j else (nk, nj)
            ring &= pd.ring in pd.pair.links and big - small >= RING_MIN_DIFF
        else:
            ring &= pd.ring is None
    out["ring_clearance"] = ring
    # every gear and its pairs in one module of the series
    series = set(opts.modules)
    mod = all(pd.module in series for pd in pds) and all(g.module in series for g in d.gears)
    for g in d.gears:
        mod &= all(pds[train.ends[e].pair].module == g.module for e in g.ends)
    out["modules"] = bool(mod)
    # idler-free spur pairs of a group: m (N_j +- N_k) / 2 is the group's centre distance, in mm
    cd = True
    for g in train.groups:
        if pds[g.pairs[0]].kind == "bevel":
            continue
        a = d.centre_distances.get(g.index)
        cd &= a is not None and a > 0
        for i in g.pairs:
            if pds[i].kind != "bevel" and pds[i].idlers == 0:
                cd &= a == pds[i].module * pds[i].centre_distance / 2
    out["centre_distances"] = bool(cd)
    out["lengths"] = all(d.centre_distances.get(g) == a for g, a in opts.lengths)
    out["shared_gears"] = _shared_ok(train, d, opts.shaft_angle)
    ratios = d.ratios()
    try:
        M = evaluate(A, ratios)
    except GRMError:
        out.update({k: False for k in CHECKS if k not in out})
        d.matrix = None
        return out
    d.matrix = M
    out["required_zeros"] = all(M[jo.joint - 1][jo.column] == 0 for jo in spec.zeros)
    out["conditions_hold"] = all(condition_holds(jo, ratios) for jo in spec.zeros)
    out["side_conditions"] = all(_side_holds(s, ratios) for jo in spec.zeros for s in jo.side_conditions)
    out["nonzero_entries"] = all(M[r][c] != 0 for r, c in spec.nonzero)
    d.det = det_numeric(M)
    out["det_nonzero"] = d.det != 0
    gains = True
    worst = Fraction(0)
    for r, c, v in spec.gains:
        err = abs(M[r][c] - v) / abs(v)
        worst = max(worst, err)
        gains &= err <= opts.gain_tolerance
    out["gains"] = bool(gains)
    d.gain_error = worst
    out["gain_rank"] = d.gains_inexact == sum(1 for r, c, v in spec.gains if M[r][c] != v)
    return out


def _shared_ok(train: Train, d: Design, shaft_angle=90) -> bool:
    pds = d.pairs
    seen = set()
    teeth_of_end = {}
    for pd in pds:
        teeth_of_end[2 * pd.pair.index] = pd.teeth[0]
        teeth_of_end[2 * pd.pair.index + 1] = pd.teeth[1]
    for g in d.gears:
        ends = [train.ends[e] for e in g.ends]
        if seen & set(g.ends):
            return False
        seen |= set(g.ends)
        if len({e.link for e in ends}) != 1 or ends[0].link != g.link or len({e.axis for e in ends}) != 1:
            return False
        if any(teeth_of_end[e.index] != g.teeth for e in ends):
            return False
        kinds = [pds[e.pair].kind for e in ends]
        if len(ends) == 1:
            continue
        if len({k == "bevel" for k in kinds}) != 1:
            return False  # one gear is spur or bevel
        if kinds[0] == "bevel":
            if len({train.groups[train.pairs[e.pair].group].carrier for e in ends}) != 1:
                return False  # one pitch cone: the pairs of one carrier only
            # one pitch cone: partners on one side have equal teeth; two coaxial partners mesh from
            # opposite sides (opposite signs), their teeth N_b - N_a = +-2 cos(S) N_L
            tc = two_cos(shaft_angle)
            by_group: dict[int, list] = {}
            for e in ends:
                by_group.setdefault(train.pairs[e.pair].group, []).append(e)
            sides = []
            for es in by_group.values():
                if len(es) > 2:
                    return False
                if len(es) == 2:
                    if pds[es[0].pair].sign == pds[es[1].pair].sign or tc is None:
                        return False
                    na, nb = teeth_of_end[es[0].index ^ 1], teeth_of_end[es[1].index ^ 1]
                    if abs(na - nb) != abs(tc) * g.teeth:
                        return False
                sides.append(min(teeth_of_end[e.index ^ 1] for e in es))
            if len(set(sides)) > 1:
                return False
        else:
            rings = {pds[e.pair].ring == g.link for e in ends}
            if len(rings) != 1:
                return False  # external-toothed in all meshes, or a ring in all
    return seen == set(range(len(train.ends)))
