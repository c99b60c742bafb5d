"""Gear-ratio symbols, a restricted expression parser, and the canonical text of an expression.

Text from files and databases is never handed to ``eval``/``sympify``: :func:`parse` accepts only
numbers, ratio symbols ``e_<k>_<j>``, ``+ - * / ** ^`` and parentheses.
"""
from __future__ import annotations

import hashlib
import re
from fractions import Fraction
from functools import lru_cache

from .lazy import lazy_module
from .model import GRMError

sympy = lazy_module("sympy")  # imported at first use: the enumerator runs without it


def link_token(v) -> str:
    """How a link appears inside a symbol name (negative ids as n<abs>, so names stay parseable)."""
    if isinstance(v, int) and v < 0:
        return f"n{-v}"
    return str(v)


@lru_cache(maxsize=None)
def symbol(name: str) -> sympy.Symbol:
    return sympy.Symbol(name)


@lru_cache(maxsize=1 << 16)  # called per gear pair of every candidate; few distinct pairs
def ratio_name(j, k) -> str:
    """The ratio symbol of gear pair [j, k] (docs/THEORY.md section 2): e_k_j."""
    return f"e_{link_token(k)}_{link_token(j)}"


def ratio(j, k) -> sympy.Symbol:
    return symbol(ratio_name(j, k))


_SYM = r"e_[A-Za-z0-9]+_[A-Za-z0-9]+"
# re.ASCII: \d would take any script's digits (Arabic-Indic '٣' read as 3)
_TOKEN = re.compile(rf"\s*(?:(?P<num>\d+(?:\.\d+)?)|(?P<sym>{_SYM})|(?P<op>\*\*|[-+*/^()]))", re.ASCII)
MAX_TEXT = 20000
# Bounds on every number read from text (command line, file or database), checked on the text
# before any conversion: Python's int() refuses more than 4300 digits with a traceback, and
# Fraction('1e999999999') computes 10**999999999 for minutes.
MAX_NUMBER_CHARS = 64  # a number's whole text
MAX_DIGITS = 40  # digits of one integer, mantissa, numerator or denominator
MAX_EXPONENT = 40  # |n| in 1.5e-n
MAX_POWER_DIGITS = 1000  # digits of a number raised to a power inside an expression
NUMBER_HELP = (f"exact: 3/2, -2, 0.5, 1.5e3; at most {MAX_DIGITS} digits per integer part "
               f"and exponents within +-{MAX_EXPONENT}")


class ParseError(GRMError):
    pass


def parse(text: str, allowed: set[str] | None = None) -> sympy.Expr:
    """Parse an expression in ratio symbols; ``allowed`` restricts which symbol names may occur."""
    if not isinstance(text, str):
        raise ParseError(f"expression must be text, got {type(text).__name__}")
    if len(text) > MAX_TEXT:
        raise ParseError(f"expression longer than {MAX_TEXT} characters")
    toks = []
    pos = 0
    stripped = text.rstrip()
    while pos < len(stripped):
        m = _TOKEN.match(stripped, pos)
        if not m or m.end() == pos:
            raise ParseError(f"cannot read expression {text!r} at character {pos + 1}")
        pos = m.end()
        kind = m.lastgroup
        toks.append((kind, m.group(kind)))
    if not toks:
        raise ParseError("empty expression")
    p = _Parser(toks, text, allowed)
    out = p.expr()
    if p.i != len(toks):
        raise ParseError(f"unexpected {toks[p.i][1]!r} in expression {text!r}")
    return out


class _Parser:
    def __init__(self, toks, text, allowed):
        self.toks, self.i, self.text, self.allowed, self.depth = toks, 0, text, allowed, 0

    def peek(self):
        return self.toks[self.i][1] if self.i < len(self.toks) else None

    def take(self):
        t = self.toks[self.i]
        self.i += 1
        return t

    def expr(self):
        self.depth += 1
        if self.depth > 200:
            raise ParseError("expression nested too deeply")
        terms = [self.term()]
        while self.peek() in ("+", "-"):
            op = self.take()[1]
            t = self.term()
            terms.append(t if op == "+" else -t)
        self.depth -= 1
        return sympy.Add(*terms)

    def term(self):
        f = self.unary()
        while self.peek() in ("*", "/"):
            op = self.take()[1]
            g = self.unary()
            f = f * g if op == "*" else f / g
        return f

    def unary(self):
        if self.peek() == "-":
            self.take()
            return -self.unary()
        if self.peek() == "+":
            self.take()
            return self.unary()
        return self.power()

    def power(self):
        b = self.atom()
        if self.peek() in ("**", "^"):
            self.take()
            e = self.unary()
            if not (e.is_Integer and abs(int(e)) <= 64):
                raise ParseError(f"only small integer powers are allowed in {shown(self.text)}")
            if b.is_Rational and max(len(str(abs(b.p))), len(str(b.q))) * abs(int(e)) > MAX_POWER_DIGITS:
                # ((9**64)**64)**64 would have 10^5 digits: refused before sympy computes it
                raise ParseError(f"a power in {shown(self.text)} has more than {MAX_POWER_DIGITS} digits")
            return b ** e
        return b

    def atom(self):
        if self.i >= len(self.toks):
            raise ParseError(f"expression {self.text!r} ends too early")
        kind, val = self.take()
        if kind == "num":
            if sum(ch.isdigit() for ch in val) > MAX_DIGITS:
                raise ParseError(f"number {shown(val)} in an expression has more than {MAX_DIGITS} digits")
            return sympy.Rational(val) if "." not in val else sympy.Rational(Fraction(val))
        if kind == "sym":
            if self.allowed is not None and val not in self.allowed:
                raise ParseError(f"unknown ratio {val} in expression {self.text!r}")
            return symbol(val)
        if val == "(":
            e = self.expr()
            if self.peek() != ")":
                raise ParseError(f"missing ')' in expression {self.text!r}")
            self.take()
            return e
        raise ParseError(f"unexpected {val!r} in expression {self.text!r}")


