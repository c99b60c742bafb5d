"""The jump-over effect (docs/THEORY.md section 5; seed section 5, Eq. 34-40).

An entry ``A[r, c]`` of the structure matrix (rows joints, columns actuators) that is not
identically zero but can vanish for admissible gear ratios -- its numerator after cancellation is
not a constant times a monomial, every ratio stays non-zero and no denominator of ``A`` vanishes --
while some later entry ``A[r', c]`` (``r' > r``) stays non-zero and ``A`` stays non-singular, lets
actuator ``c`` drive joint ``r'`` without influencing joint ``r``. The criterion is applied to every
entry, not only to the paper's worked case (the upper forward gain of JU-1/JU-3).

How an entry is examined
------------------------
* Fast path: an entry whose numerator contains no sum is a constant times a monomial and cannot
  vanish (ratios are non-zero). A matrix without any other entry costs no cancellation at all.
* Otherwise the numerator (after ``cancel``) is factored over Q. Each irreducible factor with more
  than one term is a way for the entry to vanish; factors are tried in a fixed order (fewest terms,
  then text) and the first admissible one is reported, one record per entry.
* The factor is solved for ONE ratio ``x`` in which it has degree 1 (Tsai matrices are multilinear
  in the ratios, so such a symbol always exists there; a factor with no degree-1 symbol is skipped).
  With ``f = a*x + b`` the rule is: fewest terms of ``f`` containing ``x`` (terms of ``a``), then
  ``a`` a constant times a monomial, then lowest total degree of ``a``, then the symbol name in
  natural order (``e_3_9 < e_10_2``). The condition ``x = -b/a`` is equivalent to ``f = 0`` under the
  side condition ``a != 0``.
* Side conditions: every irreducible non-monomial factor of any denominator of ``A`` and of the
  solved value's numerator (so ``x != 0``) and denominator (so ``a != 0``) must be non-zero.
* Verification: a deterministic rational witness point on the condition (all ratios non-zero, all
  side conditions hold) is sought; a later entry or ``det(A)`` that is non-zero there is non-zero
  identically on the condition. Whatever is zero at every witness tried is decided exactly with
  ``sympy.cancel`` after substituting ``x = value``.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from fractions import Fraction
from functools import lru_cache
from typing import Iterator, Mapping, Sequence

from .exprs import canonical, parse_number, sample_value, symbol
from .kinematics import PRIME, det_mod, det_numeric, to_mod
from .lazy import lazy_module
from .model import GRMError
from .ratfun import _lex_lead_positive, _negated, _poly_expr, _poly_names, _printed_terms, entry_text, factor_text
from .words import counted

sympy = lazy_module("sympy")  # imported at first use: the enumerator runs without it

WITNESS_SEEDS = tuple(range(1, 11))


@dataclass(frozen=True)
class JumpOver:
    """Entry ``A[joint-1, column]`` can vanish while a later joint stays driven by ``input``."""

    joint: int  # 1-based row of the vanishing entry
    column: int  # 0-based column (actuator index)
    input: int  # the input link of that column
    entry: str  # the entry, canonical text
    ratio: str  # the ratio symbol the condition is solved for
    value: sympy.Expr  # its value under the condition (canonical form)
    condition: str  # "e_8_7 = e_3_9*e_6_7*e_9_6"
    side_conditions: tuple[str, ...]  # "e_6_7*e_9_6 != 1", sorted, without duplicates
    later_joints: tuple[int, ...]  # 1-based rows r' > joint that stay non-zero under the condition
    factor: sympy.Expr = field(default=None, compare=False)  # the vanishing numerator factor

    def to_json(self) -> dict:
        return {
            "joint": self.joint,
            "input": self.input,
            "condition": self.condition,
            "side_conditions": list(self.side_conditions),
            "entry": self.entry,
            "ratio": self.ratio,
            "later_joints": list(self.later_joints),
        }


# ---------------------------------------------------------------------------------------------
# small helpers


@lru_cache(maxsize=1 << 16)  # ratio names recur in every matrix of a run
def _natural(name: str):
    return tuple((0, int(p), "") if p.isdigit() else (1, 0, p) for p in re.split(r"_", name))


def _sorted_syms(syms) -> list[sympy.Symbol]:
    return sorted(syms, key=lambda s: _natural(s.name))


def _is_monomial(poly_expr: sympy.Expr) -> bool:
    """A constant times a monomial (an expression whose expansion has one term)."""
    if not poly_expr.has(sympy.Add):
        return True
    gens = _sorted_syms(poly_expr.free_symbols)
    if not gens:
        return True
    return len(sympy.Poly(poly_expr, *gens).terms()) <= 1


def _ev(e, p: Mapping[str, Fraction]) -> Fraction:
    """Exact value of a rational expression in ratio symbols (ZeroDivisionError on a zero divisor)."""
    if e.is_Symbol:
        return p[e.name]
    if e.is_Rational:
        return Fraction(int(e.p), int(e.q))
    if e.is_Add:
        return sum((_ev(a, p) for a in e.args), Fraction(0))
    if e.is_Mul:
        out = Fraction(1)
        for a in e.args:
            out *= _ev(a, p)
        return out
    if e.is_Pow and e.exp.is_Integer:
        return _ev(e.base, p) ** int(e.exp)
    raise GRMError(f"cannot evaluate {e}: only rational expressions in gear ratios are allowed")


def _nonmonomial_factors(poly_expr: sympy.Expr) -> list[sympy.Expr]:
    """Irreducible factors over Q with more than one term, sign-normalised."""
    if _is_monomial(poly_expr):
        return []
    _, facs = sympy.factor_list(poly_expr)
    out = []
    for f, _mult in facs:
        if not _is_monomial(f):
            out.append(_normalise_sign(f))
    return out


def _normalise_sign(f: sympy.Expr) -> sympy.Expr:
    gens = _sorted_syms(f.free_symbols)
    P = sympy.Poly(f, *gens)
    if P.LC() < 0:
        P = -P
    return P.as_expr()


def side_text(f: sympy.Expr) -> str:
    """``m1 - m2`` as ``"m1 != m2"`` (higher-degree monomial on the left), otherwise ``"f != 0"``."""
    gens = _sorted_syms(f.free_symbols)
    P = sympy.Poly(f, *gens)
    terms = P.terms()
    if len(terms) == 2:
        def term(mon, coef):
            return sympy.Mul(coef, *[g**k for g, k in zip(gens, mon)])

        ts = sorted(terms, key=lambda t: (-sum(t[0]), str(term(t[0], 1))))
        (m1, c1), (m2, c2) = ts
        left, right = term(m1, c1), term(m2, -c2)
        if c1 < 0:
            left, right = -left, -right
        return f"{left} != {right}"
    return f"{_normalise_sign(f)} != 0"


class _Prepared:
    """A matrix with its entries cancelled and the factors of its denominators (computed once)."""

    @classmethod
    def from_factored(cls, cells) -> "_Prepared":
        """The same from atlas.ratfun.FR cells: numerators, denominators and their irreducible
        factors are already known, so nothing is cancelled or factored again, and values at a
        point are computed from the factors (the sympy matrix is built only if an exact
        fallback needs it)."""
        self = cls.__new__(cls)
        n = len(cells)
        self.n_rows = self.n_cols = n
        self.cells = cells
        self._A = None
        self.num_factors, self.text, self.num_polys = {}, {}, {}
        dfac = {}
        names = set()
        self.den_polys = {}
        for r in range(n):
            for c in range(n):
                x = cells[r][c]
                self.text[r, c] = x.text()
                if x.is_zero():
                    self.num_factors[r, c] = []
                    continue
                self.num_polys[r, c] = [p for p, e in x.f.items() if e > 0 and len(p) > 1]
                self.num_factors[r, c] = [_factor_expr(p) for p in self.num_polys[r, c]]
                for p, e in x.f.items():
                    names.update(_poly_names(p))
                    if e < 0:
                        self.den_polys[p] = None
                        if len(p) > 1:
                            dfac[_factor_expr(p)] = p
        self.names = sorted(names, key=_natural)
        self.den_factors = list(dfac)
        self.den_factor_polys = list(dfac.values())
        return self

    @property
    def A(self) -> sympy.Matrix:
        if self._A is None:
            self._A = sympy.Matrix([[x.to_sympy() for x in row] for row in self.cells])
        return self._A

    @property
    def nd(self) -> dict:
        if self._nd is None:
            self._nd = {}
            for r in range(self.n_rows):
                for c in range(self.n_cols):
                    x = self.cells[r][c]
                    if x.is_zero():
                        self._nd[r, c] = (sympy.Integer(0), sympy.Integer(1))
                        continue
                    num = sympy.Rational(x.c.numerator) * sympy.Mul(*[_poly_expr(p) ** e for p, e in x.f.items() if e > 0])
                    den = sympy.Rational(x.c.denominator) * sympy.Mul(*[_poly_expr(p) ** -e for p, e in x.f.items() if e < 0])
                    self._nd[r, c] = (num, den)
        return self._nd

    @nd.setter
    def nd(self, value):
        self._nd = value

    def is_nonzero(self, r, c) -> bool:
        if self.cells is not None:
            return not self.cells[r][c].is_zero()
        return self.A[r, c] != 0

    def den_vanishes(self, p) -> bool:
        """Whether some denominator of A is zero at the point."""
        if self.cells is not None:
            return any(_poly_value(q, p) == 0 for q in self.den_polys)
        return any(_ev(self.nd[k][1], p) == 0 for k in self.nd)

    _nd = None

    def __init__(self, A: sympy.Matrix):
        self.num_factors, self.text, self.num_polys = None, None, None
        self.cells = None
        self._A = A
        self.n_rows, self.n_cols = A.shape
        self.nd = {}
        for r in range(self.n_rows):
            for c in range(self.n_cols):
                e = A[r, c]
                if e == 0:
                    self.nd[r, c] = (sympy.Integer(0), sympy.Integer(1))
                elif not e.has(sympy.Add):  # a constant times a Laurent monomial
                    self.nd[r, c] = e.as_numer_denom()
                else:
                    self.nd[r, c] = sympy.fraction(sympy.cancel(e))
        self.names = sorted({s.name for s in A.free_symbols}, key=_natural)
        dfac = {}
        for _n, d in self.nd.values():
            if d.has(sympy.Add):
                for f in _nonmonomial_factors(d):
                    dfac[f] = None
        self.den_factors = list(dfac)

    def value_at(self, r, c, p) -> Fraction:
        if self.cells is not None:
            x = self.cells[r][c]
            v = x.c
            for q, e in x.f.items():
                v *= _poly_value(q, p) ** e
            return v
        n, d = self.nd[r, c]
        return _ev(n, p) / _ev(d, p)


def _poly_value(poly, p) -> Fraction:
    """An atlas.ratfun polynomial ((mono, coeff), ...) at a point."""
    out = 0
    for mono, k in poly:
        t = k
        for name, e in mono:
            t = t * p[name] ** e
        out += t
    return Fraction(out)


@lru_cache(maxsize=1 << 16)
def _factor_expr(poly):
    """An atlas.ratfun polynomial as the sign-normalised sympy factor this module works with."""
    return _normalise_sign(_poly_expr(poly))


@lru_cache(maxsize=1 << 16)
def _factor_rank(f):
    return (len(sympy.Add.make_args(sympy.expand(f))), str(f))


# ---------------------------------------------------------------------------------------------
# candidates


@dataclass(frozen=True)
class _Choice:
    factor: sympy.Expr
    ratio: sympy.Symbol
    value: sympy.Expr
    value_factors: tuple[sympy.Expr, ...]
    # fast path (from an atlas.ratfun polynomial): f = a*x + b and the value factors as
    # polynomials, evaluated without sympy
    a: tuple | None = field(default=None, compare=False)
    b: tuple | None = field(default=None, compare=False)
    value_polys: tuple | None = field(default=None, compare=False)


def _poly_sympy(terms: dict):
    return sympy.Add(*[sympy.Integer(k) * sympy.Mul(*[symbol(nm) ** e for nm, e in mono]) for mono, k in terms.items()])


def _solve_parts(poly):
    """(x, a, b) with poly = a*x + b for the ratio x the module's rule picks (fewest terms of a, a
    monomial, lowest degree of a, natural name order); a and b as {mono: coeff}. None: no symbol
    of degree 1."""
    best = None
    for x in sorted(_poly_names(poly), key=_natural):
        a, b = {}, {}
        deg = 0
        for mono, k in poly:
            d = dict(mono)
            e = d.pop(x, 0)
            deg = max(deg, e)
            if e:
                a[tuple(sorted(d.items()))] = k
            else:
                b[mono] = k
        if deg != 1:
            continue
        key = (len(a), 0 if len(a) == 1 else 1, max(sum(e for _, e in m) for m in a), _natural(x))
        if best is None or key < best[0]:
            best = (key, x, a, b)
    return None if best is None else best[1:]


def _value_polys(fb, fa) -> tuple:
    """The irreducible non-monomial factors of b and a, given factored (those of the solved value
    -b/a: f is irreducible, so a and b are coprime and nothing cancels)."""
    return tuple(q for fr in (fb, fa) for q, e in fr.f.items() if e > 0 and len(q) > 1)


@lru_cache(maxsize=1 << 14)
def _choose_poly(poly) -> _Choice | None:
    """choose_ratio(_factor_expr(poly)), read off the polynomial's terms: the same ratio by the
    same rule, the same canonical value (it depends on the rational function -b/a only) and the
    same value factors."""
    parts = _solve_parts(poly)
    if parts is None:
        return None
    x, a, b = parts
    value = canonical(-_poly_sympy(b) / _poly_sympy(a))
    from .ratfun import _factor_terms

    vpolys = _value_polys(_factor_terms(b), _factor_terms(a))
    vf = tuple(_factor_expr(q) for q in vpolys)
    return _Choice(_factor_expr(poly), symbol(x), value, vf, tuple(a.items()), tuple(b.items()), vpolys)


def choose_ratio(f: sympy.Expr) -> _Choice | None:
    """Solve the factor ``f = 0`` for one ratio by the module's rule (None: no degree-1 symbol)."""
    gens = _sorted_syms(f.free_symbols)
    best = None
    for x in gens:
        Px = sympy.Poly(f, x)
        if Px.degree() != 1:
            continue
        a = Px.coeff_monomial(x)
        b = Px.coeff_monomial(1)
        others = [g for g in gens if g != x]
        Pa = sympy.Poly(a, *others) if others else sympy.Poly(a, x)
        key = (len(Pa.terms()), 0 if len(Pa.terms()) == 1 else 1, Pa.total_degree(), _natural(x.name))
        if best is None or key < best[0]:
            best = (key, x, a, b)
    if best is None:
        return None
    _, x, a, b = best
    value = canonical(-b / a)
    num, den = sympy.fraction(sympy.cancel(-b / a))
    vf = tuple(_nonmonomial_factors(num)) + tuple(_nonmonomial_factors(den))
    return _Choice(f, x, value, vf)


