"""Opening the atlas database: URL resolution, schema version, migrations, sessions."""
from __future__ import annotations

import os
from contextlib import contextmanager
from pathlib import Path

from sqlalchemy import create_engine, event, inspect, select
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.exc import DBAPIError, OperationalError, SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

from ..jsontext import dumps  # noqa: F401 (the store's JSON text; atlas.store.db.dumps for its users)
from ..model import GRMError
from . import migrations
from .models import Meta
from .signals import deferred_signals  # (apart: it must not import SQLAlchemy, see there)

DEFAULT_PATH = Path("db") / "atlas.sqlite"
ENV = "ATLAS_DB"


def resolve_url(db: str | None) -> str:
    """--db URL, else $ATLAS_DB, else the embedded SQLite file db/atlas.sqlite under the cwd.
    A bare path is taken as an SQLite file."""
    val = db or os.environ.get(ENV) or str(DEFAULT_PATH)
    if "://" not in val:
        return f"sqlite:///{val}"
    return val


def describe_url(url: str) -> str:
    """The URL as shown in messages: the password hidden, an SQLite URL as written."""
    if url.startswith("sqlite"):
        return url
    try:
        return make_url(url).render_as_string(hide_password=True)
    except Exception:
        return url


def _sqlite_target(url: str) -> tuple[str | None, bool]:
    """(file path, read-only) of an SQLite URL; (None, False) for other databases and :memory:.

    Understands the URI form ``sqlite:///file:PATH?mode=ro&uri=true``."""
    try:
        u = make_url(url)
    except Exception:
        return None, False
    if not u.drivername.startswith("sqlite"):
        return None, False
    db = u.database
    if not db or db == ":memory:":
        return None, False
    readonly = False
    if str(u.query.get("uri", "")).lower() in ("true", "1") and db.startswith("file:"):
        db = db[len("file:") :]
        if db.startswith("//"):  # file://host/path or file:///path
            db = "/" + db[2:].split("/", 1)[1] if "/" in db[2:] else ""
        mode = str(u.query.get("mode", ""))
        readonly = mode == "ro"
        if not db or db == ":memory:" or mode == "memory":
            return None, readonly
    return db, readonly


def _sqlite_path(url: str) -> str | None:
    return _sqlite_target(url)[0]


# the pip package that provides a driver module SQLAlchemy could not import
DRIVER_PACKAGES = {
    "psycopg": "psycopg[binary]",
    "psycopg2": "psycopg2-binary",
    "asyncpg": "asyncpg",
    "pg8000": "pg8000",
    "MySQLdb": "mysqlclient",
    "pymysql": "PyMySQL",
}


# SQLite waits this long for another writer's lock (busy timeout); a write may ask for less
BUSY_TIMEOUT = 60.0

# key of the PostgreSQL advisory lock that serializes the atlas's write transactions
PG_WRITE_LOCK = 0x67726D2D61746C  # "grm-atl"


def db_error(exc: Exception, url: str) -> GRMError:
    msg = str(getattr(exc, "orig", exc)).strip().splitlines()[0] if str(getattr(exc, "orig", exc)).strip() else type(exc).__name__
    if "readonly" in msg or "read-only" in msg:
        return GRMError(f"database {describe_url(url)} is read-only: {msg}")
    return GRMError(f"database {describe_url(url)}: {msg}")


class Store:
    def __init__(self, url: str, engine: Engine):
        self.url = url
        self.engine = engine
        self.Session = sessionmaker(engine, expire_on_commit=False)
        # write transactions take SQLite's write lock when they begin, so that two writers wait
        # for each other (busy timeout) instead of one failing on a lock upgrade
        self.WriteSession = sessionmaker(engine.execution_options(atlas_write=True), expire_on_commit=False)

    @contextmanager
    def session(self, write: bool = False, timeout: float | None = None):
        """One transaction: committed on success, rolled back on any error (nothing half-written).
        ``write=True`` for a transaction that writes: SIGINT and SIGTERM then wait until it has
        ended (deferred_signals); ``timeout`` is how long it may wait for the write lock held by
        another connection (default BUSY_TIMEOUT)."""
        if not write:
            with self._transaction(self.Session) as s:
                yield s
            return
        maker = self.WriteSession
        if timeout is not None:
            maker = sessionmaker(self.engine.execution_options(atlas_write=True, atlas_timeout=timeout), expire_on_commit=False)
        with deferred_signals(), self._transaction(maker) as s:
            yield s

    @contextmanager
    def _transaction(self, maker):
        s: Session = maker()
        try:
            yield s
            s.commit()
        except SQLAlchemyError as exc:
            s.rollback()
            raise db_error(exc, self.url) from None
        except BaseException:
            s.rollback()
            raise
        finally:
            s.close()

    def close(self):
        self.engine.dispose()


