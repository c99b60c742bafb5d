"""The structure-matrix pattern language: rows separated by '/', entries by spaces:
'0' zero, 'x' non-zero, '*' anything. Matching ignores column order (columns are actuators)."""
from __future__ import annotations

from dataclasses import dataclass

from .model import GRMError
from .words import counted

TOKENS = ("0", "x", "*")
# matching tries column permutations: a pattern is at most as large as the largest DOF enumerated
MAX_ROWS = 12
MAX_TEXT = 1000


@dataclass(frozen=True)
class Pattern:
    rows: tuple[tuple[str, ...], ...]

    @property
    def dof(self) -> int:
        return len(self.rows)

    def __str__(self) -> str:
        return " / ".join(" ".join(r) for r in self.rows)

    def column(self, c: int) -> tuple[str, ...]:
        return tuple(r[c] for r in self.rows)

    def assignments(self, rows: list[list[str]], fits=None):
        """Every bijection pattern column -> matrix column whose entries fit, as tuples perm with
        perm[c] = matrix column. Matrix entries are '0'/'x' by default; ``fits(p, m)`` decides
        whether pattern token p accepts matrix state m otherwise."""
        n = self.dof
        fits = fits or (lambda p, m: p == "*" or p == m)
        cols = [tuple(r[c] for r in rows) for c in range(n)]

        def ok(pc, mc):
            return all(fits(p, m) for p, m in zip(self.column(pc), cols[mc]))

        used = [False] * n
        perm = [0] * n

        def rec(pc):
            if pc == n:
                yield tuple(perm)
                return
            for mc in range(n):
                if not used[mc] and ok(pc, mc):
                    used[mc] = True
                    perm[pc] = mc
                    yield from rec(pc + 1)
                    used[mc] = False

        yield from rec(0)

    def matches_rows(self, rows: list[list[str]]) -> bool:
        if len(rows) != self.dof:
            return False
        return next(self.assignments(rows), None) is not None


def parse_pattern(text: str, dof: int | None = None) -> Pattern:
    if not isinstance(text, str) or not text.strip():
        raise GRMError("--pattern is empty: write rows separated by '/', entries 0, x or *")
    if len(text) > MAX_TEXT:
        raise GRMError(f"--pattern is longer than {MAX_TEXT} characters (at most {MAX_ROWS} rows)")
    if text.count("/") >= MAX_ROWS:
        raise GRMError(f"--pattern has {text.count('/') + 1} rows; at most {MAX_ROWS}")
    rows = []
    for i, part in enumerate(text.split("/")):
        toks = part.split()
        if not toks:
            raise GRMError(f"--pattern row {i + 1} is empty")
        for t in toks:
            t2 = t.lower()
            if t2 not in TOKENS:
                raise GRMError(f"--pattern row {i + 1}: bad token {t!r} (use 0, x or *)")
        rows.append(tuple(t.lower() for t in toks))
    n = len(rows)
    for i, r in enumerate(rows):
        if len(r) != n:
            raise GRMError(f"--pattern must be square: row {i + 1} has {counted(len(r), 'entry', 'entries')}, there are {counted(n, 'row')}")
    if dof is not None and n != dof:
        raise GRMError(f"--pattern has {counted(n, 'row')} but --dof is {dof}")
    return Pattern(tuple(rows))