# the choice depends on the factor only: once per factor and process
_choose_cached = lru_cache(maxsize=1 << 14)(choose_ratio)
_side_text_cached = lru_cache(maxsize=1 << 14)(side_text)
_str_cached = lru_cache(maxsize=1 << 14)(str)


@lru_cache(maxsize=1 << 14)
def _value_nd(value):
    return sympy.fraction(sympy.cancel(value))


def _candidate_entries(A: sympy.Matrix) -> list[tuple[int, int]]:
    """Entries whose numerator may have several terms (cheap test, no cancellation)."""
    out = []
    for c in range(A.cols):
        for r in range(A.rows - 1):  # the last row has no later row
            e = A[r, c]
            if e == 0 or not e.has(sympy.Add):
                continue
            n, _d = e.as_numer_denom()
            if _is_monomial(n):
                continue
            if not any(A[rr, c] != 0 for rr in range(r + 1, A.rows)):
                continue
            out.append((r, c))
    return out


def _verify(prep: _Prepared, r: int, c: int, ch: _Choice):
    """(later rows, side factors) if the condition is admissible and useful, else None."""
    x = ch.ratio.name
    side = list(dict.fromkeys(prep.den_factors + list(ch.value_factors)))
    later_candidates = [rr for rr in range(r + 1, prep.n_rows) if prep.is_nonzero(rr, c)]
    vnum, vden = _value_nd(ch.value) if ch.a is None else (None, None)
    names = sorted(set(prep.names) | {s.name for s in ch.value.free_symbols}, key=_natural)

    later_nonzero: set[int] = set()
    det_nonzero = False
    witnessed = False
    fast = prep.cells is not None and ch.a is not None
    if fast:
        side_polys = list(dict.fromkeys(prep.den_factor_polys + list(ch.value_polys)))
    for seed in WITNESS_SEEDS:
        p = {nm: sample_value(nm, seed) for nm in names if nm != x}
        if fast:
            den = _poly_value(ch.a, p)
            if den == 0:
                continue
            xv = -_poly_value(ch.b, p) / den
        else:
            den = _ev(vden, p)
            if den == 0:
                continue
            xv = _ev(vnum, p) / den
        if xv == 0:
            continue
        p[x] = xv
        if fast:
            if any(_poly_value(q, p) == 0 for q in side_polys):
                continue
        elif any(_ev(f, p) == 0 for f in side):
            continue
        if prep.den_vanishes(p):
            continue
        witnessed = True
        for rr in later_candidates:
            if rr not in later_nonzero and prep.value_at(rr, c, p) != 0:
                later_nonzero.add(rr)
        if not det_nonzero:
            M = [[prep.value_at(i, j, p) for j in range(prep.n_cols)] for i in range(prep.n_rows)]
            det_nonzero = det_numeric(M) != 0
        if det_nonzero and len(later_nonzero) == len(later_candidates):
            break

    sub = {ch.ratio: ch.value}
    A = prep.A if (not witnessed or len(later_nonzero) < len(later_candidates) or not det_nonzero) else None
    if not witnessed:
        # No admissible point found among the seeds: decide admissibility exactly.
        for f in side:
            if sympy.cancel(f.xreplace(sub)) == 0:
                return None
        for k in prep.nd:
            if sympy.cancel(prep.nd[k][1].xreplace(sub)) == 0:
                return None
    for rr in later_candidates:
        if rr not in later_nonzero and sympy.cancel(A[rr, c].xreplace(sub)) != 0:
            later_nonzero.add(rr)
    if not later_nonzero:
        return None
    if not det_nonzero:
        if sympy.cancel(A.xreplace(sub).det(method="berkowitz")) == 0:
            return None
    return tuple(sorted(later_nonzero)), side


