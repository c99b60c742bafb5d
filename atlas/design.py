"""Design by structure-matrix pattern (paper section 5): which GRMs realise a target pattern, and
which gear-ratio conditions to impose. A '0' is met by a structural zero or by a jump-over
condition, an 'x' by a non-zero entry (that stays non-zero under the conditions imposed)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import sympy

from .enumerate import GRMRecord
from .exprs import parse
from .jumpover import JumpOver, find_jump_overs, impose
from .pattern import Pattern


@dataclass(frozen=True)
class Match:
    record: GRMRecord
    columns: tuple[int, ...]  # pattern column i -> input link driving it
    conditions: tuple[JumpOver, ...]

    def to_json(self) -> dict:
        side = sorted({s for c in self.conditions for s in c.side_conditions})
        return {
            "key": self.record.key,
            "dof": self.record.dof,
            "links": self.record.links,
            "jointed": self.record.jointed,
            "columns": list(self.columns),
            "conditions": [c.condition for c in self.conditions],
            "side_conditions": side,
            "jump_over": [c.to_json() for c in self.conditions],
            "decompositions": [d["text"] for d in self.record.decompositions],
        }


def _nonzero(e) -> bool:
    return sympy.cancel(e) != 0


def match_record(rec: GRMRecord, pat: Pattern) -> Match | None:
    """The simplest way (fewest conditions) ``rec`` realises ``pat``, or None."""
    if rec.dof != pat.dof:
        return None
    rows = rec.structure_matrix
    jos = {(j["joint"] - 1, rec.graph["inputs"].index(j["input"])) for j in rec.jump_over}
    lazy = _Lazy(lambda: sympy.Matrix([[parse(x) for x in row] for row in rows]), rec.graph["inputs"])
    best = None
    for perm in pat.assignments(_states(rows, jos), _fits):
        need = _needed(rows, perm, pat)
        if best is not None and len(need) >= len(best.conditions):
            continue
        conds = _conditions(lazy, need, perm, pat)
        if conds is None:
            continue
        best = Match(rec, tuple(rec.graph["inputs"][perm[i]] for i in range(rec.dof)), conds)
        if not conds:
            return best
    return best


def realisations(A: sympy.Matrix, inputs, pat: Pattern) -> list[tuple[tuple[int, ...], tuple[JumpOver, ...]]]:
    """Every column assignment ``perm`` (pattern column i -> matrix column perm[i]) by which ``A``
    realises ``pat``, with the jump-over conditions it needs, by the same rules as match_record."""
    if A.rows != pat.dof:
        return []
    rows = [["0" if A[r, c] == 0 else "x" for c in range(A.cols)] for r in range(A.rows)]
    lazy = _Lazy(lambda: A, list(inputs))
    jos = set(lazy.full())
    out = []
    for perm in pat.assignments(_states(rows, jos), _fits):
        conds = _conditions(lazy, _needed(rows, perm, pat), perm, pat)
        if conds is not None:
            out.append((perm, conds))
    return out


class _Lazy:
    """The symbolic matrix and its jump-over records, computed only when a condition is needed."""

    def __init__(self, make, inputs):
        self._make, self.inputs, self._A, self._full = make, inputs, None, None

    def A(self) -> sympy.Matrix:
        if self._A is None:
            self._A = self._make()
        return self._A

    def full(self) -> dict:
        if self._full is None:
            self._full = {(j.joint - 1, j.column): j for j in find_jump_overs(self.A(), self.inputs)}
        return self._full


def _states(rows, jos) -> list[list[str]]:
    """An entry's possible states: '0' structural, 'x' non-zero, 'x0' can be made zero."""
    n = len(rows)
    return [["0" if rows[r][c] == "0" else ("x0" if (r, c) in jos else "x") for c in range(n)] for r in range(n)]


def _needed(rows, perm, pat) -> list[tuple[int, int]]:
    n = len(rows)
    return [(r, perm[pc]) for pc in range(n) for r in range(n) if pat.rows[r][pc] == "0" and rows[r][perm[pc]] != "0"]


def _conditions(lazy: _Lazy, need, perm, pat) -> tuple[JumpOver, ...] | None:
    """The conditions that make the ``need`` entries vanish with every 'x' still non-zero (and, for
    several conditions, A non-singular), or None."""
    if not need:
        return ()
    n = len(perm)
    full = lazy.full()
    conds = [full[rc] for rc in need if rc in full]
    if len(conds) != len(need):
        return None
    if len({c.ratio for c in conds}) != len(conds):
        return None
    M = impose(lazy.A(), conds)
    if any(M[r, c] != 0 for r, c in need):
        return None
    if not all(_nonzero(M[r, perm[pc]]) for pc in range(n) for r in range(n) if pat.rows[r][pc] == "x"):
        return None
    # one condition was verified non-singular by the jump-over analysis; several together are checked here
    if len(conds) > 1 and not _nonzero(M.det(method="berkowitz")):
        return None
    return tuple(conds)


def _fits(p: str, state: str) -> bool:
    """Pattern token p against an entry state: '0' structural zero, 'x' non-zero, 'x0' non-zero
    that a jump-over condition can make zero."""
    return p == "*" or (p == "0" and state != "x") or (p == "x" and state != "0")


def _order(m: Match):
    return (m.record.links, len(m.conditions), m.record.key)


def design(records: Iterable[GRMRecord], pat: Pattern) -> list[Match]:
    """Every record that can realise the pattern, smallest first (links, conditions, key)."""
    out = [m for m in (match_record(r, pat) for r in records) if m is not None]
    out.sort(key=_order)
    return out


def design_first(records: Iterable[GRMRecord], pat: Pattern, limit: int) -> tuple[list[Match], int, bool]:
    """The first ``limit`` of :func:`design` (the same matches in the same order), matching only
    as far as they need: ``records`` in non-decreasing number of links (as the store's query
    gives them), the search stops at the first size beyond one by which ``limit`` matches were
    found (the order is by links first). Returns (matches, how many were found, whether every
    record was matched)."""
    out: list[Match] = []
    size = None
    for r in records:
        if size is not None and r.links < size:
            raise ValueError("design_first needs the records in non-decreasing number of links")
        if size is not None and r.links > size and len(out) >= limit:
            out.sort(key=_order)
            return out[:limit], len(out), False
        size = r.links
        m = match_record(r, pat)
        if m is not None:
            out.append(m)
    out.sort(key=_order)
    return out[:limit], len(out), True
