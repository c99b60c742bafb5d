"""Rational functions in ratio symbols, kept factored into irreducibles: the fast exact path of
the unit-by-unit evaluation.

Unit gains are solved in this form once (atlas.kinematics.solve_factored); a structure-matrix
entry is mostly a product of gains of different units, so its factorisation is the union of
theirs and no polynomial arithmetic is needed. Only a sum (a jointed unit's G11*SU + G12*SL) is
factored again (python-flint; sympy if it is missing). Each irreducible factor is normalised
(integer content 1, leading term positive), so by unique factorisation the printed text is the
same for equal rational functions, whichever composition produced them. :func:`factor_text`
prints one as ``str(sympy.factor(...))`` does. The enumerator's path never imports sympy (the
conversions to and from sympy import it when first called).
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache
from typing import Callable
from math import gcd

from .exprs import symbol
from .lazy import lazy_module

sympy = lazy_module("sympy")  # imported at first use: the enumerator runs without it

_ZERO = Fraction(0)

Mono = tuple  # ((name, exp), ...) sorted by name
Poly = tuple  # ((mono, coeff), ...) normalised, sorted


def _term_key(t):
    mono = t[0]
    return (-sum(e for _, e in mono), mono)


def _normalise(terms: dict) -> tuple[int, Poly]:
    """terms {mono: coeff} -> (c, poly) with terms = c * poly, poly with content 1 and a positive
    leading term."""
    items = [(m, c) for m, c in terms.items() if c]
    if not items:
        return 0, ()
    g = 0
    for _, c in items:
        g = gcd(g, c)
    items.sort(key=_term_key)
    if items[0][1] < 0:
        g = -g
    return g, tuple((m, c // g) for m, c in items)


class FR:
    """coefficient * prod(factor ** exponent); factors are normalised irreducible polynomials.
    A single-variable factor is the polynomial ((((name, 1),), 1),)."""

    __slots__ = ("c", "f")

    def __init__(self, c: Fraction, f: dict | None = None):
        self.c = c if type(c) is Fraction else Fraction(c)
        self.f = f or {}
        if not self.c:
            self.f = {}

    # -- construction
    @staticmethod
    def const(v) -> "FR":
        return FR(Fraction(v))

    @staticmethod
    def var(name: str, exp: int = 1) -> "FR":
        return FR(Fraction(1), {((((name, 1),), 1),): exp})

    @staticmethod
    def from_sympy(expr) -> "FR":
        expr = sympy.cancel(sympy.together(sympy.sympify(expr)))
        if expr == 0:
            return FR(Fraction(0))
        num, den = sympy.fraction(expr)
        out = FR(Fraction(1))
        for part, sign in ((num, 1), (den, -1)):
            coeff, facs = sympy.factor_list(part)
            c = Fraction(int(sympy.numer(coeff)), int(sympy.denom(coeff)))
            out.c *= c if sign == 1 else 1 / c
            for fac, e in facs:
                out = out * (_poly_fr(fac) ** (sign * int(e)))
        return out

    @staticmethod
    def from_factored(expr) -> "FR":
        """An expression already in factored form (a canonical entry text, parsed) as an FR,
        without factoring again: each sum in it is taken as one irreducible factor, so the
        result equals :meth:`from_sympy`'s only for such input (the stored texts, which verify
        checks are canonical). Several times faster: for printing stored entries."""
        out = FR(Fraction(1))
        for part in sympy.Mul.make_args(expr):
            base, e = part.as_base_exp()
            if part.is_Rational:
                out = out * FR(Fraction(int(part.p), int(part.q)))
            elif base.is_Symbol and e.is_Integer:
                out = out * FR.var(base.name, int(e))
            elif base.is_Add and e.is_Integer:
                out = out * (_poly_fr(base) ** int(e))
            else:  # not a product of integer powers of numbers, symbols and sums
                return FR.from_sympy(expr)
        return out

    # -- arithmetic
    def __mul__(self, other) -> "FR":
        if not isinstance(other, FR):
            other = FR.const(other)
        a, b = self.c, other.c
        if not a or not b:
            return FR(_ZERO)
        f = dict(self.f)
        for k, e in other.f.items():
            v = f.get(k, 0) + e
            if v:
                f[k] = v
            else:
                f.pop(k, None)
        out = FR.__new__(FR)  # (a product of non-zero coefficients: no zero to clear)
        out.c, out.f = (a if b == 1 else b if a == 1 else a * b), f
        return out

    __rmul__ = __mul__

    def __pow__(self, e: int) -> "FR":
        if e == 0:
            return FR(Fraction(1))
        if self.c == 0:
            if e < 0:
                raise ZeroDivisionError("zero to a negative power")
            return FR(Fraction(0))
        return FR(self.c**e, {k: v * e for k, v in self.f.items()})

    def __add__(self, other) -> "FR":
        if not isinstance(other, FR):
            other = FR.const(other)
        if self.c == 0:
            return other
        if other.c == 0:
            return self
        # factor out what both share, add the rest (cached per pair), factor the sum
        sf, of = self.f, other.f
        common = {}
        for k, e in sf.items():
            oe = of.get(k)
            if oe is not None:
                m = min(e, oe) if e > 0 and oe > 0 else max(e, oe) if e < 0 and oe < 0 else 0
                if m:
                    common[k] = m
        if common:  # self / g and other / g, g the common part (coefficient 1)
            sf = {k: v - common.get(k, 0) for k, v in sf.items() if v != common.get(k, 0)}
            of = {k: v - common.get(k, 0) for k, v in of.items() if v != common.get(k, 0)}
        out = _add_cached((self.c, tuple(sorted(sf.items()))), (other.c, tuple(sorted(of.items()))))
        return FR(Fraction(1), common) * out if common else out

    __radd__ = __add__

    def __neg__(self) -> "FR":
        return FR(-self.c, dict(self.f))

    def __sub__(self, other) -> "FR":
        return self + (-other if isinstance(other, FR) else FR.const(-other))

    def __truediv__(self, other) -> "FR":
        return self * (other if isinstance(other, FR) else FR.const(other)) ** -1

    # -- renaming: name -> (new name, flipped); a flipped symbol s becomes 1/t
    def rename(self, mapping: dict) -> "FR":
        return FR.rename_by_plan(self.rename_plan(), mapping)

    def rename_plan(self) -> tuple:
        """What :meth:`rename_by_plan` needs, for an FR renamed many times (an item's cached
        column entry): its single-symbol factors and its other factors with their names."""
        syms, polys = [], []
        for poly, e in self.f.items():
            if len(poly) == 1 and poly[0][1] == 1 and len(poly[0][0]) == 1 and poly[0][0][0][1] == 1:
                syms.append((poly[0][0][0][0], e))
            else:
                polys.append((poly, e, _poly_names(poly)))
        return self, tuple(syms), tuple(polys)

    @staticmethod
    def rename_by_plan(plan: tuple, mapping: dict) -> "FR":
        """``plan[0]`` renamed (see :meth:`rename`) from its plan; a constant (or zero) names
        nothing and is returned as it is (FRs are never changed in place)."""
        fr, syms, polys = plan
        if not fr.f:
            return fr
        c = fr.c
        f = {}
        for name, e in syms:
            new, flip = mapping.get(name, (name, False))
            k = _var_poly(new)
            v = f.get(k, 0) + (-e if flip else e)  # two names may map to one
            if v:
                f[k] = v
            else:
                f.pop(k, None)
        for poly, e, names in polys:
            r = _rename_poly_cached(poly, tuple(mapping.get(nm, (nm, False)) for nm in names))
            if e != 1:
                r = r ** e
            if r.c != 1:
                c = c * r.c
            for k, v in r.f.items():
                v += f.get(k, 0)
                if v:
                    f[k] = v
                else:
                    f.pop(k, None)
        out = FR.__new__(FR)
        out.c, out.f = c, f if c else {}
        return out

    # -- views
    def key(self):
        return (self.c, tuple(sorted(self.f.items())))

    def is_zero(self) -> bool:
        return self.c == 0

    def klass(self) -> str:
        """zero, monomial (numerator a monomial: never vanishes) or can_vanish."""
        if self.c == 0:
            return "zero"
        for poly, e in self.f.items():
            if e > 0 and len(poly) > 1:
                return "can_vanish"
        return "monomial"

    def to_sympy(self):
        out = sympy.Rational(self.c.numerator, self.c.denominator)
        for poly, e in self.f.items():
            out *= _poly_expr(poly) ** e
        return out

    def text(self) -> str:
        """The canonical text of a matrix entry, the one every command prints: the signed
        coefficient, then the factors (each normalised: content 1, leading term positive) in the
        order of their texts, a '/' before the denominator's; a lone sum without parentheses."""
        if self.c == 0:
            return "0"
        lone = self._lone_sum()
        if lone is not None:
            return _poly_text(lone)
        num = sorted(_fac_text(p, e) for p, e in self.f.items() if e > 0)
        den = sorted(_fac_text(p, -e) for p, e in self.f.items() if e < 0)
        a, b = self.c.numerator, self.c.denominator
        sign = "-" if a < 0 else ""
        a = abs(a)
        nparts = ([str(a)] if a != 1 or not num else []) + num
        s = sign + "*".join(nparts)
        dparts = ([str(b)] if b != 1 else []) + den
        if dparts:
            s += "/" + (dparts[0] if len(dparts) == 1 else "(" + "*".join(dparts) + ")")
        return s

    def _lone_sum(self):
        """The polynomial when self is exactly one sum (coefficient 1, power 1), else None."""
        if self.c == 1 and len(self.f) == 1:
            ((poly, e),) = self.f.items()
            if e == 1 and len(poly) > 1:
                return poly
        return None

    def latex(self) -> str:
        """:meth:`text` as LaTeX: the same factors in the same order, ratios as e_{k,j}, a
        denominator as a fraction."""
        return _markup(self, LATEX)

    def mathml(self) -> str:
        """:meth:`text` as presentation MathML (the same form as :meth:`latex`)."""
        return _markup(self, MATHML)

    def __repr__(self):
        return f"FR({self.text()})"


