"""The 3D view of saved gear-train designs: `report --design SAVED.json[#N]` writes each design's
GLB beside the report and shows it on its GRM's card in the vendored <model-viewer>;
`serve --design` shows it on the GRM's page. The GLBs here are small hand-written ones
(tests/glb_samples.py: rank + 1 coloured boxes) in place of the CAD model; in headless Chromium
the viewer loads them with no console error and a mouse drag turns the camera."""
from __future__ import annotations

import base64
import hashlib
import json
import math
import re
import sys
import urllib.error
import urllib.request
from pathlib import Path

import pytest

import atlas.view3d as V
from atlas.model import GRMError
from atlas_helpers import assert_one_line_error, built_db, example_key, free_port, invoke, serving
from glb_samples import boxes_glb, sample_glb
from test_report import _need_browser, chrome, severe

FIG3 = Path(__file__).resolve().parent / "data" / "fig3_designs.json"
ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    return str(built_db(tmp_path_factory, 3, 9))


@pytest.fixture
def fake_cad(monkeypatch):
    """The CAD extra's glb_bytes replaced by the sample GLBs."""
    monkeypatch.setattr(V, "default_glb", sample_glb)


def _saved():
    return json.loads(FIG3.read_text())


# ------------------------------------------------------------------ the designs and their names


def test_designs_named_by_file_and_rank():
    key = example_key("fig3")
    refs = V.read_designs([str(FIG3)])
    assert [(r.key, r.rank) for r in refs] == [(key, 1), (key, 2), (key, 3)]
    refs = V.read_designs([f"{FIG3}#2", str(FIG3), f"{FIG3}#2"])  # each design once, first-named order
    assert [r.rank for r in refs] == [2, 1, 3]
    assert [r.rank for r in V.read_designs([f"{FIG3}#3", f"{FIG3.parent}/../data/{FIG3.name}"])] == [3, 1, 2]


def test_two_files_with_one_name_are_refused(tmp_path):
    other = tmp_path / "other.json"
    other.write_text(FIG3.read_text())
    assert [r.rank for r in V.read_designs([f"{FIG3}#1", f"{other}#2"])] == [1, 2]
    with pytest.raises(GRMError, match=re.escape(f"--design {other}#1: design 1 of GRM {example_key('fig3')} is named by {FIG3} too")):
        V.read_designs([str(FIG3), f"{other}#1"])


def test_captions():
    assert V.caption(_saved()["designs"][0]) == (
        "design 1: 180 teeth; 7-8 36/18, 7-6 18/18 bevel, 6-9 18/18 bevel, 9-3 36/18 internal, 8-4 18/18")
    assert V.caption({"rank": 4, "total_teeth": 60, "pairs": [
        {"pair": [2, 3], "teeth": [20, 30], "kind": "external", "idler_teeth": [10]}]}) == (
        "design 4: 60 teeth; 2-3 20/30 (idlers 10)")


@pytest.mark.parametrize("spec, needle", [
    ("{d}/none.json", "no such file"),
    ("{fig3}#9", "no design of rank 9 (ranks 1..3)"),
    ("{fig3}#x", "after '#' comes a design rank"),
    ("{fig3}#0", "after '#' comes a design rank"),
    ("{d}/not.json", "not JSON"),
    ("{d}/grm.json", "needs 'grm' and 'designs' keys"),
])
def test_bad_design_names(tmp_path, spec, needle):
    (tmp_path / "not.json").write_text("{")
    (tmp_path / "grm.json").write_text(json.dumps(_saved()["grm"]))
    spec = spec.format(d=tmp_path, fig3=FIG3)
    with pytest.raises(GRMError, match=re.escape(needle)) as e:
        V.read_designs([spec])
    assert str(e.value).startswith(f"--design {spec}: ")


def test_a_model_that_is_not_a_glb_is_refused():
    with pytest.raises(GRMError, match="not a binary glTF"):
        V.build_models(V.read_designs([f"{FIG3}#1"]), make_glb=lambda saved, rank: b"solid x\n")


def test_the_missing_extra_is_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "atlas.cad", None)  # `import atlas.cad` raises ImportError
    with pytest.raises(GRMError, match=re.escape("pip install 'grm-atlas[cad]'")):
        V.build_models(V.read_designs([f"{FIG3}#1"]))


