#!/usr/bin/env python
"""A local Dask cluster for `grm-atlas enumerate --scheduler`: start `dask scheduler` and two
`dask worker` processes on 127.0.0.1, enumerate through the cluster and locally, and compare the
two exports byte for byte.

    python scripts/dask_local.py [--dof 3] [--max-links 11] [--workers 2] [--keep DIR]
    python scripts/dask_local.py --dof 6 --max-links 27 --cluster-only --shards 240 --keep DIR
                                     # a size too large for a local comparison: the cluster's
                                     # atlas (kept in DIR) and its counts

Prints one JSON line: the scheduler address, wall seconds of the cluster run and of the local run,
the counts and whether the exports are identical (exit status 1 if they are not). The cluster's
processes are stopped at the end (only those this script started).
"""
from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def dask_cli() -> list[str]:
    """The `dask` command: on PATH, else beside this interpreter (a virtual environment not
    activated), else through `python -m dask`."""
    beside = Path(sys.executable).parent / "dask"
    exe = shutil.which("dask") or (str(beside) if beside.exists() else None)
    return [exe] if exe else [sys.executable, "-m", "dask"]  # pragma: no cover


def grm(*args) -> subprocess.CompletedProcess:
    p = subprocess.run([sys.executable, "-m", "atlas.cli", *map(str, args)], capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"dask_local: grm-atlas {' '.join(map(str, args))} failed ({p.returncode}): {p.stderr.strip()}")
    return p


def wait_for_workers(address: str, n: int, timeout: float = 120.0) -> None:
    from dask.distributed import Client

    with Client(address, timeout=timeout, set_as_default=False) as c:
        c.wait_for_workers(n, timeout=timeout)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dof", default="3")
    ap.add_argument("--max-links", type=int, default=11)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--keep", help="keep the two databases in this folder")
    ap.add_argument("--shards", type=int, help="shards per DOF (enumerate --shards); the default is enumerate's")
    ap.add_argument("--cluster-only", action="store_true",
                    help="enumerate through the cluster only and print its counts (no local run, no export)")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="grm-dask-"))
    procs: list[subprocess.Popen] = []
    logs = []
    try:
        sched_file = tmp / "scheduler.json"
        log = open(tmp / "scheduler.log", "w")
        logs.append(log)
        procs.append(subprocess.Popen(dask_cli() + ["scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                                                    "--scheduler-file", str(sched_file)], stdout=log, stderr=subprocess.STDOUT))
        for _ in range(600):
            if sched_file.exists() and sched_file.stat().st_size:
                break
            if procs[0].poll() is not None:
                raise SystemExit(f"dask_local: the scheduler exited; see {tmp / 'scheduler.log'}")
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())["address"]
        for i in range(args.workers):
            wl = open(tmp / f"worker{i}.log", "w")
            logs.append(wl)
            procs.append(subprocess.Popen(dask_cli() + ["worker", address, "--nthreads", "1", "--nworkers", "1", "--no-dashboard",
                                                        "--host", "127.0.0.1", "--local-directory", str(tmp / f"w{i}")],
                                          stdout=wl, stderr=subprocess.STDOUT))
        wait_for_workers(address, args.workers)
        dbs = {"cluster": tmp / "cluster.sqlite", "local": tmp / "local.sqlite"}
        if args.cluster_only:
            dbs = {"cluster": Path(args.keep) / "cluster.sqlite" if args.keep else tmp / "cluster.sqlite"}
            if args.keep:
                Path(args.keep).mkdir(parents=True, exist_ok=True)
        out = {"scheduler": address, "workers": args.workers, "dof": args.dof, "max_links": args.max_links}
        exports = {}
        for name, db in dbs.items():
            extra = ["--scheduler", address] if name == "cluster" else []
            if args.shards:
                extra += ["--shards", args.shards]
            t0 = time.perf_counter()
            s = json.loads(grm("enumerate", "--dof", args.dof, "--max-links", args.max_links, "--db", db, "-q", "--format", "json", *extra).stdout)
            out[f"{name}_wall_s"] = round(time.perf_counter() - t0, 2)
            out[f"{name}_distinct"] = s["distinct"]
            if args.cluster_only:
                out["counts"] = json.loads(grm("counts", "--db", db, "--format", "json").stdout)
                break
            exports[name] = grm("export", "--db", db, "--format", "json").stdout.encode()
            out[f"{name}_export_sha256"] = hashlib.sha256(exports[name]).hexdigest()
        if args.cluster_only:
            print(json.dumps(out, sort_keys=True))
            return 0
        out["identical_export"] = exports["cluster"] == exports["local"]
        if args.keep:
            Path(args.keep).mkdir(parents=True, exist_ok=True)
            for db in dbs.values():
                shutil.copy(db, Path(args.keep) / db.name)
        print(json.dumps(out, sort_keys=True))
        return 0 if out["identical_export"] else 1
    finally:
        for p in reversed(procs):  # workers first, then the scheduler
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in reversed(procs):
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for f in logs:
            f.close()
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
