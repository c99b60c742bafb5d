"""Units placed into a GRM graph (docs/THEORY.md section 4).

A composition is a multiset of MTL items: a :class:`Disjointed` MTL (an IU on the base, then TUs
on links 1..k-1) or a :class:`Jointed` pair of MTLs sharing one JU on primary link m. Placing a
unit maps its local axes A -> alpha_p, B -> alpha_{p+1}, private axes -> fresh ones; coaxial
groups are then hung as stars on their member nearest the base (the canonical form).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

from .exprs import ratio
from .model import GRM, GRMError
from .units import Unit, get


@dataclass(frozen=True, order=True)
class Disjointed:
    units: tuple[str, ...]  # IU, then the TUs on links 1..k-1

    @property
    def width(self) -> int:
        return 1

    @property
    def end(self) -> int:
        return len(self.units)

    def names(self):
        return self.units

    def describe(self, inputs) -> str:
        return f"input {inputs[0]}: disjointed MTL [{', '.join(_onlink(self.units, 0))}] ending at joint {self.end}"


@dataclass(frozen=True, order=True)
class Jointed:
    m: int  # primary link carrying the JU
    ju: str
    upper_pre: tuple[str, ...]  # IU + TUs on links 0..m-1 (empty when m = 0)
    lower_pre: tuple[str, ...]
    upper_post: tuple[str, ...]  # TUs on links m+1..kU-1
    lower_post: tuple[str, ...]

    @property
    def width(self) -> int:
        return 2

    @property
    def k_upper(self) -> int:
        return self.m + 1 + len(self.upper_post)

    @property
    def k_lower(self) -> int:
        return self.m + 1 + len(self.lower_post)

    def names(self):
        return self.upper_pre + self.lower_pre + (self.ju,) + self.upper_post + self.lower_post

    def describe(self, inputs) -> str:
        up = _onlink(self.upper_pre, 0) + [f"{self.ju} on link {self.m}"] + _onlink(self.upper_post, self.m + 1)
        lo = _onlink(self.lower_pre, 0) + [f"{self.ju} on link {self.m}"] + _onlink(self.lower_post, self.m + 1)
        return (
            f"inputs {inputs[0]} and {inputs[1]}: jointed MTLs, upper [{', '.join(up)}] ending at joint "
            f"{self.k_upper}, lower [{', '.join(lo)}] ending at joint {self.k_lower}"
        )


def _onlink(names, first):
    out = []
    for i, nm in enumerate(names):
        p = first + i
        out.append(nm if nm.startswith("IU") else f"{nm} on link {p}")
    return out


Item = Disjointed | Jointed


def item_cost(item: Item) -> int:
    return sum(get(nm).cost for nm in item.names())


def item_from_json(d: dict) -> Item:
    if d.get("kind") == "disjointed":
        return Disjointed(tuple(d["units"]))
    return Jointed(d["m"], d["ju"], tuple(d["upper_pre"]), tuple(d["lower_pre"]), tuple(d["upper_post"]), tuple(d["lower_post"]))


def item_to_json(it: Item) -> dict:
    if isinstance(it, Disjointed):
        return {"kind": "disjointed", "units": list(it.units)}
    return {
        "kind": "jointed",
        "m": it.m,
        "ju": it.ju,
        "upper_pre": list(it.upper_pre),
        "lower_pre": list(it.lower_pre),
        "upper_post": list(it.upper_post),
        "lower_post": list(it.lower_post),
    }


@dataclass(frozen=True)
class Placement:
    unit: str
    link: int  # primary link p (0 for an IU)
    links: tuple[tuple[str, int], ...]  # local link -> global link

    def mapping(self) -> dict:
        return dict(self.links)

    def subs(self) -> dict:
        """Local ratio symbols -> global ones."""
        m = self.mapping()
        return {ratio(j, k): ratio(m[j], m[k]) for j, k in get(self.unit).gears}


@dataclass(frozen=True)
class Column:
    """One MTL: its input, the joint where it ends and its unit chain (placement indices)."""

    input: int
    end: int
    item: int  # index of the item in the composition
    role: str  # 'disjointed', 'upper' or 'lower'


@dataclass(frozen=True)
class Composed:
    dof: int
    items: tuple[Item, ...]
    grm: GRM
    placements: tuple[tuple[Placement, ...], ...]  # per item, in chain order
    columns: tuple[Column, ...]
    # (parent, axis, depth, groups) of the stars finish() hung, and per item (its template, the
    # links and the axes created before it): atlas.canonical.analyse_composed
    tree: tuple | None = field(default=None, compare=False, repr=False)


class _Builder:
    def __init__(self, n: int):
        self.n = n
        self.next_link = n + 1
        self.next_axis = 0
        self.edges: list[tuple[int, int, str]] = [(i - 1, i, f"P{i}") for i in range(1, n + 1)]
        self.gears: list[tuple[int, int]] = []

    def new_link(self) -> int:
        v = self.next_link
        self.next_link += 1
        return v

    def new_axis(self) -> str:
        self.next_axis += 1
        return f"F{self.next_axis}"

    def axis(self, i: int) -> str:
        return f"P{i}"

    def place(self, unit: Unit, p: int, ports: dict, axis_a: str | None) -> Placement:
        portmap, private_links, private_axes = _plan(unit.name)
        m = {"p": p}
        for port, glob in ports.items():
            m[portmap.get(port, port)] = glob
        for v in private_links:
            m[v] = self.new_link()
        labels = {"B": f"P{p + 1}"}
        if axis_a is not None:
            labels["A"] = axis_a
        for lab in private_axes:
            labels[lab] = self.new_axis()
        edges = self.edges
        for a, b, lab in unit.thin:
            edges.append((m[a], m[b], labels[lab]))
        self.gears += [(m[j], m[k]) for j, k in unit.gears]
        return Placement(unit.name, p, tuple(sorted(m.items())))  # local names are distinct

    def chain(self, names, first_p: int, x: int | None, end: int) -> tuple[list[Placement], int, int]:
        """Units on links first_p.. starting from running link x (None: the IU makes the input).

        The last unit's y is primary link `end` when the chain ends there, else a new link.
        Returns (placements, input link, running link at the end)."""
        out = []
        inp = x
        for i, nm in enumerate(names):
            u = get(nm)
            p = first_p + i
            last_y = end if p + 1 == end else None
            if u.kind == "IU":
                portmap = _plan(nm)[0]
                if portmap.get("x", "x") == portmap.get("y", "y"):
                    y = last_y if last_y is not None else self.new_link()
                    ports = {"x": y}
                    inp = y
                else:
                    inp = self.new_link()
                    y = last_y if last_y is not None else self.new_link()
                    ports = {"x": inp, "y": y}
                out.append(self.place(u, 0, ports, None))
            else:
                y = last_y if last_y is not None else self.new_link()
                out.append(self.place(u, p, {"x": x, "y": y}, f"P{p}"))
            x = y
        return out, inp, x

    def finish(self, inputs) -> GRM:
        return self.finish_tree(inputs)[0]

    def finish_tree(self, inputs) -> tuple[GRM, tuple]:
        """The GRM, and the stars as (parent, axis, depth, groups) in analyse()'s terms."""
        # Union of coaxial groups, hung as stars on the member nearest the base.
        groups: dict[str, set[int]] = {}
        for a, b, lab in self.edges:
            g = groups.get(lab)
            if g is None:
                groups[lab] = {a, b}
            else:
                g.add(a)
                g.add(b)
        member_of: dict[int, list[str]] = {}
        for lab in sorted(groups):
            for v in groups[lab]:
                m = member_of.get(v)
                if m is None:
                    member_of[v] = [lab]
                else:
                    m.append(lab)
        thin = []  # (pivot, link, axis)
        parent, axis, depth, stars = {}, {}, {0: 0}, {}
        seen_groups = set()
        queue = [0]
        for u in queue:  # breadth first: the queue grows while it is walked
            du = depth[u] + 1
            for lab in member_of.get(u, ()):
                if lab in seen_groups:
                    continue
                seen_groups.add(lab)
                others = []
                for v in sorted(groups[lab]):
                    if v == u:
                        continue
                    if v in depth:
                        raise GRMError(f"composition closes a loop of turning pairs at link {v}")
                    depth[v] = du
                    parent[v] = u
                    axis[v] = lab
                    others.append(v)
                    thin.append((u, v, lab))
                    queue.append(v)
                stars[lab] = (u, tuple(others))
        thin.sort()
        grm = GRM(tuple(range(self.n + 1)), tuple(inputs), tuple(thin), tuple(self.gears))
        return grm, (parent, axis, depth, stars)