def _poly_fr(fac) -> FR:
    """An irreducible sympy polynomial -> FR (a monomial splits into its variables)."""
    gens = sorted(fac.free_symbols, key=lambda s: s.name)
    if not gens:
        return FR(Fraction(int(sympy.numer(fac)), int(sympy.denom(fac))))
    P = sympy.Poly(fac, *gens)
    names = [g.name for g in gens]
    terms = {}
    for monom, coeff in P.terms():
        m = tuple((names[i], int(x)) for i, x in enumerate(monom) if x)
        terms[m] = int(coeff)
    return _from_terms(terms)


def _from_terms(terms: dict) -> FR:
    c, poly = _normalise(terms)
    if c == 0:
        return FR(Fraction(0))
    if len(poly) == 1:
        mono, k = poly[0]
        out = FR(Fraction(c * k))
        for name, e in mono:
            out = out * FR.var(name, e)
        return out
    return FR(Fraction(c), {poly: 1})


@lru_cache(maxsize=65536)
def _var_poly(name: str) -> Poly:
    return ((((name, 1),), 1),)


@lru_cache(maxsize=65536)
def _poly_names(poly: Poly) -> tuple:
    return tuple(sorted({name for mono, _ in poly for name, _e in mono}))


@lru_cache(maxsize=65536)
def _rename_poly_cached(poly: Poly, targets: tuple) -> FR:
    """_rename_poly with the mapping given as the targets of _poly_names(poly), in order (the
    result is shared: callers must not change it)."""
    return _rename_poly(poly, dict(zip(_poly_names(poly), targets)))


