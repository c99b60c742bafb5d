"""The gear-train model of a GRM (docs/GEARS.md): gear pairs with their carrier and axes, groups of
pairs between the same two axes of one carrier, the gear ends a link may share, and the design
record with its JSON form.

A gear pair ``[j, k]`` has the ratio ``e_k_j = s * N_k / N_j`` (docs/THEORY.md section 2). Its carrier is
the transfer vertex of its fundamental circuit in canonical form; the two axes are the two labels
on that circuit's thin path (the gear on ``j`` turns about the label on ``j``'s side).
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from fractions import Fraction

from ..canonical import Structure
from ..exprs import ratio_name
from ..model import GRMError

KINDS = ("external", "internal", "bevel")

# Defaults an expert accepts (docs/GEARS.md says why and gives the sources).
MAX_TEETH = 1000
DEFAULT_MAX_TEETH = 100
RING_MIN_DIFF = 12  # ring teeth - pinion teeth, 20-degree full-depth internal mesh, no tip interference
DEFAULT_PRESSURE_ANGLE = Fraction(20)  # degrees, ISO 53 basic rack
DEFAULT_SHAFT_ANGLE = Fraction(90)  # degrees, bevel pairs
ADDENDUM = Fraction(1)  # h_a* (ISO 53 profile A), in modules
DEDENDUM = Fraction(5, 4)  # h_f*
# ISO 54:1996 modules (mm), first and second choice
ISO54_FIRST = tuple(Fraction(x) for x in ("1", "1.25", "1.5", "2", "2.5", "3", "4", "5", "6", "8", "10", "12", "16",
                                          "20", "25", "32", "40", "50"))
ISO54_SECOND = tuple(Fraction(x) for x in ("1.125", "1.375", "1.75", "2.25", "2.75", "3.5", "4.5", "5.5", "7", "9",
                                           "11", "14", "18", "22", "28", "36", "45"))
DEFAULT_CLEARANCE = Fraction(1, 2)  # mm: least gap between solids that do not mesh
DEFAULT_MAX_GAIN = Fraction(20)  # |A entry| above this is flagged (and ranked after the others)
MAX_PLANETS = 12


def min_teeth(pressure_angle: Fraction) -> int:
    """Fewest teeth of an external gear cut by the ISO 53 rack without undercut: z >= 2 h_a* / sin^2 alpha
    (17.1 at 20 degrees, so 18)."""
    s = math.sin(math.radians(float(pressure_angle)))
    return math.ceil(2 * float(ADDENDUM) / (s * s) - 1e-9)


def min_ring_teeth(pressure_angle: Fraction) -> int:
    """Fewest teeth of a standard internal gear: its tip circle m (z - 2 h_a*) must lie outside its
    base circle m z cos alpha, z >= 2 h_a* / (1 - cos alpha) (33.2 at 20 degrees, so 34)."""
    c = math.cos(math.radians(float(pressure_angle)))
    return math.ceil(2 * float(ADDENDUM) / (1 - c) - 1e-9)


def min_pinion_teeth(ring_teeth: int, pressure_angle: Fraction) -> int:
    """Fewest teeth of a pinion meshing a standard ring of ``ring_teeth`` without involute
    interference (the ring's tip entering the pinion's base circle), at the standard centre
    distance: z_p / z_r >= 1 - tan(alpha_a) / tan(alpha), cos(alpha_a) = z_r cos(alpha) /
    (z_r - 2 h_a*) (KHK, Gear Technical Reference, internal gears: involute interference).
    A ring too small to have a tip outside its base circle admits no pinion (ring_teeth + 1)."""
    a = math.radians(float(pressure_angle))
    c = ring_teeth * math.cos(a) / (ring_teeth - 2 * float(ADDENDUM)) if ring_teeth > 2 * ADDENDUM else 2.0
    if c >= 1:
        return ring_teeth + 1
    tan_a = math.sqrt(1 - c * c) / c
    return max(0, math.ceil(ring_teeth * (1 - tan_a / math.tan(a)) - 1e-9))


def two_cos(shaft_angle) -> int | None:
    """2 cos S for the shaft angles where it is rational (Niven: 60, 90, 120 degrees), else None:
    the teeth of a shared bevel gear's two coaxial partners differ by 2 cos(S) times its own."""
    return {Fraction(60): 1, Fraction(90): 0, Fraction(120): -1}.get(Fraction(shaft_angle))


def default_teeth(pressure_angle: Fraction = DEFAULT_PRESSURE_ANGLE) -> tuple[int, int]:
    return (min_teeth(pressure_angle), DEFAULT_MAX_TEETH)


