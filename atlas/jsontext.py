"""The JSON text of the atlas's stored values: sorted keys, no spaces (one text per value, so
that a digest of it identifies the value)."""
from __future__ import annotations

import json

import orjson


def dumps(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def record_dumps(obj) -> str:
    """dumps(obj) for the JSON of an enumerated record (graph, decomposition, jump-over: strings,
    string keys, integers, booleans, null, no floats), the same text about 8 times faster
    (orjson: a third of the write time was json's encoder). orjson writes other characters than
    ASCII, and DEL, as they are where json escapes them, refuses non-string keys and integers beyond 64
    bits, and prints floats its own way: the first two fall back to json here; the enumerator
    makes no floats."""
    try:
        b = orjson.dumps(obj, option=orjson.OPT_SORT_KEYS)
    except TypeError:  # (orjson.JSONEncodeError is a TypeError)
        return dumps(obj)
    # json escapes DEL (0x7f) too, though it is ASCII
    return b.decode() if b.isascii() and b"\x7f" not in b else dumps(obj)
