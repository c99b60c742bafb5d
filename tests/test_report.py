"""The HTML atlas: written from a 3-DOF atlas up to 10 links, opened in headless
Chromium (Debian's package, installed by .ci/run): no console errors, cards loaded in batches as
the page scrolls, filters, the pattern search against `list --pattern`, sorting, one anchor per
GRM, downloads of the shown rows, brackets that stretch to the matrix; a screenshot is checked."""
import csv
import io
import json
import os
import shutil
import struct
from xml.etree import ElementTree as ET

import pytest
from click.testing import CliRunner

from atlas.cli import cli

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
# column order matters in the second and third: the CLI matches up to a permutation of columns
PATTERNS = ("x x x / x x x / 0 0 x", "x * * / 0 x * / 0 0 x", "* x * / * 0 x / x * 0")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    db = str(tmp / "a.sqlite")
    r = CliRunner().invoke(cli, ["enumerate", "--dof", "3", "--max-links", "10", "--db", db, "--quiet"])
    assert r.exit_code == 0, r.output
    out = tmp / "site"
    r = CliRunner().invoke(cli, ["report", "--out", str(out), "--db", db, "--quiet"])
    assert r.exit_code == 0, r.output
    return out, db


def _data(out):
    text = (out / "data.js").read_text()
    prefix = "window.ATLAS_DATA = "
    assert text.startswith(prefix) and text.rstrip().endswith(";")
    return json.loads(text[len(prefix):].rstrip().rstrip(";"))["grms"]


def _cli_json(args):
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    return out if isinstance(out, list) else out["grms"]


def test_report_files(report):
    out, db = report
    page = (out / "index.html").read_text()
    grms = _data(out)
    assert len(grms) == 193
    keys = [g["k"] for g in grms]
    listed = _cli_json(["list", "--db", db, "--format", "json"])
    assert keys == [g["key"] for g in listed]  # the atlas order
    site = page + (out / "data.js").read_text()
    assert "http://" not in site.replace("http://www.w3.org", "") and "https://" not in site
    assert all(g["m"].startswith('<math display="block">') and 'stretchy="true"' in g["m"] for g in grms)
    assert "mfenced" not in site  # not in MathML Core: Chromium would not draw it
    svgs = sorted((out / "svg").glob("*.svg"))
    assert sorted(p.stem for p in svgs) == sorted(keys)
    g0 = grms[0]
    tree = ET.parse(out / "svg" / f"{g0['k']}.svg")
    ids = {e.get("id") for e in tree.iter() if e.get("id")}
    assert len([i for i in ids if i.endswith(tuple(f"-link-{v}" for v in range(g0["l"]))) and not i.startswith("label")]) == g0["l"]
    assert len([i for i in ids if i.startswith("gear-")]) == g0["g"]


def test_report_errors(tmp_path):
    r = CliRunner().invoke(cli, ["report", "--out", str(tmp_path / "x"), "--db", str(tmp_path / "none.sqlite")])
    assert r.exit_code == 2 and "no atlas database" in r.stderr


def _need_browser():
    if CHROMIUM and DRIVER:
        return
    if os.environ.get("CI"):
        pytest.fail("CI must install chromium and chromium-driver (.ci/run does)")
    pytest.skip("headless Chromium not installed here (apt-get install chromium chromium-driver)")


def chrome(tmp_path, width=1400, height=1000):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
              "--disable-background-networking", "--disable-component-update", "--disable-sync",
              f"--user-data-dir={tmp_path / 'profile'}", f"--window-size={width},{height}"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver.Chrome(service=Service(DRIVER), options=opts)


def severe(drv):
    return [e for e in drv.get_log("browser") if e.get("level") == "SEVERE"]