def _rename_poly(poly: Poly, mapping: dict) -> FR:
    flipped = set()
    ren = {}
    for mono, _ in poly:
        for name, _e in mono:
            if name not in ren:
                new, flip = mapping.get(name, (name, False))
                ren[name] = new
                if flip:
                    flipped.add(name)
    # degree of each flipped symbol: s = 1/t, multiply through by t^d
    deg = {s: max(dict(m).get(s, 0) for m, _ in poly) for s in flipped}
    terms = {}
    for mono, c in poly:
        m = dict(mono)
        new = {}
        for name in set(m) | flipped:
            e = m.get(name, 0)
            if name in flipped:
                e = deg[name] - e
            if e:
                nn = ren[name]
                new[nn] = new.get(nn, 0) + e
        key = tuple(sorted(new.items()))
        terms[key] = terms.get(key, 0) + c
    out = _from_terms(terms)
    for s in flipped:
        if deg[s]:
            out = out * FR.var(ren[s], -deg[s])
    return out


@lru_cache(maxsize=65536)
def _poly_expr_cached(poly: Poly):
    return sympy.Add(*[c * sympy.Mul(*[symbol(n) ** e for n, e in mono]) for mono, c in poly])


def _poly_expr(poly: Poly):
    return _poly_expr_cached(poly)


