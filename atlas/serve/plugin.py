"""The Datasette plugin of `grm-atlas serve` (registered by :func:`atlas.serve.app.build`).

- ``/-/grm/KEY``: one GRM's page (a unique key prefix redirects to the full key): its drawing
  (SVG from the project's layout, drawn on first request and cached), the structure matrix as
  MathML, the jump-over conditions, every decomposition, links to its JSON and its row;
- with ``serve --design SAVED.json``: the page shows each design's 3D model in the vendored
  ``<model-viewer>`` (served at ``/-/grm-atlas/model-viewer-umd.min.js``), its GLB at
  ``/-/grm/KEY/design-N.glb``; the models are built once, when the server starts;
- ``/-/grm/KEY.svg``, ``/-/grm/KEY.json`` (the GRM's record: the fields of ``grm-atlas export``
  and ``show --format json``, from :meth:`atlas.enumerate.GRMRecord.to_json`);
- SQL function ``grm_matches_pattern(pattern_or_matrix_json, pattern)``: the CLI's pattern match
  (atlas.pattern: 0 / x / *, column order free) for the canned query and hand-written SQL;
- every ``key`` cell of the atlas links to the GRM's page."""
from __future__ import annotations

import asyncio
import json
import re
import weakref
from functools import lru_cache

from datasette import hookimpl
from markupsafe import Markup, escape

from ..model import GRM, GRMError
from ..pattern import parse_pattern
from .app import DB_NAME, PLUGIN_NAME

KEY_RE = r"[0-9a-fA-F]{4,64}"


@lru_cache(maxsize=256)
def _pattern(text: str):
    return parse_pattern(text)


def matches_pattern(value, pattern) -> int | None:
    """1 if the matrix (stored pattern text 'x 0 / ...' or matrix JSON) fits ``pattern``, else 0."""
    if value is None or pattern is None or not str(pattern).strip():
        return None  # no pattern given yet (the canned query's empty form): no rows, no error
    value = str(value)
    if value.lstrip().startswith("["):
        rows = [["0" if str(x).strip() == "0" else "x" for x in r] for r in json.loads(value)]
    else:
        rows = [r.split() for r in value.split("/")]
    if pattern_error(pattern) is not None:
        # SQLite reports any exception of a function as "user-defined function raised
        # exception": the canned query's page and JSON carry pattern_error's text instead
        raise ValueError(pattern_error(pattern))
    return int(_pattern(str(pattern)).matches_rows(rows))


@lru_cache(maxsize=256)
def pattern_error(pattern) -> str | None:
    """The CLI's one-line message for a bad pattern (None for a good one)."""
    try:
        _pattern(str(pattern))
    except GRMError as exc:
        return str(exc).replace("--pattern", "pattern")
    return None


PATTERN_QUERY = f"/{DB_NAME}/pattern"  # the canned query's path (app.QUERIES["pattern"])


@hookimpl
def prepare_connection(conn):
    conn.create_function("grm_matches_pattern", 2, matches_pattern, deterministic=True)


@hookimpl
def extra_template_vars(template, request):
    """The canned pattern query's page after a bad pattern (see asgi_wrapper): its message, and
    the pattern as typed in the form."""
    bad = request.scope.get("grm_bad_pattern") if request is not None else None
    if not bad or not template.startswith("query"):
        return {}
    return {"error": bad[1], "named_parameter_values": {"pattern": bad[0]}}


@hookimpl
def asgi_wrapper(datasette):
    """The canned pattern query with a bad pattern answers 400 with the CLI's message, and runs no
    SQL: SQLite would report the function's exception as "user-defined function raised exception",
    and Datasette log it on every request. The JSON is answered here; the page is Datasette's,
    for an empty pattern (no rows), with the message (extra_template_vars)."""

    def wrap(app):
        async def wrapped(scope, receive, send):
            path = scope.get("path", "") if scope.get("type") == "http" else ""
            if path.removesuffix(".json") == PATTERN_QUERY:
                from urllib.parse import parse_qs, urlencode

                args = parse_qs(scope.get("query_string", b"").decode("latin-1"), keep_blank_values=True)
                pattern = (args.get("pattern") or [""])[0]
                msg = pattern_error(pattern) if pattern.strip() else None
                if msg and path.endswith(".json"):
                    from datasette.utils.asgi import Response

                    await Response.json({"ok": False, "error": msg, "rows": [], "database": DB_NAME,
                                         "query_name": "pattern"}, status=400).asgi_send(send)
                    return
                if msg:
                    args["pattern"] = [""]
                    scope = dict(scope, query_string=urlencode(args, doseq=True).encode(), grm_bad_pattern=(pattern, msg))
                    send = _with_status(send, 400)
            await app(scope, receive, send)

        return wrapped

    return wrap


def _with_status(send, status: int):
    async def sending(message):
        if message.get("type") == "http.response.start":
            message = dict(message, status=status)
        await send(message)

    return sending


@hookimpl
def render_cell(value, column, table, database, datasette):
    if database == DB_NAME and column == "key" and isinstance(value, str) and 4 <= len(value) <= 64:
        return Markup(f'<a href="/-/grm/{escape(value)}">{escape(value)}</a>')
    return None


