"""Schema versions and migrations (the path is documented in db/README.md).

The schema version lives in the database, in the ``meta`` table (``name='schema_version'``).

* A new database is created directly at the current version: ``create_all`` of models.py, then
  the version is stamped, in one transaction (a kill while creating leaves no half schema).
* An existing database at version ``v < SCHEMA_VERSION`` is brought forward by the steps
  ``STEPS[v+1] .. STEPS[SCHEMA_VERSION]``, each in its own transaction together with its stamp.
* A database at a version newer than this code knows is refused (db.open_store).

Version 2 added the SQL views ``atlas_grms`` and ``atlas_jump_overs`` (``_to_2``; VIEWS below).
Version 3 writes an entry that is one sum without outer parentheses and renames the flag
``grms.jump_over`` to ``jump_over_capable`` (``_to_3``).
A read open does not migrate across a step that only adds views (VIEW_ONLY_STEPS); ``enumerate``
and ``serve`` do. Every open migrates across version 3 (every command reads entry texts).

Adding version 4: change models.py, set ``models.SCHEMA_VERSION = 4``, write ``_to_4(conn)`` below
(dialect-neutral: ``Table.create(conn)``, ``Index.create(conn)``, or plain SQL that SQLite and
PostgreSQL both accept, e.g. ``ALTER TABLE grms ADD COLUMN note TEXT``), register it as
``STEPS[4] = _to_4``, regenerate db/schema*.sql with ``python scripts/dump_schema.py`` (keeping the
version-3 files as db/schema-v3*.sql), and add a test that a version-3 database migrates.
"""
from __future__ import annotations

from typing import Callable

from sqlalchemy import delete, event, insert, text
from sqlalchemy.engine import Connection, Engine

from . import models
from .models import Base, Meta

# ------------------------------------------------------------------ views (version 2)

# SQL views that make the atlas easy to query by hand (and browse with `grm-atlas serve`); they
# read the tables and add nothing to them (docs/BROWSE.md documents their columns). The SQL is per
# dialect: SQLite's JSON1 functions and PostgreSQL's json_agg, same columns, same meaning.
VIEWS: dict[str, dict[str, str]] = {
    "sqlite": {
        "atlas_grms": """CREATE VIEW atlas_grms AS
SELECT g.id AS grm_id, g.key, g.dof, g.links, g.gear_pairs, g.jointed, g.jump_over_capable, g.pattern,
  (SELECT json_group_array(json(r.cells)) FROM
    (SELECT e."row" AS "row",
       (SELECT json_group_array(c.expr) FROM
         (SELECT e2.expr FROM matrix_entries e2 WHERE e2.grm_id = g.id AND e2."row" = e."row" ORDER BY e2.col) c) AS cells
     FROM matrix_entries e WHERE e.grm_id = g.id AND e.col = 0 ORDER BY e."row") r) AS matrix_json,
  (SELECT json_group_array(u.unit) FROM
    (SELECT gu.unit FROM grm_units gu WHERE gu.grm_id = g.id ORDER BY gu.unit) u) AS units_json,
  (SELECT count(*) FROM decompositions d WHERE d.grm_id = g.id) AS decompositions,
  (SELECT count(*) FROM jump_overs j WHERE j.grm_id = g.id) AS jump_over_conditions,
  json_extract(g.graph, '$.inputs') AS inputs_json,
  g.graph AS graph_json
FROM grms g""",
        "atlas_jump_overs": """CREATE VIEW atlas_jump_overs AS
SELECT g.key, g.dof, g.links, j.ordinal, j.joint, j.input,
  (SELECT CAST(k.key AS INTEGER) FROM json_each(g.graph, '$.inputs') k WHERE k.value = j.input) AS input_column,
  json_extract(j.data, '$.ratio') AS ratio,
  json_extract(j.data, '$.condition') AS condition,
  json_extract(j.data, '$.side_conditions') AS side_conditions_json,
  json_extract(j.data, '$.later_joints') AS later_joints_json,
  j.grm_id
FROM jump_overs j JOIN grms g ON g.id = j.grm_id""",
    },
    "postgresql": {
        "atlas_grms": """CREATE VIEW atlas_grms AS
SELECT g.id AS grm_id, g.key, g.dof, g.links, g.gear_pairs, g.jointed, g.jump_over_capable, g.pattern,
  (SELECT json_agg(r.cells ORDER BY r."row")::text FROM
    (SELECT e."row" AS "row", json_agg(e.expr ORDER BY e.col) AS cells
     FROM matrix_entries e WHERE e.grm_id = g.id GROUP BY e."row") r) AS matrix_json,
  (SELECT coalesce(json_agg(gu.unit ORDER BY gu.unit), '[]'::json)::text
     FROM grm_units gu WHERE gu.grm_id = g.id) AS units_json,
  (SELECT count(*) FROM decompositions d WHERE d.grm_id = g.id) AS decompositions,
  (SELECT count(*) FROM jump_overs j WHERE j.grm_id = g.id) AS jump_over_conditions,
  (g.graph::json -> 'inputs')::text AS inputs_json,
  g.graph AS graph_json
FROM grms g""",
        "atlas_jump_overs": """CREATE VIEW atlas_jump_overs AS
SELECT g.key, g.dof, g.links, j.ordinal, j.joint, j.input,
  (SELECT (k.ord - 1)::integer FROM json_array_elements_text(g.graph::json -> 'inputs') WITH ORDINALITY AS k(v, ord)
    WHERE k.v::integer = j.input) AS input_column,
  j.data::json ->> 'ratio' AS ratio,
  j.data::json ->> 'condition' AS condition,
  (j.data::json -> 'side_conditions')::text AS side_conditions_json,
  (j.data::json -> 'later_joints')::text AS later_joints_json,
  j.grm_id
FROM jump_overs j JOIN grms g ON g.id = j.grm_id""",
    },
}


