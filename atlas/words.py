"""Counted nouns in messages: '1 gear pair', '2 gear pairs'."""
from __future__ import annotations


def counted(n: int, noun: str, plural: str | None = None) -> str:
    """``n`` and the noun, singular for one (the plural is noun + 's' unless given)."""
    return f"{n} {noun if n == 1 else plural or noun + 's'}"
