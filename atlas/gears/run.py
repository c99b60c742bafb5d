"""One gear-train request, as the CLI and the Python API make it: parse the option texts, build
what the structure matrix must meet, search, and give the result with its JSON form
(docs/GEARS.md). The command ``grm-atlas gears`` only parses its arguments, calls :func:`run` and
prints."""
from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Callable, Sequence

from ..canonical import analyse
from ..exprs import parse_number
from ..kinematics import check_solvable, tsai_matrix
from ..model import GRM, GRMError
from ..pattern import parse_pattern
from .model import (ADDENDUM, DEDENDUM, DEFAULT_CLEARANCE, DEFAULT_LIMIT, DEFAULT_MAX_GAIN, DEFAULT_MAX_IDLERS, DEFAULT_PRESSURE_ANGLE,
                    DEFAULT_SHAFT_ANGLE, ISO54_FIRST, ISO54_SECOND, MAX_PLANETS, RING_MIN_DIFF, fr, mm, parse_teeth, train_of)
from .solve import (DEFAULT_WORK, MAX_GEOMETRIES, Budget, Options, Result, best_per_geometry, diagnose, geometries, search,
                    spec_for_jump_overs, specs_for_pattern)

_NUMBER = re.compile(r"-?[0-9]{1,12}(/[0-9]{1,12}|\.[0-9]{1,12})?")
_DECIMAL = re.compile(r"[0-9]{1,6}(\.[0-9]{1,6})?")


def _jump_over(items) -> list[tuple[int, int]]:
    out = []
    for it in items:
        m = re.fullmatch(r"\s*([0-9]{1,4})\s*:\s*(-?[0-9]{1,9})\s*", it)
        if not m:
            raise GRMError(f"--jump-over {it!r}: write JOINT:INPUT, e.g. 2:5 (joint 2, input link 5)")
        out.append((int(m.group(1)), int(m.group(2))))
    if len(set(out)) != len(out):
        raise GRMError("--jump-over: the same entry is given twice")
    return out


def _share(items) -> tuple[str, tuple]:
    mode, forced = "auto", []
    for it in items:
        t = it.strip()
        if t in ("auto", "none"):
            mode = t
            continue
        m = re.fullmatch(r"(-?[0-9]{1,9})\s*:\s*(-?[0-9]{1,9}(?:\s*,\s*-?[0-9]{1,9})+)", t)
        if not m:
            raise GRMError(f"--share {it!r}: write auto, none or LINK:PARTNER,PARTNER (e.g. 6:7,9)")
        partners = tuple(int(x) for x in m.group(2).split(","))
        if len(set(partners)) != len(partners):
            raise GRMError(f"--share {it!r}: a partner is repeated")
        forced.append((int(m.group(1)), partners))
    return mode, tuple(forced)


def _gains(items, inputs, n) -> tuple:
    out = []
    for it in items:
        m = re.fullmatch(r"\s*([0-9]{1,4})\s*,\s*(-?[0-9]{1,9})\s*=\s*(\S+)\s*", it)
        if not m:
            raise GRMError(f"--gain {it!r}: write ROW,COL=VALUE: joint, input link, exact value (e.g. 3,5=-1/2)")
        row, col, val = int(m.group(1)), int(m.group(2)), m.group(3)
        if not 1 <= row <= n:
            raise GRMError(f"--gain {it!r}: joint {row} is not 1..{n}")
        if col not in inputs:
            raise GRMError(f"--gain {it!r}: link {col} is not an input (inputs: {', '.join(map(str, inputs))})")
        if not _NUMBER.fullmatch(val):
            raise GRMError(f"--gain {it!r}: {val!r} is not an exact number such as 3/2 or -0.5 (at most 12 digits a part)")
        v = parse_number(val, f"--gain {it}")
        if v == 0:
            raise GRMError(f"--gain {it!r}: a zero gain is a jump-over: use --pattern or --jump-over")
        out.append((row - 1, inputs.index(col), v))
    if len({(r, c) for r, c, _ in out}) != len(out):
        raise GRMError("--gain: the same entry is given twice")
    return tuple(out)


_GROUP = r"(-?[0-9]{1,9})\s*:\s*(\w{1,64})\s*,\s*(\w{1,64})"  # CARRIER:AXIS,AXIS