def _views_for(dialect_name: str) -> dict[str, str]:
    return VIEWS.get(dialect_name, VIEWS["sqlite"])


def _version_2_views(dialect_name: str) -> dict[str, str]:
    """The views as version 2 defined them, over its column grms.jump_over (renamed in 3)."""
    return {name: sql.replace("g.jump_over_capable,", "g.jump_over,") for name, sql in _views_for(dialect_name).items()}


def create_views(conn: Connection, views: dict[str, str] | None = None) -> None:
    for name, sql in (views or _views_for(conn.dialect.name)).items():
        conn.execute(text(f"DROP VIEW IF EXISTS {name}"))
        conn.execute(text(sql))


@event.listens_for(Base.metadata, "before_drop")
def _drop_views(target, connection, **kw) -> None:
    """metadata.drop_all drops the views first (PostgreSQL refuses to drop a table a view reads)."""
    for name in _views_for(connection.dialect.name):
        connection.execute(text(f"DROP VIEW IF EXISTS {name}"))


def _to_2(conn: Connection) -> None:
    """Version 2 adds the views atlas_grms and atlas_jump_overs (no table changes)."""
    create_views(conn, _version_2_views(conn.dialect.name))


def lone_sum_text(expr: str) -> str:
    """A version-2 entry text as version 3 writes it: a lone sum (coefficient 1, power 1) without
    the parentheses around all of it, '(a - b)' -> 'a - b' (FR.text); other texts unchanged."""
    if not expr.startswith("("):
        return expr
    depth = 0
    for i, ch in enumerate(expr):
        depth += (ch == "(") - (ch == ")")
        if depth == 0:
            return expr[1:-1] if i == len(expr) - 1 else expr
    return expr


