"""The graph model of a geared robot manipulator (docs/THEORY.md section 1) and its JSON form
(docs/FORMAT.md; the JSON Schema atlas/data/grm.schema.json).

A GRM is links (integers), a primary chain from the base to the end-effector, the input links
(one per actuator, in column order), turning pairs ``[pivot, link, axis]`` (thin edges) and gear
pairs ``[j, k]`` (heavy edges; the pair ``[j, k]`` carries the ratio symbol ``e_k_j``).

A GRM file is validated against the JSON Schema first (atlas.schema); this module then checks
the types the schema cannot pin down (1.0 is no link id); the structural rules (spanning tree,
contiguous axes, transfer vertices, counts) live in :mod:`atlas.canonical`, which raises the same error class.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

from .schema import first_error, kind as _kind


class GRMError(ValueError):
    """Invalid input: the message is one line that names the offending link, edge or field.
    The Python API's one exception class, public as ``atlas.AtlasError`` (docs/API.md)."""


@dataclass(frozen=True)
class GRM:
    primary: tuple[int, ...]
    inputs: tuple[int, ...]
    turning_pairs: tuple[tuple[int, int, str], ...]
    gear_pairs: tuple[tuple[int, int], ...]
    name: str = ""
    extra: dict = field(default_factory=dict, compare=False, hash=False, repr=False)

    @property
    def base(self) -> int:
        return self.primary[0]

    @property
    def end_effector(self) -> int:
        return self.primary[-1]

    @property
    def dof(self) -> int:
        return len(self.primary) - 1

    @property
    def links(self) -> tuple[int, ...]:
        seen = set(self.primary) | set(self.inputs)
        for a, b, _ in self.turning_pairs:
            seen.update((a, b))
        for a, b in self.gear_pairs:
            seen.update((a, b))
        return tuple(sorted(seen))

    @property
    def n_links(self) -> int:
        return len(self.links)

    def to_json(self) -> dict:
        out: dict[str, Any] = {}
        if self.name:
            out["name"] = self.name
        out["primary"] = list(self.primary)
        out["inputs"] = list(self.inputs)
        out["turning_pairs"] = [[a, b, lab] for a, b, lab in self.turning_pairs]
        out["gear_pairs"] = [[a, b] for a, b in self.gear_pairs]
        return out

    @classmethod
    def from_json(cls, obj: Any) -> "GRM":
        if not isinstance(obj, dict):
            raise GRMError(f"a GRM must be a JSON object, got {_kind(obj)}")
        for key in ("primary", "inputs", "turning_pairs", "gear_pairs"):
            if key not in obj:
                raise GRMError(f"missing field '{key}'")
        primary = tuple(_link(v, f"primary[{i}]") for i, v in enumerate(_list(obj["primary"], "primary")))
        if len(primary) < 2:
            raise GRMError("'primary' must list the base and at least one more link")
        inputs = tuple(_link(v, f"inputs[{i}]") for i, v in enumerate(_list(obj["inputs"], "inputs")))
        thin = []
        for i, e in enumerate(_list(obj["turning_pairs"], "turning_pairs")):
            where = f"turning_pairs[{i}]"
            e = _list(e, where)
            if len(e) != 3:
                raise GRMError(f"{where} must be [pivot, link, axis], got {len(e)} items")
            a, b = _link(e[0], f"{where}[0]"), _link(e[1], f"{where}[1]")
            thin.append((a, b, _label(e[2], f"{where}[2]")))
        gears = []
        for i, e in enumerate(_list(obj["gear_pairs"], "gear_pairs")):
            where = f"gear_pairs[{i}]"
            e = _list(e, where)
            if len(e) != 2:
                raise GRMError(f"{where} must be [j, k], got {len(e)} items")
            gears.append((_link(e[0], f"{where}[0]"), _link(e[1], f"{where}[1]")))
        name = obj.get("name", "")
        if not isinstance(name, str):
            raise GRMError(f"'name' must be a string, got {_kind(name)}")
        extra = {k: v for k, v in obj.items() if k not in ("name", "primary", "inputs", "turning_pairs", "gear_pairs")}
        return cls(primary, inputs, tuple(thin), tuple(gears), name, extra)

    @classmethod
    def from_text(cls, text: str, source: str = "input") -> "GRM":
        if not text.strip():
            raise GRMError(f"{source}: empty input, expected a GRM JSON object")
        try:
            obj = json.loads(text, parse_int=_bounded_int, object_pairs_hook=_unique_keys)
        except GRMError as exc:  # from _bounded_int or _unique_keys
            raise GRMError(f"{source}: {exc}") from None
        except json.JSONDecodeError as exc:
            raise GRMError(f"{source}: malformed JSON at line {exc.lineno} column {exc.colno}: {exc.msg}") from None
        except RecursionError:
            raise GRMError(f"{source}: JSON nested too deeply") from None
        except ValueError as exc:  # an integer of more than 4300 digits
            raise GRMError(f"{source}: unreadable number in the JSON ({str(exc).split(':')[0]})") from None
        where = _lone_surrogate(obj)
        if where is not None:
            raise GRMError(f"{source}: {where} holds a lone surrogate escape (\\ud800-\\udfff), which is not text")
        problem = first_error(obj)
        if problem is not None:
            raise GRMError(f"{source}: {problem}")
        try:
            return cls.from_json(obj)
        except GRMError as exc:
            raise GRMError(f"{source}: {exc}") from None

    def relabel(self, links: dict[int, int] | None = None, labels: dict[str, str] | None = None) -> "GRM":
        """The same mechanism with links and/or axis labels renamed."""
        lm = (lambda v: links.get(v, v)) if links else (lambda v: v)
        am = (lambda s: labels.get(s, s)) if labels else (lambda s: s)
        return GRM(
            tuple(lm(v) for v in self.primary),
            tuple(lm(v) for v in self.inputs),
            tuple((lm(a), lm(b), am(s)) for a, b, s in self.turning_pairs),
            tuple((lm(a), lm(b)) for a, b in self.gear_pairs),
            self.name,
        )