def _group_of(train, carrier: str, a: str, b: str, what: str):
    """The group a ``CARRIER:AXIS,AXIS`` reference names (an error naming the groups if none)."""
    for g in train.groups:
        if (g.carrier, g.axes) == (int(carrier), tuple(sorted((a, b)))):
            return g
    have = "; ".join(f"{g.carrier}:{','.join(g.axes)}" for g in train.groups)
    raise GRMError(f"{what}: no gear pairs between these axes on this carrier (groups: {have})")


def _geometry(train, spur, bevel) -> tuple:
    fixed = {}
    for opt, items, is_bevel in (("--spur", spur, False), ("--bevel", bevel, True)):
        for it in items:
            m = re.fullmatch(r"\s*" + _GROUP + r"\s*", it, re.ASCII)
            if not m:
                raise GRMError(f"{opt} {it!r}: write CARRIER:AXIS,AXIS, e.g. 5:a,d")
            g = _group_of(train, *m.groups(), f"{opt} {it!r}").index
            if fixed.get(g, is_bevel) != is_bevel:
                raise GRMError(f"{opt} {it!r}: the group is also given the other geometry")
            fixed[g] = is_bevel
    return tuple(sorted(fixed.items()))



def _cut(text: str, n: int = 40) -> str:
    text = str(text)
    return repr(text) if len(text) <= n else repr(text[:n]) + f"... ({len(text)} characters)"


def _decimal(text, what: str, lo: Fraction, hi: Fraction) -> Fraction:
    t = str(text).strip()
    if not _DECIMAL.fullmatch(t):
        raise GRMError(f"{what} {_cut(text)}: write a decimal number such as 20 or 62.5 (at most 6 digits a part)")
    v = Fraction(t)
    if not lo <= v <= hi:
        raise GRMError(f"{what} {t}: must be between {mm(lo)} and {mm(hi)}")
    return v


MODULE_SERIES = {"iso54": ISO54_FIRST, "iso54-2": ISO54_SECOND, "iso54-all": tuple(sorted(ISO54_FIRST + ISO54_SECOND))}


def parse_modules(text: str | None) -> tuple[Fraction, ...]:
    """``iso54`` (ISO 54 first choice, the default), ``iso54-2``, ``iso54-all``, or a list of modules in mm."""
    if text is None:
        return ISO54_FIRST
    t = text.strip().lower()
    if t in MODULE_SERIES:
        return MODULE_SERIES[t]
    items = [x for x in t.split(",")]
    if len(items) > 40:
        raise GRMError(f"--modules: {len(items)} modules, at most 40")
    vals = sorted({_decimal(x, "--modules", Fraction(1, 100), Fraction(100)) for x in items})
    return tuple(vals)


def _lengths(items, train, S: int) -> tuple[tuple[int, Fraction], ...]:
    """``LINK=MM`` (the length of a primary-chain link whose joint axes carry a spur group) or
    ``CARRIER:AXIS,AXIS=MM`` (a group's centre distance)."""
    out: dict[int, Fraction] = {}
    by_link = {g.link_length: g for g in train.groups if g.link_length is not None}
    for it in items:
        m = re.fullmatch(r"\s*(?:(-?[0-9]{1,9})|" + _GROUP + r")\s*=\s*(\S{1,40})\s*", it, re.ASCII)
        if not m:
            raise GRMError(f"--length {_cut(it)}: write LINK=MM (e.g. 2=40) or CARRIER:AXIS,AXIS=MM (e.g. 2:a,b=40)")
        if m.group(1) is not None:
            link = int(m.group(1))
            g = by_link.get(link)
            if g is None:
                have = ", ".join(f"{l} ({g.carrier}:{','.join(g.axes)})" for l, g in sorted(by_link.items())) or "none"
                raise GRMError(f"--length {it.strip()}: no gear pair spans link {link}'s two joint axes on one carrier "
                               f"(links with a gear-set length: {have})")
        else:
            g = _group_of(train, m.group(2), m.group(3), m.group(4), f"--length {it.strip()}")
        a = _decimal(m.group(5), f"--length {it.strip().split('=')[0]}=", Fraction(1, 1000), Fraction(100000))
        if (2 * a * S).denominator != 1:
            raise GRMError(f"--length {it.strip()}: no centre distance m (N1 +- N2) / 2 with these modules is {mm(a)} mm "
                           f"(they are multiples of {mm(Fraction(1, 2 * S))} mm)")
        if out.get(g.index, a) != a:
            raise GRMError(f"--length {it.strip()}: that gear set is given two lengths")
        out[g.index] = a
    return tuple(sorted(out.items()))


