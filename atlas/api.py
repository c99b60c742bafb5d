"""The Python API (docs/API.md): open an atlas, filter it, take a GRM's structure matrix as a sympy
``Matrix``, evaluate it, design by pattern and design gear trains, build an atlas.

The command line is a thin layer over these functions: ``grm-atlas list`` is
:meth:`Atlas.query` of :func:`filters`, ``show`` is ``Atlas[key]``, ``analyze`` is
:func:`analyze`, ``design`` is :func:`design`, ``evaluate`` is :meth:`GRM.evaluate`, ``enumerate``
is :class:`Enumeration` and ``gears`` is :func:`atlas.gears.run.run`, which :func:`gears` calls.
Every invalid input raises :class:`AtlasError` with the command's one-line message.

Importing this module is light: sympy, SQLAlchemy, networkx and the enumerator are imported when
first used.
"""
from __future__ import annotations

import json
import os
import time
from typing import TYPE_CHECKING, Any, Callable, Iterable, Iterator, Mapping, Sequence, Union

from . import model as _model
from .model import GRMError

if TYPE_CHECKING:
    import networkx
    import sympy

    from .enumerate import GRMRecord, Params
    from .pattern import Pattern
    from .store.atlas import Filters
    from .store.db import Store

    PathLike = Union[str, os.PathLike[str]]
    GRMLike = Union["GRM", _model.GRM, Mapping[str, Any], PathLike]

#: The one exception class of the API (and of the command line): invalid input, a database that
#: cannot be used, a request with no result. Its message is the command's one line.
AtlasError = GRMError

MAX_LINKS = 1000  # the list filters' bound (enumerate goes to 40)
MAX_LIMIT = 10**9
SAME_PATTERN_LIMIT = 200  # keys of the same pattern that analyze lists; the count is of all of them


# ------------------------------------------------------------------ JSON records as objects


class Record:
    """A JSON object read through attributes: ``r.key`` is ``r["key"]``; nested objects are
    Records too, lists stay lists. ``to_json()`` gives the JSON object back."""

    __slots__ = ("_data",)

    def __init__(self, data: Mapping[str, Any]):
        object.__setattr__(self, "_data", dict(data))

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):  # (copy and pickle probe these before _data is set)
            raise AttributeError(name)
        try:
            return _wrap(self._data[name])
        except KeyError:
            raise AttributeError(f"{type(self).__name__} has no field {name!r} (fields: {', '.join(self._data)})") from None

    def __setattr__(self, name, value):
        raise AttributeError(f"{type(self).__name__} is read-only")

    def __getitem__(self, name: str) -> Any:
        return _wrap(self._data[name])

    def __contains__(self, name: object) -> bool:
        return name in self._data

    def __dir__(self):
        return sorted(set(super().__dir__()) | set(self._data))

    def __reduce__(self):
        return (Record, (self._data,))

    def fields(self) -> list[str]:
        return list(self._data)

    def to_json(self) -> dict:
        return json.loads(json.dumps(self._data))

    def __eq__(self, other):
        return isinstance(other, Record) and self._data == other._data

    __hash__ = None

    def __repr__(self):
        inner = ", ".join(f"{k}={v!r}" for k, v in list(self._data.items())[:6])
        return f"{type(self).__name__}({inner}{', ...' if len(self._data) > 6 else ''})"


def _wrap(v):
    if isinstance(v, dict):
        return Record(v)
    if isinstance(v, list):
        return [_wrap(x) for x in v]
    return v


# ------------------------------------------------------------------ GRMs


def read_grm(path: str) -> _model.GRM:
    """A GRM from a JSON file, or from stdin when path is '-'."""
    import sys

    if path == "-":
        text = sys.stdin.read()
        source = "stdin"
    else:
        try:
            with open(path, encoding="utf-8") as fh:
                text = fh.read(10_000_001)
        except FileNotFoundError:
            raise GRMError(f"no such file: {path}") from None
        except IsADirectoryError:
            raise GRMError(f"{path} is a directory, not a GRM JSON file") from None
        except UnicodeDecodeError:
            raise GRMError(f"{path} is not UTF-8 text") from None
        except OSError as exc:
            raise GRMError(f"cannot read {path}: {exc.strerror}") from None
        source = path
    if len(text) > 10_000_000:
        raise GRMError(f"{source}: more than 10 MB; not a GRM this tool analyses")
    return _model.GRM.from_text(text, source=source)


