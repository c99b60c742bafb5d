"""The Datasette plugin of `grm-atlas serve` (registered by :func:`atlas.serve.app.build`).

- ``/-/grm/KEY``: one GRM's page (a unique key prefix redirects to the full key): its drawing
  (SVG from the project's layout, drawn on first request and cached), the structure matrix as
  MathML, the jump-over conditions, every decomposition, links to its JSON and its row;
- ``/-/grm/KEY.svg``, ``/-/grm/KEY.json`` (the GRM's record: the fields of ``grm-atlas export``
  and ``show --format json``, from :meth:`atlas.enumerate.GRMRecord.to_json`);
- SQL function ``grm_matches_pattern(pattern_or_matrix_json, pattern)``: the CLI's pattern match
  (atlas.pattern: 0 / x / *, column order free) for the canned query and hand-written SQL;
- every ``key`` cell of the atlas links to the GRM's page."""
from __future__ import annotations

import asyncio
import json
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
    try:
        pat = _pattern(str(pattern))
    except GRMError as exc:
        raise ValueError(str(exc).replace("--pattern", "pattern")) from None
    return int(pat.matches_rows(rows))


@hookimpl
def prepare_connection(conn):
    conn.create_function("grm_matches_pattern", 2, matches_pattern, deterministic=True)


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


@hookimpl
def register_routes():
    return [
        (rf"^/-/grm/(?P<key>{KEY_RE})\.svg$", grm_svg),
        (rf"^/-/grm/(?P<key>{KEY_RE})\.json$", grm_json),
        (rf"^/-/grm/(?P<key>{KEY_RE})$", grm_page),
    ]