@dataclass
class GearsResult:
    """What one request found: the ranked designs, the count, the best design per geometry."""

    label: str
    grm: GRM
    train: object
    what: str
    specs: list
    opts: Options
    result: Result
    per_geometry: list = field(default_factory=list)  # (geometry, Found | None)
    geometry_note: str | None = None

    @property
    def found(self):
        return self.result.found

    @property
    def notes(self) -> list[str]:
        return list(self.result.notes)

    def count_text(self) -> str:
        res = self.result
        return f"{len(res.found)} of {res.total}" if res.exhausted else f"{len(res.found)} of at least {res.total}"

    def to_json(self) -> dict:
        train, opts, res = self.train, self.opts, self.result
        out = {
            "target": self.label,
            "inputs": list(self.grm.inputs),
            "request": self.what,
            "options": options_json(opts, train),
            "train": train_json(train),
            "groups": [{"carrier": g.carrier, "axes": list(g.axes), "pairs": [list(train.pairs[i].links) for i in g.pairs]}
                       for g in train.groups],
            "count": {"shown": len(res.found), "at_least": res.total, "exact": res.exhausted,
                      "arrangements": res.arrangements, "unsettled_arrangements": res.unsettled},
            "designs": [design_json(train, f, opts) for f in res.found],
            "best_per_geometry": [{"geometry": geometry_json(train, b), "design": design_json(train, f, opts) if f else None}
                                  for b, f in self.per_geometry],
            "notes": self.notes + ([self.geometry_note] if self.geometry_note else []),
            "grm": self.grm.to_json(),
        }
        if self.geometry_note:
            out["per_geometry_note"] = self.geometry_note
        return out


def options_json(opts: Options, train=None) -> dict:
    lengths = [{"group": g, "mm": mm(a)} for g, a in opts.lengths]
    if train is not None:
        for ln in lengths:
            grp = train.groups[ln["group"]]
            ln.update(carrier=grp.carrier, axes=list(grp.axes))
    return {"teeth": list(opts.teeth), "max_idlers": opts.max_idlers, "share": opts.share,
            "forced_shares": [[l, list(p)] for l, p in opts.forced], "gain_tolerance": fr(opts.gain_tolerance),
            "pressure_angle_deg": mm(opts.pressure_angle), "shaft_angle_deg": mm(opts.shaft_angle),
            "modules": [mm(m) for m in opts.modules], "planets": opts.planets,
            "addendum": mm(ADDENDUM), "dedendum": mm(DEDENDUM), "clearance_mm": mm(opts.clearance),
            "lengths": lengths,
            "min_teeth": opts.z_min, "min_ring_teeth": opts.ring_min, "gain_bound": mm(opts.max_gain), "work": opts.work}


def train_json(train) -> dict:
    return {"primary": list(train.primary), "inputs": list(train.inputs),
            "groups": [{"group": g.index, "carrier": g.carrier, "axes": list(g.axes),
                        "pairs": [list(train.pairs[i].links) for i in g.pairs], "link_length": g.link_length}
                       for g in train.groups],
            "planet_links": [{"link": p.link, "carrier": p.carrier, "axis": p.axis, "central_axis": p.central_axis}
                             for p in train.planets]}


def design_json(train, f, opts: Options | None = None) -> dict:
    out = dict(f.design.to_json(train), columns=list(f.spec.columns), conditions=[jo.condition for jo in f.spec.zeros])
    if opts is not None:
        for g in out["groups"]:
            if g["kind"] == "bevel":
                g["shaft_angle_deg"] = mm(opts.shaft_angle)
    return out


def geometry_json(train, bevel) -> list[dict]:
    return [{"carrier": g.carrier, "axes": list(g.axes), "kind": "bevel" if bevel[g.index] else "spur"} for g in train.groups]


