"""`grm-atlas serve [--db URL] [--port P] [--host H]`: the atlas in Datasette, read-only."""
from __future__ import annotations

import errno

import click

from ..model import GRMError
from .atlas_cmd import db_option


def _ro_url(path: str) -> str:
    from urllib.parse import quote

    return f"sqlite:///file:{quote(path)}?mode=ro&uri=true"


@click.command("serve")
@db_option
@click.option("--port", type=click.IntRange(1, 65535), default=8001, show_default=True, help="TCP port.")
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address to bind (the default answers this machine only).")
@click.option("--design", "designs", multiple=True, metavar="SAVED.json[#N]",
              help="Show the 3D models of a saved `gears --format json` on its GRM's page: every design, or "
                   "design N with #N (repeatable; needs pip install 'grm-atlas[cad]'). Built once, at start.")
def serve_command(db, port, host, designs):
    """Browse the atlas in Datasette (pip install 'grm-atlas[serve]'): tables and views with facets,
    canned queries (pattern, unit, jump-over by size), a page per GRM at /-/grm/KEY. Read-only
    (immutable mode); SQLite atlases only. Ctrl-C stops it."""
    import os

    from ..store import migrations
    from ..store.db import _sqlite_target, describe_url, open_store, resolve_url

    url = resolve_url(db)
    path, _ = _sqlite_target(url)
    if path is None:
        raise GRMError(f"serve reads SQLite atlas files only (Datasette), not {describe_url(url)}: "
                       f"export it or point --db at an SQLite file")
    try:
        import datasette  # noqa: F401
        import uvicorn
    except ImportError:
        raise GRMError("serve needs Datasette: pip install 'grm-atlas[serve]'") from None
    from ..store import atlas as A
    from ..view3d import build_models, read_designs

    refs = read_designs(designs)
    store = open_store(db)  # an atlas, not newer than this code
    with store.engine.connect() as conn:
        from sqlalchemy import text

        version = int(conn.execute(text("SELECT value FROM meta WHERE name = 'schema_version'")).scalar())
    store.close()
    if version < migrations.target_version():  # the pages need the views: migrate once
        open_store(db, create=True).close()
        click.echo(f"grm-atlas: upgraded {path} to schema version {migrations.target_version()} (SQL views)", err=True)
    if refs:  # each design's GRM must have a page
        store = open_store(db)
        try:
            for ref in refs:
                try:
                    A.by_prefix(store, ref.key)
                except GRMError:
                    raise GRMError(f"--design {ref.source}: its GRM {ref.key} is not in the atlas {path}") from None
        finally:
            store.close()
    from ..serve.app import build

    path = os.path.abspath(path)
    sock = _bind(host, port)  # before saying "serving": a busy port is one line, exit 2
    try:
        models = build_models(refs, progress=lambda ref: click.echo(
            f"grm-atlas: built the 3D model of {ref.source} design {ref.rank}", err=True))
    except BaseException:
        sock.close()
        raise
    ds = build(path, _ro_url(path), models)
    click.echo(f"grm-atlas: serving {path} read-only at http://{host}:{port}/ (Ctrl-C stops)", err=True)
    # Server.run, not uvicorn.run: that one swallows the KeyboardInterrupt that the server raises
    # again once it has shut down on Ctrl-C, and the command would end with exit 0
    server = uvicorn.Server(uvicorn.Config(ds.app(), host=host, port=port, log_level="warning", lifespan="on"))
    server.run(sockets=[sock])


def _bind(host: str, port: int):
    """A listening socket on host:port, as uvicorn would open it (GRMError if that fails)."""
    import socket

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except socket.gaierror as exc:
        raise GRMError(f"--host {host}: {exc.strerror}") from None
    family, kind, proto, _, addr = infos[0]
    sock = socket.socket(family, kind, proto)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(addr)
        sock.listen(2048)
    except OSError as exc:
        sock.close()
        what = "is in use" if exc.errno == errno.EADDRINUSE else f"cannot be opened: {exc.strerror}"
        raise GRMError(f"--port {port} on {host} {what}") from None
    sock.set_inheritable(True)
    return sock


COMMANDS = [serve_command]
