"""The Python API (atlas.api, docs/API.md) against the command line it underlies: the same keys in
the same order as `grm-atlas list` for each filter, the same counts, records, evaluations, design
matches, analyses and gear trains as the commands' JSON, the same one-line errors as AtlasError,
round trips of GRMs and records, a read-only atlas, and `import atlas` staying light."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import pytest
import sympy

import atlas
from atlas.model import GRMError

from atlas_helpers import PREFIX, _isolated, db310, invoke, ok  # noqa: F401 (fixtures)

ROOT = Path(__file__).resolve().parent.parent
FIG3 = "x x x / 0 0 x / 0 x 0"


def cli_json(*args):
    return json.loads(ok(*args).stdout)


def cli_error(*args) -> str:
    r = invoke(*args)
    assert r.exit_code == 2, (args, r.exit_code, r.output)
    line = r.stderr.strip()
    assert line.startswith(PREFIX) and "\n" not in line, line
    return line[len(PREFIX):]


@pytest.fixture(scope="module")
def a310(db310):
    with atlas.open(db310) as a:
        yield a


# ------------------------------------------------------------------ list, counts, show


@pytest.mark.parametrize("opts,kw", [
    ((), {}),
    (("--pattern", "x x x / 0 x x / 0 x x"), {"pattern": "x x x / 0 x x / 0 x x"}),
    (("--pattern", "x * x / 0 x * / 0 * x"), {"pattern": "x * x / 0 x * / 0 * x"}),
    (("--jump-over",), {"jump_over": True}),
    (("--jointed", "--links", "10"), {"jointed": True, "links": 10}),
    (("--disjointed", "--max-links", "9", "--limit", "7"), {"jointed": False, "max_links": 9, "limit": 7}),
    (("--unit", "JU-3", "--dof", "3"), {"unit": "JU-3", "dof": 3}),
    (("--no-jump-over", "--pattern", "x x x / 0 x x / 0 0 x", "--limit", "3"),
     {"jump_over": False, "pattern": "x x x / 0 x x / 0 0 x", "limit": 3}),
])
def test_grms_give_the_keys_of_list_in_its_order(db310, a310, opts, kw):
    want = [r["key"] for r in cli_json("list", "--db", db310, "--format", "json", "--fields", "key", *opts)]
    assert want, opts  # every case selects something
    got = a310.grms(**kw)
    assert not isinstance(got, list)  # lazily iterated
    assert [g.key for g in got] == want


def test_counts_len_and_index_match_the_commands(db310, a310):
    counts = cli_json("counts", "--db", db310, "--format", "json")
    assert a310.counts() == counts
    assert len(a310) == sum(r["total"] for r in counts) == 193
    shown = cli_json("show", "8084ba1d", "--db", db310, "--format", "json")
    g = a310["8084ba1d"]
    assert g.key == shown["key"] == "8084ba1d8135d4d9fabc6c17"
    assert (g.dof, g.n_links, g.inputs, g.primary) == (3, 9, tuple(shown["graph"]["inputs"]), tuple(shown["graph"]["primary"]))
    assert g.structure_matrix == shown["structure_matrix"]
    assert [j.to_json() for j in g.jump_overs] == shown["jump_over"]
    assert [d.to_json() for d in g.decompositions] == shown["decompositions"]
    assert g.jointed is shown["jointed"] and g.jump_over_capable is shown["jump_over_capable"]
    assert g.key in a310 and "0" * 24 not in a310


def test_A_is_a_sympy_matrix_in_the_ratio_symbols(a310):
    g = a310["8084ba1d"]
    A = g.A
    assert isinstance(A, sympy.MatrixBase) and A.shape == (3, 3)
    assert set(g.symbols) == set(g.ratio_names) and len(g.ratio_names) == 5
    assert A.free_symbols <= set(g.symbols.values())
    e = g.symbols
    assert A[0, :] == sympy.Matrix([[1, 1, 1]]) and A[1, 0] == A[2, 0] == 0
    assert A[1, 1] == e["e_2_4"]
    assert sympy.expand(A[1, 2] - (e["e_2_4"] + e["e_6_5"] * e["e_7_6"] * (e["e_8_7"] - e["e_2_4"]))) == 0
    assert g.structure_matrix[1][2] == "-(e_2_4*e_6_5*e_7_6 - e_6_5*e_7_6*e_8_7 - e_2_4)"


def test_graph_is_a_networkx_view_and_draw_is_svg(a310):
    g = a310["8084ba1d"]
    G = g.graph
    assert G.number_of_nodes() == g.n_links == 9
    assert sorted(tuple(sorted(e)) for e, d in ((e[:2], e[2]) for e in G.edges(data=True)) if d["kind"] == "gear") == \
        sorted(tuple(sorted(p)) for p in g.gear_pairs)
    assert G.nodes[g.primary[0]]["role"] == "base"
    svg = g.draw()
    assert svg.startswith("<svg") and svg.count('class="node input"') == 3 and svg == g._repr_svg_()


# ------------------------------------------------------------------ evaluate, design, analyze, gears


def test_evaluate_is_the_command_exactly(db310, a310, tmp_path):
    g = a310["8084ba1d"]
    ratios = {n: str(Fraction(i + 2, 3)) for i, n in enumerate(g.ratio_names)}
    args = [x for k, v in ratios.items() for x in ("--ratio", f"{k}={v}")]
    want = cli_json("evaluate", g.key[:8], "--db", db310, *args, "--torque", "1,2,-1/2", "--format", "json")
    ev = g.evaluate(ratios, torque=["1", "2", "-1/2"])
    assert ev.to_json() == want and want["target"] == g.key
    # exact values, also from numbers
    num = g.evaluate({k: Fraction(v) for k, v in ratios.items()})
    assert num.matrix == sympy.Matrix([[sympy.Rational(x) for x in row] for row in want["structure_matrix"]])
    assert num.matrix == g.A.subs({g.symbols[k]: sympy.Rational(v) for k, v in ratios.items()}).applyfunc(sympy.cancel)
    # a GRM file
    f = tmp_path / "g.json"
    f.write_text(json.dumps(g.to_json()))
    fg = atlas.load_grm(f)
    want_f = cli_json("evaluate", f, *args, "--format", "json")
    assert fg.evaluate(ratios).to_json() == want_f


def test_design_is_the_command(db310, a310):
    want = cli_json("design", "--pattern", FIG3, "--db", db310, "--format", "json", "--fields",
                    "key,dof,links,jointed,columns,conditions,side_conditions,decompositions,jump_over")
    d = atlas.design(FIG3, db=db310)
    assert [m.key for m in d] == [w["key"] for w in want] == ["8084ba1d8135d4d9fabc6c17", "e94d14ddb22100e3da463e03",
                                                              "0143e11417ae479352cd2d2e", "22e80ba6f54d61f7713754eb"]
    assert d.to_json() == [{k: w[k] for k in d[0].fields()} for w in want]
    assert d.total == 4 and d.complete_up_to == 10 and d.note is None
    m = d[1]
    assert m.conditions == ["e_2_5 = e_6_5*e_7_6*e_8_7"] and m.columns == [1, 4, 5]
    assert m.grm.key == m.key
    cut = a310.design(FIG3, limit=1)
    assert len(cut) == 1 and cut.complete is False and 1 <= cut.total <= 4 and cut[0].key == d[0].key


def test_analyze_is_the_command(db310):
    want = cli_json("analyze", "--example", "fig3", "--db", db310, "--format", "json")
    rep = atlas.analyze(atlas.example("fig3"), db=db310)
    assert rep.to_json() == want
    assert rep.key == "e94d14ddb22100e3da463e03" and rep.atlas.in_atlas is True
    assert rep.atlas.same_pattern_total == len(rep.atlas.same_pattern) == 108


def test_gears_designs_carry_the_json_fields(db310):
    want = cli_json("gears", "e94d14dd", "--pattern", FIG3, "--limit", "1", "--no-per-geometry", "--teeth", "17-40",
                    "--db", db310, "--format", "json")
    with atlas.open(db310) as a:
        g = a["e94d14dd"]
    trains = atlas.gears(g, pattern=FIG3, limit=1, per_geometry=False, teeth="17-40", label=g.key)  # the CLI names the full key
    assert trains.to_json() == want
    (d,) = trains.designs
    assert d.to_json() == want["designs"][0]
    assert d.rank == 1 and d.ratios.to_json() == want["designs"][0]["ratios"] and d.columns == [1, 4, 5]
    assert trains.count.shown == 1 and len(trains) == 1
    # the design meets the pattern exactly: A at its ratios has the zeros of Fig. 3
    A = g.evaluate(d.ratios.to_json()).matrix
    assert (A[1, 0], A[1, 1], A[2, 0], A[2, 2]) == (0, 0, 0, 0) and A.det() != 0


# ------------------------------------------------------------------ round trips, errors, writing


def test_round_trips(tmp_path, a310):
    g = a310["e94d14dd"]
    again = atlas.load_grm(g.to_json())
    assert again.key == g.key and again.to_json() == g.to_json()
    assert again.pattern == g.pattern and (again.A - g.A).applyfunc(sympy.cancel) == sympy.zeros(3, 3)
    jo = lambda grm: [(j.joint, j.input, j.condition, j.side_conditions, j.later_joints) for j in grm.jump_overs]  # noqa: E731
    assert jo(again) == jo(g) == [(2, 4, "e_2_5 = e_6_5*e_7_6*e_8_7", ["e_6_5*e_7_6 != 1"], [3])]
    f = tmp_path / "fig3.json"
    f.write_text(json.dumps(atlas.example("fig3").to_json()))
    fig3 = atlas.load_grm(f)
    assert fig3.key == g.key and fig3.label == str(f) and fig3.inputs == (2, 5, 9)
    assert atlas.load_grm(fig3) is fig3 and atlas.load_grm(fig3.model).key == g.key
    assert atlas.analyze(f).key == g.key
    import copy
    import pickle

    rec = g.jump_overs[0]
    assert atlas.api.Record(rec.to_json()) == rec and rec.joint == rec["joint"] == 2
    assert copy.deepcopy(rec) == rec == pickle.loads(pickle.dumps(rec)) and "condition" in dir(rec)
    with pytest.raises(AttributeError, match="no field 'nope'"):
        rec.nope


@pytest.mark.parametrize("call,cli", [
    (lambda a: a["zz"], ("show", "zz")),
    (lambda a: a["ffffff"], ("show", "ffffff")),
    (lambda a: a["0"], ("show", "0")),
    (lambda a: list(a.grms(pattern="x x / 0")), ("list", "--pattern", "x x / 0")),
    (lambda a: list(a.grms(pattern="x x / 0 x", dof=3)), ("list", "--pattern", "x x / 0 x", "--dof", "3")),
    (lambda a: list(a.grms(unit="JU-99")), ("list", "--unit", "JU-99")),
    (lambda a: list(a.grms(dof="0")), ("list", "--dof", "0")),
    (lambda a: a["8084ba1d"].evaluate({"e_9_9": "1"}), ("evaluate", "8084ba1d", "--ratio", "e_9_9=1")),
    (lambda a: a["8084ba1d"].evaluate({"e_2_4": "x"}), ("evaluate", "8084ba1d", "--ratio", "e_2_4=x")),
    (lambda a: a["8084ba1d"].evaluate({n: "2" for n in a["8084ba1d"].ratio_names}, torque="1,2"),
     ("evaluate", "8084ba1d", *[x for n in ("e_2_4", "e_3_8", "e_6_5", "e_7_6", "e_8_7") for x in ("--ratio", f"{n}=2")],
      "--torque", "1,2")),
    (lambda a: atlas.design("x x / x", db=a), ("design", "--pattern", "x x / x")),
    (lambda a: atlas.gears(a["e94d14dd"], pattern="x x x / x x x / x x x", teeth="9-8"),
     ("gears", "e94d14dd", "--pattern", "x x x / x x x / x x x", "--teeth", "9-8")),
])
def test_errors_are_AtlasError_with_the_commands_message(db310, a310, call, cli):
    assert atlas.AtlasError is GRMError
    with pytest.raises(atlas.AtlasError) as exc:
        call(a310)
    msg = cli_error(*cli, "--db", db310)
    assert str(exc.value) == msg.replace("e94d14dd:", "e94d14ddb22100e3da463e03:"), (str(exc.value), msg)


def test_open_errors_and_default_path(tmp_path, monkeypatch):
    with pytest.raises(atlas.AtlasError) as exc:
        atlas.open(tmp_path / "none.sqlite")
    assert str(exc.value) == cli_error("counts", "--db", tmp_path / "none.sqlite")
    assert not (tmp_path / "none.sqlite").exists()
    monkeypatch.chdir(tmp_path)  # the default: db/atlas.sqlite under the cwd, as the command line
    with pytest.raises(atlas.AtlasError, match="no atlas database at db/atlas.sqlite"):
        atlas.open()
    with pytest.raises(atlas.AtlasError, match="load_grm takes a file path or a dict"):
        atlas.load_grm(3)
    with pytest.raises(atlas.AtlasError) as exc:
        atlas.load_grm({"primary": [0, 1], "inputs": [1], "turning_pairs": [[0, 1, "a"]]})
    assert "gear_pairs" in str(exc.value)


def test_read_only_unless_writable(db310, tmp_path):
    import shutil

    from atlas.store import atlas as A

    p = tmp_path / "ro.sqlite"
    shutil.copyfile(db310, p)
    before = p.read_bytes()
    with atlas.open(p) as a:
        assert not a.writable
        with pytest.raises(atlas.AtlasError, match="is read-only"):
            A.start_run(a.store, "enumerate", {})
    assert p.read_bytes() == before
    with atlas.open(p, writable=True) as a:
        A.finish_run(a.store, A.start_run(a.store, "test", {}), "done", None)
    with atlas.open(tmp_path / "new.sqlite", writable=True) as a:
        assert len(a) == 0 and a.counts() == []


def test_enumerate_builds_the_atlas_the_command_builds(tmp_path):
    seen = []
    s = atlas.enumerate(2, 7, db=tmp_path / "api.sqlite", progress=lambda done, total: seen.append((done, total)))
    want = cli_json("enumerate", "--dof", "2", "--max-links", "7", "--db", tmp_path / "cli.sqlite", "--quiet", "--format", "json")
    strip = lambda d: {k: v for k, v in d.items() if k not in ("seconds", "database")}  # noqa: E731
    assert strip(s.to_json()) == strip(want) and s.new == s.distinct > 0
    assert seen == [(i, seen[-1][1]) for i in range(1, seen[-1][1] + 1)] and seen[-1][1] == 8
    with atlas.open(tmp_path / "api.sqlite") as a, atlas.open(tmp_path / "cli.sqlite") as b:
        assert a.counts() == b.counts()
        assert [g.key for g in a.grms()] == [g.key for g in b.grms()]
        assert a.incomplete_warning() is None
    again = atlas.enumerate("2", 7, db=tmp_path / "api.sqlite")
    assert again.new == 0 and again.already_present == s.distinct
    with pytest.raises(atlas.AtlasError) as exc:
        atlas.enumerate(2, 7, units="nope", db=tmp_path / "x.sqlite")
    assert "--units" in str(exc.value) and not (tmp_path / "x.sqlite").exists()


def test_the_modules_stay_modules_and_are_callable():
    import atlas.enumerate as E
    import atlas.gears.run
    from atlas.enumerate import GRMRecord

    assert E is atlas.enumerate and E.GRMRecord is GRMRecord and callable(atlas.enumerate)
    assert atlas.gears.run.run.__module__ == "atlas.gears.run" and callable(atlas.gears)
    assert callable(atlas.design) and atlas.design.Match.__name__ == "Match"
    assert set(atlas.__all__) >= {"open", "load_grm", "analyze", "design", "gears", "enumerate", "Atlas", "GRM", "AtlasError"}
    assert all(hasattr(atlas, n) for n in atlas.__all__)
    assert (ROOT / "atlas" / "py.typed").is_file()


def test_import_atlas_is_light(tmp_path):
    """`import atlas` loads none of the heavy modules and takes well under 0.2 s of its own (the
    self time of the package's modules, compiled files warm, best of four: the machine may be busy)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONPYCACHEPREFIX=str(tmp_path / "pyc"))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    code = ("import sys, atlas; heavy = [m for m in ('sympy', 'sqlalchemy', 'networkx', 'ortools', 'numpy', 'pynauty', "
            "'matplotlib', 'jsonschema', 'atlas.enumerate', 'atlas.store') if m in sys.modules]; print(heavy)")
    own = []
    for _ in range(5):
        p = subprocess.run([sys.executable, "-X", "importtime", "-c", code], env=env, capture_output=True, text=True, check=True)
        assert p.stdout.strip() == "[]", p.stdout
        selfs = {m: int(us) for us, m in re.findall(r"^import time:\s+(\d+) \|\s+\d+ \|\s+(atlas\S*)$", p.stderr, re.M)}
        assert {"atlas", "atlas.api", "atlas.model"} <= set(selfs), p.stderr[-2000:]
        own.append(sum(selfs.values()) / 1e6)
    assert min(own[1:]) < 0.2, own