def _poly_text(poly: Poly) -> str:
    out = []
    for i, (mono, c) in enumerate(poly):
        body = "*".join(n if e == 1 else f"{n}**{e}" for n, e in mono)
        a = abs(c)
        if not body:
            t = str(a)
        elif a == 1:
            t = body
        else:
            t = f"{a}*{body}"
        if i == 0:
            out.append(("-" if c < 0 else "") + t)
        else:
            out.append((" - " if c < 0 else " + ") + t)
    return "".join(out)


@lru_cache(maxsize=65536)  # the same factors recur in every GRM's entries
def _fac_text(poly: Poly, e: int) -> str:
    t = _poly_text(poly)
    if len(poly) > 1:
        t = f"({t})"
    return t if e == 1 else f"{t}**{e}"


@dataclass(frozen=True)
class Notation:
    """How :func:`_markup` writes the parts of an entry's canonical form."""

    name: Callable[[str, str], str]  # a ratio e_k_j from (k, j)
    other: Callable[[str], str]  # any other symbol name
    number: Callable[[int], str]
    times: str
    plus: str
    minus: str  # between terms
    neg: str  # in front
    paren: Callable[[str], str]
    power: Callable[[str, int], str]
    frac: Callable[[str, str], str]
    row: Callable[[str], str] = staticmethod(lambda t: t)  # a group of items


LATEX = Notation(
    name=lambda k, j: f"e_{{{k},{j}}}", other=lambda n: n, number=str, times=" ", plus=" + ", minus=" - ", neg="-",
    paren=lambda t: f"\\left({t}\\right)", power=lambda t, e: f"{t}^{{{e}}}", frac=lambda a, b: f"\\frac{{{a}}}{{{b}}}",
)
MATHML = Notation(
    name=lambda k, j: f"<msub><mi>e</mi><mrow><mi>{k}</mi><mo>,</mo><mi>{j}</mi></mrow></msub>",
    other=lambda n: f"<mi>{n}</mi>", number=lambda n: f"<mn>{n}</mn>", times="<mo>&#8290;</mo>",
    plus="<mo>+</mo>", minus="<mo>&#8722;</mo>", neg="<mo>&#8722;</mo>",
    paren=lambda t: f"<mrow><mo>(</mo>{t}<mo>)</mo></mrow>", power=lambda t, e: f"<msup>{t}<mn>{e}</mn></msup>",
    frac=lambda a, b: f"<mfrac><mrow>{a}</mrow><mrow>{b}</mrow></mfrac>", row=lambda t: f"<mrow>{t}</mrow>",
)


def _markup_name(name: str, nt: Notation) -> str:
    parts = name.split("_")
    return nt.name(parts[1], parts[2]) if len(parts) == 3 and parts[0] == "e" else nt.other(name)


def _markup_poly(poly: Poly, nt: Notation) -> str:
    out = []
    for i, (mono, c) in enumerate(poly):
        factors = [_markup_name(n, nt) if e == 1 else nt.power(_markup_name(n, nt), e) for n, e in mono]
        a = abs(c)
        t = nt.times.join(([nt.number(a)] if a != 1 or not factors else []) + factors)
        out.append((nt.neg if c < 0 else "") + t if i == 0 else (nt.minus if c < 0 else nt.plus) + t)
    return nt.row("".join(out))


def _markup_factor(poly: Poly, e: int, nt: Notation) -> str:
    t = _markup_poly(poly, nt)
    if len(poly) > 1:
        t = nt.paren(t)
    return t if e == 1 else nt.power(t, e)


def _markup(fr: FR, nt: Notation) -> str:
    """fr's canonical form (FR.text: the same factors in the same order) in a notation."""
    if fr.c == 0:
        return nt.number(0)
    lone = fr._lone_sum()
    if lone is not None:
        return _markup_poly(lone, nt)
    num = [t for _, t in sorted((_fac_text(p, e), _markup_factor(p, e, nt)) for p, e in fr.f.items() if e > 0)]
    den = [t for _, t in sorted((_fac_text(p, -e), _markup_factor(p, -e, nt)) for p, e in fr.f.items() if e < 0)]
    a, b = abs(fr.c.numerator), fr.c.denominator
    top = nt.times.join(([nt.number(a)] if a != 1 or not num else []) + num)
    bottom = nt.times.join(([nt.number(b)] if b != 1 else []) + den)
    return nt.row((nt.neg if fr.c < 0 else "") + (nt.frac(top, bottom) if bottom else top))


def entry_text(expr) -> str:
    """The canonical text (FR.text) of a sympy expression: what the sympy paths (analyze, design,
    evaluate) print for a matrix entry, identical to the enumerator's stored text."""
    return FR.from_sympy(expr).text()


