"""`grm-atlas serve`: Datasette on a 3-DOF atlas up to 9 links, started on a free port
of 127.0.0.1 in a subprocess. Over HTTP: the views, facets, canned queries (pattern with the CLI's
semantics, unit, jump-over by size), a GRM's page, SVG and JSON, writes refused and the file
unchanged. In headless Chromium: the atlas table, a facet, a GRM's page with its matrix and
drawing, the pattern canned query, no console errors."""
from __future__ import annotations

import hashlib
import json
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.parse
import urllib.request

import pytest
from click.testing import CliRunner

from atlas.canonical import analyse, canonicalize
from atlas.cli import cli
from atlas.model import load_example
from test_report import _cli_json, _need_browser, chrome, severe

pytest.importorskip("datasette")
PATTERN = "x * * / 0 x * / 0 0 x"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _get(url, data=None, method=None):
    req = urllib.request.Request(url, data=data, method=method)
    try:
        with urllib.request.urlopen(req, timeout=30) as r:
            return r.status, r.read().decode()
    except urllib.error.HTTPError as e:
        return e.code, e.read().decode(errors="replace")


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("serve")
    db = str(tmp / "a.sqlite")
    r = CliRunner().invoke(cli, ["enumerate", "--dof", "3", "--max-links", "9", "--db", db, "--quiet"])
    assert r.exit_code == 0, r.output
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "atlas.cli", "serve", "--db", db, "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.time() + 90
        while True:
            try:
                if _get(base + "/-/versions.json")[0] == 200:
                    break
            except OSError:
                pass
            assert proc.poll() is None, proc.communicate()
            assert time.time() < deadline, "serve did not answer within 90 s"
            time.sleep(0.3)
        yield base, db
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()


def _rows(base, path, **params):
    q = urllib.parse.urlencode({**params, "_shape": "array", "_size": "max"})
    status, body = _get(f"{base}{path}.json?{q}")
    assert status == 200, body
    return json.loads(body)


def _sha(db):
    return hashlib.sha256(open(db, "rb").read()).hexdigest()


def test_serve_over_http(server):
    base, db = server
    rows = _rows(base, "/atlas/atlas_grms")
    assert len(rows) == 49 and {r["dof"] for r in rows} == {3}
    md = json.loads(_get(base + "/-/metadata.json")[1])
    assert md["title"].startswith("grm-atlas") and set(md["databases"]["atlas"]["queries"]) >= {"pattern", "unit", "jump_over_by_size"}
    status, page = _get(base + "/atlas/atlas_grms")
    assert status == 200 and "The structure matrix A as JSON rows" in page  # column descriptions shown
    status, body = _get(base + "/atlas/atlas_grms.json?_facet=links")
    table = json.loads(body)
    facets = table["facet_results"]
    assert {"dof", "links", "jointed", "jump_over_capable", "units_json"} <= set(facets)  # from the metadata
    assert {f["value"]: f["count"] for f in facets["links"]["results"]} == {7: 1, 8: 5, 9: 43}
    assert len(_rows(base, "/atlas/atlas_grms", links=9, jump_over_capable=1)) == 4
    # canned queries: the CLI's answers
    for p in (PATTERN, "x x x / x x x / 0 0 x"):
        got = sorted(r["key"] for r in _rows(base, "/atlas/pattern", pattern=p))
        assert got == sorted(g["key"] for g in _cli_json(["list", "--db", db, "--pattern", p, "--format", "json"]))
    got = sorted(r["key"] for r in _rows(base, "/atlas/unit", unit="JU-3"))
    assert got == sorted(g["key"] for g in _cli_json(["list", "--db", db, "--unit", "JU-3", "--format", "json"])) != []
    by_size = _rows(base, "/atlas/jump_over_by_size")
    assert [(r["links"], r["grms"], r["jump_over_capable"]) for r in by_size] == [(7, 1, 0), (8, 5, 0), (9, 43, 4)]
    jo = _rows(base, "/atlas/jump_over_of_size", dof=3, links=9)
    assert len(jo) == len(_rows(base, "/atlas/atlas_jump_overs")) > 0
    # the GRM's page, drawing and record (Fig. 3 is in the atlas)
    key = canonicalize(analyse(load_example("fig3"))).key
    status, page = _get(f"{base}/-/grm/{key}")
    assert status == 200 and 'id="grm-matrix"' in page and "<math" in page and 'class="node input"' in page
    assert "JU-3" in page
    status, svg = _get(f"{base}/-/grm/{key}.svg")
    assert status == 200 and svg.startswith("<svg") and svg.count('class="edge gear"') == 5
    status, body = _get(f"{base}/-/grm/{key}.json")
    rec = json.loads(body)
    shown = json.loads(CliRunner().invoke(cli, ["show", key, "--db", db, "--format", "json"]).stdout)
    assert {k: rec[k] for k in shown if k in rec} == {k: shown[k] for k in shown if k in rec}
    assert {"graph", "structure_matrix", "decompositions", "jump_over"} <= set(rec)
    (j,) = rec["jump_over"]  # the paper's: joint 2 free of input 5 (here renumbered canonically)
    col = rec["graph"]["inputs"].index(j["input"])
    assert j["joint"] == 2 and col == 1 and f"joint 2, input {j['input']} (column 1): " in page and j["condition"] in page
    assert _get(f"{base}/-/grm/{key[:8]}")[0] == 200  # a unique prefix redirects to the key
    assert _get(f"{base}/-/grm/ffffffffffff")[0] == 404


