"""Scale-out: the same atlas from local processes, shards of any count and a Dask
cluster, through the library and through the CLI (`enumerate` then `export`, byte for byte)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from dask import distributed  # in the test extra: these tests run, never skip

from atlas.enumerate import enumerate_grms
from atlas.model import GRMError


def _dump(recs) -> str:
    return json.dumps([r.to_json() for r in recs], sort_keys=True)


def _cli(*args, check=True, env=None):
    p = subprocess.run([sys.executable, "-m", "atlas.cli", *map(str, args)], capture_output=True, text=True, timeout=600,
                       env=None if env is None else {**os.environ, **env})
    if check:
        assert p.returncode == 0, (args, p.returncode, p.stdout, p.stderr)
    return p


def _enumerate_and_export(db, *extra, dof=3, links=10) -> str:
    s = json.loads(_cli("enumerate", "--dof", dof, "--max-links", links, "--db", db, "-q", "--format", "json", *extra).stdout)
    assert s["distinct"] == s["new"] > 0
    return _cli("export", "--db", db).stdout


@pytest.fixture(scope="module")
def cluster():
    # two single-threaded worker processes: the shard results really travel pickled
    c = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
    try:
        yield c
    finally:
        c.close()


@pytest.fixture(scope="module")
def local_export(tmp_path_factory):
    db = tmp_path_factory.mktemp("scale") / "one.sqlite"
    return _enumerate_and_export(db, "--shards", 1, "--jobs", 1)


def test_dask_equals_local(cluster):
    local = enumerate_grms(3, 10)
    remote = enumerate_grms(3, 10, scheduler=cluster.scheduler_address)
    assert _dump(remote) == _dump(local)
    odd = enumerate_grms(3, 10, shards=7, scheduler=cluster.scheduler_address)
    assert _dump(odd) == _dump(local)


def test_dask_two_dofs_and_stats(cluster):
    from atlas.enumerate import Stats

    a, b = Stats(), Stats()
    local = enumerate_grms([2, 3], 9, stats_out=a)
    remote = enumerate_grms([2, 3], 9, scheduler=cluster.scheduler_address, stats_out=b)
    assert _dump(remote) == _dump(local)
    assert a.to_json() == b.to_json()


def test_cli_sharded_equals_unsharded(tmp_path, local_export):
    assert local_export.startswith("[") and json.loads(local_export)
    sharded = _enumerate_and_export(tmp_path / "seven.sqlite", "--shards", 7, "--jobs", 2)
    assert sharded == local_export


def test_cli_scheduler_equals_local(tmp_path, cluster, local_export):
    remote = _enumerate_and_export(tmp_path / "dask.sqlite", "--scheduler", cluster.scheduler_address)
    assert remote == local_export


def test_cli_unreachable_scheduler_is_one_line_error(tmp_path):
    # nothing listens on port 9 (discard) of localhost
    p = _cli("enumerate", "--dof", 2, "--max-links", 6, "--db", tmp_path / "x.sqlite", "-q",
             "--scheduler", "tcp://127.0.0.1:9", check=False,
             env={"DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "2s"})
    assert p.returncode != 0
    lines = [l for l in p.stderr.splitlines() if l.strip()]
    assert lines and lines[-1].startswith("grm-atlas: error: ") and "Dask scheduler" in lines[-1], p.stderr
    assert "Traceback" not in p.stderr


def test_run_on_dask_without_tasks_connects_to_nothing():
    from atlas.distributed import run_on_dask

    assert list(run_on_dask([], "tcp://127.0.0.1:9")) == []


def test_missing_dask_is_a_clear_error(monkeypatch):
    import builtins

    from atlas import distributed as D

    real = builtins.__import__

    def no_dask(name, *a, **kw):
        if name.startswith("dask"):
            raise ImportError(name)
        return real(name, *a, **kw)

    monkeypatch.setattr(builtins, "__import__", no_dask)
    with pytest.raises(GRMError, match=r"pip install 'grm-atlas\[dist\]'"):
        D._client("tcp://127.0.0.1:9")


def _no_atlas_on_worker(*task):
    raise ModuleNotFoundError("No module named 'atlas'", name="atlas")


def test_workers_without_grm_atlas_is_a_clear_error(monkeypatch):
    from atlas import enumerate as E
    from atlas.distributed import run_on_dask
    from atlas.enumerate import Params, tasks_for

    monkeypatch.setattr(E, "run_shard", _no_atlas_on_worker)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0") as c:
        with pytest.raises(GRMError, match="cannot import grm-atlas"):
            list(run_on_dask(tasks_for(Params((2,), 6), 1, 2), c.scheduler_address, E.run_shard))