# ------------------------------------------------------------------ the vendored viewer


def test_the_vendored_viewer_is_the_pinned_one():
    script = (ROOT / "scripts" / "vendor_viewer.sh").read_text()
    sha = re.search(r"^JS_SHA256=([0-9a-f]{64})$", script, re.M).group(1)
    lic = re.search(r"^LICENSE_SHA256=([0-9a-f]{64})$", script, re.M).group(1)
    js = V.VIEWER_DIR / V.VIEWER_JS
    assert hashlib.sha256(js.read_bytes()).hexdigest() == sha
    assert hashlib.sha256((V.VIEWER_DIR / "LICENSE").read_bytes()).hexdigest() == lic
    assert 500_000 < js.stat().st_size < 1_500_000
    assert re.search(r"^VERSION=4\.4\.0$", script, re.M)
    assert '"model-viewer/*"' in (ROOT / "pyproject.toml").read_text()  # shipped in the wheel


# ------------------------------------------------------------------ the static report


def _script_srcs(page: str) -> list[str]:
    return re.findall(r"<script[^>]*\bsrc=\"([^\"]*)\"", page)


def test_report_with_designs(db, tmp_path, fake_cad):
    key = example_key("fig3")
    out = tmp_path / "site"
    # --links 8 leaves fig3 (9 links) out: the named design adds its card
    r = invoke("report", "--out", out, "--db", db, "--links", "8", "-q", "--design", FIG3)
    assert r.exit_code == 0, r.output
    assert r.stdout == f"wrote 5 GRMs (+1 of --design); 3 3D models to {out / 'index.html'}\n"
    data = json.loads((out / "data.js").read_text().removeprefix("window.ATLAS_DATA = ").rstrip().rstrip(";"))["grms"]
    assert len(data) == 6 and data[-1]["k"] == key and data[-1]["l"] == 9
    assert sorted(p.name for p in (out / "3d").iterdir()) == sorted(
        f"{key}-{n}.glb{x}" for n in (1, 2, 3) for x in ("", ".js"))
    for n in (1, 2, 3):
        glb = (out / "3d" / f"{key}-{n}.glb").read_bytes()
        assert glb == boxes_glb(n + 1)
        js = (out / "3d" / f"{key}-{n}.glb.js").read_text()
        b64 = re.fullmatch(r'\(window\.ATLAS_GLB = window\.ATLAS_GLB \|\| \{\}\)\["' + key + f'-{n}"\\] = "([A-Za-z0-9+/=]+)";\n', js)
        assert base64.b64decode(b64.group(1)) == glb
    assert (out / "model-viewer" / V.VIEWER_JS).read_bytes() == V.viewer_bytes()
    assert (out / "model-viewer" / "LICENSE").read_bytes() == (V.VIEWER_DIR / "LICENSE").read_bytes()
    page = (out / "index.html").read_text()
    assert _script_srcs(page) == ["data.js", f"model-viewer/{V.VIEWER_JS}"]  # all local, no CDN
    assert "https://" not in page and "http://" not in page.replace("http://www.w3.org", "")
    models = json.loads(re.search(r"window\.ATLAS_MODELS = (\{.*?\});</script>", page).group(1))
    caps = [V.caption(d) for d in _saved()["designs"]]
    assert models == {key: [{"n": f"{key}-{n}", "c": caps[n - 1]} for n in (1, 2, 3)]}
    # one design by #N; the report of that run replaces the previous one whole
    r = invoke("report", "--out", out, "--db", db, "-q", "--design", f"{FIG3}#2")
    assert r.exit_code == 0, r.output
    assert r.stdout == f"wrote 49 GRMs; 1 3D model to {out / 'index.html'}\n"
    assert sorted(p.name for p in (out / "3d").iterdir()) == [f"{key}-2.glb", f"{key}-2.glb.js"]


def test_report_without_designs_has_no_viewer(db, tmp_path):
    out = tmp_path / "plain"
    assert invoke("report", "--out", out, "--db", db, "-q").exit_code == 0
    page = (out / "index.html").read_text()
    assert _script_srcs(page) == ["data.js"] and "ATLAS_MODELS =" not in page
    assert sorted(p.name for p in out.iterdir()) == ["atlas.json", "data.js", "index.html", "svg"]


