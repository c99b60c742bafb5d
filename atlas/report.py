"""A static, self-contained HTML atlas that scales to tens of thousands of GRMs.

DIR/index.html is a page shell (counts table, filters, sorting, search, downloads); DIR/data.js
holds one compact JSON object per GRM (structure matrix as MathML, units, jump-over conditions,
decompositions), and the page renders cards from it in batches as the user scrolls. Each GRM has
an anchor: index.html#KEY opens the page on its card. DIR/svg/KEY.svg is its drawing, written as
SVG text straight from the project's layout (:func:`atlas.draw.svg_text`, no matplotlib figure).
The pattern search has the CLI's semantics (``atlas.pattern``: 0 / x / *, column order free), ported
to the page's JavaScript. With saved gear-train designs (``models``), a GRM's card also shows each
design's 3D model in the vendored ``<model-viewer>`` (DIR/model-viewer/), its GLB at
DIR/3d/KEY-N.glb and, for pages opened from disk, as the script DIR/3d/KEY-N.glb.js (see
:mod:`atlas.view3d`). No server and no network: open index.html."""
from __future__ import annotations

import html
import json
import os
import re
import shutil
import signal
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterable, Sequence

from .enumerate import GRMRecord
from .exprs import parse
from .model import GRM, GRMError
from .ratfun import FR

if TYPE_CHECKING:
    from .view3d import DesignModel

_SUB = re.compile(r"(<msub><mi>e</mi><mrow><mi>[^<]*</mi>)<mo> </mo>")


@lru_cache(maxsize=65536)
def entry_mathml(text: str) -> str:
    """Presentation MathML of one matrix entry, in the factored form every command prints
    (FR.mathml; entries repeat a lot across an atlas: cached)."""
    return FR.from_factored(parse(text)).mathml()


def matrix_mathml(rows: list[list[str]]) -> str:
    """The matrix as MathML Core: an mtable between brackets that stretch to its height (an
    ``mo`` with stretchy/fence set, as MathML Core renders them; not the deprecated mfenced)."""
    body = "".join("<mtr>" + "".join(f"<mtd>{entry_mathml(x)}</mtd>" for x in r) + "</mtr>" for r in rows)
    return ('<math display="block"><mrow><mo fence="true" form="prefix" stretchy="true" symmetric="true">[</mo>'
            f'<mtable>{body}</mtable><mo fence="true" form="postfix" stretchy="true" symmetric="true">]</mo></mrow></math>')


def jump_text(j: dict) -> str:
    side = "; ".join(j.get("side_conditions") or [])
    return (f"joint {j['joint']} free of input {j['input']} when {j['condition']}" + (f" (with {side})" if side else ""))


def card_data(rec: GRMRecord) -> dict:
    """What the page needs of one GRM (short keys: the file holds thousands)."""
    return {
        "k": rec.key, "d": rec.dof, "l": rec.links, "g": rec.gear_pairs, "j": int(rec.jointed),
        "o": int(rec.jump_over_capable), "p": rec.pattern, "u": rec.unit_names, "i": rec.graph["inputs"],
        "a": rec.structure_matrix, "m": matrix_mathml(rec.structure_matrix),
        "c": [jump_text(j) for j in rec.jump_over],
        "x": [d["text"] for d in rec.decompositions[:4]], "n": len(rec.decompositions),
    }


# Brackets stretch only with a font that has an OpenType MATH table: name the common ones.
MATH_FONTS = '"DejaVu Math TeX Gyre","STIX Two Math","Cambria Math","Latin Modern Math","TeX Gyre Pagella Math",math'

CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em;color:#222}
h1{font-size:1.4em;margin:0 0 .3em}
table.counts{border-collapse:collapse;margin:.5em 0 1em}
table.counts td,table.counts th{border:1px solid #bbb;padding:.15em .6em;text-align:right}
#filters{position:sticky;top:0;background:#f6f6f6;padding:.6em;border:1px solid #ddd;display:flex;gap:.8em 1.2em;flex-wrap:wrap;align-items:center;z-index:2}
#filters input[type=search]{width:13em}
#perr{color:#b00;font-size:.85em}
#cards{display:flex;flex-wrap:wrap;gap:1em;margin-top:1em}
.card{border:1px solid #ccc;border-radius:6px;padding:.7em;width:430px;background:#fff;scroll-margin-top:var(--bar,7em)}
.card.target{outline:3px solid #e90}
.card h2{font-size:.95em;font-family:monospace;margin:0 0 .3em}
.card h2 a{color:inherit;text-decoration:none}
.card img{width:100%;height:auto;border:1px solid #eee;min-height:120px}
.meta{font-size:.85em;color:#555}
.jump{color:#a40;font-size:.85em}
.dec{font-size:.8em;color:#333}
math{font-size:1.05em;margin:.4em 0;font-family:""" + MATH_FONTS + """}
#more{height:40px;margin:1em;color:#777}
.model3d{margin:.4em 0}
.model3d model-viewer{width:100%;height:300px;background:#f4f4f4;border:1px solid #eee}
.model3d figcaption{font-size:.8em;color:#333}
"""

# The pattern matcher is atlas/pattern.py's, line for line: parse_pattern, Pattern.assignments
# (a bijection pattern column -> matrix column by backtracking) and matches_rows.
JS = r"""
(function(){
'use strict';
var D = window.ATLAS_DATA, ALL = D.grms, BATCH = 60;
var $ = function(id){ return document.getElementById(id); };
var f = {dof: $('f-dof'), links: $('f-links'), unit: $('f-unit'), jump: $('f-jump'), kind: $('f-kind'),
         q: $('f-q'), pattern: $('f-pattern'), sort: $('f-sort')};
var shown = [], rendered = 0, cards = $('cards');

function parsePattern(text){
  if (!text.trim()) throw new Error("pattern is empty: write rows separated by '/', entries 0, x or *");
  var rows = text.split('/').map(function(part, i){
    var toks = part.split(/\s+/).filter(function(t){ return t.length; });
    if (!toks.length) throw new Error('pattern row ' + (i + 1) + ' is empty');
    return toks.map(function(t){
      var t2 = t.toLowerCase();
      if (t2 !== '0' && t2 !== 'x' && t2 !== '*') throw new Error('pattern row ' + (i + 1) + ": bad token '" + t + "' (use 0, x or *)");
      return t2;
    });
  });
  rows.forEach(function(r, i){
    if (r.length !== rows.length) throw new Error('pattern must be square: row ' + (i + 1) + ' has ' + r.length + ' entries, there are ' + rows.length + ' rows');
  });
  return rows;
}
function matchesRows(pat, rows){
  var n = pat.length;
  if (rows.length !== n) return false;
  var used = [], c, r;
  for (c = 0; c < n; c++) used.push(false);
  function ok(pc, mc){
    for (r = 0; r < n; r++){ var p = pat[r][pc]; if (!(p === '*' || p === rows[r][mc])) return false; }
    return true;
  }
  function rec(pc){
    if (pc === n) return true;
    for (var mc = 0; mc < n; mc++){
      if (!used[mc] && ok(pc, mc)){ used[mc] = true; if (rec(pc + 1)) return true; used[mc] = false; }
    }
    return false;
  }
  return rec(0);
}
window.atlasPattern = {parse: parsePattern, matches: matchesRows};

ALL.forEach(function(g, i){
  g.rows = g.p.split(' / ').map(function(r){ return r.split(' '); });
  g.search = [g.k, g.p, g.j ? 'jointed' : 'disjointed'].concat(g.u).join(' ').toLowerCase();
  g.ord = i;
});
var SORTS = {
  size: function(a, b){ return a.ord - b.ord; },
  key: function(a, b){ return a.k < b.k ? -1 : a.k > b.k ? 1 : 0; },
  links_desc: function(a, b){ return b.d - a.d || b.l - a.l || a.ord - b.ord; },
  gears: function(a, b){ return a.g - b.g || a.ord - b.ord; },
  decomps: function(a, b){ return b.n - a.n || a.ord - b.ord; },
  jump: function(a, b){ return b.c.length - a.c.length || a.ord - b.ord; }
};
function esc(s){ return String(s).replace(/[&<>"]/g, function(c){ return {'&':'&amp;','<':'&lt;','>':'&gt;','"':'&quot;'}[c]; }); }
var MODELS = window.ATLAS_MODELS || {}, GLB_URLS = {};
function models(g){
  return (MODELS[g.k] || []).map(function(m){
    return '<figure class="model3d"><model-viewer data-glb="' + m.n + '" camera-controls alt="3D model, ' + esc(m.c) + '"></model-viewer>'
      + '<figcaption>' + esc(m.c) + ' (<a href="3d/' + m.n + '.glb" download>GLB</a>)</figcaption></figure>';
  }).join('');
}
// The GLB comes as a script (3d/NAME.glb.js): a page opened from disk may not fetch the .glb file
function showModels(el){
  el.querySelectorAll('model-viewer[data-glb]').forEach(function(mv){
    var name = mv.getAttribute('data-glb');
    function show(){
      if (!GLB_URLS[name]){
        var b = atob(window.ATLAS_GLB[name]), u = new Uint8Array(b.length);
        for (var i = 0; i < b.length; i++) u[i] = b.charCodeAt(i);
        GLB_URLS[name] = URL.createObjectURL(new Blob([u], {type: 'model/gltf-binary'}));
      }
      mv.src = GLB_URLS[name];
    }
    if (window.ATLAS_GLB && window.ATLAS_GLB[name]) return show();
    var s = document.createElement('script');
    s.src = '3d/' + name + '.glb.js'; s.onload = show;
    document.head.appendChild(s);
  });
}
function card(g){
  var el = document.createElement('div');
  el.className = 'card'; el.id = g.k;
  el.setAttribute('data-dof', g.d); el.setAttribute('data-links', g.l);
  var kind = g.j ? 'jointed' : 'disjointed';
  el.innerHTML = '<h2><a href="#' + g.k + '" title="link to this GRM">' + g.k + '</a></h2>'
    + '<div class="meta">' + g.d + ' DOF, ' + g.l + ' links, ' + g.g + ' gear pairs, ' + kind
    + '; inputs [' + g.i.join(', ') + ']; units ' + esc(g.u.join(', ')) + '</div>'
    + '<img src="svg/' + g.k + '.svg" alt="graph of GRM ' + g.k + '" loading="lazy" width="430" height="240">'
    + models(g)
    + g.m
    + g.c.map(function(t){ return '<div class="jump">jump-over: ' + esc(t) + '</div>'; }).join('')
    + g.x.map(function(t){ return '<div class="dec">' + esc(t) + '</div>'; }).join('')
    + (g.n > g.x.length ? '<div class="dec">(+' + (g.n - g.x.length) + ' more)</div>' : '');
  if (MODELS[g.k]) showModels(el);
  return el;
}
function renderMore(upto){
  var end = Math.min(shown.length, Math.max(rendered + BATCH, upto || 0));
  var frag = document.createDocumentFragment();
  for (; rendered < end; rendered++) frag.appendChild(card(shown[rendered]));
  cards.appendChild(frag);
  $('more').textContent = rendered < shown.length ? (shown.length - rendered) + ' more below' : '';
}
function apply(){
  var pat = null;
  $('perr').textContent = '';
  if (f.pattern.value.trim()){
    try { pat = parsePattern(f.pattern.value); } catch (e) { $('perr').textContent = e.message; }
  }
  var q = f.q.value.trim().toLowerCase();
  shown = ALL.filter(function(g){
    return (!f.dof.value || String(g.d) === f.dof.value)
      && (!f.links.value || String(g.l) === f.links.value)
      && (!f.unit.value || g.u.indexOf(f.unit.value) >= 0)
      && (!f.jump.checked || g.o === 1)
      && (!f.kind.value || (f.kind.value === 'jointed') === (g.j === 1))
      && (!q || g.search.indexOf(q) >= 0)
      && (!pat || matchesRows(pat, g.rows));
  });
  shown.sort(SORTS[f.sort.value] || SORTS.size);
  cards.innerHTML = ''; rendered = 0;
  $('shown').textContent = shown.length;
  renderMore();
}
function barMargin(){  // a card scrolled to (#KEY, by the browser or by openHash) clears the sticky filter bar
  document.documentElement.style.setProperty('--bar', ($('filters').offsetHeight + 8) + 'px');
}
function openHash(){
  var key = decodeURIComponent(location.hash.slice(1));
  if (!key) return;
  var i = shown.findIndex(function(g){ return g.k === key; });
  if (i < 0 && ALL.some(function(g){ return g.k === key; })){
    Object.keys(f).forEach(function(k){ if (f[k].type === 'checkbox') f[k].checked = false; else if (k !== 'sort') f[k].value = ''; });
    apply();
    i = shown.findIndex(function(g){ return g.k === key; });
  }
  if (i < 0) return;
  if (i >= rendered) renderMore(i + 1);
  var prev = document.querySelector('.card.target');
  if (prev) prev.classList.remove('target');
  var el = document.getElementById(key);
  el.classList.add('target');
  barMargin();
  el.scrollIntoView({block: 'start'});
}
function exportText(kind){
  var rows = shown.map(function(g){
    return {key: g.k, dof: g.d, links: g.l, gear_pairs: g.g, jointed: !!g.j, jump_over_capable: !!g.o, pattern: g.p,
            units: g.u, inputs: g.i, structure_matrix: g.a, jump_over_conditions: g.c};
  });
  var text, type;
  if (kind === 'json'){ text = JSON.stringify(rows, null, 1) + '\n'; type = 'application/json'; }
  else {
    var q = function(v){ v = String(v); return /[",\n]/.test(v) ? '"' + v.replace(/"/g, '""') + '"' : v; };
    text = 'key,dof,links,gear_pairs,jointed,jump_over_capable,pattern,units\n' + rows.map(function(r){
      return [r.key, r.dof, r.links, r.gear_pairs, +r.jointed, +r.jump_over_capable, r.pattern, r.units.join(' ')].map(q).join(',');
    }).join('\n') + '\n';
    type = 'text/csv';
  }
  return {text: text, type: type};
}
window.atlasExport = exportText;
function download(kind){
  var t = exportText(kind), text = t.text, type = t.type;
  var a = document.createElement('a');
  a.href = URL.createObjectURL(new Blob([text], {type: type}));
  a.download = 'grm-atlas.' + kind;
  document.body.appendChild(a); a.click(); a.remove();
}
['change', 'input'].forEach(function(ev){ Object.keys(f).forEach(function(k){ f[k].addEventListener(ev, apply); }); });
$('dl-json').addEventListener('click', function(){ download('json'); });
$('dl-csv').addEventListener('click', function(){ download('csv'); });
new IntersectionObserver(function(es){
  if (es.some(function(e){ return e.isIntersecting; }) && rendered < shown.length) renderMore();
}, {rootMargin: '800px'}).observe($('more'));
window.addEventListener('hashchange', openHash);
window.addEventListener('resize', barMargin);  // the bar wraps to more lines on a narrow window
barMargin();
apply();
openHash();
})();
"""


def _options(values, label) -> str:
    opts = [f'<option value="">{html.escape(label)}</option>'] + [
        f'<option value="{html.escape(str(v))}">{html.escape(str(v))}</option>' for v in values
    ]
    return "".join(opts)


def _card_files(args) -> tuple[str, str]:
    """(drawing SVG, data.js line) of one record: the costly part, run in the workers."""
    from .draw import svg_text

    rec, quick = args
    return (svg_text(GRM.from_json(rec.graph), quick=quick),
            json.dumps(card_data(rec), separators=(",", ":"), ensure_ascii=False))


def _chunks(it, n):
    chunk = []
    for x in it:
        chunk.append(x)
        if len(chunk) == n:
            yield chunk
            chunk = []
    if chunk:
        yield chunk


def write_report(out: Path, records: Iterable[GRMRecord], counts: list[dict] | None = None, title: str = "grm-atlas",
                 progress: Callable[[int], None] | None = None, full_layout: bool = False, jobs: int = 1,
                 models: Sequence[DesignModel] = ()) -> int:
    """Write DIR/index.html, DIR/data.js and DIR/svg/<key>.svg; returns the number of GRMs.

    ``models`` (:func:`atlas.view3d.build_models`) are shown on their GRMs' cards, each of which
    must be among ``records`` (GRMError otherwise, and nothing is written).

    Drawings use the quick layout (:func:`atlas.draw.layout` with ``quick=True``) unless
    ``full_layout``; with ``jobs`` > 1 they are laid out by that many processes (the same bytes:
    each drawing depends on its graph only). Records are consumed in chunks and written as they
    come, so memory holds one chunk of cards at a time. The counts table is ``counts`` (rows as
    atlas.store.atlas.counts gives them), by default that of the records written."""
    out = Path(out)
    _check_replaceable(out)
    # written beside it and renamed into place: an interrupted run leaves the previous report whole
    part = out.parent / f".{out.name}.{os.getpid()}.part"
    if part.exists():
        shutil.rmtree(part)
    try:
        n = _write_files(part, records, counts, title, progress, full_layout, jobs, models)
        _replace(part, out)
    except BaseException:
        shutil.rmtree(part, ignore_errors=True)
        raise
    return n


REPORT_FILES = {"index.html", "data.js", "atlas.json", "svg", "3d", "model-viewer"}


def _check_replaceable(out: Path) -> None:
    """A new folder, or one holding a report only: replacing it loses nothing else."""
    if not out.exists():
        return
    if not out.is_dir():
        raise GRMError(f"--out {out} is a file, not a folder")
    other = sorted(p.name for p in out.iterdir() if p.name not in REPORT_FILES)
    if other:
        more = f" and {len(other) - 3} more" if len(other) > 3 else ""
        raise GRMError(f"--out {out} holds files that are not a report's ({', '.join(other[:3])}{more}): "
                       f"name a new or empty folder, or a report's")


def _replace(part: Path, out: Path) -> None:
    """Rename ``part`` to ``out``, the old ``out`` (if any) removed; Ctrl-C and SIGTERM wait until
    both renames are done, so ``out`` is always one whole report."""
    old = out.parent / f".{out.name}.{os.getpid()}.old"
    stop = {signal.SIGINT, signal.SIGTERM}
    signal.pthread_sigmask(signal.SIG_BLOCK, stop)
    try:
        if out.exists():
            os.rename(out, old)
        os.rename(part, out)
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, stop)
    shutil.rmtree(old, ignore_errors=True)


def _write_files(out: Path, records, counts, title, progress, full_layout, jobs, models) -> int:
    (out / "svg").mkdir(parents=True)
    n, dofs, links, units, tally, keys = 0, set(), set(), set(), {}, set()
    pool = None
    if jobs > 1:
        import multiprocessing

        # workers ignore Ctrl-C (a terminal sends it to them too): the main process stops them
        pool = multiprocessing.get_context("fork").Pool(jobs, initializer=signal.signal, initargs=(signal.SIGINT, signal.SIG_IGN))
    ok = False
    try:
        with open(out / "data.js", "w", encoding="utf-8") as data:
            data.write('window.ATLAS_DATA = {"grms": [\n')
            for chunk in _chunks(records, 64):
                args = [(rec, not full_layout) for rec in chunk]
                files = pool.map(_card_files, args, chunksize=4) if pool else map(_card_files, args)
                for rec, (svg, line) in zip(chunk, files):
                    n = _write_card(out, data, rec, svg, line, n, dofs, links, units, progress)
                    keys.add(rec.key)
                    t = tally.setdefault((rec.dof, rec.links), [0, 0, 0])
                    t[0] += 1
                    t[1] += bool(rec.jointed)
                    t[2] += bool(rec.jump_over_capable)
            data.write("]};\n")
        ok = True
    finally:
        if pool and ok:
            pool.close()
            pool.join()
        elif pool:  # interrupted: the workers' tasks are abandoned (close and join would wait for ever)
            pool.terminate()
    if counts is None:  # the GRMs of this report, not the whole atlas (a filtered report)
        counts = [{"dof": d, "links": nl, "total": t, "disjointed": t - j, "jointed": j, "jump_over_capable": o}
                  for (d, nl), (t, j, o) in sorted(tally.items())]
    _write_models(out, models, keys)
    _write_page(out, n, counts, title, dofs, links, units, models)
    return n


def _write_models(out: Path, models, keys) -> None:
    """DIR/3d/<KEY>-<N>.glb and .glb.js of each model, and the viewer in DIR/model-viewer/."""
    if not models:
        return
    from .view3d import VIEWER_DIR, VIEWER_FILES, glb_script

    for m in models:
        if m.key not in keys:
            raise GRMError(f"--design {m.source}: its GRM {m.key} is not among the report's GRMs")
    (out / "3d").mkdir()
    for m in models:
        (out / "3d" / f"{m.name}.glb").write_bytes(m.glb)
        (out / "3d" / f"{m.name}.glb.js").write_text(glb_script(m), encoding="ascii")
    (out / "model-viewer").mkdir()
    for name in VIEWER_FILES:
        shutil.copyfile(VIEWER_DIR / name, out / "model-viewer" / name)


def _write_card(out, data, rec, svg, line, n, dofs, links, units, progress) -> int:
    (out / "svg" / f"{rec.key}.svg").write_text(svg, encoding="utf-8")
    data.write(("," if n else "") + line + "\n")
    dofs.add(rec.dof)
    links.add(rec.links)
    units.update(rec.unit_names)
    if progress:
        progress(1)
    return n + 1


def _models_script(models) -> str:
    """The viewer's script and each GRM's models (name, caption), for the page's JavaScript."""
    if not models:
        return ""
    from .view3d import VIEWER_JS, by_key

    table = {k: [{"n": m.name, "c": m.caption} for m in ms] for k, ms in by_key(models).items()}
    text = json.dumps(table, separators=(",", ":"), ensure_ascii=False).replace("</", "<\\/")
    return f'<script src="model-viewer/{VIEWER_JS}"></script>\n<script>window.ATLAS_MODELS = {text};</script>\n'


def _write_page(out, n, counts, title, dofs, links, units, models=()) -> None:
    from .units import _order, get

    rows = "".join(
        f"<tr><td>{r['dof']}</td><td>{r['links']}</td><td>{r['total']}</td><td>{r['disjointed']}</td>"
        f"<td>{r['jointed']}</td><td>{r['jump_over_capable']}</td></tr>"
        for r in counts
    )
    unit_list = sorted(units, key=lambda nm: _order(get(nm)))
    sorts = [("size", "DOF, links, key"), ("key", "key"), ("links_desc", "most links first"),
             ("gears", "fewest gear pairs"), ("decomps", "most decompositions"), ("jump", "most jump-over conditions")]
    sort_opts = "".join(f'<option value="{v}">{html.escape(t)}</option>' for v, t in sorts)
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<link rel="icon" href="data:,">
<style>{CSS}</style></head><body>
<h1>{html.escape(title)}: geared robot manipulators</h1>
<table class="counts"><thead><tr><th>DOF</th><th>links</th><th>total</th><th>disjointed</th><th>jointed</th><th>jump-over</th></tr></thead>
<tbody>{rows}</tbody></table>
<div id="filters">
<label>DOF <select id="f-dof">{_options(sorted(dofs), "any")}</select></label>
<label>links <select id="f-links">{_options(sorted(links), "any")}</select></label>
<label>unit <select id="f-unit">{_options(unit_list, "any")}</select></label>
<label>kind <select id="f-kind"><option value="">any</option><option value="jointed">jointed</option><option value="disjointed">disjointed</option></select></label>
<label><input type="checkbox" id="f-jump"> jump-over only</label>
<label>pattern <input type="search" id="f-pattern" placeholder="x x x / 0 * x / 0 x 0"></label><span id="perr"></span>
<label>search <input type="search" id="f-q" placeholder="key, unit, kind"></label>
<label>sort <select id="f-sort">{sort_opts}</select></label>
<span><b id="shown">{n}</b> of {n} GRMs shown</span>
<button type="button" id="dl-json">download JSON</button><button type="button" id="dl-csv">download CSV</button>
</div>
<div id="cards"></div>
<div id="more"></div>
<script src="data.js"></script>
{_models_script(models)}<script>{JS}</script>
</body></html>
"""
    (out / "index.html").write_text(page, encoding="utf-8")
    (out / "atlas.json").write_text(json.dumps({"count": n}) + "\n")