def run(grm: GRM, *, label: str | None = None, pattern: str | None = None, jump_over: Sequence[str] = (),
        teeth: str | None = None, max_idlers: int = DEFAULT_MAX_IDLERS, share: Sequence[str] = (),
        spur: Sequence[str] = (), bevel: Sequence[str] = (), gains: Sequence[str] = (), gain_tolerance: str = "0",
        limit: int = DEFAULT_LIMIT, per_geometry: bool = False, modules: str | None = None,
        pressure_angle: str | None = None, shaft_angle: str | None = None, length: Sequence[str] = (),
        planets: int = 1, max_gain: str | None = None, work: float = DEFAULT_WORK,
        progress: Callable[[float, float], None] | None = None) -> GearsResult:
    """The gear trains that make ``grm``'s structure matrix meet ``pattern`` (or the ``jump_over``
    items ``JOINT:INPUT``), ranked and each checked exactly. The option texts are those of
    ``grm-atlas gears``; a bad one, or a request with no design, raises :class:`GRMError` with the
    command's one-line message."""
    if (pattern is None) == (not jump_over):
        raise GRMError("give a pattern or jump-over items JOINT:INPUT (one of them)")
    label = label or grm.name or "GRM"
    st = analyse(grm)
    check_solvable(st)
    A = tsai_matrix(st)
    inputs = list(grm.inputs)
    train = train_of(st)
    tol_text = str(gain_tolerance).strip()
    if not _NUMBER.fullmatch(tol_text):
        raise GRMError(f"--gain-tolerance {_cut(gain_tolerance)} is not an exact number such as 0.01")
    tol = parse_number(tol_text, "--gain-tolerance")
    if tol < 0 or tol > 1000:
        raise GRMError("--gain-tolerance must be between 0 and 1000")
    mode, forced = _share(share)
    for link, partners in forced:
        mesh = {e.partner for e in train.ends_of(link)}
        if not mesh:
            raise GRMError(f"--share {link}:...: link {link} carries no gear")
        bad = [p for p in partners if p not in mesh]
        if bad:
            raise GRMError(f"--share {link}:{','.join(map(str, partners))}: link {link} does not mesh with {bad[0]} (it meshes {', '.join(map(str, sorted(mesh)))})")
        if len({e.axis for e in train.ends_of(link) if e.partner in partners}) > 1:
            raise GRMError(f"--share {link}:{','.join(map(str, partners))}: these gears of link {link} turn about different axes")
    alpha = DEFAULT_PRESSURE_ANGLE if pressure_angle is None else _decimal(pressure_angle, "--pressure-angle", Fraction(10), Fraction(35))
    sigma = DEFAULT_SHAFT_ANGLE if shaft_angle is None else _decimal(shaft_angle, "--shaft-angle", Fraction(10), Fraction(170))
    gmax = DEFAULT_MAX_GAIN if max_gain is None else _decimal(max_gain, "--max-gain", Fraction(1), Fraction(10**6))
    if not 1 <= int(planets) <= MAX_PLANETS:
        raise GRMError(f"--planets {planets}: must be 1..{MAX_PLANETS}")
    if not 0.1 <= float(work) <= 3600:
        raise GRMError(f"--work {work}: must be between 0.1 and 3600 deterministic seconds")
    series = parse_modules(modules)
    geo = _geometry(train, spur, bevel)
    opts = Options(parse_teeth(teeth, alpha), max_idlers, mode, forced, tol, limit, geo, alpha, sigma, series, (),
                   int(planets), DEFAULT_CLEARANCE, gmax, float(work))
    lengths = _lengths(length, train, opts.scale)
    for g, a in lengths:
        if opts.max_idlers == 0 and not _reachable(a, opts):
            grp = train.groups[g]
            raise GRMError(f"--length: no idler-free pair with modules {', '.join(mm(m) for m in opts.modules)} mm and teeth "
                           f"{opts.teeth[0]}-{opts.teeth[1]} has a centre distance of {mm(a)} mm "
                           f"({grp.carrier}:{','.join(grp.axes)}; allow idlers, or change --modules or --teeth)")
    if lengths:
        # a length fixes a centre distance: those groups are spur
        fixed = dict(geo)
        for g, _a in lengths:
            if fixed.get(g) is True:
                grp = train.groups[g]
                raise GRMError(f"--length: the gear set {grp.carrier}:{','.join(grp.axes)} is given --bevel, which has no centre distance")
            fixed[g] = False
        opts = dataclasses.replace(opts, lengths=lengths, geometry=tuple(sorted(fixed.items())))
    if pattern is not None:
        pat = parse_pattern(pattern, grm.dof)
        specs = specs_for_pattern(A, inputs, pat)
        if not specs:
            raise GRMError(f"{label} cannot realise the pattern {pat}: no column assignment meets it (structural zeros and jump-over conditions)")
        what = f"pattern {pat}"
    else:
        specs = [spec_for_jump_overs(A, inputs, _jump_over(jump_over))]
        what = "jump-over " + ", ".join(jump_over)
    gains_t = _gains(gains, inputs, grm.dof)
    specs = [type(s)(s.zeros, s.nonzero, gains_t, s.columns) for s in specs]
    for r, c, v in gains_t:
        if any(jo.joint - 1 == r and jo.column == c for s in specs for jo in s.zeros):
            raise GRMError(f"--gain {r + 1},{inputs[c]}: that entry is made zero by the jump-over")
        if A[r, c] == 0:
            raise GRMError(f"--gain {r + 1},{inputs[c]}: entry A[{r + 1}, input {inputs[c]}] is zero for every gear train")
        if A[r, c].is_number and Fraction(str(A[r, c])) != v and tol == 0:
            raise GRMError(f"--gain {r + 1},{inputs[c]}={fr(v)}: entry A[{r + 1}, input {inputs[c]}] is {A[r, c]} for every gear train")
    physical = buildable(grm, train, opts)
    budget = Budget(opts.work, progress)  # one bound for the whole request
    res = search(train, A, specs, opts, physical, budget=budget)
    if not res.found:
        msg = diagnose(train, A, specs, opts, physical, budget)
        if res.discarded and msg.startswith("no design with teeth"):
            worst = max(res.failed_checks.items(), key=lambda t: (t[1], t[0]))[0] if res.failed_checks else "?"
            msg = (f"no design passed the checks: the search's {res.discarded} designs failed them, most often "
                   f"'{worst}' (docs/GEARS.md); relax --length, --modules, --teeth or --max-idlers")
        raise GRMError(msg)
    geo_note = None
    per_geo = []
    if per_geometry:
        n_geo = len(geometries(train, opts))
        if n_geo > MAX_GEOMETRIES:
            geo_note = (f"{n_geo} geometries are open, more than the {MAX_GEOMETRIES} summarised: "
                        "fix some groups with --spur/--bevel")
        elif n_geo > 1:
            budget.cut = False
            per_geo, cut = best_per_geometry(train, A, specs, opts, physical, budget=budget)
            if cut:
                geo_note = (f"the work bound ({opts.work:g} deterministic s) left {cut} of {n_geo} geometries "
                            "unsearched: they show no design")
    return GearsResult(label, grm, train, what, specs, opts, res, per_geo, geo_note)