def _iter_jump_overs(A: sympy.Matrix, inputs: Sequence[int]) -> Iterator[JumpOver]:
    if not isinstance(A, sympy.MatrixBase):
        A = sympy.Matrix(A)
    if A.rows != A.cols:
        raise GRMError(f"the structure matrix must be square, got {A.rows} x {A.cols}")
    if len(inputs) != A.cols:
        raise GRMError(f"{counted(len(inputs), 'input link')} given for a matrix with {counted(A.cols, 'column')}")
    cands = _candidate_entries(A)
    if not cands:
        return
    yield from _jump_overs_prepared(_Prepared(A), cands, inputs)


def _jump_overs_prepared(prep: "_Prepared", cands, inputs) -> Iterator[JumpOver]:
    for r, c in cands:
        if prep.num_polys is not None:
            # fast path: the factors as polynomials, the choice read off their terms
            choices = [(f, p) for p in prep.num_polys[r, c] for f in (_factor_expr(p),)]
        else:
            choices = [(f, None) for f in _nonmonomial_factors(prep.nd[r, c][0])]
        for f, p in sorted(choices, key=lambda fp: _factor_rank(fp[0])):
            ch = _choose_poly(p) if p is not None else _choose_cached(f)
            if ch is None:
                continue
            res = _verify(prep, r, c, ch)
            if res is None:
                continue
            later, side = res
            yield JumpOver(
                joint=r + 1,
                column=c,
                input=inputs[c],
                entry=prep.text[r, c] if prep.text is not None else entry_text(prep.A[r, c]),
                ratio=ch.ratio.name,
                value=ch.value,
                condition=f"{ch.ratio.name} = {_str_cached(ch.value)}",
                side_conditions=tuple(sorted(set(_side_text_cached(s) for s in side))),
                later_joints=tuple(rr + 1 for rr in later),
                factor=f,
            )
            break


