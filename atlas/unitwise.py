"""The paper's unit-by-unit evaluation of the structure matrix (Eq. 12-27, docs/THEORY.md section 4).

No simultaneous solve: each column is built from the forward gains of the units along its MTL.
The same code runs on sympy expressions (exact, symbolic) and on Fractions (a fast check at a
sample point): the formulas use only + and *.
"""
from __future__ import annotations

from fractions import Fraction
from functools import lru_cache

from .compose import Composed, Disjointed
from .lazy import lazy_module
from .units import get

sympy = lazy_module("sympy")  # imported at first use: the enumerator runs without it


def _gains_symbolic(pl, extra_subs=None):
    u = get(pl.unit)
    subs = pl.subs()
    if extra_subs:
        subs = {k: v.xreplace(extra_subs) for k, v in subs.items()}
    entries = [sympy.sympify(g).xreplace(subs) for g in u.gain_entries()]
    return entries


@lru_cache(maxsize=None)
def _compiled(unit_name: str):
    """The unit's gain entries as functions of the local ratio values (exact Fractions)."""
    u = get(unit_name)
    return [_compile(sympy.sympify(g)) for g in u.gain_entries()]


def _compile(expr):
    if expr.is_Symbol:
        name = expr.name
        return lambda env: env[name]
    if expr.is_Rational:
        val = Fraction(int(expr.p), int(expr.q))
        return lambda env: val
    args = [_compile(a) for a in expr.args]
    if expr.is_Add:
        def f(env):
            s = Fraction(0)
            for a in args:
                s += a(env)
            return s
        return f
    if expr.is_Mul:
        def f(env):
            s = Fraction(1)
            for a in args:
                s *= a(env)
            return s
        return f
    if expr.is_Pow and expr.exp.is_Integer:
        b, e = args[0], int(expr.exp)
        return lambda env: b(env) ** e
    raise ValueError(f"cannot compile {expr}")


def _gains_numeric(pl, values):
    u = get(pl.unit)
    m = pl.mapping()
    from .exprs import ratio_name

    env = {ratio_name(j, k): values[ratio_name(m[j], m[k])] for j, k in u.gears}
    return [f(env) for f in _compiled(pl.unit)]


def _matrix(comp: Composed, gains, one, zero):
    """Rows x columns, columns in the order of comp.columns (= comp.grm.inputs)."""
    cols = _columns(comp, gains, one, zero)
    n = comp.dof
    return [[cols[c][r] for c in range(n)] for r in range(n)]


def _columns(comp: Composed, gains, one, zero):
    """The columns of A, one per MTL of comp (of every item, even when comp is a single item)."""
    return _columns_of_gains(comp.dof, comp.items, [[gains(pl) for pl in pls] for pls in comp.placements], one, zero)


def _columns_of_gains(n: int, items, item_gains, one, zero):
    """The columns of A of an n-DOF composition of ``items`` from the gains of every placement
    (item_gains[i][p]: the gain entries of placement p of item i)."""
    cols = []
    for it, g in zip(items, item_gains):
        if isinstance(it, Disjointed):
            col, acc = [zero] * n, one
            for r, gg in enumerate(g):
                acc = acc * gg[0]
                col[r] = acc
            cols.append(col)
            continue
        m = it.m
        nu, nl = len(it.upper_pre), len(it.lower_pre)
        pre_u, pre_l = g[:nu], g[nu : nu + nl]
        G = g[nu + nl]
        post = g[nu + nl + 1 :]
        post_u, post_l = post[: len(it.upper_post)], post[len(it.upper_post) :]
        up, lo = [zero] * n, [zero] * n
        PU = PL = one
        for r in range(m):
            PU = PU * pre_u[r][0]
            PL = PL * pre_l[r][0]
            up[r], lo[r] = PU, PL
        G11, G12, G22 = G[0], G[1], G[3]
        SU = SL = one
        for r in range(m + 1, n + 1):  # joint r (1-based)
            if r > m + 1:
                i = r - m - 2
                SU = SU * post_u[i][0] if i < len(post_u) else zero
                SL = SL * post_l[i][0] if i < len(post_l) else zero
            if r > it.k_upper:
                SU = zero
            if r > it.k_lower:
                SL = zero
            up[r - 1] = PU * (G11 * SU + G12 * SL)
            lo[r - 1] = PL * G22 * SL
        cols += [up, lo]
    return cols