_DECIMAL = re.compile(r"(?P<sign>[+-]?)(?P<int>\d*)(?:\.(?P<frac>\d*))?(?:[eE](?P<exp>[+-]?\d+))?", re.ASCII)
_INTEGER = re.compile(r"[+-]?\d+", re.ASCII)


def shown(text: str, width: int = 24) -> str:
    """``text`` quoted for a message, cut to ``width`` characters (a 5000-digit argument is not echoed)."""
    return repr(text) if len(text) <= width else repr(text[:width]) + f"... ({len(text)} characters)"


def parse_number(text: str, what: str) -> Fraction:
    """An exact rational: '3/2', '-2', '0.25', '1.5e3'.

    Bounded on the text before anything is converted: at most MAX_NUMBER_CHARS characters,
    MAX_DIGITS digits in each integer part and exponents within +-MAX_EXPONENT (GRMError otherwise)."""
    if not isinstance(text, str):
        raise GRMError(f"{what}: {text!r} is not an exact number such as 3/2 or -0.5")
    t = text.strip()
    if len(t) > MAX_NUMBER_CHARS:
        raise GRMError(f"{what}: {shown(t)} is longer than {MAX_NUMBER_CHARS} characters")
    if "/" in t:
        a, b = (x.strip() for x in t.split("/", 1))
        if not (_INTEGER.fullmatch(a) and _INTEGER.fullmatch(b)):
            raise GRMError(f"{what}: {shown(t)} is not an exact number such as 3/2 or -0.5")
        for part in (a, b):
            _check_digits(part.lstrip("+-"), t, what)
        if int(b) == 0:
            raise GRMError(f"{what}: {shown(t)} divides by zero")
        return Fraction(int(a), int(b))
    m = _DECIMAL.fullmatch(t)
    if not m or not (m["int"] or m["frac"]):
        raise GRMError(f"{what}: {shown(t)} is not an exact number such as 3/2 or -0.5")
    _check_digits((m["int"] or "") + (m["frac"] or ""), t, what)
    exp = m["exp"]
    if exp is not None:
        digits = exp.lstrip("+-").lstrip("0") or "0"
        if len(digits) > len(str(MAX_EXPONENT)) or int(digits) > MAX_EXPONENT:
            raise GRMError(f"{what}: the exponent of {shown(t)} is outside +-{MAX_EXPONENT}")
    return Fraction(t)


def _check_digits(digits: str, t: str, what: str) -> None:
    if len(digits.lstrip("0")) > MAX_DIGITS:
        raise GRMError(f"{what}: {shown(t)} has more than {MAX_DIGITS} digits")


def canonical(expr) -> sympy.Expr:
    """The normal form stored and printed: a single fraction, numerator and denominator factored.

    Two expressions of the same rational function give the same text, whichever composition or
    method produced them.
    """
    return sympy.factor(sympy.cancel(sympy.together(expr)))


def text(expr) -> str:
    return str(expr)


@lru_cache(maxsize=1 << 16)  # a blake2b per call otherwise; few distinct (name, seed)
def sample_value(name: str, seed: int = 0) -> Fraction:
    """A deterministic pseudo-random non-zero rational for one symbol (independent of hash seeds)."""
    h = hashlib.blake2b(f"{seed}:{name}".encode(), digest_size=8).digest()
    a = int.from_bytes(h[:4], "big") % 20011 - 10005
    b = int.from_bytes(h[4:], "big") % 9973 + 1
    if a == 0:
        a = 7919
    return Fraction(a, b)


def symbols_of(expr) -> list[str]:
    return sorted(s.name for s in expr.free_symbols)