class GRM:
    """A geared robot manipulator: its graph, and (computed on first use, or read from the atlas)
    its key, structure matrix, jump-over conditions and decompositions into units.

    A GRM from an atlas is in the canonical numbering and carries its stored record; one loaded
    from a file keeps the file's numbering. ``model`` is the plain graph (:class:`atlas.model.GRM`)."""

    def __init__(self, graph: _model.GRM | None = None, *, record: GRMRecord | None = None, label: str | None = None):
        if graph is None and record is None:
            raise GRMError("a GRM needs a graph or an atlas record")
        self._model = graph
        self._record = record
        self._label = label
        self._cache: dict[str, Any] = {}

    @classmethod
    def from_record(cls, record: GRMRecord) -> "GRM":
        return cls(record=record, label=record.key)

    # -- the graph

    @property
    def model(self) -> _model.GRM:
        if self._model is None:
            self._model = _model.GRM.from_json(self._record.graph)
        return self._model

    @property
    def record(self) -> GRMRecord | None:
        """The stored atlas record (atlas.enumerate.GRMRecord), None for a GRM not read from an atlas."""
        return self._record

    @property
    def label(self) -> str:
        """How messages name it: the key for an atlas GRM, the file (or name) for a loaded one."""
        return self._label or self.model.name or "GRM"

    @property
    def name(self) -> str:
        return self.model.name

    @property
    def dof(self) -> int:
        return self._record.dof if self._record is not None else self.model.dof

    @property
    def primary(self) -> tuple[int, ...]:
        """The primary chain, base first, end-effector last."""
        return self.model.primary

    @property
    def inputs(self) -> tuple[int, ...]:
        """The input links, one per actuator, in the structure matrix's column order."""
        return self.model.inputs

    @property
    def turning_pairs(self) -> tuple[tuple[int, int, str], ...]:
        return self.model.turning_pairs

    @property
    def gear_pairs(self) -> tuple[tuple[int, int], ...]:
        return self.model.gear_pairs

    @property
    def links(self) -> tuple[int, ...]:
        """The link ids, in increasing order (``n_links`` is how many)."""
        return self.model.links

    @property
    def n_links(self) -> int:
        return self._record.links if self._record is not None else self.model.n_links

    @property
    def graph(self) -> "networkx.Graph":
        """The graph as networkx sees it (atlas.interchange.to_networkx): links are nodes with a
        ``role``; turning pairs edges of ``kind="turning"`` with their ``axis``, gear pairs of
        ``kind="gear"`` with their ``ratio`` symbol."""
        from .interchange import to_networkx

        return to_networkx(self.model, self.key)

    # -- derived

    def _structure(self):
        if "st" not in self._cache:
            from .canonical import analyse

            self._cache["st"] = analyse(self.model)
        return self._cache["st"]

    @property
    def key(self) -> str:
        """The canonical key (the same for every numbering of the same mechanism)."""
        if self._record is not None:
            return self._record.key
        if "key" not in self._cache:
            from .canonical import canonicalize

            self._cache["key"] = canonicalize(self._structure()).key
        return self._cache["key"]

    @property
    def ratio_names(self) -> tuple[str, ...]:
        """The gear-ratio symbols ``e_k_j``, one per gear pair, in the pairs' order."""
        from .exprs import ratio_name

        return tuple(ratio_name(j, k) for j, k in self.gear_pairs)

    @property
    def symbols(self) -> dict[str, "sympy.Symbol"]:
        """The sympy symbols of the gear ratios, by name (those ``A`` is written in)."""
        from .exprs import symbol

        return {nm: symbol(nm) for nm in self.ratio_names}

    @property
    def A(self) -> "sympy.Matrix":
        """The structure matrix (rows joints, columns inputs) as a sympy Matrix in the ratio
        symbols: the stored one for an atlas GRM, Tsai's solution for a loaded one."""
        if "A" not in self._cache:
            import sympy

            if self._record is not None:
                from .exprs import parse

                allowed = set(self.ratio_names)
                self._cache["A"] = sympy.Matrix([[parse(x, allowed) for x in row] for row in self._record.structure_matrix])
            else:
                from .kinematics import check_solvable, tsai_matrix

                st = self._structure()
                check_solvable(st)
                self._cache["A"] = tsai_matrix(st)
        return self._cache["A"]

    @property
    def structure_matrix(self) -> list[list[str]]:
        """The structure matrix as text, in the canonical form the atlas stores."""
        if self._record is not None:
            return [list(r) for r in self._record.structure_matrix]
        from .analysis import matrix_text

        return matrix_text(self.A)

    @property
    def pattern(self) -> str:
        """'x' for a non-zero entry, '0' for a zero one, rows joined by ' / '."""
        from .analysis import pattern_of

        return pattern_of(self.structure_matrix)

    @property
    def jump_overs(self) -> list[Record]:
        """The jump-over conditions (as ``show --format json`` gives them): joint, input,
        condition, side_conditions, entry, ratio, later_joints."""
        if self._record is not None:
            return [Record(j) for j in self._record.jump_over]
        return [Record(j.to_json()) for j in self._jump_over_objects()]

    def _jump_over_objects(self):
        if "jo" not in self._cache:
            from .jumpover import find_jump_overs

            self._cache["jo"] = find_jump_overs(self.A, list(self.inputs))
        return self._cache["jo"]

    @property
    def decompositions(self) -> list[Record]:
        """The decompositions into units: the stored ones of an atlas GRM (with ``text``), the
        analysis's of a loaded one (with ``describe``)."""
        if self._record is not None:
            return [Record(d) for d in self._record.decompositions]
        return [Record(d) for d in self.analyze()["decompositions"]]

    @property
    def jointed(self) -> bool:
        if self._record is not None:
            return self._record.jointed
        return not any(d["all_disjointed"] for d in self.analyze()["decompositions"])

    @property
    def jump_over_capable(self) -> bool:
        return bool(self.jump_overs)

    def analyze(self, extended: bool = True) -> dict:
        """The analysis report of ``grm-atlas analyze --format json`` (as a dict)."""
        k = ("analysis", extended)
        if k not in self._cache:
            from .analysis import analyse_grm

            self._cache[k] = analyse_grm(self.model, extended=extended)
        return self._cache[k]

    def evaluate(self, ratios: Mapping[str, object], torque: str | Sequence[object] | None = None) -> "Evaluation":
        """The exact structure matrix at the given gear ratios (name -> '3/2', 3, Fraction(3, 2)),
        with ``tau = A xi`` for the actuator torques ``torque`` and whether each jump-over
        condition holds: ``grm-atlas evaluate``."""
        from .exprs import parse_number, shown
        from .jumpover import condition_holds, evaluate, torques

        M, inputs, label = self.A, list(self.inputs), self.label
        known = set(self.ratio_names)
        unknown = sorted(k for k in ratios if k not in known)
        if unknown:
            names = ", ".join(u if len(u) <= 24 else shown(u) for u in unknown)
            raise GRMError(f"unknown gear ratio{'s' if len(unknown) > 1 else ''} for {label}: {names} (it has {', '.join(sorted(known))})")
        given = {k: (parse_number(v, f"--ratio {k}") if isinstance(v, str) else v) for k, v in ratios.items()}
        num = evaluate(M, given, known=known, inputs=inputs)
        tau = None
        if torque is not None:
            parts = torque.split(",") if isinstance(torque, str) else list(torque)
            if len(parts) != len(inputs):
                from .words import counted

                raise GRMError(f"--torque needs {counted(len(inputs), 'value')} (one per input {inputs}), got {len(parts)}")
            tau = torques(num, [parse_number(t, f"--torque of input {i}") if isinstance(t, str) else t for t, i in zip(parts, inputs)])
        holds = []
        for j in self._jump_over_objects():
            try:
                h = condition_holds(j, given)
            except GRMError:
                h = False
            holds.append({"joint": j.joint, "input": j.input, "condition": j.condition, "holds": h})
        return Evaluation({
            "target": label,
            "inputs": inputs,
            "structure_matrix": [[_fr(x) for x in row] for row in num],
            "torques": [_fr(x) for x in tau] if tau is not None else None,
            "jump_over": holds,
        })

    # -- output

    def draw(self, title: str | None = None) -> str:
        """The drawing in the paper's style as SVG text (atlas.draw.svg_text)."""
        from .draw import svg_text

        return svg_text(self.model, title=title)

    def _repr_svg_(self) -> str:
        return self.draw()

    def to_json(self) -> dict:
        """The GRM file form (docs/FORMAT.md): what :func:`load_grm` and ``grm-atlas analyze`` read."""
        return self.model.to_json()

    def __repr__(self):
        return f"<GRM {self.key}: {self.dof} DOF, {self.n_links} links>"


