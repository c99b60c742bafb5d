"""The one output grammar of the commands that print records (sqlite-utils is the model):

``--format table|json|jsonl|csv|tsv`` and ``--fields a,b,c``. Every format has the same columns,
in the order of ``--fields`` (default: the command's default columns). Booleans are true/false in
every format; in table, csv and tsv a list is joined (each column says with what) and any other
nested value is compact JSON; json and jsonl keep the JSON values. json is one array with one
record per line, jsonl one record per line, keys in column order (``export`` sorts them: its
byte-identical format). Only click, csv and json are imported here: this module loads with ``--help``.
"""
from __future__ import annotations

import csv
import json
import sys
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence

import click

from ..model import GRMError
from ..words import counted

FORMATS = ("table", "json", "jsonl", "csv", "tsv")


@dataclass(frozen=True)
class Column:
    name: str
    get: Callable[[Any], Any]  # record -> its JSON value in this column
    join: str = " "  # how table/csv/tsv join a list of scalars
    flat: Callable[[Any], str] | None = None  # value -> text for table/csv/tsv, when the rules below do not fit

    def text(self, value) -> str:
        if self.flat is not None:
            return self.flat(value)
        if isinstance(value, list) and all(_scalar(x) for x in value):
            return self.join.join(scalar_text(x) for x in value)
        return scalar_text(value) if _scalar(value) else json.dumps(value, sort_keys=True, ensure_ascii=False)


def _scalar(v) -> bool:
    return v is None or isinstance(v, (bool, int, float, str))


def scalar_text(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):  # before int: bool is an int
        return "true" if v else "false"
    return str(v)


def field(name: str, join: str = " ", flat=None, key: str | None = None) -> Column:
    """A column read from a dict record's ``key`` (default: ``name``)."""
    k = key or name
    return Column(name, lambda rec: rec[k], join, flat)


class Schema:
    """The columns a command can print, and the ones it prints by default."""

    def __init__(self, columns: Sequence[Column], default: Sequence[str] | None = None, sort_keys: bool = False):
        self.columns = {c.name: c for c in columns}
        self.sort_keys = sort_keys  # json/jsonl keys sorted instead of in column order
        self.default = list(default) if default is not None else [c.name for c in columns]
        assert all(d in self.columns for d in self.default), self.default

    def select(self, fields: str | None) -> "Selection":
        """The columns of ``--fields a,b,c`` (None: the default ones); GRMError names an unknown field."""
        return Selection(self._names(fields), self.sort_keys)

    def _names(self, fields):
        if fields is None:
            return [self.columns[n] for n in self.default]
        names = [x.strip() for x in fields.split(",")]
        if not fields.strip() or any(not n for n in names):
            raise GRMError(f"--fields {fields!r}: write column names separated by commas (valid: {self.valid()})")
        unknown = [n for n in names if n not in self.columns]
        if unknown:
            plural = "s" if len(unknown) > 1 else ""
            raise GRMError(f"--fields: unknown field{plural} {', '.join(unknown)} (valid: {self.valid()})")
        seen = set()
        return [self.columns[n] for n in names if not (n in seen or seen.add(n))]

    def valid(self) -> str:
        return ", ".join(self.columns)

    def help(self) -> str:
        extra = [n for n in self.columns if n not in self.default]
        return (f"Columns to print, comma-separated (default: {', '.join(self.default)}"
                + (f"; also: {', '.join(extra)}" if extra else "") + ").")


class Selection(list):
    """The columns to write (a list of Column) and how json orders their keys."""

    def __init__(self, columns, sort_keys: bool = False):
        super().__init__(columns)
        self.sort_keys = sort_keys


def format_option(default: str = "table", extra: Sequence[str] = (), after: Sequence[str] = ()):
    """``--format``: the record formats, after any of the command's own (``extra``, e.g. 'text')
    and before formats that are not records (``after``, e.g. export's graph formats)."""
    choices = list(extra) + list(FORMATS) + list(after)
    return click.option(
        "--format", "fmt", type=click.Choice(choices), default=default, show_default=True,
        help="Output format: the record formats have the same columns; json for scripts.",
    )


