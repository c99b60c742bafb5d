"""Stage 3, one candidate: compose its items, validate, check unit by unit against Tsai at an exact
random point (modulo a prime), and key it canonically (``evaluate_candidate``)."""
from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Sequence

from ..canonical import Canonical, analyse_composed, canonicalize
from ..compose import Composed, Item, compose, describe
from ..exprs import ratio_name, sample_value
from ..kinematics import det_mod, sample_mod, tsai_mod_rows, tsai_numeric
from ..unitwise import unitwise_mod_rows, unitwise_numeric
from .items import DIRECT_DRIVE
from .params import _clock


class MismatchError(AssertionError):
    """Unit-by-unit and Tsai disagree: a bug, never data."""


def _hall_ok(supports: list[int], n: int) -> bool:
    """A column reaching joint s has its non-zeros within rows 1..s: A can be non-singular only if
    the sorted reaches satisfy s_(i) >= i."""
    return all(s >= i + 1 for i, s in enumerate(sorted(supports)))


@dataclass
class Candidate:
    status: str  # 'ok', 'singular', 'repeated_input'
    key: str = ""
    links: int = 0
    comp: Composed | None = None
    canon: Canonical | None = None


def evaluate_candidate(n: int, items: Sequence[Item], supports: Sequence[int], seed: int = 1, times: Counter | None = None) -> Candidate:
    """Compose, validate, check unit-by-unit against Tsai, key. ``times`` (optional) collects CPU
    seconds under 'checks' and 'key'."""
    if sum(1 for it in items if it == DIRECT_DRIVE) > 1:
        return Candidate("repeated_input")
    if not _hall_ok(list(supports), n):
        return Candidate("singular")
    t0 = _clock() if times is not None else 0.0
    comp = compose(n, items)
    st = analyse_composed(comp.grm, comp.tree)
    gears = comp.grm.gear_pairs  # = the circuits' order
    # Exact arithmetic modulo a 61-bit prime at a pseudo-random point: agreement there is
    # agreement of the rational functions except with probability ~1e-18 (tests check exactly).
    for s in (seed, seed + 1, seed + 2):
        vals = [sample_mod(ratio_name(j, k), s) for j, k in gears]
        A_t = tsai_mod_rows(st, vals)
        if A_t is not None and det_mod(A_t) != 0:
            break
    else:
        if times is not None:
            times["checks"] += _clock() - t0
        return Candidate("singular")
    try:
        A_u = unitwise_mod_rows(comp, vals)
    except (ZeroDivisionError, ValueError):
        # a gain's denominator vanishes at this point (pow(0, -1, p) raises ValueError): exact rationals
        point = {nm: sample_value(nm, s) for nm in (ratio_name(j, k) for j, k in gears)}
        A_u, A_t = unitwise_numeric(comp, point), tsai_numeric(st, point)
    if A_u != A_t:
        raise MismatchError(f"unit-by-unit and Tsai disagree for {describe(items, comp.grm.inputs)}")
    if times is not None:
        t1 = _clock()
        times["checks"] += t1 - t0
    canon = canonicalize(st)
    if times is not None:
        times["key"] += _clock() - t1
    return Candidate("ok", canon.key, len(st.links), comp, canon)