def _fr(x) -> str:
    return str(x.numerator) if x.denominator == 1 else f"{x.numerator}/{x.denominator}"


class Evaluation(Record):
    """The fields of ``grm-atlas evaluate --format json``; ``matrix`` is the exact matrix as a
    sympy Matrix of rationals."""

    __slots__ = ()

    def __reduce__(self):
        return (Evaluation, (self._data,))

    @property
    def matrix(self) -> "sympy.Matrix":
        import sympy

        return sympy.Matrix([[sympy.Rational(x) for x in row] for row in self._data["structure_matrix"]])


def load_grm(path_or_dict: GRMLike) -> GRM:
    """A GRM from a JSON file (docs/FORMAT.md; '-' reads stdin), a dict of that form, or an
    :class:`atlas.model.GRM`; validated as ``grm-atlas analyze`` validates a file."""
    if isinstance(path_or_dict, GRM):
        return path_or_dict
    if isinstance(path_or_dict, _model.GRM):
        return GRM(path_or_dict)
    if isinstance(path_or_dict, Mapping):
        try:
            text = json.dumps(dict(path_or_dict))
        except (TypeError, ValueError) as exc:
            raise GRMError(f"a GRM must be JSON data: {exc}") from None
        g = _model.GRM.from_text(text, source=str(path_or_dict.get("name") or "GRM"))
        return GRM(g, label=g.name or None)
    if isinstance(path_or_dict, (str, os.PathLike)):
        p = os.fspath(path_or_dict)
        return GRM(read_grm(p), label=p)
    raise GRMError(f"load_grm takes a file path or a dict, got {type(path_or_dict).__name__}")