def matrix_latex(rows) -> str:
    """A matrix of canonical entry texts as LaTeX (a bracketed matrix environment), each entry
    the LaTeX of the same factored form. The texts are read with the restricted parser."""
    from .exprs import parse

    body = r" \\ ".join(" & ".join(FR.from_factored(parse(t)).latex() for t in row) for row in rows)
    return r"\left[\begin{matrix}" + body + r"\end{matrix}\right]"


def _pmul(p: dict, q: dict) -> dict:
    out: dict = {}
    for m1, c1 in p.items():
        d1 = dict(m1)
        for m2, c2 in q.items():
            d = dict(d1)
            for n, e in m2:
                d[n] = d.get(n, 0) + e
            k = tuple(sorted(d.items()))
            out[k] = out.get(k, 0) + c1 * c2
    return {k: v for k, v in out.items() if v}


def _as_poly(fr: "FR", lcm: dict) -> dict:
    """fr * prod(poly**e for poly, e in lcm.items()) as a term dict (must be a polynomial)."""
    f = dict(fr.f)
    for poly, e in lcm.items():
        f[poly] = f.get(poly, 0) + e
    c = fr.c
    out = {(): 1}
    for poly, e in f.items():
        assert e >= 0, "lcm does not clear the denominator"
        d = dict(poly)
        for _ in range(e):
            out = _pmul(out, d)
    return out, c


try:  # FLINT's multivariate factoring: ~20x faster than sympy's on the enumerator's sums
    import flint as _flint
except ImportError:  # pragma: no cover - python-flint is a dependency; sympy is the fallback
    _flint = None


def _factor_terms(terms: dict, use_flint: bool | None = None) -> "FR":
    """Factor a polynomial given as {mono: int} into a normalised FR, with python-flint
    (fmpz_mpoly.factor) when it is installed, else sympy's factor_list. The factorisation into
    normalised irreducibles is unique, so both give the same FR."""
    names = sorted({n for m in terms for n, _ in m})
    if not names:
        return FR(Fraction(sum(terms.values())))
    idx = {n: i for i, n in enumerate(names)}
    rep = {}
    for m, c in terms.items():
        v = [0] * len(names)
        for n, e in m:
            v[idx[n]] = e
        rep[tuple(v)] = c
    if use_flint is None:
        use_flint = _flint is not None
    if use_flint:
        P = _flint.fmpz_mpoly_ctx.get(tuple(names), "lex").from_dict(rep)
        coeff, facs = P.factor()
        facs = [(fp.to_dict().items(), e) for fp, e in facs]
    else:
        P = sympy.Poly.from_dict(rep, *[symbol(n) for n in names], domain="ZZ")
        coeff, facs = P.factor_list()
        facs = [(fp.terms(), e) for fp, e in facs]
    out = FR(Fraction(int(coeff)))
    for fterms, e in facs:
        t = {}
        for monom, c in fterms:
            t[tuple((names[i], int(x)) for i, x in enumerate(monom) if x)] = int(c)
        out = out * (_from_terms(t) ** int(e))
    return out


@lru_cache(maxsize=65536)
def _add_cached(ka, kb) -> FR:
    a = FR(ka[0], dict(ka[1]))
    b = FR(kb[0], dict(kb[1]))
    # common denominator: every denominator factor at its largest power
    lcm: dict = {}
    for x in (a, b):
        for poly, e in x.f.items():
            if e < 0:
                lcm[poly] = max(lcm.get(poly, 0), -e)
    pa, ca = _as_poly(a, lcm)
    pb, cb = _as_poly(b, lcm)
    den = ca.denominator * cb.denominator // gcd(ca.denominator, cb.denominator)
    ia, ib = int(ca * den), int(cb * den)
    terms = {k: v * ia for k, v in pa.items()}
    for k, v in pb.items():
        terms[k] = terms.get(k, 0) + v * ib
    terms = {k: v for k, v in terms.items() if v}
    if not terms:
        return FR(Fraction(0))
    out = _factor_terms(terms) * FR(Fraction(1, den))
    for poly, e in lcm.items():
        out = out * FR(Fraction(1), {poly: -e})
    return out


# ------------------------------------------------------------------ text as sympy prints factor()


