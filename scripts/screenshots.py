#!/usr/bin/env python
"""Screenshots of the two ways to browse the atlas, for the README and docs/BROWSE.md.

    python scripts/screenshots.py [OUTDIR]     # default: docs/figures/ of this repository

Builds a 3-DOF atlas up to 10 links in a temporary folder, writes its HTML report and serves it
with `grm-atlas serve` on a free port of 127.0.0.1, then takes with headless Chromium (Debian's
chromium + chromium-driver):

- report-card.png: the report's card of the paper's Fig. 3 GRM, opened by its anchor index.html#KEY;
- serve-grm.png: the served page of the same GRM (/-/grm/KEY).
"""
from __future__ import annotations

import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

from atlas.canonical import analyse, canonicalize
from atlas.model import load_example

DEFAULT = Path(__file__).resolve().parent.parent / "docs" / "figures"


def cli(*args):
    subprocess.run([sys.executable, "-m", "atlas.cli", *args], check=True)


def driver(profile: Path, width: int, height: int):
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = shutil.which("chromium") or shutil.which("chromium-browser")
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
              "--hide-scrollbars", f"--user-data-dir={profile}", f"--window-size={width},{height}"):
        opts.add_argument(a)
    return webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else DEFAULT
    out.mkdir(parents=True, exist_ok=True)
    key = canonicalize(analyse(load_example("fig3"))).key
    tmp = Path(tempfile.mkdtemp(prefix="grm-screens-"))
    proc = None
    try:
        db = str(tmp / "atlas.sqlite")
        cli("enumerate", "--dof", "3", "--max-links", "10", "--db", db, "--quiet")
        cli("report", "--out", str(tmp / "site"), "--db", db, "--quiet")
        from selenium.webdriver.common.by import By

        drv = driver(tmp / "p1", 1400, 1000)
        try:
            drv.get((tmp / "site" / "index.html").resolve().as_uri() + "#" + key)
            time.sleep(0.5)
            card = drv.find_element(By.ID, key)
            drv.execute_script("arguments[0].classList.remove('target');"
                               "document.getElementById('filters').style.position = 'static'", card)
            card.screenshot(str(out / "report-card.png"))
        finally:
            drv.quit()
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        proc = subprocess.Popen([sys.executable, "-m", "atlas.cli", "serve", "--db", db, "--port", str(port)])
        base = f"http://127.0.0.1:{port}"
        for _ in range(300):
            try:
                urllib.request.urlopen(base + "/-/versions.json", timeout=5)
                break
            except OSError:
                time.sleep(0.3)
        drv = driver(tmp / "p2", 1000, 1500)
        try:
            drv.get(f"{base}/-/grm/{key}")
            h = drv.execute_script("return document.querySelector('#grm-decompositions').getBoundingClientRect().bottom")
            drv.set_window_size(1000, int(h) + 160)
            drv.save_screenshot(str(out / "serve-grm.png"))
        finally:
            drv.quit()
    finally:
        if proc is not None:
            proc.terminate()
            proc.wait(timeout=20)
        shutil.rmtree(tmp, ignore_errors=True)
    for name in ("report-card.png", "serve-grm.png"):
        print(f"wrote {out / name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