def test_report_in_headless_chromium(report, tmp_path):
    _need_browser()
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support.ui import Select

    out, db = report
    drv = chrome(tmp_path)
    try:
        drv.get((out / "index.html").resolve().as_uri())
        n_cards = lambda: drv.execute_script("return document.querySelectorAll('.card').length")  # noqa: E731
        shown = lambda: int(drv.find_element(By.ID, "shown").text)  # noqa: E731
        assert shown() == 193
        first = n_cards()
        assert 0 < first < 193  # a first batch, not the whole atlas
        for _ in range(20):  # scrolling to the end loads the rest, batch by batch
            drv.execute_script("window.scrollTo(0, document.body.scrollHeight)")
            drv.implicitly_wait(0)
            if n_cards() == 193:
                break
            drv.execute_script("return new Promise(r => setTimeout(r, 150))")
        assert n_cards() == 193

        # brackets that stretch: each bracket is as tall as the table it encloses
        h = drv.execute_script(
            "var m = document.querySelector('.card math'); var o = m.querySelectorAll('mo');"
            "return [o[0].getBoundingClientRect().height, o[o.length-1].getBoundingClientRect().height,"
            "m.querySelector('mtable').getBoundingClientRect().height]")
        assert h[2] > 40 and h[0] >= 0.9 * h[2] and h[1] >= 0.9 * h[2], h

        drv.find_element(By.ID, "f-jump").click()
        jump = shown()
        assert jump == len(_cli_json(["list", "--db", db, "--jump-over", "--format", "json"]))
        drv.find_element(By.ID, "f-jump").click()
        Select(drv.find_element(By.ID, "f-links")).select_by_value("9")
        assert shown() == 43
        Select(drv.find_element(By.ID, "f-unit")).select_by_value("JU-3")
        assert shown() == len(_cli_json(["list", "--db", db, "--links", "9", "--unit", "JU-3", "--format", "json"])) > 0
        Select(drv.find_element(By.ID, "f-links")).select_by_value("")
        Select(drv.find_element(By.ID, "f-unit")).select_by_value("")

        # the pattern search has the CLI's semantics (column order free)
        box = drv.find_element(By.ID, "f-pattern")
        for p in PATTERNS:
            want = _cli_json(["list", "--db", db, "--pattern", p, "--format", "json"])
            assert len(want) > 0
            box.clear()
            box.send_keys(p)
            assert shown() == len(want), p
            got = drv.execute_script("return JSON.parse(window.atlasExport('json').text).map(r => r.key)")
            assert sorted(got) == sorted(g["key"] for g in want)
        box.clear()
        box.send_keys("x x / 0")
        assert "square" in drv.find_element(By.ID, "perr").text
        box.clear()
        assert shown() == 193

        # sorting, and the CSV download of the shown rows
        Select(drv.find_element(By.ID, "f-sort")).select_by_value("links_desc")
        rows = list(csv.DictReader(io.StringIO(drv.execute_script("return window.atlasExport('csv').text"))))
        assert len(rows) == 193 and rows[0]["links"] == "10" and rows[-1]["links"] == "7"
        Select(drv.find_element(By.ID, "f-sort")).select_by_value("size")

        # one anchor per GRM: index.html#KEY renders and scrolls to that card, even past a filter
        last = _data(out)[-1]["k"]
        at = f"var e = document.getElementById('{last}'); return e && e.classList.contains('target') ? e.getBoundingClientRect().top : null"
        Select(drv.find_element(By.ID, "f-links")).select_by_value("8")
        drv.execute_script("location.hash = '#" + last + "'")
        top = drv.execute_script(at)
        assert top is not None and 0 <= top < 900 and shown() == 193  # in view (the last card cannot reach the top)
        drv.get("about:blank")
        drv.get((out / "index.html").resolve().as_uri() + "#" + last)
        top = drv.execute_script(at)
        assert top is not None and 0 <= top < 900

        shot = tmp_path / "report.png"
        assert drv.save_screenshot(str(shot))
        data = shot.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        w, h = struct.unpack(">II", data[16:24])
        assert w >= 1000 and h >= 500
        assert severe(drv) == []
    finally:
        drv.quit()


def test_svg_text_matches_the_matplotlib_drawing():
    """The report's SVG, written from the layout, has the groups (ids, classes) of draw's SVG and
    puts each link where the layout says; quick layouts are deterministic and valid."""
    import re

    from atlas.draw import SVG_PX, layout, render, svg_text
    from atlas.model import load_example

    g = load_example("fig3")
    coords = layout(g)
    text = svg_text(g, coords)
    ET.fromstring(text)
    ours = dict(re.findall(r'<g id="([^"]+)" class="([^"]+)"', text))
    theirs = dict(re.findall(r'<g id="([^"]+)" class="([^"]+)"', render(g, "svg", coords=coords).decode()))
    assert ours == theirs and len(ours) == 2 * 9 + 2 * 8 + 5
    xs = {v: float(m) for v, m in re.findall(r'id="(?:primary|input|secondary)-link-(\d+)" class="[^"]+"><(?:circle cx|rect x)="([-\d.]+)"', text)}
    assert len(xs) == 9
    assert xs["4"] - xs["1"] == pytest.approx((coords[4][0] - coords[1][0]) * SVG_PX)
    q = layout(g, quick=True)
    assert q == layout(g, quick=True) and set(q) == set(g.links)
    assert svg_text(g, quick=True) == svg_text(g, q)


def test_report_jobs_and_filters_same_bytes(report, tmp_path):
    """--jobs 2 writes the same files as --jobs 1; a filtered report holds just those GRMs."""
    _, db = report
    trees = []
    for jobs in ("1", "2"):
        out = tmp_path / f"j{jobs}"
        r = CliRunner().invoke(cli, ["report", "--out", str(out), "--db", db, "--links", "9", "--jobs", jobs, "--quiet"])
        assert r.exit_code == 0, r.output
        trees.append({p.relative_to(out): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()})
    assert trees[0] == trees[1]
    assert len([p for p in trees[0] if p.suffix == ".svg"]) == 43
    assert [g["k"] for g in _data(tmp_path / "j1")] == [g["key"] for g in _cli_json(["list", "--db", db, "--links", "9", "--format", "json"])]