def _engine(url: str) -> Engine:
    try:
        if url.startswith("sqlite"):
            eng = create_engine(url, connect_args={"timeout": BUSY_TIMEOUT})

            @event.listens_for(eng, "connect")
            def _pragmas(dbapi_conn, _):
                # let SQLAlchemy, not the driver, open transactions: then DDL (the schema
                # migrations) is transactional too, so a kill while creating the schema leaves none
                dbapi_conn.isolation_level = None
                cur = dbapi_conn.cursor()
                cur.execute("PRAGMA foreign_keys=ON")
                cur.close()

            @event.listens_for(eng, "begin")
            def _begin(conn):
                opts = conn.get_execution_options()
                # every transaction sets its wait, so a short one (the run's final mark after a
                # signal) does not stay on the pooled connection
                ms = int(1000 * opts.get("atlas_timeout", BUSY_TIMEOUT))
                conn.exec_driver_sql(f"PRAGMA busy_timeout = {ms}")
                conn.exec_driver_sql("BEGIN IMMEDIATE" if opts.get("atlas_write") else "BEGIN")

            return eng
        eng = create_engine(url, pool_pre_ping=True)
        if eng.dialect.name == "postgresql":

            @event.listens_for(eng, "begin")
            def _pg_begin(conn):
                # the PostgreSQL counterpart of BEGIN IMMEDIATE: write transactions (and the
                # migrations) queue on one transaction-scoped advisory lock, so concurrent writers
                # wait for each other instead of failing on a key (grms.key, units.name) both
                # inserted; reads never wait
                opts = conn.get_execution_options()
                if opts.get("atlas_write"):
                    if "atlas_timeout" in opts:  # this transaction only (set_config ..., true)
                        ms = int(1000 * opts["atlas_timeout"])
                        conn.exec_driver_sql(f"SELECT set_config('lock_timeout', '{ms}ms', true)")
                    conn.exec_driver_sql(f"SELECT pg_advisory_xact_lock({PG_WRITE_LOCK})")

        return eng
    except ModuleNotFoundError as exc:
        pkg = DRIVER_PACKAGES.get(exc.name or "", exc.name)
        raise GRMError(
            f"database URL {describe_url(url)} needs the Python driver '{exc.name}', which is not installed "
            f"(pip install '{pkg}')"
        ) from None
    except (SQLAlchemyError, ValueError) as exc:
        raise GRMError(f"cannot use database URL {describe_url(url)}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from None


def open_store(db: str | None = None, create: bool = False) -> Store:
    """Open (and with create=True, create or migrate) the atlas. Read commands never create a file."""
    url = resolve_url(db)
    path, readonly = _sqlite_target(url)
    if path is not None:
        p = Path(path)
        if not p.exists():
            if not create or readonly:
                raise GRMError(
                    f"no atlas database at {path}: build one with `grm-atlas enumerate --dof 3 --max-links 9` "
                    f"(or name another with --db / ${ENV})"
                )
            if not p.parent.is_dir():
                # only the default's folder (db/ under the cwd) is made: a folder missing from a
                # path given is more likely a typo than a wish for new folders
                if p.parent.exists() or url != resolve_url(None) or os.environ.get(ENV):
                    what = "is not a folder" if p.parent.exists() else "does not exist"
                    raise GRMError(f"cannot create the database {path}: the folder {p.parent} {what}")
                try:
                    p.parent.mkdir(parents=True, exist_ok=True)
                except OSError as exc:
                    raise GRMError(f"cannot create the folder {p.parent} for the database: {exc.strerror}") from None
        elif p.is_dir():
            raise GRMError(f"{path} is a directory, not an atlas database")
    eng = _engine(url)
    store = Store(url, eng)
    try:
        with eng.connect() as conn:
            insp = inspect(conn)
            has_meta = insp.has_table("meta")
            version = None
            if has_meta:
                row = conn.execute(select(Meta.value).where(Meta.name == "schema_version")).first()
                try:
                    version = int(row[0]) if row else None
                except ValueError:
                    raise GRMError(f"database {describe_url(url)} records a schema version {row[0]!r} that is not a number") from None
            elif insp.get_table_names() and path is not None:
                raise GRMError(f"{path} is an SQLite database but not a grm-atlas atlas (no meta table)")
    except GRMError:
        eng.dispose()
        raise
    except (OperationalError, DBAPIError) as exc:
        eng.dispose()
        msg = str(exc.orig).strip().splitlines()[0] if getattr(exc, "orig", None) else str(exc)
        if "file is not a database" in msg:
            raise GRMError(f"{path or describe_url(url)} is not an SQLite database") from None
        raise GRMError(f"cannot reach database {describe_url(url)}: {msg}") from None
    target = migrations.target_version()
    if version is not None and version > target:
        eng.dispose()
        raise GRMError(
            f"database {describe_url(url)} has schema version {version}, newer than this grm-atlas "
            f"understands ({target}): upgrade grm-atlas"
        )
    if version is None and not create:
        eng.dispose()
        raise GRMError(f"database {describe_url(url)} holds no atlas yet: run `grm-atlas enumerate` on it first")
    if version is not None and version < target and not create and not migrations.read_needs_upgrade(version):
        return _with_units(store)  # only views are missing, which no command reads: a read open writes nothing
    if version is None or version < target:
        try:
            with deferred_signals():
                migrations.upgrade(eng.execution_options(atlas_write=True), version)
        except SQLAlchemyError as exc:
            eng.dispose()
            raise db_error(exc, url) from None
    return _with_units(store)


def _with_units(store: Store) -> Store:
    """The store, its units resolvable by name (a derived unit set's JU-d1 ...)."""
    from .atlas import register_stored_units

    try:
        register_stored_units(store)
    except GRMError:
        store.close()
        raise
    return store


def versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for pkg in ("grm-atlas", "sympy", "networkx", "SQLAlchemy", "pynauty", "click"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = None
    import platform

    out["python"] = platform.python_version()
    return out