def example(name: str) -> GRM:
    """One of the paper's GRMs shipped with the package: 'fig1' or 'fig3'."""
    return GRM(_model.load_example(name), label=name)


# ------------------------------------------------------------------ the atlas


def _int_option(v, name: str, lo: int, hi: int) -> int | None:
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise GRMError(f"{name} must be an integer from {lo} to {hi}, got {v!r}")
    return v


def _dof_option(dof: int | str | Sequence[int] | None) -> tuple[int, ...] | None:
    """dof as ``grm-atlas`` takes it ('3', '2-3'), or an int, or several ints."""
    from .enumerate import parse_dof

    if dof is None:
        return None
    if isinstance(dof, str):
        return parse_dof(dof)
    if isinstance(dof, int) and not isinstance(dof, bool):
        return parse_dof(str(dof))
    if isinstance(dof, Iterable):
        out = set()
        for d in dof:
            if isinstance(d, bool) or not isinstance(d, int):
                raise GRMError(f"--dof: {d!r} is not a number of degrees of freedom")
            out.update(parse_dof(str(d)))
        if not out:
            raise GRMError("--dof: no degrees of freedom given")
        return tuple(sorted(out))
    raise GRMError(f"--dof: {dof!r} is not a number of degrees of freedom")


def filters(dof: int | str | Sequence[int] | None = None, links: int | None = None, max_links: int | None = None, unit: str | None = None,
            jointed: bool | None = None, jump_over: bool | None = None, pattern: "str | Pattern | None" = None,
            limit: int | None = None, check_unit: bool = True) -> "Filters":
    """The filters of ``grm-atlas list`` (atlas.store.atlas.Filters), checked as the command checks them.
    ``check_unit=False`` leaves the unit name to be checked once the atlas is open (an atlas of a
    derived unit set registers its own units, such as JU-d1, when it is opened)."""
    from .pattern import Pattern, parse_pattern
    from .store import atlas as A

    # `is not None`: an empty value given on the command line is an error, not "no filter"
    dofs = _dof_option(dof)
    links = _int_option(links, "--links", 1, MAX_LINKS)
    max_links = _int_option(max_links, "--max-links", 1, MAX_LINKS)
    limit = _int_option(limit, "--limit", 1, MAX_LIMIT)
    pat = pattern if isinstance(pattern, Pattern) else (parse_pattern(pattern) if pattern is not None else None)
    if pat is not None and dofs and pat.dof not in dofs:
        from .words import counted

        raise GRMError(f"--pattern has {counted(pat.dof, 'row')} but --dof is {dof}")
    if unit is not None and check_unit:
        from . import units as catalogue

        catalogue.get(unit)  # unknown unit name: a clear error
    for name, v in (("--jointed", jointed), ("--jump-over", jump_over)):
        if v is not None and not isinstance(v, bool):
            raise GRMError(f"{name} must be True, False or None, got {v!r}")
    return A.Filters(dofs, links, max_links, unit, jointed, jump_over, pat, limit)