@lru_cache(maxsize=None)
def _plan(unit_name: str):
    """(port -> local link, private links, private axes) of a unit, once per process."""
    u = get(unit_name)
    return dict(u.ports), u.private_links, u.private_axes


def _add_item(b: _Builder, idx: int, it: Item, placements: list, columns: list, inputs: list) -> None:
    """Place item ``it`` (the idx-th of its composition) with builder b."""
    if isinstance(it, Disjointed):
        pl, inp, _ = b.chain(it.units, 0, None, it.end)
        placements.append(tuple(pl))
        columns.append(Column(inp, it.end, idx, "disjointed"))
        inputs.append(inp)
        return
    m = it.m
    if it.k_upper == m + 1 and it.k_lower == m + 1:
        raise GRMError(f"jointed MTLs with {it.ju} on link {m}: yU and yL cannot both be primary link {m + 1}")
    if m == 0:
        xu, xl = b.new_link(), b.new_link()
        pre_u, pre_l = [], []
        in_u, in_l = xu, xl
        axis_a = b.new_axis()
    else:
        pre_u, in_u, xu = b.chain(it.upper_pre, 0, None, m + 1 + 10**6)  # never ends inside
        pre_l, in_l, xl = b.chain(it.lower_pre, 0, None, m + 1 + 10**6)
        axis_a = b.axis(m)
    ju = get(it.ju)
    yu = m + 1 if it.k_upper == m + 1 else b.new_link()
    yl = m + 1 if it.k_lower == m + 1 else b.new_link()
    pj = b.place(ju, m, {"xU": xu, "xL": xl, "yU": yu, "yL": yl}, axis_a)
    post_u, _, _ = b.chain(it.upper_post, m + 1, yu, it.k_upper)
    post_l, _, _ = b.chain(it.lower_post, m + 1, yl, it.k_lower)
    placements.append(tuple(pre_u + pre_l + [pj] + post_u + post_l))
    columns.append(Column(in_u, it.k_upper, idx, "upper"))
    columns.append(Column(in_l, it.k_lower, idx, "lower"))
    inputs += [in_u, in_l]


