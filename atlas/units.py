"""The unit catalogue (docs/THEORY.md section 3), read from package data; gains derived by the solver.

Local link names: ``p`` the primary link, ``x``/``y`` (IU, TU) or ``xU``/``xL``/``yU``/``yL`` (JU)
the ports, digits for private links. Local axes: ``A`` before p, ``B`` after p, others private.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from functools import cached_property, lru_cache
from importlib import resources

from .canonical import _circuit, build_tree
from .exprs import parse
from .kinematics import solve_factored, solve_symbolic
from .lazy import lazy_module

sympy = lazy_module("sympy")  # imported at first use: the enumerator runs without it

KINDS = ("IU", "TU", "JU")
PORT_AXES = ("A", "B")


@dataclass(frozen=True)
class Unit:
    name: str
    kind: str  # IU, TU or JU
    source: str  # as written in the catalogue
    thin: tuple[tuple[str, str, str], ...]
    gears: tuple[tuple[str, str], ...]
    ports: tuple[tuple[str, str], ...]  # port name -> local link (IU-1: y is x)
    published: object = None  # the catalogue's gain as written (text, or a tuple of texts for a JU), for tests

    @cached_property
    def published_gain(self):
        """The catalogue's formula (checked against the paper), parsed (atlas.exprs.parse)."""
        g = self.published
        if g is None:
            return None
        return [parse(x) for x in g] if isinstance(g, tuple) else parse(g)

    @property
    def provenance(self) -> str:
        s = self.source.lower()
        if s.startswith("paper"):
            return "paper"
        if s.startswith("extended"):
            return "extended"
        return "reconstructed"

    @property
    def extended(self) -> bool:
        return self.provenance == "extended"

    def port(self, name: str) -> str:
        return dict(self.ports).get(name, name)

    @property
    def input_ports(self) -> tuple[str, ...]:
        return ("xU", "xL") if self.kind == "JU" else ("x",)

    @property
    def output_ports(self) -> tuple[str, ...]:
        return ("yU", "yL") if self.kind == "JU" else ("y",)

    @cached_property
    def local_links(self) -> tuple[str, ...]:
        s = {"p"}
        for a, b, _ in self.thin:
            s.update((a, b))
        return tuple(sorted(s))

    @property
    def n_links(self) -> int:
        return len(self.local_links)

    @cached_property
    def private_links(self) -> tuple[str, ...]:
        ports = {self.port(q) for q in self.input_ports + self.output_ports}
        return tuple(v for v in self.local_links if v != "p" and v not in ports)

    @cached_property
    def private_axes(self) -> tuple[str, ...]:
        return tuple(sorted({lab for _, _, lab in self.thin if lab not in PORT_AXES}))

    @property
    def cost(self) -> int:
        """Links the unit adds to a GRM (docs/THEORY.md section 4 counting): its links less p, less the
        link it receives, less the one it hands on (for a JU: less both of each)."""
        return self.n_links - (3 if self.kind == "JU" else 2)

    @cached_property
    def structure(self):
        parent, plabel, depth, groups = build_tree("p", set(self.local_links), self.thin)
        circuits = tuple(_circuit(j, k, parent, plabel, depth, f"{self.name} gear [{j}, {k}]") for j, k in self.gears)
        return parent, plabel, depth, groups, circuits

    def _solve_gains(self, solve, one):
        """(xU row, xL row) for a JU, else the forward gain, by ``solve`` (a kinematics solver)."""
        parent, _, _, _, circuits = self.structure
        if self.kind == "JU":
            sol = solve(parent, circuits, ["yU", "yL"], what=self.name)
            return sol["xU"], sol["xL"]
        x, y = self.port("x"), self.port("y")
        if x == y:
            return one
        return solve(parent, circuits, [y], what=self.name)[x][0]

    @cached_property
    def gain(self):
        """Forward gain g (IU, TU: q_x,p = g q_y,p) or 2x2 gain matrix G (JU), by Tsai's method."""
        g = self._solve_gains(solve_symbolic, sympy.Integer(1))
        return sympy.Matrix(list(g)) if self.kind == "JU" else g

    def gain_entries(self) -> list:
        g = self.gain
        return list(g) if self.kind == "JU" else [g]

    @cached_property
    def gain_factored(self) -> tuple:
        """gain_entries() as atlas.ratfun.FR (factored), solved without sympy: what the enumerator
        uses, so that it never imports sympy."""
        from .ratfun import FR

        g = self._solve_gains(solve_factored, FR.const(1))
        return tuple(g[0] + g[1]) if self.kind == "JU" else (g,)

    @property
    def upper_forward_gain(self):
        assert self.kind == "JU"
        return self.gain[0, 0] + self.gain[0, 1]

    def to_json(self) -> dict:
        from .ratfun import factor_text

        texts = [factor_text(g) for g in self.gain_factored]
        return {
            "name": self.name,
            "kind": self.kind,
            "provenance": self.provenance,
            "source": self.source,
            "links": self.n_links,
            "thin": [list(e) for e in self.thin],
            "gears": [list(e) for e in self.gears],
            # str(sympy.factor(g)) for each gain entry, printed from the factored form
            "gain": texts if self.kind == "JU" else texts[0],
        }


def _from_json(name: str, d: dict) -> Unit:
    kind = d["kind"]
    if kind not in KINDS:
        raise ValueError(f"unit {name}: unknown kind {kind!r}")
    g = d.get("gain")
    return Unit(
        name=name,
        kind=kind,
        source=d.get("source", ""),
        thin=tuple((str(a), str(b), str(c)) for a, b, c in d["thin"]),
        gears=tuple((str(a), str(b)) for a, b in d["gears"]),
        ports=tuple(sorted((str(k), str(v)) for k, v in d.get("ports", {}).items())),
        published=tuple(g) if isinstance(g, list) else g,
    )


@lru_cache(maxsize=None)
def catalogue() -> dict[str, Unit]:
    data = json.loads((resources.files("atlas.data") / "units.json").read_text())
    return {name: _from_json(name, d) for name, d in data.items()}


def _order(u: Unit):
    num = "".join(ch for ch in u.name.split("-", 1)[1] if ch.isdigit())
    return (KINDS.index(u.kind), u.extended, int(num or 0), u.name)


def units(extended: bool = False, kind: str | None = None) -> list[Unit]:
    out = [u for u in catalogue().values() if (extended or not u.extended) and (kind is None or u.kind == kind)]
    return sorted(out, key=_order)


# Units outside the catalogue (atlas.derive's new ones) that get() resolves; never listed by units().
_REGISTERED: dict[str, Unit] = {}


def register(extra) -> None:
    """Make units outside the catalogue resolvable by :func:`get` (e.g. ``atlas.derive``'s
    ``TU-d1``). Re-registering the same graph under a name is a no-op; a catalogue name, or a
    name already registered for a different graph, raises ValueError."""
    cat = catalogue()
    for u in extra:
        have = cat.get(u.name) or _REGISTERED.get(u.name)
        if have is not None:
            if (have.kind, have.thin, have.gears, have.ports) != (u.kind, u.thin, u.gears, u.ports):
                raise ValueError(f"unit name {u.name!r} is already used by a different unit")
            continue
        _REGISTERED[u.name] = u


def get(name: str) -> Unit:
    cat = catalogue()
    if name in cat:
        return cat[name]
    if name in _REGISTERED:
        return _REGISTERED[name]
    from .model import GRMError

    raise GRMError(f"unknown unit '{name}' (have: {', '.join(sorted(cat) + sorted(_REGISTERED))})")