# ---------------------------------------------------------------------------------------------
# public API


def find_jump_overs(A: sympy.Matrix, inputs: Sequence[int]) -> list[JumpOver]:
    """Every entry of ``A`` that can vanish while a later joint of its column stays driven.

    One record per entry, ordered by column, then joint.
    """
    return sorted(_iter_jump_overs(A, inputs), key=lambda j: (j.column, j.joint))


def _factored_candidates(cells) -> list[tuple[int, int]]:
    """(row, column) of the FR cells that can vanish and have a later non-zero entry in their
    column, by column, then row."""
    n = len(cells)
    return [
        (r, c)
        for c in range(n)
        for r in range(n - 1)
        if cells[r][c].klass() == "can_vanish" and any(not cells[rr][c].is_zero() for rr in range(r + 1, n))
    ]


def find_jump_overs_factored(cells, inputs: Sequence[int]) -> list[JumpOver]:
    """find_jump_overs for a matrix of atlas.ratfun.FR cells (the enumerator's exact form): the
    same rules and results, without re-cancelling or re-factoring the entries."""
    cands = _factored_candidates(cells)
    if not cands:
        return []
    prep = _Prepared.from_factored(cells)
    return sorted(_jump_overs_prepared(prep, cands, inputs), key=lambda j: (j.column, j.joint))


