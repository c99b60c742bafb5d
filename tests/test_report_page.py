"""The static report's page: its counts table describes the GRMs of the report (a filtered report
counts what it holds, not the whole atlas), and index.html#KEY shows the card clear of the sticky
filter bar (scroll-margin-top from the bar's height), in headless Chromium."""
from __future__ import annotations

import json
import re

import pytest

from atlas_helpers import built_db, invoke
from test_report import _need_browser, chrome, severe

ROW = re.compile(r"<tr><td>(\d+)</td><td>(\d+)</td><td>(\d+)</td><td>(\d+)</td><td>(\d+)</td><td>(\d+)</td></tr>")
COLS = ("dof", "links", "total", "disjointed", "jointed", "jump_over_capable")


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    return str(built_db(tmp_path_factory, "2-3", 8))


def _table(out):
    page = (out / "index.html").read_text()
    return [dict(zip(COLS, map(int, m))) for m in ROW.findall(page)]


def _counts(db, *filters):
    """The counts of the GRMs `list` gives for the filters, as the counts command tabulates them."""
    rows = json.loads(invoke("list", "--db", db, "--format", "json", "--fields", "dof,links,jointed,jump_over_capable", *filters).stdout)
    out = {}
    for r in rows:
        t = out.setdefault((r["dof"], r["links"]), {"dof": r["dof"], "links": r["links"], "total": 0, "disjointed": 0,
                                                    "jointed": 0, "jump_over_capable": 0})
        t["total"] += 1
        t["jointed" if r["jointed"] else "disjointed"] += 1
        t["jump_over_capable"] += bool(r["jump_over_capable"])
    return [out[k] for k in sorted(out)]


def test_the_counts_table_is_the_reports(db, tmp_path):
    out = tmp_path / "all"
    assert invoke("report", "--out", out, "--db", db, "-q").exit_code == 0
    whole = json.loads(invoke("counts", "--db", db, "--format", "json").stdout)
    assert _table(out) == whole  # unfiltered: the atlas's own table
    for filters in (["--dof", "3"], ["--links", "8"], ["--jump-over"], ["--dof", "2", "--limit", "5"]):
        out = tmp_path / "-".join(x.strip("-") for x in filters)
        r = invoke("report", "--out", out, "--db", db, "-q", *filters)
        assert r.exit_code == 0, r.stderr
        table = _table(out)
        assert table == _counts(db, *filters), filters
        assert sum(t["total"] for t in table) < sum(t["total"] for t in whole)


def _bar_and_card(drv, key):
    return drv.execute_script("return [document.getElementById('filters').getBoundingClientRect().bottom,"
                              f"document.getElementById('{key}').getBoundingClientRect().top]")


def test_the_anchor_clears_the_sticky_bar(db, tmp_path):
    _need_browser()
    out = tmp_path / "site"
    assert invoke("report", "--out", out, "--db", db, "-q").exit_code == 0
    keys = [g["key"] for g in json.loads(invoke("list", "--db", db, "--format", "json", "--fields", "key").stdout)]
    drv = chrome(tmp_path, width=700, height=700)  # a narrow window: the bar wraps to several lines
    try:
        for key in (keys[len(keys) // 2], keys[-3]):
            drv.get((out / "index.html").resolve().as_uri() + "#" + key)
            drv.execute_script("return new Promise(r => setTimeout(r, 300))")
            bar, card = _bar_and_card(drv, key)
            assert bar > 60  # the bar is sticky at the top, several lines high
            # below the bar, in the window's upper half (the card is the last one rendered, so
            # the page may end before it can reach the bar)
            assert bar <= card <= 350, (key, bar, card)
        # a card's own link (a hash change) too
        key = keys[len(keys) // 3]
        drv.execute_script(f"location.hash = '{key}'")
        drv.execute_script("return new Promise(r => setTimeout(r, 300))")
        bar, card = _bar_and_card(drv, key)
        assert bar <= card <= 350, (key, bar, card)
        assert severe(drv) == []
    finally:
        drv.quit()