@hookimpl
def menu_links(datasette, actor):
    return [{"href": datasette.urls.path(f"/{DB_NAME}/atlas_grms"), "label": "All GRMs"}]


# ------------------------------------------------------------------ GRM pages

_STORES: dict = {}
# the 3D models of each Datasette instance (atlas.serve.app.build): {key: {rank: DesignModel}}
_MODELS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()
VIEWER_PATH = "/-/grm-atlas/model-viewer-umd.min.js"


def set_models(datasette, models) -> None:
    table: dict = {}
    for m in models:
        table.setdefault(m.key, {})[m.rank] = m
    _MODELS[datasette] = table


def _models(datasette, key: str) -> dict:
    return _MODELS.get(datasette, {}).get(key, {})


def _store(datasette):
    from ..store.db import open_store

    url = (datasette.plugin_config(PLUGIN_NAME) or {})["store_url"]
    if url not in _STORES:
        _STORES[url] = open_store(url)
    return _STORES[url]


def _record(datasette, key: str):
    from ..store import atlas as A

    return A.by_prefix(_store(datasette), key)


@lru_cache(maxsize=4096)
def _svg(key: str, graph_json: str) -> str:
    from ..draw import svg_text

    return svg_text(GRM.from_json(json.loads(graph_json)))


async def _lookup(datasette, key: str):
    from datasette.utils.asgi import NotFound

    try:
        return await asyncio.to_thread(_record, datasette, key)
    except GRMError as exc:
        raise NotFound(str(exc)) from None


async def grm_page(datasette, request):
    from datasette.utils.asgi import Response

    from ..report import jump_text, matrix_mathml

    key = request.url_vars["key"].lower()
    rec = await _lookup(datasette, key)
    if rec.key != key:
        return Response.redirect(datasette.urls.path(f"/-/grm/{rec.key}"))
    svg = await asyncio.to_thread(_svg, rec.key, json.dumps(rec.graph, sort_keys=True))
    g = rec.graph
    context = {
        "rec": rec,
        "kind": "jointed" if rec.jointed else "disjointed",
        "svg": Markup(svg),
        "matrix": Markup(matrix_mathml(rec.structure_matrix)),
        "jump_overs": [dict(j, text=jump_text(j), column=g["inputs"].index(j["input"])) for j in rec.jump_over],
        "decompositions": rec.decompositions,
        "turning": ", ".join(f"{a}-{b} ({lab})" for a, b, lab in g["turning_pairs"]),
        "gears": ", ".join(f"[{j}, {k}] e_{k}_{j}" for j, k in g["gear_pairs"]),
        "row_url": datasette.urls.path(f"/{DB_NAME}/atlas_grms?key={rec.key}"),
        "json_url": datasette.urls.path(f"/-/grm/{rec.key}.json"),
        "svg_url": datasette.urls.path(f"/-/grm/{rec.key}.svg"),
        "models": [{"rank": r, "caption": m.caption, "url": datasette.urls.path(f"/-/grm/{rec.key}/design-{r}.glb")}
                   for r, m in sorted(_models(datasette, rec.key).items())],
        "viewer_url": datasette.urls.path(VIEWER_PATH),
    }
    return Response.html(await datasette.render_template("grm.html", context, request=request))


async def grm_svg(datasette, request):
    from datasette.utils.asgi import Response

    rec = await _lookup(datasette, request.url_vars["key"].lower())
    svg = await asyncio.to_thread(_svg, rec.key, json.dumps(rec.graph, sort_keys=True))
    return Response(svg, content_type="image/svg+xml; charset=utf-8", headers={"Cache-Control": "max-age=3600"})


async def grm_json(datasette, request):
    from datasette.utils.asgi import Response

    rec = await _lookup(datasette, request.url_vars["key"].lower())
    return Response.json(rec.to_json())


async def grm_glb(datasette, request):
    from datasette.utils.asgi import NotFound, Response

    from ..view3d import GLB_TYPE

    key, rank = request.url_vars["key"].lower(), int(request.url_vars["rank"])
    model = _models(datasette, key).get(rank)
    if model is None:
        raise NotFound(f"no 3D model of design {rank} of GRM {key} (serve --design SAVED.json adds them)")
    return Response(model.glb, content_type=GLB_TYPE, headers={"Cache-Control": "max-age=3600"})


async def viewer_js(datasette, request):
    from datasette.utils.asgi import Response

    from ..view3d import viewer_bytes

    return Response(viewer_bytes(), content_type="text/javascript; charset=utf-8",
                    headers={"Cache-Control": "max-age=86400"})


@hookimpl
def register_routes():
    return [
        (rf"^/-/grm/(?P<key>{KEY_RE})/design-(?P<rank>[0-9]{{1,6}})\.glb$", grm_glb),
        ("^" + re.escape(VIEWER_PATH) + "$", viewer_js),
        (rf"^/-/grm/(?P<key>{KEY_RE})\.svg$", grm_svg),
        (rf"^/-/grm/(?P<key>{KEY_RE})\.json$", grm_json),
        (rf"^/-/grm/(?P<key>{KEY_RE})$", grm_page),
    ]