DEFAULT_TEETH = default_teeth()
DEFAULT_MAX_IDLERS = 2
MAX_IDLERS = 6
DEFAULT_LIMIT = 10
MAX_LIMIT = 1000


@dataclass(frozen=True)
class Pair:
    index: int  # position in the GRM's gear_pairs
    j: int
    k: int
    carrier: int
    axis_j: str  # axis of the gear on j (relative to the carrier)
    axis_k: str
    group: int  # index into Train.groups

    @property
    def ratio(self) -> str:
        return ratio_name(self.j, self.k)

    @property
    def links(self) -> tuple[int, int]:
        return (self.j, self.k)

    def axis_of(self, side: int) -> str:
        return self.axis_j if side == 0 else self.axis_k


@dataclass(frozen=True)
class Group:
    """All pairs between the same two axes of one carrier: one geometry (spur or bevel)."""

    index: int
    carrier: int
    axes: tuple[str, str]  # sorted
    pairs: tuple[int, ...]
    link_length: int | None = None  # the primary-chain link whose two joint axes these are


@dataclass(frozen=True)
class Planet:
    """A link that can be repeated about a central axis of its carrier: not an input, not on the
    primary chain, no link pivots on it, and every gear pair of it is on this carrier with the
    other gear on ``central_axis``."""

    link: int
    carrier: int
    axis: str
    central_axis: str


@dataclass(frozen=True)
class End:
    """One end of a gear pair: the gear on ``link`` for pair ``pair`` (side 0 = j, 1 = k)."""

    index: int
    pair: int
    side: int
    link: int
    axis: str
    partner: int  # the link at the other end


@dataclass(frozen=True)
class Train:
    pairs: tuple[Pair, ...]
    groups: tuple[Group, ...]
    ends: tuple[End, ...]
    planets: tuple[Planet, ...] = ()
    primary: tuple[int, ...] = ()
    inputs: tuple[int, ...] = ()

    def end(self, pair: int, side: int) -> End:
        return self.ends[2 * pair + side]

    def shareable(self) -> list[tuple[int, int]]:
        """Pairs of ends (e1 < e2) that one gear may serve: same link, same axis."""
        out = []
        for a in self.ends:
            for b in self.ends:
                if a.index < b.index and a.link == b.link and a.axis == b.axis:
                    out.append((a.index, b.index))
        return out

    def ends_of(self, link: int) -> list[End]:
        return [e for e in self.ends if e.link == link]


def train_of(st: Structure) -> Train:
    """Carriers, axes and groups of every gear pair of a validated GRM (canonical form)."""
    pairs, keys = [], {}
    for i, c in enumerate(st.circuits):
        # canonical.analyse guarantees one transfer vertex, so neither path is empty and each side
        # of the circuit carries one label
        aj = st.plabel[c.path_j[0][0]]
        ak = st.plabel[c.path_k[0][0]]
        key = (c.carrier, tuple(sorted((aj, ak))))
        g = keys.setdefault(key, len(keys))
        pairs.append(Pair(i, c.j, c.k, c.carrier, aj, ak, g))
    prim = st.grm.primary
    # link prim[i] (0 < i < n) holds joints i and i + 1: its two joint axes
    joint_axes = {prim[i]: tuple(sorted((st.plabel[prim[i]], st.plabel[prim[i + 1]]))) for i in range(1, len(prim) - 1)}
    groups = tuple(
        Group(g, key[0], key[1], tuple(p.index for p in pairs if p.group == g),
              key[0] if joint_axes.get(key[0]) == key[1] else None)
        for key, g in sorted(keys.items(), key=lambda t: t[1])
    )
    ends = []
    for p in pairs:
        ends.append(End(2 * p.index, p.index, 0, p.j, p.axis_j, p.k))
        ends.append(End(2 * p.index + 1, p.index, 1, p.k, p.axis_k, p.j))
    return Train(tuple(pairs), groups, tuple(ends), _planets(st, pairs), tuple(prim), tuple(st.grm.inputs))


def _planets(st: Structure, pairs) -> tuple[Planet, ...]:
    fixed = set(st.grm.primary) | set(st.grm.inputs)
    pivots = set(st.parent.values())
    out = []
    for link in sorted({x for p in pairs for x in p.links}):
        if link in fixed or link in pivots or link not in st.parent:
            continue
        mine = [p for p in pairs if link in p.links]
        carriers = {p.carrier for p in mine}
        if carriers != {st.parent[link]}:
            continue
        own = {p.axis_j if p.j == link else p.axis_k for p in mine}
        other = {p.axis_k if p.j == link else p.axis_j for p in mine}
        if len(own) == 1 and len(other) == 1 and own != other:
            out.append(Planet(link, st.parent[link], own.pop(), other.pop()))
    return tuple(out)