@dataclass(frozen=True)
class _Template:
    """An item placed first into an n-DOF builder. Placed after others it is the same but for
    the links and axes it creates: the builder numbers them in sequence, so they are these plus
    the number the items before it created (links above n, axes F<k>)."""

    edges: tuple  # (a, b, label, k): k > 0 for the created axis F<k>, else 0
    gears: tuple
    placements: tuple
    columns: tuple  # (input, end, role)
    inputs: tuple
    new_links: int
    new_axes: int
    # The item's stars alone (parent, axis, depth), None where its primary chain is not hung as
    # 0-1-..-n on axes P1..Pn; and (link, parent, axis, k) for each link it creates, k > 0 for an
    # axis F<k>. Where a composition hangs these links alike (renumbered), the item's gear
    # circuits are its own renumbered: atlas.canonical.analyse_composed reuses them.
    tree: tuple | None = None
    own: tuple = ()
    # analyse_composed's cache: links created before the item -> its circuits so renumbered
    circuits: dict = field(default_factory=dict, compare=False, repr=False)


def _created_index(label: str) -> int:
    """k of an axis F<k> a placement created (_Builder.new_axis), else 0."""
    return int(label[1:]) if label.startswith("F") else 0


@lru_cache(maxsize=1 << 14)  # bounded: at 5-6 DOF there are 10^5 items
def _template(n: int, it: Item) -> _Template:
    b = _Builder(n)
    placements, columns, inputs = [], [], []
    _add_item(b, 0, it, placements, columns, inputs)
    edges = tuple((a, c, lab, _created_index(lab)) for a, c, lab in b.edges[n:])
    cols = tuple((c.input, c.end, c.role) for c in columns)
    tree, own = None, ()
    try:
        _grm, (parent, axis, depth, _stars) = b.finish_tree(inputs)
    except GRMError:  # (a composition holding the item is refused alike)
        pass
    else:
        if all(parent.get(i) == i - 1 and axis.get(i) == b.axis(i) for i in range(1, n + 1)) and all(
            v in parent for v in range(n + 1, b.next_link)
        ):
            tree = (parent, axis, depth)
            own = tuple((v, parent[v], axis[v], _created_index(axis[v])) for v in range(n + 1, b.next_link))
    return _Template(edges, tuple(b.gears), placements[0], cols, tuple(inputs), b.next_link - (n + 1), b.next_axis, tree, own)