class Atlas:
    """An open atlas database (SQLite file or SQLAlchemy URL). Use it as a context manager, or
    call ``close()``. Read-only unless opened with ``writable=True``."""

    def __init__(self, store: "Store", writable: bool = False):
        self.store = store
        self.writable = writable

    @property
    def url(self) -> str:
        from .store.db import describe_url

        return describe_url(self.store.url)

    def close(self) -> None:
        self.store.close()

    def __enter__(self) -> "Atlas":
        return self

    def __exit__(self, *exc) -> bool:
        self.close()
        return False

    def __repr__(self):
        return f"<Atlas {self.url}{'' if self.writable else ' (read-only)'}>"

    def incomplete_warning(self) -> str | None:
        """The warning the commands print when the atlas holds an interrupted (or running) run."""
        from .store import atlas as A

        return A.incomplete_warning(self.store)

    def counts(self) -> list[dict]:
        """GRMs per DOF and number of links: ``grm-atlas counts --format json``."""
        from .store import atlas as A

        return A.counts(self.store)

    def query(self, f: "Filters") -> Iterator[GRM]:
        """The GRMs that pass the filters, lazily, in the order of ``grm-atlas list``."""
        from .store import atlas as A

        for row in A.query(self.store, f):
            yield GRM.from_record(A.row_to_record(row))

    def grms(self, dof: int | str | Sequence[int] | None = None, links: int | None = None, max_links: int | None = None, unit: str | None = None,
             jointed: bool | None = None, jump_over: bool | None = None, pattern: "str | Pattern | None" = None,
             limit: int | None = None) -> Iterator[GRM]:
        """The GRMs that pass the filters of ``grm-atlas list`` (same options, same order, lazily)."""
        return self.query(filters(dof, links, max_links, unit, jointed, jump_over, pattern, limit))

    def count(self, f: "Filters | None" = None) -> int:
        """How many GRMs pass the filters (ignoring their limit)."""
        from .store import atlas as A

        return A.count(self.store, f if f is not None else A.Filters())

    def __len__(self) -> int:
        return self.count()

    def __iter__(self) -> Iterator[GRM]:
        return self.grms()

    def __getitem__(self, key_or_prefix: str) -> GRM:
        """The GRM whose key starts with this (unique) prefix."""
        from .store import atlas as A

        if not isinstance(key_or_prefix, str):
            raise GRMError(f"an atlas is indexed by a key (prefix), got {type(key_or_prefix).__name__}")
        return GRM.from_record(A.by_prefix(self.store, key_or_prefix))

    def __contains__(self, key: object) -> bool:
        from .store import atlas as A

        return isinstance(key, str) and A.find_key(self.store, key) is not None

    def design(self, pattern: "str | Pattern", max_links: int | None = None, dof: int | None = None,
               limit: int | None = None) -> "Designs":
        """:func:`design` on this atlas."""
        return design(pattern, max_links=max_links, dof=dof, limit=limit, db=self)


def open_atlas(url_or_path: PathLike | None = None, writable: bool = False) -> Atlas:
    """Open the atlas at an SQLite path or SQLAlchemy URL (default: $ATLAS_DB, else
    db/atlas.sqlite, as the command line). Read-only unless ``writable=True``, which also creates
    it when missing."""
    from .store.db import open_store

    db = os.fspath(url_or_path) if url_or_path is not None else None
    store = open_store(db, create=writable)
    if not writable:
        _read_only(store)
    return Atlas(store, writable)


def _read_only(store: "Store") -> None:
    """Every later connection of the store refuses to write (the open itself may have migrated
    an old schema, as any read command does)."""
    from sqlalchemy import event

    eng = store.engine
    if eng.dialect.name == "sqlite":
        stmt = "PRAGMA query_only = ON"
    elif eng.dialect.name == "postgresql":
        stmt = "SET SESSION CHARACTERISTICS AS TRANSACTION READ ONLY"
    else:
        return

    @event.listens_for(eng, "connect")
    def _connect(dbapi_conn, _):
        cur = dbapi_conn.cursor()
        cur.execute(stmt)
        cur.close()

    eng.dispose()  # connections opened before the listener


