"""Start-up time of the command line, as ratios against the bare interpreter in the same run.

    python scripts/bench_startup.py [--runs N] [--json-only]

Each case runs N times as a fresh process (default 15) and reports the median wall time:

- ``python -c pass``: the interpreter alone, the floor every case pays;
- ``grm-atlas --help`` (``python -m atlas.cli --help``): the group, its lazy command table and click;
- ``grm-atlas counts`` on an empty atlas (a fresh SQLite file with the schema): the store only;
- ``eager --help``: ``--help`` after importing every command module and the modules they imported
  at their top before commands loaded lazily (``OLD_TOP_IMPORTS``): the baseline of the "a third of
  today's time" target, measured on the current code;
- with ``--old-src DIR`` (a tree from ``git archive 3481a76 | tar -x -C DIR``), that version's own
  ``--help`` as ``old_help``.

It prints a table and one JSON line with every figure (``help_vs_eager`` is the help time over
the eager one: the target is at most 1/3). scripts/bench.py can call ``measure()``.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# what the command modules imported at their top before they loaded lazily (commit 3481a76)
OLD_TOP_IMPORTS = ("atlas.derive", "atlas.units", "atlas.analysis", "atlas.enumerate", "atlas.exprs", "atlas.pattern",
                   "atlas.store.atlas", "atlas.store.db", "atlas.canonical", "atlas.design", "atlas.jumpover",
                   "atlas.kinematics", "atlas.report")
EAGER = ("import importlib, sys; import atlas.cli.main; m = sys.modules['atlas.cli.main']; "
         f"[importlib.import_module(n) for n in {OLD_TOP_IMPORTS!r}]; "
         "[importlib.import_module(v[0].split(':')[0]) for v in m.LAZY.values()]; "
         "sys.argv = ['grm-atlas', '--help']; m.main()")


def _time(cmd: list[str], env: dict, runs: int, cwd: Path = ROOT) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        p = subprocess.run(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=cwd)
        times.append(time.perf_counter() - t0)
        if p.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed ({p.returncode}): {p.stderr.decode()[-500:]}")
    return statistics.median(times)


def empty_atlas(path: Path) -> None:
    """A fresh SQLite atlas with the schema and no GRM (through the store, not the CLI)."""
    subprocess.run([sys.executable, "-c", "import sys; from atlas.store.db import open_store; open_store(sys.argv[1], create=True)",
                    str(path)], check=True, cwd=ROOT)


def measure(runs: int = 15, old_src: Path | None = None) -> dict:
    """Median seconds per case; ``old_src``: a source tree of an earlier version (e.g. from
    ``git archive 3481a76``) whose ``--help`` is timed too, as case ``old_help``."""
    py = sys.executable
    env = dict(os.environ)
    env.pop("ATLAS_DB", None)
    with tempfile.TemporaryDirectory() as tmp:
        db = Path(tmp) / "empty.sqlite"
        empty_atlas(db)
        cases = {
            "python_pass": [py, "-c", "pass"],
            "help": [py, "-m", "atlas.cli", "--help"],
            "counts_empty": [py, "-m", "atlas.cli", "counts", "--db", str(db)],
            "eager_help": [py, "-c", EAGER],
        }
        secs = {name: _time(cmd, env, runs) for name, cmd in cases.items()}
        if old_src is not None:  # its own tree first on sys.path (python -m puts the cwd first)
            secs["old_help"] = _time([py, "-m", "atlas.cli", "--help"], dict(env, PYTHONPATH=str(old_src)), runs, cwd=old_src)
    base = secs["python_pass"]
    out = {"runs": runs, "seconds": {k: round(v, 4) for k, v in secs.items()},
           "over_python": {k: round(v / base, 2) for k, v in secs.items()},
           "help_vs_eager": round(secs["help"] / secs["eager_help"], 3),
           "counts_vs_eager": round(secs["counts_empty"] / secs["eager_help"], 3),
           "target_help_vs_eager": round(1 / 3, 3)}
    if "old_help" in secs:
        out["help_vs_old"] = round(secs["help"] / secs["old_help"], 3)
    out["target_met"] = out["help_vs_eager"] <= out["target_help_vs_eager"]
    return out


def table(res: dict) -> str:
    rows = [("case", "median s", "x python -c pass", "x eager --help")]
    eager = res["seconds"]["eager_help"]
    for k, v in res["seconds"].items():
        rows.append((k, f"{v:.4f}", f"{res['over_python'][k]:.2f}", f"{v / eager:.3f}"))
    w = [max(len(r[i]) for r in rows) for i in range(4)]
    lines = ["  ".join(c.ljust(w[i]) if i == 0 else c.rjust(w[i]) for i, c in enumerate(r)) for r in rows]
    lines.insert(1, "  ".join("-" * x for x in w))
    lines.append(f"--help takes {res['help_vs_eager']:.3f} of the eager start-up (target <= 0.333: "
                 f"{'met' if res['target_met'] else 'MISSED'}); median of {res['runs']} runs each")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=15, help="runs per case (median)")
    ap.add_argument("--json-only", action="store_true", help="print only the JSON line")
    ap.add_argument("--old-src", type=Path, default=None, metavar="DIR",
                    help="also time --help of an earlier source tree (git archive COMMIT | tar -x -C DIR)")
    args = ap.parse_args()
    res = measure(max(1, args.runs), args.old_src)
    if not args.json_only:
        print(table(res))
    print(json.dumps(res, sort_keys=True))


if __name__ == "__main__":
    main()