@lru_cache(maxsize=1 << 15)  # bounded as _template; an item recurs at few offsets in a run
def _placed(n: int, it: Item, off: int, aoff: int, idx: int) -> tuple:
    """An item's template placed as the idx-th item after others that created ``off`` links and
    ``aoff`` axes: (its template, turning pairs, gear pairs, placements, inputs, columns), all
    renumbered (shared: callers must not change them)."""
    t = _template(n, it)

    def sh(v):
        return v + off if v > n else v

    edges = tuple((sh(a), sh(c), f"F{k + aoff}" if k else lab) for a, c, lab, k in t.edges)
    gears = tuple((sh(j), sh(k)) for j, k in t.gears)
    if off:
        pls = tuple(Placement(pl.unit, pl.link, tuple([(loc, sh(v)) for loc, v in pl.links])) for pl in t.placements)
    else:
        pls = t.placements
    inputs = tuple(sh(v) for v in t.inputs)
    columns = tuple(Column(sh(inp), end, idx, role) for inp, end, role in t.columns)
    return t, edges, gears, pls, inputs, columns


def placed_alone(n: int, it: Item) -> tuple:
    """(placements, gear pairs) of item ``it`` composed alone: those of compose(n, [it])."""
    t = _template(n, it)
    return t.placements, t.gears


def compose(n: int, items) -> Composed:
    """The GRM of a multiset of items, placed in order (each item from its cached template)."""
    b = _Builder(n)
    edges, gears = b.edges, b.gears
    placements, columns, inputs, hints = [], [], [], []
    off = aoff = 0  # links and axes created by the items before
    for idx, it in enumerate(items):
        t, e, g, pls, ins, cols = _placed(n, it, off, aoff, idx)
        edges += e
        gears += g
        placements.append(pls)
        inputs += ins
        columns += cols
        hints.append((t, off, aoff))
        off += t.new_links
        aoff += t.new_axes
    b.next_link, b.next_axis = n + 1 + off, aoff
    grm, tree = b.finish_tree(inputs)
    return Composed(n, tuple(items), grm, tuple(placements), tuple(columns), tree + (tuple(hints),))


def describe(items, inputs) -> str:
    out, i = [], 0
    for it in items:
        parts = _describe_parts(it)
        if parts is None:
            out.append(it.describe(inputs[i : i + it.width]))
        else:
            out.append(parts[0] + "".join(str(inputs[i + w]) + parts[w + 1] for w in range(it.width)))
        i += it.width
    return "; ".join(out)


@lru_cache(maxsize=4096)
def _describe_parts(it: Item) -> tuple[str, ...] | None:
    """it.describe split around its inputs, which are all that differs between its uses (None if
    a mark is not found once, in order: then describe formats it each time)."""
    marks = [f"\0{w}\0" for w in range(it.width)]
    rest, parts = it.describe(marks), []
    for m in marks:
        head, sep, rest = rest.partition(m)
        if not sep or any(x in head for x in marks):
            return None
        parts.append(head)
    if any(x in rest for x in marks):
        return None
    return tuple(parts + [rest])
