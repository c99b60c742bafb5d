"""The JSON Schema of a GRM file (atlas/data/grm.schema.json, documented in docs/FORMAT.md).

The schema file is the single statement of the file's shape: `GRM.from_text` validates every
GRM file against it before building the model, and this module turns the first violation (in
document order) into one line that names the failing field, e.g.
``gear_pairs[2]: expected 2 link numbers [j, k], got 3 items``. The rules a JSON Schema cannot
state (spanning tree, contiguous axes, transfer vertices, counts) stay in atlas.canonical.
"""
from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources
from typing import Any

from .words import counted

SCHEMA_FILE = "grm.schema.json"
# Field order of the messages: the first violation in this order is the one reported.
_FIELD_ORDER = ("name", "primary", "inputs", "turning_pairs", "gear_pairs", "expected")


@lru_cache(maxsize=1)
def schema() -> dict:
    return json.loads((resources.files("atlas.data") / SCHEMA_FILE).read_text(encoding="utf-8"))


@lru_cache(maxsize=1)
def _validator():
    # Imported here: only commands that read a GRM file pay for jsonschema's import.
    from jsonschema import Draft202012Validator

    return Draft202012Validator(schema())


def first_error(obj: Any) -> str | None:
    """None when obj satisfies the schema, else one line naming the first failing field."""
    cut = _cut_long_lists(obj)
    errors = list(_validator().iter_errors(cut[0] if cut else obj))
    if not errors:
        return None
    err = min(errors, key=_order)
    if cut and err.validator == "maxItems" and len(err.absolute_path) == 1 and err.absolute_path[0] in cut[1]:
        field = err.absolute_path[0]
        return f"{field}: {_size_text(field, cut[1][field])}: more than the {MAX_LINKS} this tool analyses"
    return _describe(err)


MAX_LINKS = 200  # atlas.canonical.MAX_LINKS, which the schema's maxItems follow


def _size_text(field: str, n: int) -> str:
    return {"primary": f"{n} links on the primary chain", "inputs": f"{n} input links",
            "turning_pairs": f"{n} turning pairs, so {n + 1} links", "gear_pairs": f"{n} gear pairs"}.get(field, f"{n} items")


def _cut_long_lists(obj: Any):
    """(a copy of obj with each top-level list longer than its maxItems cut to one item more,
    their true lengths), or None if none is: the schema's walk checks every item before it gets
    to maxItems (7 s for a 200,000-entry primary list), and one item more still fails it."""
    if not isinstance(obj, dict):
        return None
    props = schema()["properties"]
    long = {k: len(v) for k, v in obj.items()
            if isinstance(v, list) and "maxItems" in props.get(k, {}) and len(v) > props[k]["maxItems"]}
    if not long:
        return None
    return {k: (v[:props[k]["maxItems"] + 1] if k in long else v) for k, v in obj.items()}, long


def _order(err):
    path = list(err.absolute_path)
    field = _FIELD_ORDER.index(path[0]) if path and path[0] in _FIELD_ORDER else (-1 if not path else len(_FIELD_ORDER))
    # Within a field, a wrong item type is reported before a repeated item.
    return (field, err.validator == "uniqueItems", tuple(p for p in path[1:] if isinstance(p, int)))


def where(path) -> str:
    """['turning_pairs', 1, 0] -> 'turning_pairs[1][0]'."""
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def kind(v: Any) -> str:
    kinds = {dict: "an object", list: "a list", str: "a string", bool: "a boolean", int: "an integer", float: "a number",
             type(None): "null"}
    return kinds.get(type(v), type(v).__name__)


def _got(v: Any) -> str:
    if v is None:
        return "got null"
    return f"got {kind(v)} {json.dumps(v, ensure_ascii=False)[:40]}"


def _fmt_item(v) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(repr(x) if isinstance(x, str) else json.dumps(x) for x in v) + "]"
    return json.dumps(v)


def _describe(err) -> str:
    defs = schema()["$defs"]
    path = list(err.absolute_path)
    at = where(path)
    v, kw, sub = err.instance, err.validator, err.schema
    if not path:
        if kw == "type":
            return f"expected a GRM JSON object, got {kind(v)}"
        if kw == "required":
            missing = next(k for k in err.validator_value if k not in v)
            return f"missing field '{missing}' (a GRM file needs primary, inputs, turning_pairs and gear_pairs)"
    if sub == defs["link"]:
        if kw == "type":
            return f"{at}: expected an integer link id, {_got(v)}"
        return f"{at}: link id {v} is out of range (|id| <= 10^9)"
    if sub == defs["axis"]:
        if isinstance(v, str):
            return f"{at}: axis label must have 1 to 64 characters, got {len(v)}"
        return f"{at}: expected an axis label (string or integer), {_got(v)}"
    if sub == defs["turning_pair"]:
        if kw == "type":
            return f"{at}: expected a list [pivot, link, axis], {_got(v)}"
        return f"{at}: expected [pivot, link, axis] (3 items), got {counted(len(v), 'item')}"
    if sub == defs["gear_pair"]:
        if kw == "type":
            return f"{at}: expected a list [j, k] of 2 link numbers, {_got(v)}"
        return f"{at}: expected 2 link numbers [j, k], got {counted(len(v), 'item')}"
    field = path[0] if len(path) == 1 else None
    if kw == "type" and field in ("primary", "inputs"):
        return f"{at}: expected a list of link ids, {_got(v)}"
    if kw == "type" and field in ("turning_pairs", "gear_pairs"):
        return f"{at}: expected a list of {field.replace('_', ' ')}, {_got(v)}"
    if kw == "type":
        return f"{at}: expected {'a string' if sub.get('type') == 'string' else 'an object'}, {_got(v)}"
    if kw == "minItems":
        need = {"primary": "the base and at least one more link", "inputs": "at least one input link",
                "turning_pairs": "at least one turning pair"}.get(field, f"at least {err.validator_value} items")
        return f"{at}: expected {need}, got {len(v)} item{'s' if len(v) != 1 else ''}"
    if kw == "uniqueItems":
        dup = _first_repeat(v)
        if dup is not None:
            i, j = dup
            what = {"primary": f"primary chain repeats link {v[i]}", "inputs": f"input link {v[i]} is repeated",
                    "turning_pairs": f"turning pair {_fmt_item(v[i])} is repeated",
                    "gear_pairs": f"gear pair {_fmt_item(v[i])} is repeated"}.get(field, f"{_fmt_item(v[i])} is repeated")
            return f"{at}[{i}]: {what} (as {at}[{j}])"
        return f"{at}: items are not unique"
    msg = " ".join(err.message.split())
    return f"{at or 'the document'}: {msg[:200]}"


def _first_repeat(seq: list):
    seen: dict[str, int] = {}
    for i, x in enumerate(seq):
        k = json.dumps(x, sort_keys=True)
        if k in seen:
            return i, seen[k]
        seen[k] = i
    return None