def geometry_ok(train: Train, bevel: tuple[bool, ...]) -> bool:
    """Parallelism of axis lines is transitive: a group declared bevel (intersecting axes) may not
    have both axes in one class of axes made parallel by the spur groups."""
    uf: dict[str, str] = {}

    def find(a):
        uf.setdefault(a, a)
        while uf[a] != a:
            uf[a] = uf[uf[a]]
            a = uf[a]
        return a

    for g in train.groups:
        if not bevel[g.index]:
            uf[find(g.axes[0])] = find(g.axes[1])
    return all(find(g.axes[0]) != find(g.axes[1]) for g in train.groups if bevel[g.index])


def parse_teeth(text: str | None, pressure_angle: Fraction = DEFAULT_PRESSURE_ANGLE) -> tuple[int, int]:
    """``MIN-MAX``; by default the fewest teeth without undercut at this pressure angle, to 100."""
    if text is None:
        return default_teeth(pressure_angle)
    t = str(text).strip()
    m = re.fullmatch(r"([0-9]{1,6})\s*-\s*([0-9]{1,6})", t, re.ASCII)
    if not m:
        shown = repr(t) if len(t) <= 20 else repr(t[:20]) + f"... ({len(t)} characters)"
        raise GRMError(f"--teeth must be MIN-MAX, e.g. 18-100, got {shown}")
    lo, hi = int(m.group(1)), int(m.group(2))
    if lo < 1 or hi < lo:
        raise GRMError(f"--teeth range {t!r} is empty or starts below 1")
    if hi > MAX_TEETH:
        raise GRMError(f"--teeth {hi}: at most {MAX_TEETH} teeth per gear")
    return lo, hi


# --------------------------------------------------------------------------- the design record


def fr(x: Fraction) -> str:
    return str(x.numerator) if x.denominator == 1 else f"{x.numerator}/{x.denominator}"


def mm(x: Fraction) -> str:
    """An exact length or module as a decimal when it has one (40, 62.5, 1.25), else p/q."""
    d = x.denominator
    while d % 2 == 0:
        d //= 2
    while d % 5 == 0:
        d //= 5
    if d != 1:
        return fr(x)
    if x.denominator == 1:
        return str(x.numerator)
    k = 0
    while (x * 10**k).denominator != 1:
        k += 1
    v = x * 10**k
    sign = "-" if v < 0 else ""
    digits = str(abs(v.numerator)).rjust(k + 1, "0")
    return f"{sign}{digits[:-k]}.{digits[-k:]}"


@dataclass(frozen=True)
class PairDesign:
    pair: Pair
    teeth: tuple[int, int]  # (N_j, N_k)
    kind: str  # external | internal | bevel
    idlers: int
    sign: int  # s in e_k_j = s * N_k / N_j
    ring: int | None = None  # the link carrying the ring gear of an internal pair
    module: Fraction | None = None  # mm; the pair's two gears and its idlers share it
    idler_teeth: tuple[int, ...] = ()

    @property
    def ratio(self) -> Fraction:
        return self.sign * Fraction(self.teeth[1], self.teeth[0])

    @property
    def centre_distance(self) -> int | None:
        """In half-modules: N_j + N_k (external) or |N_j - N_k| (internal); None for bevel."""
        if self.kind == "bevel":
            return None
        a, b = self.teeth
        return a + b if self.kind == "external" else abs(a - b)

    def to_json(self) -> dict:
        p = self.pair
        out = {
            "pair": [p.j, p.k],
            "group": p.group,
            "teeth": list(self.teeth),
            "kind": self.kind,
            "idlers": self.idlers,
            "idler_teeth": list(self.idler_teeth),
            "carrier": p.carrier,
            "axes": [p.axis_j, p.axis_k],
            "ratio": fr(self.ratio),
        }
        if self.ring is not None:
            out["ring"] = self.ring
        if self.module is not None:
            out["module"] = mm(self.module)
            out["diameters_mm"] = [mm(self.module * n) for n in self.teeth]  # pitch diameters (bevel: outer)
        return out


@dataclass(frozen=True)
class Gear:
    """A physical gear on ``link``, serving the pairs of ``ends`` (several when shared)."""

    link: int
    teeth: int
    ends: tuple[int, ...]  # End indices, sorted
    module: Fraction | None = None
    kind: str = "spur"  # spur | ring | bevel