def test_writes_are_refused(server):
    base, db = server
    before = _sha(db)
    for sql in ("insert into meta (name, value) values ('x', 'y')", "delete from grms", "drop view atlas_grms",
                "update grms set dof = 9", "pragma user_version = 7"):
        status, body = _get(f"{base}/atlas.json?" + urllib.parse.urlencode({"sql": sql}))
        assert status >= 400 or json.loads(body).get("ok") is False, (sql, status, body[:200])
    data = json.dumps({"row": {"name": "x", "value": "y"}}).encode()
    for path in ("/atlas/meta/-/insert", "/atlas/-/create", "/atlas/grms/1/-/delete", "/atlas/atlas_grms"):
        assert _get(base + path, data=data, method="POST")[0] >= 400, path
    assert _sha(db) == before
    assert len(_rows(base, "/atlas/atlas_grms")) == 49


def test_serve_errors(tmp_path):
    r = CliRunner().invoke(cli, ["serve", "--db", "postgresql+psycopg://u@127.0.0.1:1/none"])
    assert r.exit_code == 2 and "SQLite" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = CliRunner().invoke(cli, ["serve", "--db", str(tmp_path / "none.sqlite")])
    assert r.exit_code == 2 and "no atlas database" in r.stderr


def test_serve_in_headless_chromium(server, tmp_path):
    _need_browser()
    from selenium.webdriver.common.by import By

    base, db = server
    drv = chrome(tmp_path)
    try:
        drv.get(base + "/atlas/atlas_grms")
        assert "49 rows" in drv.find_element(By.CSS_SELECTOR, "h3").text
        # a facet: links = 9
        facet = drv.find_element(By.CSS_SELECTOR, '.facet-info[data-column="links"]')
        facet.find_element(By.XPATH, ".//a[normalize-space(text())='9']").click()
        assert "links=9" in drv.current_url
        assert "43 rows" in drv.find_element(By.CSS_SELECTOR, "h3").text
        # one GRM's page, from its key in the table
        link = drv.find_element(By.CSS_SELECTOR, "td.col-key a")
        key = link.text
        link.click()
        assert drv.current_url.endswith(f"/-/grm/{key}")
        assert key in drv.find_element(By.ID, "grm-key").text
        h = drv.execute_script(
            "var m = document.querySelector('#grm-matrix math'); var o = m.querySelectorAll('mo');"
            "return [o[0].getBoundingClientRect().height, m.querySelector('mtable').getBoundingClientRect().height,"
            " m.querySelectorAll('mtr').length]")
        assert h[2] == 3 and h[1] > 40 and h[0] >= 0.9 * h[1], h
        nodes = drv.find_elements(By.CSS_SELECTOR, "#grm-drawing svg g.node")
        assert len(nodes) == 9 and drv.find_element(By.CSS_SELECTOR, "#grm-drawing svg").size["width"] > 100
        # the pattern canned query, through its form
        drv.get(base + "/atlas/pattern")
        box = drv.find_element(By.CSS_SELECTOR, 'input[name="pattern"]')
        box.send_keys(PATTERN)
        box.submit()
        want = _cli_json(["list", "--db", db, "--pattern", PATTERN, "--format", "json"])
        got = [a.text for a in drv.find_elements(By.CSS_SELECTOR, "td.col-key a")]
        assert sorted(got) == sorted(g["key"] for g in want) and len(got) > 0
        assert severe(drv) == []
    finally:
        drv.quit()


def test_sql_function_is_the_cli_pattern_match():
    from atlas.pattern import parse_pattern
    from atlas.serve.plugin import matches_pattern

    stored = "x x x / 0 0 x / 0 x 0"
    matrix = json.dumps([["1", "1", "1"], ["0", "0", "e_3_9"], ["0", "e_4_8", "0"]])
    for p in ("x x x / 0 x 0 / 0 0 x", "x * * / 0 x * / 0 * x", "x x x / x 0 0 / 0 0 x", "* * * / * * * / * * *", "x x / 0 x"):
        want = int(parse_pattern(p).matches_rows([r.split() for r in stored.split(" / ")]))
        assert matches_pattern(stored, p) == matches_pattern(matrix, p) == want
    assert matches_pattern(stored, "x x x / 0 x 0 / 0 0 x") == 1  # columns 2 and 3 swapped
    assert matches_pattern(stored, "") is None
    with pytest.raises(ValueError, match="square"):
        matches_pattern(stored, "x x / 0")
