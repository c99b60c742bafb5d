#!/usr/bin/env python
"""Measure the HTML report at scale: build an atlas (default 3 DOF up to 12 links, 2,830
GRMs) in a temporary folder, run `grm-atlas report` on it in a child process and measure its wall
time, CPU time, peak RSS (of the child, with the interpreter and imports) and the size of what it
writes; then open the page in headless Chromium and measure the time to the load event, the time
until the first cards are on screen, console errors, and whether the pattern search finds as
many GRMs as `grm-atlas list --pattern` for three patterns.

    python scripts/report_bench.py [--dof 3] [--max-links 12] [--jobs J] [--keep DIR]

Prints a table and one JSON line with every figure. The targets are: at most 60 s and
60 MB for 3 DOF up to 12 links, page open in under 3 s, no console errors, equal counts. The
baseline run of the same process (`grm-atlas counts` on the same atlas) is printed too, so that
the report's own cost can be told from the interpreter's start-up."""
from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PATTERNS = ("x x x / x x x / 0 0 x", "x * * / 0 x * / 0 0 x", "* x * / * 0 x / x * 0")


def run(args, **kw):
    """Run the CLI in a child process: (wall s, CPU s, peak RSS MiB, stdout)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "atlas.cli", *args], capture_output=True, text=True, **kw)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(args)} failed: {p.stderr.strip()}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, after.ru_maxrss / 1024, p.stdout


def tree_size(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def browser(index: Path, counts: dict) -> dict:
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    prof = tempfile.mkdtemp(prefix="report-bench-profile-")
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
              f"--user-data-dir={prof}", "--window-size=1400,1000"):
        opts.add_argument(a)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    drv = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)
    try:
        t0 = time.perf_counter()
        drv.get(index.resolve().as_uri())  # returns after the load event
        opened = time.perf_counter() - t0
        nav = drv.execute_script(
            "var t = performance.getEntriesByType('navigation')[0]; return [t.domContentLoadedEventEnd, t.loadEventEnd]")
        paint = drv.execute_script("var p = performance.getEntriesByName('first-contentful-paint')[0]; return p ? p.startTime : null")
        cards = drv.execute_script("return document.querySelectorAll('.card').length")
        box = drv.find_element(By.ID, "f-pattern")
        found = {}
        for p in counts:
            box.clear()
            box.send_keys(p)
            found[p] = int(drv.find_element(By.ID, "shown").text)
        errors = [e["message"] for e in drv.get_log("browser") if e.get("level") == "SEVERE"]
    finally:
        drv.quit()
        shutil.rmtree(prof, ignore_errors=True)
    return {"open_s": round(opened, 3), "dom_content_loaded_ms": round(nav[0]), "load_event_ms": round(nav[1]),
            "first_contentful_paint_ms": round(paint) if paint else None, "cards_rendered_at_load": cards,
            "pattern_counts_page": found, "console_errors": errors}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dof", default="3")
    ap.add_argument("--max-links", type=int, default=12)
    ap.add_argument("--jobs", type=int, default=1, help="report --jobs (layout processes).")
    ap.add_argument("--keep", default=None, help="Write the atlas and the report here (kept).")
    a = ap.parse_args(argv)
    work = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="report-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    db = str(work / "atlas.sqlite")
    out = work / "site"
    try:
        if not Path(db).exists():
            run(["enumerate", "--dof", a.dof, "--max-links", str(a.max_links), "--db", db, "--quiet"])
        base = run(["counts", "--db", db])
        if out.exists():
            shutil.rmtree(out)
        wall, cpu, rss, stdout = run(["report", "--out", str(out), "--db", db, "--quiet", "--jobs", str(a.jobs)])
        n = json.loads((out / "atlas.json").read_text())["count"]
        size = tree_size(out)
        counts = {p: len(json.loads(run(["list", "--db", db, "--pattern", p, "--format", "json"])[3])) for p in PATTERNS}
        res = {"dof": a.dof, "max_links": a.max_links, "jobs": a.jobs, "grms": n, "report_wall_s": round(wall, 2), "report_cpu_s": round(cpu, 2),
               "report_peak_rss_mib": round(rss, 1), "counts_peak_rss_mib": round(base[2], 1), "counts_wall_s": round(base[0], 2),
               "output_mib": round(size / 2**20, 1), "svg_files": len(list((out / "svg").glob("*.svg"))),
               "data_js_mib": round((out / "data.js").stat().st_size / 2**20, 2), "pattern_counts_cli": counts,
               "nproc": os.cpu_count(), "load_average": [round(x, 2) for x in os.getloadavg()]}
        if shutil.which("chromedriver") and (shutil.which("chromium") or shutil.which("chromium-browser")):
            res.update(browser(out / "index.html", counts))
        print(f"report --jobs {a.jobs} of {n} GRMs ({a.dof} DOF, <= {a.max_links} links): {res['report_wall_s']} s wall, "
              f"{res['report_cpu_s']} s CPU, peak RSS {res['report_peak_rss_mib']} MiB (counts: {res['counts_peak_rss_mib']} MiB), "
              f"output {res['output_mib']} MiB ({res['svg_files']} SVG files, data.js {res['data_js_mib']} MiB)")
        if "open_s" in res:
            print(f"page: open {res['open_s']} s (load event {res['load_event_ms']} ms, first paint "
                  f"{res['first_contentful_paint_ms']} ms), {res['cards_rendered_at_load']} cards rendered at load, "
                  f"console errors {len(res['console_errors'])}")
            for p in PATTERNS:
                print(f"pattern {p!r}: list --pattern {counts[p]}, page {res['pattern_counts_page'][p]}")
        print(json.dumps(res, sort_keys=True))
    finally:
        if not a.keep:
            shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