def find_jump_overs_fast(cells, inputs: Sequence[int]) -> list[dict]:
    """``[j.to_json() for j in find_jump_overs_factored(cells, inputs)]`` without sympy on the way:
    the enumerator's path, where the cells' factors are already known.

    Every text is printed from the normalised polynomials as sympy prints the same expressions
    (tests compare the two paths on whole atlases), the witness points are evaluated modulo a
    prime (a value non-zero there is non-zero as a rational, so what the witnesses show is shown
    exactly), and what they leave open is decided exactly: an irreducible polynomial vanishes on
    ``f = 0`` only if it is ``f`` itself, so a later entry is silenced exactly when ``f`` is one of
    its numerator factors, and the condition is inadmissible exactly when ``f`` divides a
    denominator. Only a determinant that vanishes at every witness goes back to sympy."""
    cands = _factored_candidates(cells)
    if not cands:
        return []
    names: set = set()
    den_polys: dict = {}
    for row in cells:
        for x in row:
            for q, e in x.f.items():
                names.update(_poly_names(q))
                if e < 0:
                    den_polys[q] = None
    den_factors = [q for q in den_polys if len(q) > 1]
    names = sorted(names, key=_natural)
    # each cell as (constant residue, its factors), made once for every condition and witness
    plans = [[None if x.is_zero() else (x.c.numerator * pow(x.c.denominator, -1, PRIME) % PRIME, tuple(x.f.items()))
              for x in row] for row in cells]
    out = []
    for r, c in cands:
        polys = [q for q, e in cells[r][c].f.items() if e > 0 and len(q) > 1]
        for q in sorted(polys, key=_rank_fast):
            ch = _choose_fast(q)
            if ch is None:
                continue
            later = _verify_fast(cells, plans, names, den_polys, den_factors, r, c, q, ch)
            if later is None:
                continue
            x, value, a, b, vpolys = ch
            side = dict.fromkeys(den_factors + list(vpolys))
            out.append({
                "joint": r + 1,
                "input": inputs[c],
                "condition": f"{x} = {value}",
                "side_conditions": sorted({_side_text_fast(s) for s in side}),
                "entry": cells[r][c].text(),
                "ratio": x,
                "later_joints": [rr + 1 for rr in later],
            })
            break
    return out  # candidates run by column, then joint: already in find_jump_overs' order


