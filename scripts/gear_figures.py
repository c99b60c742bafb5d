#!/usr/bin/env python
"""Regenerate the gear-train schematic of Fig. 3d's kind of design (docs/figures/fig3-gears.svg).

    python scripts/gear_figures.py [OUTDIR] [--from SAVED.json]

runs `grm-atlas gears --example fig3 --pattern "x x x / 0 0 x / 0 x 0"` with the paper's geometry
(carriers 2 and 3 spur, 5 bevel, link 6 one bevel gear meshing 7 and 9) and draws its first design with atlas.gears.schematic; with
--from it draws design 1 of a saved `gears --format json` instead. Deterministic: the same
search gives byte-identical SVG."""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from atlas.gears.schematic import draw_design_file
from atlas.model import GRMError

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = ROOT / "docs" / "figures"
FIG3D = ["--example", "fig3", "--pattern", "x x x / 0 0 x / 0 x 0", "--share", "6:7,9",
         "--bevel", "5:a,d", "--spur", "2:a,b", "--spur", "3:b,c", "--limit", "1", "--no-per-geometry",
         "--format", "json"]


def fig3d_design() -> dict:
    """The first design of the search for Fig. 3d's geometry (the gears command's JSON)."""
    r = subprocess.run([sys.executable, "-m", "atlas.cli", "gears", *FIG3D], capture_output=True, text=True,
                       cwd=ROOT)
    if r.returncode != 0:
        raise GRMError(f"gears failed: {r.stderr.strip()}")
    return json.loads(r.stdout)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("outdir", nargs="?", default=str(DEFAULT), help="output folder (default: docs/figures/)")
    ap.add_argument("--from", dest="saved", default=None, help="draw design 1 of this saved gears JSON")
    args = ap.parse_args(argv)
    out = Path(args.outdir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        obj = fig3d_design() if args.saved is None else args.saved
        svg = draw_design_file(obj, 1)
        path = out / "fig3-gears.svg"
        path.write_text(svg, encoding="utf-8")
    except GRMError as exc:
        print(f"gear_figures: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"gear_figures: cannot write {out}: {exc.strerror}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