def _lex_lead_positive(poly, order_key) -> bool:
    """Whether poly's leading coefficient in lex order is positive, the generators ordered by
    order_key."""
    order = sorted(_poly_names(poly), key=order_key)
    return max(poly, key=lambda t: tuple(dict(t[0]).get(nm, 0) for nm in order))[1] > 0


def _negated(poly):
    return tuple((m, -k) for m, k in poly)


def _printed_terms(poly):
    """The terms in the order sympy's printer gives an Add of them: lex, descending, the
    symbols in name order (so ``e_1_3*e_5_4 - e_1_3*e_6_5 + e_5_4``)."""
    order = sorted(_poly_names(poly))
    return sorted(poly, key=lambda t: tuple(dict(t[0]).get(nm, 0) for nm in order), reverse=True)


_GEN = re.compile(r"^(.*?)(\d*)$")


def _sympy_gen_key(name: str):
    """How sympy orders the generators of a polynomial it factors (polyutils._sort_gens: a
    trailing number compares as a number)."""
    stem, index = _GEN.match(name).groups()
    return (stem, int(index) if index else 0)


def _sympy_signed(fr):
    """fr's coefficient and factors with each factor signed as sympy's factor() signs it: its
    leading coefficient (lex, its generators in _sort_gens order) positive."""
    c = fr.c
    parts = []
    for q, e in fr.f.items():
        if not _lex_lead_positive(q, _sympy_gen_key):
            q = _negated(q)
            if e % 2:
                c = -c
        parts.append((q, e))
    return c, parts


def _number_key(k):  # sympy's Number.sort_key()
    return ((1, 0, "Number"), (0, ()), (), k)


def _power_key(name: str, e: int, k=1):  # (k * name**e).sort_key(), Expr.sort_key's rules
    return ((2, 0, "Symbol"), (1, (name,)), _number_key(e), k)


def _printed_term_key(mono, k):
    if not mono:
        return _number_key(k)
    if len(mono) == 1:
        return _power_key(mono[0][0], mono[0][1], k)
    factors = tuple(sorted(_power_key(nm, e) for nm, e in mono))
    return ((3, 0, "Mul"), (len(factors), factors), _number_key(1), k)


def _sum_key(poly, e: int):
    """sympy's sort key of the factor sum**e in a product (Expr.sort_key: the base's class, its
    number of terms, their keys in printed order, then the exponent): the order in which sympy's
    printer gives a product's sums."""
    terms = _printed_terms(poly)
    return ((3, 1, "Add"), (len(terms), tuple(_printed_term_key(m, k) for m, k in terms)), _number_key(e), 1)


def factor_text(fr) -> str:
    """The text of sympy's canonical form of fr (str(sympy.factor(...)) of it, the numeric
    coefficient kept in front), printed here as sympy's StrPrinter prints a product: the sign, then
    the numerator's items, then '/' and the denominator's (in parentheses when more than one), the
    items in sympy's factor order -- the number first, the symbols by name, then the sums in the
    order of sympy's sort key (_sum_key). No sympy is imported: the enumerator prints unit gains
    and jump-over values with it."""
    c, parts = _sympy_signed(fr)
    sums = sorted(((q, e) for q, e in parts if len(q) > 1), key=lambda t: _sum_key(*t))
    syms = sorted(((q[0][0][0][0], e) for q, e in parts if len(q) == 1), key=lambda t: t[0])
    items = syms + [(f"({_poly_text(_printed_terms(q))})", e) for q, e in sums]
    if c == 1 and len(items) == 1 and (items[0][1] < -1 or items[0][1] == 1):
        # not a product: a lone power x**(-2), or the factor itself (a sum without parentheses)
        t, e = items[0]
        return (t[1:-1] if sums else t) if e == 1 else f"{t}**({e})"
    if c == -1 and not syms and len(sums) == 1 and sums[0][1] == 1:
        # factor()'s _keep_coeff: -1 times a lone sum is the sum negated term by term
        q = sums[0][0]
        return _poly_text(_printed_terms(_negated(q)))
    sign = "-" if c < 0 else ""
    p, d = abs(c.numerator), c.denominator
    num = ([str(p)] if p != 1 else []) + [t if e == 1 else f"{t}**{e}" for t, e in items if e > 0]
    den = ([str(d)] if d != 1 else []) + [t if e == -1 else f"{t}**{-e}" for t, e in items if e < 0]
    out = sign + ("*".join(num) or "1")
    if den:
        out += "/" + (den[0] if len(den) == 1 else "(" + "*".join(den) + ")")
    return out