def unitwise_matrix(comp: Composed, extra_subs=None) -> sympy.Matrix:
    """Symbolic A by unit-by-unit evaluation, in the composition's own link numbering.

    ``extra_subs`` renames the composition's ratio symbols (e.g. to a canonical numbering)."""
    rows = _matrix(comp, lambda pl: _gains_symbolic(pl, extra_subs), sympy.Integer(1), sympy.Integer(0))
    return sympy.Matrix(rows)


def unitwise_numeric(comp: Composed, values: dict) -> list[list[Fraction]]:
    """A at a point: ``values`` maps the composition's ratio names to Fractions."""
    return _matrix(comp, lambda pl: _gains_numeric(pl, values), Fraction(1), Fraction(0))


# ------------------------------------------------------------------ fast exact path (factored)


def unitwise_factored(comp: Composed, rename: dict):
    """A as factored rational functions (atlas.ratfun.FR); ``rename`` maps the composition's ratio
    names to (new name, flipped) — a flipped symbol s stands for 1/t."""
    from .ratfun import FR

    return _matrix(comp, _fr_gains(rename), FR.const(1), FR.const(0))


@lru_cache(maxsize=None)
def _unit_fr_plans(unit_name: str):
    """The unit's gain entries as rename plans, with its gear pairs (local ratio name, j, k)."""
    from .exprs import ratio_name

    u = get(unit_name)
    return [g.rename_plan() for g in u.gain_factored], [(ratio_name(j, k), j, k) for j, k in u.gears]


def _fr_gains(rename: dict):
    from .exprs import ratio_name
    from .ratfun import FR

    by_plan = FR.rename_by_plan

    def gains(pl):
        plans, gears = _unit_fr_plans(pl.unit)
        m = dict(pl.links)
        local = {}
        for nm, j, k in gears:
            g = ratio_name(m[j], m[k])
            local[nm] = rename.get(g, (g, False))
        return [by_plan(p, local) for p in plans]

    return gains


@lru_cache(maxsize=4096)  # bounded: at 4-5 DOF there are 10^5 items and a worker must stay small
def _item_columns(n: int, item):
    """An item placed alone (its placements and gear pairs, atlas.compose.placed_alone) and its
    column(s) of A as factored rational functions in that numbering: computed once per process,
    renamed for every GRM holding it."""
    from .compose import placed_alone
    from .ratfun import FR

    placements, gear_pairs = placed_alone(n, item)
    gains = _fr_gains({})
    return placements, gear_pairs, _columns_of_gains(n, (item,), [[gains(pl) for pl in placements]], FR.const(1), FR.const(0))


@lru_cache(maxsize=4096)
def _item_plans(n: int, item):
    """An item's cached columns as rename plans (atlas.ratfun.FR.rename_plan), with what maps its
    own link numbers to a composition's: the local links of its placements in order, and its gear
    pairs by local ratio name."""
    from .exprs import ratio_name

    placements, gear_pairs, lcols = _item_columns(n, item)
    links = tuple(v for pl in placements for _a, v in pl.links)
    pairs = tuple((ratio_name(j, k), j, k) for j, k in gear_pairs)
    return links, pairs, [[x.rename_plan() for x in col] for col in lcols]


def unitwise_cells_cached(comp: Composed, rename: dict):
    """(entries, texts, classes) of A, each n x n: unitwise_factored(comp, rename) from each
    item's cached columns, renamed (equal rational functions, and the factored form is unique, so
    the entries and their text are identical), with their FR.text() and FR.klass().

    An item placed in a composition gets the same unit placements as alone, only with other link
    numbers; the placements give the link correspondence. An item renamed to the same names
    recurs in many GRMs of a run (about 5 times in 6 at 3 DOF), so its renamed columns are
    cached with their texts."""
    from .exprs import ratio_name

    n = comp.dof
    cols, texts, klasses = [], [], []
    for idx, it in enumerate(comp.items):
        links, pairs, _plans = _item_plans(n, it)
        lm = dict(zip(links, (u for pl in comp.placements[idx] for _b, u in pl.links)))
        targets = []
        for _local, j, k in pairs:
            nm = ratio_name(lm[j], lm[k])
            targets.append(rename.get(nm, (nm, False)))
        c, t, k = _renamed_item(n, it, tuple(targets))
        cols += c
        texts += t
        klasses += k
    rng = range(n)
    return ([[cols[c][r] for c in rng] for r in rng], [[texts[c][r] for c in rng] for r in rng],
            [[klasses[c][r] for c in rng] for r in rng])


