"""The parameters of an enumeration run (``Params``, ``--dof``, ``--units``, ``--jointed``) and the
unit names of a unit set: what every later stage shares."""
from __future__ import annotations

import time
from dataclasses import dataclass

from .. import units as catalogue
from ..model import GRMError

UNIT_SETS = ("published", "extended")
_clock = time.process_time  # the CPU seconds per stage (Stats.seconds)
JOINTED_CHOICES = ("any", "none", "only")


@dataclass(frozen=True)
class Params:
    dofs: tuple[int, ...]
    max_links: int
    units: str = "published"
    jointed: str = "any"

    def __post_init__(self):
        if not self.dofs or min(self.dofs) < 1:
            raise GRMError("--dof must be 1 or more")
        if self.max_links < 2:
            raise GRMError("--max-links must be at least 2")
        if self.units not in UNIT_SETS and not self.units.startswith("derived"):
            raise GRMError(f"--units must be one of {', '.join(UNIT_SETS)}, got {self.units!r}")
        if self.jointed not in JOINTED_CHOICES:
            raise GRMError(f"--jointed must be one of {', '.join(JOINTED_CHOICES)}, got {self.jointed!r}")

    def to_json(self) -> dict:
        return {"dofs": list(self.dofs), "max_links": self.max_links, "units": self.units, "jointed": self.jointed}


MAX_DOF = 12


def parse_dof(text: str) -> tuple[int, ...]:
    """'3' or '1-3'."""
    if len(text) > 12:  # int() of a 5000-digit text fails with a traceback, and echoing it is no help
        raise GRMError(f"--dof must be N or N-M (at most {MAX_DOF}), got {len(text)} characters")
    try:
        if "-" in text:
            a, b = text.split("-", 1)
            lo, hi = int(a), int(b)
        else:
            lo = hi = int(text)
    except ValueError:
        raise GRMError(f"--dof must be N or N-M, got {text!r}") from None
    if lo < 1 or hi < lo:
        raise GRMError(f"--dof range {text!r} is empty or starts below 1")
    if hi > MAX_DOF:
        raise GRMError(f"--dof {hi} is beyond what this tool enumerates ({MAX_DOF})")
    return tuple(range(lo, hi + 1))


def unit_names(unit_set: str, kind: str) -> list[str]:
    if unit_set.startswith("derived"):
        from ..derive import derived_catalogue  # only for --units derived*: derive imports sympy

        us = [u for u in derived_catalogue(extended=unit_set.endswith("extended")) if u.kind == kind]
        catalogue.register(us)
        return [u.name for u in us]
    return [u.name for u in catalogue.units(extended=unit_set == "extended", kind=kind)]