def _lex_signed(poly):
    """poly with the sign _normalise_sign gives it: the leading coefficient in lex order, the
    generators in natural order, made positive."""
    return poly if _lex_lead_positive(poly, _natural) else _negated(poly)


@lru_cache(maxsize=1 << 16)
def _factor_text_fast(poly) -> str:
    """str(_factor_expr(poly))."""
    from .ratfun import _poly_text

    return _poly_text(_printed_terms(_lex_signed(poly)))


def _rank_fast(poly):
    """_factor_rank(_factor_expr(poly)): fewest terms, then the text."""
    return (len(poly), _factor_text_fast(poly))


@lru_cache(maxsize=1 << 16)
def _side_text_fast(poly) -> str:
    """side_text(_factor_expr(poly))."""
    from .ratfun import _poly_text

    if len(poly) == 2:
        def mono_text(mono, k):
            return _poly_text(((mono, k),))

        (m1, c1), (m2, c2) = sorted(poly, key=lambda t: (-sum(e for _, e in t[0]), mono_text(t[0], 1)))
        s = 1 if c1 > 0 else -1
        return f"{mono_text(m1, s * c1)} != {mono_text(m2, -s * c2)}"
    return f"{_factor_text_fast(poly)} != 0"


@lru_cache(maxsize=1 << 14)
def _choose_fast(poly):
    """(ratio, value text, a, b, value factors) as _choose_poly gives them."""
    from .ratfun import FR, _factor_terms

    parts = _solve_parts(poly)
    if parts is None:
        return None
    x, a, b = parts
    fb, fa = _factor_terms(b), _factor_terms(a)
    return x, factor_text(FR(Fraction(-1)) * fb * fa ** -1), tuple(a.items()), tuple(b.items()), _value_polys(fb, fa)