@dataclass
class Design:
    pairs: tuple[PairDesign, ...]
    gears: tuple[Gear, ...]
    gains_inexact: int = 0  # wanted gains met only within the tolerance (the first rank key)
    gain_error: Fraction = Fraction(0)  # largest relative error of the wanted gains, exact
    matrix: list | None = None  # exact numeric A (rows joints, columns inputs)
    det: Fraction | None = None
    checks: dict | None = None
    rank: int = 0
    centre_distances: dict = field(default_factory=dict)  # spur group index -> mm (exact)
    planets: int = 1
    geometry: dict | None = None  # the layout (atlas.gears.geometry)
    efficiency: dict | None = None
    warnings: list = field(default_factory=list)

    @property
    def idlers(self) -> int:
        return sum(p.idlers for p in self.pairs)

    @property
    def total_teeth(self) -> int:
        """Teeth of every distinct gear once, idlers included."""
        return sum(g.teeth for g in self.gears) + sum(sum(p.idler_teeth) for p in self.pairs)

    def ratios(self) -> dict[str, Fraction]:
        return {p.pair.ratio: p.ratio for p in self.pairs}

    def teeth_key(self):
        """The design without its sizes: teeth, kinds, idlers and sharing (one per module choice)."""
        return (tuple((KINDS.index(p.kind), p.idlers, p.teeth, p.sign) for p in self.pairs), tuple(g.ends for g in self.gears))

    def size_key(self):
        cds = tuple(sorted(self.centre_distances.items()))
        return (sum(self.centre_distances.values(), Fraction(0)), cds,
                tuple(p.module or 0 for p in self.pairs), tuple(p.idler_teeth for p in self.pairs))

    def sort_key(self):
        """The ranking (warnings, gain error, idlers, distinct gears, total teeth), then a total order."""
        detail = tuple((KINDS.index(p.kind), p.idlers, p.teeth, p.sign) for p in self.pairs)
        return (bool(self.warnings), self.gains_inexact, self.idlers, len(self.gears), self.total_teeth, self.gain_error,
                self.size_key(), detail, tuple(g.ends for g in self.gears))

    def shared(self, train: Train) -> list[Gear]:
        return [g for g in self.gears if len(g.ends) > 1]

    def gear_of_end(self) -> dict[int, int]:
        return {e: i for i, g in enumerate(self.gears) for e in g.ends}

    def to_json(self, train: Train) -> dict:
        shared = []
        for g in self.shared(train):
            shared.append({
                "link": g.link,
                "teeth": g.teeth,
                "pairs": [[train.pairs[train.ends[e].pair].j, train.pairs[train.ends[e].pair].k] for e in g.ends],
            })
        of_end = self.gear_of_end()
        pairs = []
        for pd in self.pairs:
            pj = pd.to_json()
            pj["gears"] = [of_end[2 * pd.pair.index], of_end[2 * pd.pair.index + 1]]
            pairs.append(pj)
        gears = []
        for i, g in enumerate(self.gears):
            e0 = train.ends[g.ends[0]]
            gj = {"gear": i, "link": g.link, "teeth": g.teeth, "kind": g.kind, "axis": e0.axis}
            if g.module is not None:
                gj["module"] = mm(g.module)
            gj["pairs"] = [[train.pairs[train.ends[e].pair].j, train.pairs[train.ends[e].pair].k] for e in g.ends]
            gears.append(gj)
        groups = []
        for grp in train.groups:
            if self.pairs[grp.pairs[0]].kind == "bevel":
                groups.append({"group": grp.index, "kind": "bevel"})
            else:
                cd = self.centre_distances.get(grp.index)
                groups.append({"group": grp.index, "kind": "spur", **({"centre_distance_mm": mm(cd)} if cd is not None else {})})
        out = {
            "rank": self.rank,
            "ratios": {p.pair.ratio: fr(p.ratio) for p in self.pairs},
            "pairs": pairs,
            "gears": gears,
            "groups": groups,
            "shared": shared,
            "planets": self.planets,
            "structure_matrix": [[fr(x) for x in row] for row in self.matrix],
            "det": fr(self.det),
            "idlers": self.idlers,
            "distinct_gears": len(self.gears),
            "total_teeth": self.total_teeth,
            "gain_error": fr(self.gain_error),
            "gains_inexact": self.gains_inexact,
            "checks": dict(self.checks or {}),
            "warnings": list(self.warnings),
        }
        if self.geometry is not None:
            out["geometry"] = self.geometry
        if self.efficiency is not None:
            out["efficiency"] = self.efficiency
        return out
