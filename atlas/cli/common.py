"""Options and output helpers shared by the commands."""
from __future__ import annotations

import json

import click

from ..api import read_grm  # noqa: F401 (the commands read GRM files through the API)


class Bounded(click.IntRange):
    """click.IntRange that reads at most 12 characters: int() of a 5000-digit argument fails with
    a traceback (or runs long), and click would echo all of it in its message."""

    MAX_CHARS = 12

    def convert(self, value, param, ctx):
        if isinstance(value, str) and len(value.strip()) > self.MAX_CHARS:
            self.fail(f"{value.strip()[:self.MAX_CHARS]!r}... ({len(value.strip())} characters) is not an integer "
                      f"in the range {self._describe_range()}", param, ctx)
        return super().convert(value, param, ctx)


class ShortText(click.ParamType):
    """Text of at most ``max_chars`` characters: a longer value is refused with its start only
    (atlas.exprs.shown), as --ratio's numbers are; the option's own parser and click would echo
    all of it (10,000 digits)."""

    name = "text"

    def __init__(self, max_chars: int):
        self.max_chars = max_chars

    def convert(self, value, param, ctx):
        if isinstance(value, str) and len(value) > self.max_chars:
            from ..exprs import shown

            self.fail(f"{shown(value)} is longer than {self.max_chars} characters", param, ctx)
        return value


def short_text(max_chars: int) -> ShortText:
    return ShortText(max_chars)


# the largest --limit: beyond it there is nothing to cut
MAX_LIMIT = 10**9


def bounded(lo: int, hi: int) -> Bounded:
    return Bounded(min=lo, max=hi)


def format_option(choices=("text", "json"), default=None):
    return click.option(
        "--format", "fmt", type=click.Choice(list(choices)), default=default or choices[0], show_default=True,
        help="Output format; json is for scripts.",
    )


def emit_json(obj) -> None:
    click.echo(json.dumps(obj, indent=2, sort_keys=False, ensure_ascii=False))