@lru_cache(maxsize=1 << 16)
def _sample_mod(name: str, seed: int) -> int:
    return to_mod(sample_value(name, seed))


def _poly_mod(poly, p: dict) -> int:
    out = 0
    for mono, k in poly:
        t = k
        for name, e in mono:
            t = t * (p[name] if e == 1 else pow(p[name], e, PRIME))
        out += t
    return out % PRIME


def _verify_fast(cells, plans, names, den_polys, den_factors, r, c, f, ch):
    """_verify for the fast path: the later joints (rows) still driven under f = 0, or None when
    the condition is inadmissible or useless. ``plans``: each cell as (constant residue,
    factors), None where it is zero."""
    x, _value, a, b, vpolys = ch
    n = len(cells)
    later_candidates = [rr for rr in range(r + 1, n) if not cells[rr][c].is_zero()]
    side_polys = list(dict.fromkeys(den_factors + list(vpolys)))
    later_nonzero: set = set()
    det_nonzero = witnessed = False
    for seed in WITNESS_SEEDS:
        p = {nm: _sample_mod(nm, seed) for nm in names if nm != x}
        den = _poly_mod(a, p)
        if den == 0:
            continue
        xv = -_poly_mod(b, p) * pow(den, -1, PRIME) % PRIME
        if xv == 0:
            continue
        p[x] = xv
        if any(_poly_mod(q, p) == 0 for q in side_polys):
            continue
        vals = {q: _poly_mod(q, p) for q in den_polys}
        if any(v == 0 for v in vals.values()):
            continue
        witnessed = True
        inv = {q: pow(v, -1, PRIME) for q, v in vals.items()}  # (the denominators: non-zero here)

        def value(rr, cc):
            plan = plans[rr][cc]
            if plan is None:
                return 0
            v, factors = plan
            for q, e in factors:
                if e < 0:
                    w = inv[q]
                    e = -e
                else:
                    w = vals.get(q)
                    if w is None:
                        w = vals[q] = _poly_mod(q, p)
                v = v * (w if e == 1 else pow(w, e, PRIME)) % PRIME
            return v

        for rr in later_candidates:
            if rr not in later_nonzero and value(rr, c) != 0:
                later_nonzero.add(rr)
        if not det_nonzero:
            det_nonzero = det_mod([[value(i, j) for j in range(n)] for i in range(n)]) != 0
        if det_nonzero and len(later_nonzero) == len(later_candidates):
            break
    if not witnessed and f in den_polys:
        return None  # f divides a denominator: every admissible point is excluded
    # an irreducible non-zero factor of a later entry vanishes on f = 0 only if it is f
    later_nonzero.update(rr for rr in later_candidates if f not in cells[rr][c].f)
    if not later_nonzero:
        return None
    if not det_nonzero:
        sub = {symbol(x): -_poly_sympy(dict(b)) / _poly_sympy(dict(a))}
        A = sympy.Matrix([[y.to_sympy() for y in row] for row in cells])
        if sympy.cancel(A.xreplace(sub).det(method="berkowitz")) == 0:
            return None
    return tuple(sorted(later_nonzero))


def is_jump_over_capable(A: sympy.Matrix, inputs: Sequence[int]) -> bool:
    for _ in _iter_jump_overs(A, inputs):
        return True
    return False


def _exact(v, name: str) -> Fraction:
    if isinstance(v, bool):
        raise GRMError(f"ratio {name}: {v!r} is not a number")
    if isinstance(v, (int, Fraction)):
        return Fraction(v)
    if isinstance(v, sympy.Rational):
        return Fraction(int(v.p), int(v.q))
    if isinstance(v, str):
        return parse_number(v.strip(), f"ratio {name}")
    raise GRMError(f"ratio {name}: {v!r} is not an exact number (use a fraction such as 3/2)")