def _reachable(a: Fraction, opts: Options) -> bool:
    """Some module of the series and some idler-free spur pair within the teeth bounds have centre
    distance ``a``: m (N1 + N2) / 2 (external) or m (N_ring - N_pinion) / 2 (internal)."""
    lo, hi = max(opts.teeth[0], opts.z_min), opts.teeth[1]
    for m in opts.modules:
        c = 2 * a / m
        if c.denominator != 1:
            continue
        c = int(c)
        if 2 * lo <= c <= 2 * hi or (RING_MIN_DIFF <= c <= hi - lo and max(opts.ring_min, lo + c) <= hi):
            return True
    return False


def buildable(grm: GRM, train, opts: Options):
    """The physical side of a design, written apart from the search (atlas.gears.geometry,
    physics, efficiency), working from the design's JSON alone: the layout (positions of axes,
    idlers and planets, bevel cones), the physical checks and the efficiency estimate. The checks
    join the design's checks, so that a design failing one is discarded; the warnings (near-locked
    differentials, gains beyond --max-gain) rank it after the designs without."""
    from .physics import assess

    tj = train_json(train)
    oj = options_json(opts, train)

    def physical(d) -> None:
        dj = d.to_json(train)
        for g in dj["groups"]:
            if g["kind"] == "bevel":
                g["shaft_angle_deg"] = mm(opts.shaft_angle)
        res = assess(grm, tj, dj, oj)
        for k, v in res["checks"].items():
            d.checks[k] = bool(d.checks.get(k, True) and v)
        d.geometry = res["geometry"]
        d.efficiency = res["efficiency"]
        d.warnings = list(res["warnings"])

    return physical