def _to_3(conn: Connection) -> None:
    """Version 3 writes a matrix entry that is one sum without outer parentheses (one canonical
    text per entry in every command): the stored entries and the jump-over records' ``entry``;
    and names the flag grms.jump_over_capable (``jump_over`` is the list of conditions in every
    command), in the view atlas_grms too."""
    import json

    from ..jsontext import record_dumps

    for name in _views_for(conn.dialect.name):  # (they read the column renamed here)
        conn.execute(text(f"DROP VIEW IF EXISTS {name}"))
    conn.execute(text("ALTER TABLE grms RENAME COLUMN jump_over TO jump_over_capable"))
    create_views(conn)
    rows = conn.execute(text("SELECT grm_id, \"row\", col, expr FROM matrix_entries WHERE expr LIKE '(%'")).all()
    for gid, r, c, expr in rows:
        new = lone_sum_text(expr)
        if new != expr:
            conn.execute(text("UPDATE matrix_entries SET expr = :e WHERE grm_id = :g AND \"row\" = :r AND col = :c"),
                         {"e": new, "g": gid, "r": r, "c": c})
    for gid, ordinal, data in conn.execute(text("SELECT grm_id, ordinal, data FROM jump_overs")).all():
        d = json.loads(data)
        new = lone_sum_text(d.get("entry", ""))
        if new != d.get("entry", ""):
            d["entry"] = new
            conn.execute(text("UPDATE jump_overs SET data = :d WHERE grm_id = :g AND ordinal = :o"),
                         {"d": record_dumps(d), "g": gid, "o": ordinal})


# version -> the step that brings a database from version-1 to version
STEPS: dict[int, Callable[[Connection], None]] = {2: _to_2, 3: _to_3}

# versions whose step adds only views: a reader of an older database needs none of them, so a
# read open does not migrate across them (a read-only or shared atlas stays untouched)
VIEW_ONLY_STEPS = frozenset({2})


def read_needs_upgrade(current: int) -> bool:
    """Whether a database at ``current`` must be migrated before the commands can read it."""
    return any(v not in VIEW_ONLY_STEPS for v in range(current + 1, target_version() + 1))


def target_version() -> int:
    return models.SCHEMA_VERSION


def _stamp(conn: Connection, version: int) -> None:
    conn.execute(delete(Meta).where(Meta.name == "schema_version"))
    conn.execute(insert(Meta).values(name="schema_version", value=str(version)))


def upgrade(engine: Engine, current: int | None) -> int:
    """Create (``current`` None) or migrate the schema to the current version."""
    target = target_version()
    if current is None:
        with engine.begin() as conn:
            Base.metadata.create_all(conn)
            create_views(conn)
            _stamp(conn, target)
        return target
    for v in range(current + 1, target + 1):
        step = STEPS.get(v)
        if step is None:
            raise RuntimeError(f"no migration to schema version {v} (atlas/store/migrations.py STEPS)")
        with engine.begin() as conn:
            step(conn)
            _stamp(conn, v)
    return target


def ddl(dialect_name: str = "sqlite") -> str:
    """The CREATE statements of the current schema for a dialect, as kept under db/
    (schema.sql for SQLite, schema.postgresql.sql); regenerate with scripts/dump_schema.py."""
    from sqlalchemy.dialects import postgresql, sqlite
    from sqlalchemy.schema import CreateIndex, CreateTable

    dialects = {"sqlite": sqlite.dialect(), "postgresql": postgresql.dialect()}
    if dialect_name not in dialects:
        raise ValueError(f"no DDL for dialect {dialect_name!r} (have: {', '.join(dialects)})")
    dialect = dialects[dialect_name]
    out = [
        f"-- grm-atlas atlas schema, version {target_version()}, {dialect_name} dialect.\n"
        f"-- Generated from atlas/store/models.py by scripts/dump_schema.py: do not edit by hand."
    ]
    for t in Base.metadata.sorted_tables:
        out.append(str(CreateTable(t).compile(dialect=dialect)).strip() + ";")
        for ix in sorted(t.indexes, key=lambda i: i.name):
            out.append(str(CreateIndex(ix).compile(dialect=dialect)).strip() + ";")
    for sql in _views_for(dialect_name).values():
        out.append(sql + ";")
    out.append(f"INSERT INTO meta (name, value) VALUES ('schema_version', '{target_version()}');")
    text = "\n\n".join(out) + "\n"
    return "\n".join(line.rstrip() for line in text.split("\n"))