def fields_option(schema: Schema):
    return click.option("--fields", "fields", default=None, metavar="A,B,...", help=schema.help())


class HeldOutput:
    """Text held back from ``out`` until the command has finished (``release``), so that a command
    stopped by Ctrl-C leaves no partial result on stdout. Past ``limit`` characters (a very large
    export) it writes what it holds and passes the rest through, so that memory stays bounded."""

    LIMIT = 64 * 1024 * 1024

    def __init__(self, out, limit: int | None = None):
        self.out, self.limit = out, self.LIMIT if limit is None else limit
        self.parts: list[str] | None = []
        self.size = 0

    def write(self, text: str) -> int:
        if self.parts is None:
            return self.out.write(text)
        self.parts.append(text)
        self.size += len(text)
        if self.size > self.limit:
            self._drain()
        return len(text)

    def _drain(self) -> None:
        parts, self.parts = self.parts, None
        self.out.write("".join(parts))

    def flush(self) -> None:  # held text is flushed by release()
        if self.parts is None:
            self.out.flush()

    def release(self) -> None:
        if self.parts is not None:
            self._drain()
        self.out.flush()


def write_records(records: Iterable, columns: Sequence[Column], fmt: str, out=None,
                  footer: Sequence[str] | None = None) -> int:
    """Write the records in ``fmt``; returns how many. json, jsonl, csv and tsv stream (one record
    in memory, the text held until the end, see HeldOutput); table reads them all to size its
    columns. ``footer``: a last table row (a total)."""
    held = HeldOutput(out or sys.stdout)
    n = _write_records(records, columns, fmt, held, footer)
    held.release()
    return n


def _write_records(records, columns, fmt, out, footer) -> int:
    n = 0
    if fmt in ("json", "jsonl"):
        first = True
        if fmt == "json":
            out.write("[")
        for rec in records:
            obj = {c.name: c.get(rec) for c in columns}
            line = json.dumps(obj, sort_keys=getattr(columns, "sort_keys", False), ensure_ascii=False)
            if fmt == "json":
                out.write(("\n" if first else ",\n") + line)
            else:
                out.write(line + "\n")
            first = False
            n += 1
        if fmt == "json":
            out.write("]\n" if first else "\n]\n")
    elif fmt in ("csv", "tsv"):
        w = csv.writer(out, lineterminator="\n", delimiter="," if fmt == "csv" else "\t")
        w.writerow([c.name for c in columns])
        for rec in records:
            w.writerow([c.text(c.get(rec)) for c in columns])
            n += 1
    elif fmt == "table":
        rows, numeric = [], [True] * len(columns)
        for rec in records:
            vals = [c.get(rec) for c in columns]
            for i, v in enumerate(vals):
                numeric[i] = numeric[i] and isinstance(v, int) and not isinstance(v, bool)
            rows.append([c.text(v) for c, v in zip(columns, vals)])
        n = len(rows)
        out.write(table_text([c.name for c in columns], rows + ([list(footer)] if footer and rows else []), numeric))
    else:  # pragma: no cover - click.Choice keeps other values out
        raise GRMError(f"--format {fmt}: not a record format ({'|'.join(FORMATS)})")
    out.flush()
    return n


def table_text(head: Sequence[str], rows: Sequence[Sequence[str]], numeric: Sequence[bool]) -> str:
    """A plain-text table: header, a rule of dashes, rows; numbers right-aligned."""
    w = [max([len(h)] + [len(r[i]) for r in rows]) for i, h in enumerate(head)]

    def line(cells):
        return "  ".join(x.rjust(w[i]) if numeric[i] else x.ljust(w[i]) for i, x in enumerate(cells)).rstrip() + "\n"

    return line(head) + line(["-" * x for x in w]) + "".join(line(r) for r in rows)


def n_of_m(shown: int, total: int, noun: str) -> str:
    """'5 of 144 GRMs' when a limit cut the list, else '144 GRMs' ('1 GRM'); ``noun`` singular."""
    return f"{shown} of {counted(total, noun)}" if shown < total else counted(total, noun)