def _unique_keys(pairs) -> dict:
    """json.loads' object_pairs_hook: a key given twice is refused (json keeps the last silently)."""
    out = {}
    for k, v in pairs:
        if k in out:
            raise GRMError(f"key {k!r} appears twice in one JSON object")
        out[k] = v
    return out


def _lone_surrogate(obj, path: str = "the JSON") -> str | None:
    """Where a string of the JSON holds a lone surrogate ('\\ud800' is valid JSON but no text:
    printing or encoding it fails), else None."""
    if isinstance(obj, str):
        return path if any("\ud800" <= ch <= "\udfff" for ch in obj) else None
    if isinstance(obj, dict):
        for k, v in obj.items():
            if _lone_surrogate(k) is not None:
                return f"a key of {path}"
            found = _lone_surrogate(v, f"{path}[{k!r}]" if path != "the JSON" else f"{k!r}")
            if found is not None:
                return found
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            found = _lone_surrogate(v, f"{path}[{i}]")
            if found is not None:
                return found
    return None


MAX_INT_DIGITS = 40


def _bounded_int(text: str) -> int:
    """json.loads' parse_int: int() of more than 4300 digits raises ValueError (a traceback)."""
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise GRMError(f"an integer with {len(text.lstrip('-'))} digits in the JSON (at most {MAX_INT_DIGITS}); "
                       "link ids are small integers")
    return int(text)


def _list(v: Any, where: str) -> list:
    if not isinstance(v, list):
        raise GRMError(f"'{where}' must be a list, got {_kind(v)}")
    return v


def _link(v: Any, where: str) -> int:
    # bool is an int subclass in Python; a link id of `true` is a mistake, not link 1.
    if isinstance(v, bool) or not isinstance(v, int):
        raise GRMError(f"{where} must be an integer link id, got {_kind(v)} {json.dumps(v)[:40]}")
    if abs(v) > 10**9:
        raise GRMError(f"{where}: link id {v} is out of range (|id| <= 10^9)")
    return v


def _label(v: Any, where: str) -> str:
    if isinstance(v, bool) or not isinstance(v, (str, int)):
        raise GRMError(f"{where} must be an axis label (string or integer), got {_kind(v)}")
    s = str(v)
    if not s or len(s) > 64:
        raise GRMError(f"{where}: axis label must have 1 to 64 characters")
    return s


def example_names() -> list[str]:
    return sorted(p.name[:-5] for p in resources.files("atlas.data.examples").iterdir() if p.name.endswith(".json"))


def load_example(name: str) -> GRM:
    """One of the paper's GRMs shipped with the package: 'fig1' or 'fig3'."""
    path = resources.files("atlas.data.examples") / f"{name}.json"
    if not path.is_file():
        raise GRMError(f"no shipped example '{name}' (have: {', '.join(example_names())})")
    return GRM.from_text(path.read_text(), source=name)