def _point(free: set[str], ratios: Mapping[str, object], known=None) -> dict[str, Fraction]:
    missing = sorted(free - set(ratios), key=_natural)
    if missing:
        raise GRMError(f"missing gear ratio{'s' if len(missing) > 1 else ''}: {', '.join(missing)}")
    allowed = free | set(known or ())
    unknown = sorted((k for k in ratios if k not in allowed), key=lambda k: _natural(str(k)))
    if unknown:
        raise GRMError(f"unknown gear ratio{'s' if len(unknown) > 1 else ''}: {', '.join(map(str, unknown))}")
    p = {k: _exact(v, k) for k, v in ratios.items()}
    zero = sorted((k for k, v in p.items() if v == 0), key=_natural)
    if zero:
        raise GRMError(f"gear ratio{'s' if len(zero) > 1 else ''} {', '.join(zero)} cannot be zero")
    return p


def entry_name(r: int, c: int, inputs: Sequence[int] | None = None) -> str:
    """How messages name entry A[r, c] (0-based indices): 'joint 2, input 5' as the paper says,
    with the input link of column c; 'joint 2, column 3' (1-based) when the inputs are unknown."""
    return f"joint {r + 1}, input {inputs[c]}" if inputs is not None else f"joint {r + 1}, column {c + 1}"


def evaluate(A: sympy.Matrix, ratios: Mapping[str, object], known=None, inputs: Sequence[int] | None = None) -> list[list[Fraction]]:
    """The exact numeric structure matrix at the given ratios.

    ``known``: further symbol names that may be given although ``A`` does not contain them (for
    example all ratio symbols of the GRM). ``inputs``: the input links of the columns, for
    messages. Raises GRMError for missing, unknown or zero ratios and for ratios at which a
    denominator of ``A`` vanishes.
    """
    if not isinstance(A, sympy.MatrixBase):
        A = sympy.Matrix(A)
    p = _point({s.name for s in A.free_symbols}, ratios, known)
    out = []
    for r in range(A.rows):
        row = []
        for c in range(A.cols):
            e = A[r, c]
            if e == 0:
                row.append(Fraction(0))
                continue
            n, d = sympy.fraction(sympy.cancel(e))
            dv = _ev(d, p)
            if dv == 0:
                raise GRMError(
                    f"these ratios make a denominator vanish in the entry of {entry_name(r, c, inputs)}: {entry_text(e)}"
                )
            row.append(_ev(n, p) / dv)
        out.append(row)
    return out


def torques(A_num: Sequence[Sequence[Fraction]], xi: Sequence[Fraction]) -> list[Fraction]:
    """Joint torques tau = A xi (docs/THEORY.md section 2)."""
    if any(len(row) != len(xi) for row in A_num):
        raise GRMError(f"{counted(len(xi), 'actuator torque')} given for a matrix with {counted(len(A_num[0]) if A_num else 0, 'column')}")
    xs = [_exact(v, f"actuator torque {i + 1}") for i, v in enumerate(xi)]
    return [sum((Fraction(a) * b for a, b in zip(row, xs)), Fraction(0)) for row in A_num]


def condition_holds(jo: JumpOver, ratios: Mapping[str, object]) -> bool:
    """Whether the ratios satisfy ``jo``'s condition (False where the solved value is undefined)."""
    need = {s.name for s in jo.value.free_symbols} | {jo.ratio}
    missing = sorted(need - set(ratios), key=_natural)
    if missing:
        raise GRMError(f"missing gear ratio{'s' if len(missing) > 1 else ''}: {', '.join(missing)}")
    p = {k: _exact(ratios[k], k) for k in need}
    n, d = sympy.fraction(sympy.cancel(jo.value))
    dv = _ev(d, p)
    if dv == 0:
        return False
    return p[jo.ratio] == _ev(n, p) / dv


def impose(A: sympy.Matrix, conditions: Sequence[JumpOver]) -> sympy.Matrix:
    """``A`` with each condition's ratio replaced by its value, in order; entries cancelled."""
    M = sympy.Matrix(A)
    for jo in conditions:
        M = M.xreplace({symbol(jo.ratio): jo.value})
    return M.applyfunc(sympy.cancel)