def _atlas_of(db: "PathLike | Atlas | None") -> tuple[Atlas, bool]:
    """(the atlas, whether the caller opened it and must close it)."""
    if isinstance(db, Atlas):
        return db, False
    return open_atlas(db), True


# ------------------------------------------------------------------ analyze, design, gears


def analyze(grm: GRMLike, extended: bool = True, db: "PathLike | Atlas | None" = None,
            same_pattern_limit: int | None = None) -> Record:
    """The analysis of ``grm-atlas analyze --format json``: validation, canonical form, key,
    decompositions, structure matrix unit by unit and by Tsai's method, torques, jump-over; with
    ``db`` also its place in that atlas (``atlas``: in_atlas, atlas_key, same_pattern, ...)."""
    g = load_grm(grm)
    rep = dict(g.analyze(extended=extended))
    if db is not None:
        rep["atlas"] = _atlas_place(rep, db, SAME_PATTERN_LIMIT if same_pattern_limit is None else same_pattern_limit)
    return Record(rep)


def _atlas_place(rep: dict, db, limit: int) -> dict:
    """Whether the GRM is in the atlas, and the atlas GRMs with the same pattern (the first
    ``limit`` keys, and how many there are)."""
    from .pattern import parse_pattern
    from .store import atlas as A

    at, own = _atlas_of(db)
    try:
        rec = A.find_key(at.store, rep["key"])
        f = A.Filters(dof=(rep["dof"],), pattern=parse_pattern(rep["pattern"]), limit=limit)
        same = [r.key for r in A.query(at.store, f)]
        total = len(same) if len(same) < limit else A.count(at.store, f)
    finally:
        if own:
            at.close()
    return {"in_atlas": rec is not None, "atlas_key": rec.key if rec else None, "same_pattern": same,
            "same_pattern_total": total}


class _RecordOf(Record):
    """The Record of an object's ``to_json()``, the object kept."""

    __slots__ = ("_source",)

    def __init__(self, source):
        super().__init__(source.to_json())
        object.__setattr__(self, "_source", source)

    def __reduce__(self):
        return (type(self), (self._source,))


class DesignMatch(_RecordOf):
    """One GRM that realises the pattern: the fields of ``grm-atlas design --format json`` (key,
    dof, links, jointed, columns, conditions, side_conditions, jump_over, decompositions); ``grm``
    is the GRM, ``match`` the atlas.design.Match."""

    __slots__ = ()

    @property
    def match(self):
        return self._source

    @property
    def grm(self) -> GRM:
        return GRM.from_record(self.match.record)


class Designs:
    """What :func:`design` found: the matches (smallest first, cut at ``limit``), how many there
    are in all (``total``), the largest finished --max-links of the pattern's DOF
    (``complete_up_to``), and ``note``: what the atlas lacks of what was asked (the command's
    stderr note), or None."""

    def __init__(self, pattern: "Pattern", matches: list[DesignMatch], total: int, complete_up_to: int | None,
                 note: str | None = None, complete: bool = True):
        self.pattern, self.matches, self.total, self.complete_up_to, self.note = pattern, matches, total, complete_up_to, note
        # False when ``limit`` stopped the search early: ``total`` then counts the matches found
        # before it stopped (at least ``len(matches)``), not all of them
        self.complete = complete

    def __repr__(self):
        return f"<Designs of {self.pattern}: {len(self.matches)} of {self.total}>"

    def __iter__(self) -> Iterator[DesignMatch]:
        return iter(self.matches)

    def __len__(self) -> int:
        return len(self.matches)

    def __getitem__(self, i):
        return self.matches[i]

    def to_json(self) -> list[dict]:
        return [m.to_json() for m in self.matches]