def _tree(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_report_design_errors_write_nothing(db, tmp_path, monkeypatch):
    out = tmp_path / "site"
    assert invoke("report", "--out", out, "--db", db, "--links", "8", "-q").exit_code == 0
    before = _tree(out)
    small = _two_dof(tmp_path)
    r = invoke("report", "--out", out, "--db", small, "-q", "--design", FIG3)
    assert_one_line_error(r, f"--design {FIG3}", example_key("fig3"), "is not in the atlas")
    r = invoke("report", "--out", out, "--db", db, "-q", "--design", f"{FIG3}#7")
    assert_one_line_error(r, "no design of rank 7")
    monkeypatch.setitem(sys.modules, "atlas.cad", None)  # the CAD extra is not installed
    r = invoke("report", "--out", out, "--db", db, "-q", "--design", FIG3)
    assert_one_line_error(r, "pip install 'grm-atlas[cad]'")
    assert _tree(out) == before  # the previous report whole
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []  # no half-written folder


def _two_dof(tmp_path):
    p = tmp_path / "two.sqlite"
    assert invoke("enumerate", "--dof", "2", "--max-links", "5", "--db", p, "--quiet").exit_code == 0
    return p


def _orbit(drv, mv):
    return drv.execute_script("var o = arguments[0].getCameraOrbit(); return [o.theta, o.phi, o.radius]", mv)


def _check_viewer(drv, mv, timeout_s: float = 20):
    """The <model-viewer> has loaded its GLB (its 'load' event) within ``timeout_s``, and a mouse
    drag turns the camera. (A CAD model of some 20 MB takes about 35 s in software WebGL.)"""
    from selenium.webdriver.common.action_chains import ActionChains

    drv.set_script_timeout(timeout_s + 10)
    drv.execute_script("arguments[0].scrollIntoView({block: 'center'})", mv)
    loaded = drv.execute_async_script(
        "var mv = arguments[0], done = arguments[arguments.length - 1];"
        "if (mv.loaded) return done('loaded');"
        f"var t = setTimeout(function(){{ done('timeout'); }}, {int(timeout_s * 1000)});"
        "mv.addEventListener('load', function(){ clearTimeout(t); done('load'); });"
        "mv.addEventListener('error', function(e){ clearTimeout(t); done('error ' + (e.detail && e.detail.type)); });", mv)
    assert loaded in ("load", "loaded"), loaded
    assert drv.execute_script("return arguments[0].loaded", mv) is True
    before = _orbit(drv, mv)
    # the viewer's interaction prompt may swing the camera by some 0.2 rad before the first drag:
    # a drag of about a third of a turn, compared with a wide margin (angles modulo a full turn)
    (ActionChains(drv).move_to_element_with_offset(mv, -50, 0).click_and_hold().move_by_offset(50, 0).pause(0.1)
     .move_by_offset(50, 0).release().perform())
    drv.execute_script("return new Promise(r => setTimeout(r, 800))")
    theta, phi, radius = _orbit(drv, mv)
    turn = abs(theta - before[0]) % (2 * math.pi)
    assert 0.6 < min(turn, 2 * math.pi - turn), (before, theta)  # the drag turned the camera about the model
    assert radius == pytest.approx(before[2], rel=1e-6)  # turned, not zoomed


def test_report_viewer_in_headless_chromium(db, tmp_path, fake_cad):
    _need_browser()
    from selenium.webdriver.common.by import By

    key = example_key("fig3")
    out = tmp_path / "site"
    assert invoke("report", "--out", out, "--db", db, "-q", "--design", FIG3).exit_code == 0
    drv = chrome(tmp_path)
    try:
        drv.get((out / "index.html").resolve().as_uri() + "#" + key)  # opened from disk, as a user does
        card = drv.find_element(By.ID, key)
        viewers = card.find_elements(By.CSS_SELECTOR, "figure.model3d model-viewer")
        assert [v.get_attribute("data-glb") for v in viewers] == [f"{key}-{n}" for n in (1, 2, 3)]
        assert all(v.get_attribute("camera-controls") is not None for v in viewers)
        caps = [f.text for f in card.find_elements(By.CSS_SELECTOR, "figure.model3d figcaption")]
        assert caps == [V.caption(d) + " (GLB)" for d in _saved()["designs"]]
        for mv in (viewers[0], viewers[2]):
            _check_viewer(drv, mv)
        assert severe(drv) == []
    finally:
        drv.quit()


# ------------------------------------------------------------------ the served page


@pytest.fixture(scope="module")
def served(db, tmp_path_factory):
    pytest.importorskip("datasette")
    glbs = tmp_path_factory.mktemp("glb")
    for n in (1, 2, 3):
        (glbs / f"{n}.glb").write_bytes(sample_glb({}, n))
    with serving(db, 90, extra=["--design", f"{FIG3}#1", "--design", f"{FIG3}#3"], glb_dir=glbs) as (base, proc):
        yield base, proc


def _get(url):
    try:
        with urllib.request.urlopen(url, timeout=30) as r:
            return r.status, r.headers.get("Content-Type"), r.read()
    except urllib.error.HTTPError as e:
        return e.code, e.headers.get("Content-Type"), e.read()


def test_served_models(served):
    base, _ = served
    key = example_key("fig3")
    status, ctype, page = _get(f"{base}/-/grm/{key}")
    page = page.decode()
    assert status == 200
    tags = re.findall(r'<model-viewer src="([^"]+)" camera-controls[^>]*data-rank="(\d)"', page)
    assert tags == [(f"/-/grm/{key}/design-1.glb", "1"), (f"/-/grm/{key}/design-3.glb", "3")]
    assert f'<script src="{"/-/grm-atlas/" + V.VIEWER_JS}"></script>' in page
    assert all(not s.startswith(("http:", "https:", "//")) for s in _script_srcs(page))
    assert V.caption(_saved()["designs"][2]) in page
    for n in (1, 3):
        status, ctype, body = _get(f"{base}/-/grm/{key}/design-{n}.glb")
        assert (status, ctype, body) == (200, "model/gltf-binary", boxes_glb(n + 1))
    assert _get(f"{base}/-/grm/{key}/design-2.glb")[0] == 404  # not named on the command line
    status, ctype, body = _get(f"{base}/-/grm-atlas/{V.VIEWER_JS}")
    assert status == 200 and ctype.startswith("text/javascript") and body == V.viewer_bytes()
    other = json.loads(_get(f"{base}/atlas/atlas_grms.json?_shape=array&links=8")[2])[0]["key"]
    status, _, page = _get(f"{base}/-/grm/{other}")
    assert status == 200 and b"<model-viewer" not in page and V.VIEWER_JS.encode() not in page


def test_served_viewer_in_headless_chromium(served, tmp_path):
    _need_browser()
    from selenium.webdriver.common.by import By

    base, _ = served
    key = example_key("fig3")
    drv = chrome(tmp_path)
    try:
        drv.get(f"{base}/-/grm/{key}")
        viewers = drv.find_elements(By.CSS_SELECTOR, "#grm-models model-viewer")
        assert len(viewers) == 2
        for mv in viewers:
            _check_viewer(drv, mv)
        assert severe(drv) == []
    finally:
        drv.quit()


def test_serve_design_errors(tmp_path, monkeypatch):
    pytest.importorskip("datasette")
    small = _two_dof(tmp_path)
    r = invoke("serve", "--db", small, "--design", FIG3)
    assert_one_line_error(r, f"--design {FIG3}", example_key("fig3"), "is not in the atlas")
    r = invoke("serve", "--db", small, "--design", tmp_path / "none.json")
    assert_one_line_error(r, "no such file")
    monkeypatch.setitem(sys.modules, "atlas.cad", None)
    db3 = tmp_path / "three.sqlite"
    assert invoke("enumerate", "--dof", "3", "--max-links", "9", "--db", db3, "--quiet").exit_code == 0
    r = invoke("serve", "--db", db3, "--design", FIG3, "--port", free_port())  # fails before it serves
    assert_one_line_error(r, "pip install 'grm-atlas[cad]'")