@lru_cache(maxsize=32768)  # bounded, as _item_plans: a worker must stay small at 4-5 DOF
def _renamed_item(n: int, item, targets: tuple):
    """An item's columns renamed (its gear pairs' local ratio names -> ``targets``, in the order
    of _item_plans' pairs), with their texts and classes."""
    from .ratfun import FR

    _links, pairs, plans = _item_plans(n, item)
    mapping = {local: tg for (local, _j, _k), tg in zip(pairs, targets)}
    by_plan = FR.rename_by_plan
    cols = [[by_plan(p, mapping) for p in col] for col in plans]
    return cols, [[x.text() for x in col] for col in cols], [[x.klass() for x in col] for col in cols]


# ------------------------------------------------------------------ modular check

PRIME = (1 << 61) - 1


@lru_cache(maxsize=None)
def _compiled_mod_positional(unit_name: str):
    """The unit's gain entries as functions of the tuple of its ratio residues, in the order of
    its gear pairs."""
    from .exprs import ratio_name

    u = get(unit_name)
    index = {ratio_name(j, k): i for i, (j, k) in enumerate(u.gears)}
    return tuple(_compile_mod_fr(g, index) for g in u.gain_factored)


def _compile_mod_fr(fr, index: dict):
    """A function of the tuple of residues (the ratio named nm is env[index[nm]]) for a factored
    rational function (atlas.ratfun.FR): c * prod(factor ** e), a factor of a negative power
    inverted (ValueError where it vanishes: pow(0, -1, p))."""
    c = fr.c.numerator * pow(fr.c.denominator, -1, PRIME) % PRIME
    facs = [(tuple((tuple((index[nm], e) for nm, e in mono), k % PRIME) for mono, k in poly), e) for poly, e in fr.f.items()]
    if not facs:
        return lambda env: c

    def f(env):
        s = c
        for poly, e in facs:
            v = 0
            for mono, k in poly:
                t = k
                for i, x in mono:
                    t = t * (env[i] if x == 1 else pow(env[i], x, PRIME))
                v += t
            v %= PRIME
            s = s * (pow(v, e, PRIME) if e > 0 else pow(pow(v, -1, PRIME), -e, PRIME)) % PRIME
        return s

    return f


@lru_cache(maxsize=None)
def _gear_count(unit_name: str) -> int:
    return len(get(unit_name).gears)


@lru_cache(maxsize=1 << 16)  # a unit at the same links recurs in many candidates
def _gains_mod(unit_name: str, env: tuple) -> list[int]:
    """The unit's gain entries modulo PRIME at its ratio residues ``env`` (in gear-pair order);
    shared: callers must not change it."""
    return [f(env) for f in _compiled_mod_positional(unit_name)]


def unitwise_mod_rows(comp: Composed, gear_values) -> list[list[int]]:
    """unitwise_mod with the residue of each gear pair of comp.grm given in gear-pair order.

    A composition's gear pairs are its placements' gear pairs in placement order (each unit's in
    the order of its catalogue entry), so each placement takes the next values: no ratio names.
    The products are reduced modulo PRIME once, at the end (Python's ints do not overflow)."""
    pos = 0
    item_gains = []
    for pls in comp.placements:
        g = []
        for pl in pls:
            k = _gear_count(pl.unit)
            g.append(_gains_mod(pl.unit, tuple(gear_values[pos : pos + k])))
            pos += k
        item_gains.append(g)
    cols = _columns_of_gains(comp.dof, comp.items, item_gains, 1, 0)
    n = comp.dof
    return [[cols[c][r] % PRIME for c in range(n)] for r in range(n)]


def unitwise_mod(comp: Composed, values: dict) -> list[list[int]]:
    """A modulo PRIME at a point (``values``: ratio name -> residue). ValueError (from
    pow(0, -1, PRIME)) when a gain's denominator vanishes at the point."""
    from .exprs import ratio_name

    return unitwise_mod_rows(comp, [values[ratio_name(j, k)] for j, k in comp.grm.gear_pairs])