def design(pattern: "str | Pattern", max_links: int | None = None, dof: int | None = None, limit: int | None = None,
           db: "PathLike | Atlas | None" = None) -> Designs:
    """The atlas GRMs that can realise the structure-matrix pattern, with the gear-ratio
    conditions to impose: ``grm-atlas design``."""
    from .design import design as design_matches, design_first
    from .pattern import Pattern, parse_pattern
    from .store import atlas as A

    pat = pattern if isinstance(pattern, Pattern) else parse_pattern(pattern, dof)
    max_links = _int_option(max_links, "--max-links", 2, MAX_LINKS)
    limit = _int_option(limit, "--limit", 1, MAX_LIMIT)
    at, own = _atlas_of(db)
    try:
        have = A.max_links_by_dof(at.store).get(pat.dof)
        note = None
        if have is None:
            note = (f"the atlas holds no complete {pat.dof}-DOF enumeration: run "
                    f"`grm-atlas enumerate --dof {pat.dof} --max-links {max_links or pat.dof + 6}`")
        elif max_links is not None and max_links > have:
            note = (f"the atlas holds {pat.dof}-DOF GRMs only up to {have} links: run "
                    f"`grm-atlas enumerate --dof {pat.dof} --max-links {max_links}` to search up to {max_links}")
        f = A.Filters(dof=(pat.dof,), max_links=max_links, pattern=None)
        recs = (A.row_to_record(r) for r in A.query(at.store, f))
        if limit:
            # the first `limit` matches in the same order, matched only as far as they need
            matches, total, complete = design_first(recs, pat, limit)
        else:
            matches = design_matches(recs, pat)
            total, complete = len(matches), True
    finally:
        if own:
            at.close()
    return Designs(pat, [DesignMatch(m) for m in matches], total, have, note, complete)


class GearTrains(_RecordOf):
    """The fields of ``grm-atlas gears --format json`` (target, inputs, request, options, groups,
    count, designs, best_per_geometry, ...); each design is a Record of its JSON fields (rank,
    ratios, pairs, matrix, ...). ``notes`` are the command's stderr notes, ``result`` the
    atlas.gears.run.GearsResult."""

    __slots__ = ()

    @property
    def result(self):
        return self._source

    @property
    def notes(self) -> list[str]:
        notes = list(self.result.notes)
        if self.result.geometry_note:
            notes.append(self.result.geometry_note)
        return notes

    def __iter__(self):
        return iter(self.designs)

    def __len__(self) -> int:
        return len(self._data["designs"])


def gears(grm: GRMLike, pattern: str | None = None, **options: Any) -> GearTrains:
    """Gear trains (teeth, kinds, idlers, shared gears) that make the GRM's structure matrix meet
    ``pattern`` (or ``jump_over=["JOINT:INPUT", ...]``) exactly, ranked and each checked
    exactly: ``grm-atlas gears``. The options are those of :func:`atlas.gears.run.run`, as the
    command's option texts (``teeth="17-40"``, ``limit=1``, ``per_geometry=False``, ...)."""
    from .gears.run import run

    g = load_grm(grm)
    label = options.pop("label", None) or g.label
    return GearTrains(run(g.model, label=label, pattern=pattern, **options))


# ------------------------------------------------------------------ enumerate


