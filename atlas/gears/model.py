"""The gear-train model of a GRM (docs/GEARS.md): gear pairs with their carrier and axes, groups of
pairs between the same two axes of one carrier, the gear ends a link may share, and the design
record with its JSON form.

A gear pair ``[j, k]`` has the ratio ``e_k_j = s * N_k / N_j`` (docs/THEORY.md section 2). Its carrier is
the transfer vertex of its fundamental circuit in canonical form; the two axes are the two labels
on that circuit's thin path (the gear on ``j`` turns about the label on ``j``'s side).
"""
from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

from ..canonical import Structure
from ..exprs import ratio_name
from ..model import GRMError

KINDS = ("external", "internal", "bevel")

# Defaults an expert accepts (docs/GEARS.md says why).
DEFAULT_TEETH = (17, 100)  # 17: fewest teeth of a 20-degree full-depth spur pinion without undercut
MAX_TEETH = 1000
RING_MIN_DIFF = 12  # ring teeth - pinion teeth, 20-degree full-depth internal mesh, no tip interference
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
    groups = tuple(
        Group(g, key[0], key[1], tuple(p.index for p in pairs if p.group == g)) for key, g in sorted(keys.items(), key=lambda t: t[1])
    )
    ends = []
    for p in pairs:
        ends.append(End(2 * p.index, p.index, 0, p.j, p.axis_j, p.k))
        ends.append(End(2 * p.index + 1, p.index, 1, p.k, p.axis_k, p.j))
    return Train(tuple(pairs), groups, tuple(ends))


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


def parse_teeth(text: str | None) -> tuple[int, int]:
    if text is None:
        return DEFAULT_TEETH
    try:
        a, b = text.split("-", 1)
        lo, hi = int(a), int(b)
    except ValueError:
        raise GRMError(f"--teeth must be MIN-MAX, e.g. 17-100, got {text!r}") from None
    if lo < 1 or hi < lo:
        raise GRMError(f"--teeth range {text!r} is empty or starts below 1")
    if hi > MAX_TEETH:
        raise GRMError(f"--teeth {hi}: at most {MAX_TEETH} teeth per gear")
    return lo, hi


# --------------------------------------------------------------------------- the design record


def fr(x: Fraction) -> str:
    return str(x.numerator) if x.denominator == 1 else f"{x.numerator}/{x.denominator}"


@dataclass(frozen=True)
class PairDesign:
    pair: Pair
    teeth: tuple[int, int]  # (N_j, N_k)
    kind: str  # external | internal | bevel
    idlers: int
    sign: int  # s in e_k_j = s * N_k / N_j
    ring: int | None = None  # the link carrying the ring gear of an internal pair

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
            "teeth": list(self.teeth),
            "kind": self.kind,
            "idlers": self.idlers,
            "carrier": p.carrier,
            "axes": [p.axis_j, p.axis_k],
            "ratio": fr(self.ratio),
        }
        if self.ring is not None:
            out["ring"] = self.ring
        return out


@dataclass(frozen=True)
class Gear:
    """A physical gear on ``link``, serving the pairs of ``ends`` (several when shared)."""

    link: int
    teeth: int
    ends: tuple[int, ...]  # End indices, sorted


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

    @property
    def idlers(self) -> int:
        return sum(p.idlers for p in self.pairs)

    @property
    def total_teeth(self) -> int:
        return sum(g.teeth for g in self.gears)

    def ratios(self) -> dict[str, Fraction]:
        return {p.pair.ratio: p.ratio for p in self.pairs}

    def sort_key(self):
        """The ranking (gain error, idlers, distinct gears, total teeth), then a total order."""
        detail = tuple((KINDS.index(p.kind), p.idlers, p.teeth, p.sign) for p in self.pairs)
        return (self.gains_inexact, self.idlers, len(self.gears), self.total_teeth, self.gain_error, detail,
                tuple(g.ends for g in self.gears))

    def shared(self, train: Train) -> list[Gear]:
        return [g for g in self.gears if len(g.ends) > 1]

    def to_json(self, train: Train) -> dict:
        shared = []
        for g in self.shared(train):
            shared.append({
                "link": g.link,
                "teeth": g.teeth,
                "pairs": [[train.pairs[train.ends[e].pair].j, train.pairs[train.ends[e].pair].k] for e in g.ends],
            })
        return {
            "rank": self.rank,
            "ratios": {p.pair.ratio: fr(p.ratio) for p in self.pairs},
            "pairs": [p.to_json() for p in self.pairs],
            "shared": shared,
            "structure_matrix": [[fr(x) for x in row] for row in self.matrix],
            "det": fr(self.det),
            "idlers": self.idlers,
            "distinct_gears": len(self.gears),
            "total_teeth": self.total_teeth,
            "gain_error": fr(self.gain_error),
            "gains_inexact": self.gains_inexact,
            "checks": dict(self.checks or {}),
        }