class Enumeration:
    """One ``grm-atlas enumerate`` run, in steps, so that the command can check for stop signals
    between them: ``start()`` (workers, store, run record), ``shards()`` (writes each shard's
    records as it arrives, yielding after each), ``write_held()`` and ``finish()`` (the summary,
    run marked done). ``store``, ``run_id``, ``parts`` and ``status`` say how far it got."""

    def __init__(self, params: "Params", jobs: int = 1, shards: int | None = None, scheduler: str | None = None,
                 db: str | None = None):
        from .enumerate import Stats

        self.params, self.jobs, self.shards_per_dof, self.scheduler, self.db = params, jobs, shards, scheduler, db
        self.store: Store | None = None
        self.run_id: int | None = None
        self.parts: Any = None
        self.status = "failed"
        self.stats = Stats()
        self.tasks: list = []
        self.t0 = self.elapsed = 0.0
        self._keys: dict[str, tuple[int, int]] = {}
        self.keys = self._keys  # every key a shard sent (an interrupted run counts what it wrote of them)
        self._held: list = []

    @property
    def total(self) -> int:
        return len(self.tasks)

    def start(self) -> None:
        """Run inside atlas.runtime.fewer_collections(): the workers fork inside it."""
        from .enumerate import start_parts, tasks_for, unit_names
        from .runtime import freeze_long_lived
        from .store import atlas as A
        from .store.db import open_store

        self.t0 = time.perf_counter()
        p = self.params
        names = []
        for k in ("IU", "TU", "JU"):
            names += unit_names(p.units, k)
        # workers send the store's rows as text (PackedRecord); --jointed only merges records first
        self.tasks = tasks_for(p, self.jobs, self.shards_per_dof, pack=p.jointed != "only")
        # local workers start first: the store's import and set-up (~0.3 s) overlap their work
        self.parts = start_parts(self.tasks, self.jobs, self.scheduler)
        self.store = open_store(self.db, create=True)
        self._report = A.WriteReport()
        self.run_id = A.start_run(self.store, "enumerate", p.to_json())
        A.sync_units(self.store, names)
        freeze_long_lived()  # the store's modules, imported inside fewer_collections

    def shards(self) -> Iterator[int]:
        """Each shard's records written as it arrives; yields the number of shards done."""
        from .store import atlas as A

        for i, (recs, st) in enumerate(self.parts, 1):
            self.stats.merge(st)
            if self.params.jointed == "only":
                # a key is jointed only if no shard found an all-disjointed composition of it:
                # written once every shard is in
                self._held.append(recs)
            else:
                for r in recs.values():
                    self._keys.setdefault(r.key, (r.dof, r.links))
                A.add_records(self.store, sorted(recs.values(), key=lambda r: r.key), self.run_id, self._report)
            yield i

    def write_held(self) -> None:
        """--jointed only: the records held back until every shard was in."""
        from .enumerate import Stats, merge
        from .store import atlas as A

        if self._held:
            recs_all, _ = merge((r, Stats(disjointed_keys=self.stats.disjointed_keys)) for r in self._held)
            for r in recs_all:
                self._keys.setdefault(r.key, (r.dof, r.links))
            A.add_records(self.store, recs_all, self.run_id, self._report)

    def finish(self) -> dict:
        """The summary of ``enumerate --format json``, with the run marked done."""
        from .store import atlas as A
        from .store.db import describe_url

        elapsed = self.elapsed = time.perf_counter() - self.t0
        stats, keys, report = self.stats, self._keys, self._report
        found = stats.candidates - stats.invalid_singular - stats.invalid_repeated_input
        summary = {
            "database": describe_url(self.store.url),
            "params": self.params.to_json(),
            "candidates": stats.candidates,
            "invalid_singular": stats.invalid_singular,
            "invalid_repeated_input": stats.invalid_repeated_input,
            "cut_repeated_input": stats.cut_repeated_input,
            "cut_singular": stats.cut_singular,
            "duplicates_removed": found - len(keys),
            "distinct": len(keys),
            "new": report.new,
            "already_present": len(keys) - report.new,
            "seconds": round(elapsed, 3),
        }
        A.finish_run(self.store, self.run_id, "done", summary)
        self.status = "done"
        return summary

    def abandon(self, status: str) -> None:
        """After an error or an interrupt: stop the workers, mark the run (if it was recorded)."""
        from .store import atlas as A

        if self.parts is not None:
            self.parts.close()
        if self.run_id is not None and self.status != "done":
            try:
                A.finish_run(self.store, self.run_id, status, self.stats.to_json() if status == "interrupted" else None, timeout=5.0)
            except GRMError:
                pass


def enumerate_atlas(dof: int | str | Sequence[int], max_links: int, units: str = "published", jointed: str = "any",
                    jobs: int = 1, shards: int | None = None, scheduler: str | None = None,
                    db: PathLike | None = None, progress: Callable[[int, int], None] | None = None) -> Record:
    """Enumerate every GRM up to ``max_links`` links and store the new ones in the atlas at
    ``db`` (created if missing): ``grm-atlas enumerate``. ``progress(done, total)`` is called
    after each shard. Returns the run's summary (``enumerate --format json``): distinct, new, ..."""
    from .enumerate import Params
    from .runtime import fewer_collections

    _int_option(max_links, "--max-links", 2, 40)
    _int_option(jobs, "--jobs", 1, 256)
    _int_option(shards, "--shards", 1, 100000)
    dofs = _dof_option(dof)
    run = Enumeration(Params(dofs, max_links, units, jointed), jobs, shards, scheduler,
                      os.fspath(db) if db is not None else None)
    try:
        with fewer_collections():
            run.start()
            for i in run.shards():
                if progress is not None:
                    progress(i, run.total)
        run.write_held()
        return Record(run.finish())
    except KeyboardInterrupt:
        run.abandon("interrupted")
        raise
    except BaseException:
        run.abandon("failed")
        raise


__all__ = [
    "AtlasError", "Atlas", "GRM", "Record", "Evaluation", "DesignMatch", "Designs", "GearTrains", "Enumeration",
    "open_atlas", "filters", "load_grm", "example", "analyze", "design", "gears", "enumerate_atlas", "read_grm",
]
