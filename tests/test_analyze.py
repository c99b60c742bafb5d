"""`grm-atlas analyze` on any user graph (docs/THEORY.md sections 1-7).

1. The paper's GRMs (fig1.json, fig3.json) are decomposed and evaluated as Sections 4.4 and 5 say.
2. Every GRM of the 3-DOF atlas up to 10 links, exported and disguised (links renumbered, axes
   renamed, pairs and inputs reordered, gear pairs written either way round, coaxial links
   re-hung off the canonical star), is recognised: same key, its stored decomposition(s), the same
   structure matrix after renumbering.
3. Fuzzing: any mutation of a valid GRM gives either a correct analysis (unit by unit == Tsai) or a
   clean one-line error with exit code 2.
4. ``--db``: placement of a GRM in an atlas.
5. Robustness: huge inputs are refused quickly; large valid GRMs are analysed in bounded time.
"""
from __future__ import annotations

import copy
import functools
import json
import random
import string
import time
from pathlib import Path

import pytest
import sympy
from click.testing import CliRunner
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from atlas.analysis import analyse_grm
from atlas.canonical import analyse, canonicalize
from atlas.cli import cli
from atlas.decompose import decompose
from atlas.enumerate import enumerate_grms
from atlas.exprs import parse, ratio
from atlas.model import GRM, GRMError

EXAMPLES = Path(__file__).resolve().parent.parent / "atlas" / "data" / "examples"
PREFIX = "grm-atlas: error:"
REPORT_KEYS = (
    "key", "dof", "links", "inputs", "structure_matrix", "tsai_structure_matrix", "agree", "decompositions", "jump_over",
)


# ============================================================================ helpers


def _runner():
    # click >= 8.2 always keeps stderr apart; 8.1 needs mix_stderr=False (removed in 8.2).
    try:
        return CliRunner(mix_stderr=False)
    except TypeError:
        return CliRunner()


def invoke(args, input=None):
    return _runner().invoke(cli, args, input=input)


def analyze_json(args, input=None, stderr: str = "") -> dict:
    """`grm-atlas analyze --format json ARGS`: must succeed cleanly (stderr as given); the parsed report."""
    r = invoke(["analyze", "--format", "json", *args], input=input)
    assert r.exit_code == 0, (r.exit_code, r.stderr, r.exception)
    assert r.exception is None or (isinstance(r.exception, SystemExit) and r.exception.code in (0, None))
    assert r.stderr == stderr
    return json.loads(r.stdout)


def assert_one_line_error(result, *needles) -> str:
    """Exit 2, exactly one stderr line 'grm-atlas: error: ...' naming every needle, no traceback."""
    assert result.exit_code == 2, (result.exit_code, result.output, result.exception)
    assert isinstance(result.exception, SystemExit), repr(result.exception)
    assert result.stdout == "", result.stdout
    err = result.stderr
    assert err.endswith("\n")
    lines = err.splitlines()
    assert len(lines) == 1, err
    line = lines[0]
    assert line.startswith(PREFIX + " ") and len(line) > len(PREFIX) + 5, line
    assert "Traceback" not in result.output
    for needle in needles:
        assert needle in line, f"{needle!r} not in {line!r}"
    return line


def example(name: str) -> dict:
    return json.loads((EXAMPLES / f"{name}.json").read_text())


def as_matrix(rows) -> sympy.Matrix:
    return sympy.Matrix([[parse(x) for x in row] for row in rows])


def same_matrix(A, B) -> bool:
    return A.shape == B.shape and all(sympy.cancel(a - b) == 0 for a, b in zip(A, B))


@functools.lru_cache(maxsize=None)
def atlas(dof: int, max_links: int):
    return tuple(enumerate_grms(dof, max_links))


def atlas3():
    return atlas(3, 10)


# ============================================================================ 1. the paper's GRMs


def _placements(dec):
    return [[(p["unit"], p["primary_index"], p["link"]) for p in pls] for pls in dec["placements"]]


def _check_paper_report(rep, doc):
    for k in REPORT_KEYS:
        assert k in rep, k
    assert rep["valid"] is True and rep["dof"] == 3 and rep["links"] == 9 and rep["gear_pairs"] == 5
    assert rep["inputs"] == doc["inputs"] and rep["primary"] == doc["primary"]
    want = as_matrix(doc["expected"]["structure_matrix_rows_joints_cols_inputs"])
    assert same_matrix(as_matrix(rep["structure_matrix"]), want)
    assert same_matrix(as_matrix(rep["tsai_structure_matrix"]), want)
    # both matrices are printed in the same normal form: the texts agree too
    assert rep["structure_matrix"] == rep["tsai_structure_matrix"]
    assert rep["agree"] is True and rep["decomposable"] is True
    assert rep["decompositions_truncated"] is False and rep["note"] is None and rep["unassigned"] is None
    assert len(rep["decompositions"]) == 1  # the paper's decomposition is the only one
    d = rep["decompositions"][0]
    assert d["agrees_with_tsai"] is True and d["all_disjointed"] is False
    # every ratio symbol is the file's own (e_k_j for the pair written [j, k])
    names = {s.name for s in as_matrix(rep["structure_matrix"]).free_symbols}
    assert names <= {f"e_{k}_{j}" for j, k in doc["gear_pairs"]}
    assert len(rep["torque_relation"]) == 3 and rep["torque_relation"][0].startswith("tau_1 = ")
    return d


@pytest.fixture(params=["file", "stdin"])
def paper_report(request, tmp_path):
    def run(name):
        doc = example(name)
        if request.param == "file":
            path = tmp_path / f"{name}.json"
            path.write_text(json.dumps(doc))
            return doc, analyze_json([str(path)])
        return doc, analyze_json(["-"], input=json.dumps(doc))

    return run


def test_fig1_as_section_4_4(paper_report):
    doc, rep = paper_report("fig1")
    d = _check_paper_report(rep, doc)
    assert d["describe"] == doc["expected"]["decomposition"]
    assert d["inputs"] == [1, 5, 4]
    assert d["items"] == [
        {"kind": "disjointed", "units": ["IU-1"]},
        {"kind": "jointed", "m": 1, "ju": "JU-1", "upper_pre": ["IU-1"], "lower_pre": ["IU-1"],
         "upper_post": ["TU-1"], "lower_post": []},
    ]
    assert _placements(d) == [
        [("IU-1", 0, 0)],
        [("IU-1", 0, 0), ("IU-1", 0, 0), ("JU-1", 1, 1), ("TU-1", 2, 2)],
    ]
    ju = d["placements"][1][2]
    assert ju["links"] == {"p": 1, "xU": 5, "xL": 4, "1": 6, "2": 7, "yU": 8, "yL": 2}
    assert ju["axes"] == {"A": "a", "B": "b", "C": "d"}
    assert d["placements"][1][3]["links"] == {"p": 2, "x": 8, "y": 3}
    assert [p["links"] for p in d["placements"][1][:2]] == [{"p": 0, "x": 5}, {"p": 0, "x": 4}]
    # Fig. 1a can jump over too: A[2, input 5] = e_6_5 e_7_6 e_8_7 + e_2_4 (1 - e_6_5 e_7_6) can vanish
    assert [(j["joint"], j["input"], j["ratio"], j["later_joints"]) for j in rep["jump_over"]] == [(2, 5, "e_8_7", [3])]
    _check_jump_condition(rep, rep["jump_over"][0])


def test_fig3_as_section_5(paper_report):
    doc, rep = paper_report("fig3")
    d = _check_paper_report(rep, doc)
    # fig3.json writes "input 2: [IU-1] ..." without the words "disjointed MTL"
    assert d["describe"] == doc["expected"]["decomposition"].replace("input 2: [", "input 2: disjointed MTL [")
    assert d["inputs"] == [2, 5, 9]
    assert d["items"][1] == {"kind": "jointed", "m": 1, "ju": "JU-3", "upper_pre": ["IU-1"], "lower_pre": ["IU-1"],
                             "upper_post": ["TU-1"], "lower_post": []}
    assert _placements(d) == [
        [("IU-1", 0, 1)],
        [("IU-1", 0, 1), ("IU-1", 0, 1), ("JU-3", 1, 2), ("TU-1", 2, 3)],
    ]
    ju = d["placements"][1][2]
    assert ju["links"] == {"p": 2, "xU": 5, "xL": 9, "1": 6, "2": 7, "yU": 8, "yL": 3}
    assert ju["axes"] == {"A": "a", "B": "b", "C": "d"}
    # Section 5, Eq. (39): joint 2 is free of the actuator on link 5 when e_8_7 = e_9_6 e_6_7 e_3_9
    (jo,) = rep["jump_over"]
    assert (jo["joint"], jo["input"], jo["ratio"], jo["later_joints"]) == (2, 5, "e_8_7", [3])
    lhs, rhs = jo["condition"].split(" = ")
    assert lhs == "e_8_7" and sympy.cancel(parse(rhs) - parse("e_9_6*e_6_7*e_3_9")) == 0
    assert jo["side_conditions"] == ["e_6_7*e_9_6 != 1"]
    _check_jump_condition(rep, jo)


def _check_jump_condition(rep, jo):
    """Under the condition the entry vanishes, the later joints stay driven, A stays non-singular."""
    A = as_matrix(rep["tsai_structure_matrix"])
    c = rep["inputs"].index(jo["input"])
    lhs, rhs = jo["condition"].split(" = ")
    B = A.subs(sympy.Symbol(lhs), parse(rhs))
    assert sympy.cancel(B[jo["joint"] - 1, c]) == 0
    for r in jo["later_joints"]:
        assert sympy.cancel(B[r - 1, c]) != 0
    assert sympy.cancel(B.det()) != 0


@pytest.mark.parametrize("name", ["fig1", "fig3"])
def test_paper_text_report(name):
    r = invoke(["analyze", str(EXAMPLES / f"{name}.json")])
    assert r.exit_code == 0 and r.stderr == ""
    out = r.stdout
    assert "valid 3-DOF GRM, 9 links, 5 gear pairs" in out
    assert "decompositions (1):" in out and "Tsai's simultaneous method gives the same matrix." in out
    assert "jump-over: joint 2 free of input 5 when e_8_7 = " in out
    # --example gives the same report as the file
    assert analyze_json(["--example", name]) == analyze_json([str(EXAMPLES / f"{name}.json")])


def fig1_with_extra_planet() -> dict:
    """Fig. 1 with a planet 9 on the JU's private link 6, meshing with input 4: valid, not made of units."""
    d = example("fig1")
    del d["expected"]
    d["turning_pairs"].append([6, 9, "e"])
    d["gear_pairs"].append([9, 4])
    return d


def test_not_decomposable_grm_is_analysed_by_tsai():
    doc = fig1_with_extra_planet()
    rep = analyze_json(["-"], input=json.dumps(doc))
    for k in REPORT_KEYS:
        assert k in rep, k
    assert rep["decomposable"] is False and rep["decompositions"] == [] and rep["decompositions_truncated"] is False
    assert rep["agree"] is None and rep["structure_matrix"] is None
    assert rep["unassigned"]["links"] == [6, 7, 8, 9] and [9, 4] in rep["unassigned"]["gear_pairs"]
    assert rep["note"] == rep["unassigned"]["message"] and "fit no unit of the catalogue" in rep["note"]
    assert sympy.cancel(as_matrix(rep["tsai_structure_matrix"]).det()) != 0
    text = invoke(["analyze", "-"], input=json.dumps(doc))
    assert text.exit_code == 0 and text.stderr == ""
    assert "\nno decomposition into catalogue units: links 6, 7, 8, 9 and gear pairs" in text.stdout
    assert "structure matrix A by Tsai's method" in text.stdout


def _small_budget(monkeypatch, first: int | None, second: int | None):
    import atlas.analysis as analysis
    from atlas import decompose as dec

    def small_decompose(g, extended=False, limit=1000):
        return dec.decompose(g, extended, limit, budget=first)

    def small_undecomposable_links(g, extended=False):
        return dec.undecomposable_links(g, extended, budget=second)

    if first is not None:
        monkeypatch.setattr(analysis, "decompose", small_decompose)
    if second is not None:
        monkeypatch.setattr(analysis, "undecomposable_links", small_undecomposable_links)


@pytest.mark.parametrize("which", ["decompose", "undecomposable_links"])
def test_decomposition_budget_is_a_note_not_a_failure(monkeypatch, which):
    """When the decomposition search runs out of budget before it finds anything, the analysis still
    succeeds (Tsai's matrix, torques, jump-over), says so, and does not claim 'not decomposable'."""
    if which == "decompose":
        _small_budget(monkeypatch, 20, None)
        doc = example("fig1")
    else:  # the first search is complete and finds nothing; the search for what does not fit runs out
        _small_budget(monkeypatch, None, 20)
        doc = fig1_with_extra_planet()
    rep = analyze_json(["-"], input=json.dumps(doc))
    assert rep["decomposable"] is None and rep["decompositions"] == [] and rep["decompositions_truncated"] is True
    assert rep["agree"] is None and rep["structure_matrix"] is None and rep["unassigned"] is None
    assert "stopped after 20 steps" in rep["note"]
    assert rep["jump_over"] and len(rep["torque_relation"]) == 3
    text = invoke(["analyze", "-"], input=json.dumps(doc))
    assert text.exit_code == 0
    assert "decomposition into catalogue units not settled: decomposition search stopped" in text.stdout


# ============================================================================ 2. the whole 3-DOF atlas, disguised


def _links_of(doc) -> list[int]:
    s = set(doc["primary"]) | set(doc["inputs"])
    for a, b, _ in doc["turning_pairs"]:
        s.update((a, b))
    for a, b in doc["gear_pairs"]:
        s.update((a, b))
    return sorted(s)


def _random_label(rng: random.Random):
    kind = rng.random()
    if kind < 0.3:
        return rng.randint(-10**6, 10**6)  # an integer label (read as its decimal text)
    alphabet = string.ascii_letters + string.digits + "_-. /αβγΩ軸"
    return "".join(rng.choice(alphabet) for _ in range(rng.randint(1, 12)))


def disguise(graph: dict, rng: random.Random, rehang: bool = True):
    """The same mechanism written differently. Returns (doc, link map old -> new, set of gear pairs
    (old numbering, as written in graph) whose orientation was reversed)."""
    links = _links_of(graph)
    new_ids = rng.sample(range(-10**5, 10**5), len(links))
    f = dict(zip(links, new_ids))
    labels = sorted({lab for _, _, lab in graph["turning_pairs"]})
    names, seen = {}, set()
    for lab in labels:
        while True:
            nm = _random_label(rng)
            if str(nm) not in seen:
                break
        seen.add(str(nm))
        names[lab] = nm
    tp = [[f[a], f[b], names[lab]] for a, b, lab in graph["turning_pairs"]]
    if rehang:
        # hang one member of a coaxial star on another member (not canonical; same mechanism)
        by_lab = {}
        for i, (a, b, lab) in enumerate(tp):
            by_lab.setdefault(str(lab), []).append(i)
        stars = [ix for ix in by_lab.values() if len(ix) >= 2 and len({tp[i][0] for i in ix}) == 1]
        if stars:
            ix = rng.choice(stars)
            i, j = rng.sample(ix, 2)
            tp[j] = [tp[i][1], tp[j][1], tp[j][2]]
    for e in tp:
        if rng.random() < 0.5:
            e[0], e[1] = e[1], e[0]
    rng.shuffle(tp)
    flips = set()
    gp = []
    for a, b in graph["gear_pairs"]:
        if rng.random() < 0.5:
            flips.add((a, b))
            gp.append([f[b], f[a]])
        else:
            gp.append([f[a], f[b]])
    rng.shuffle(gp)
    inputs = [f[v] for v in graph["inputs"]]
    rng.shuffle(inputs)
    doc = {"name": "disguised", "primary": [f[v] for v in graph["primary"]], "inputs": inputs,
           "turning_pairs": tp, "gear_pairs": gp}
    return json.loads(json.dumps(doc)), f, flips


def expected_matrix(rec, f, flips, new_inputs) -> sympy.Matrix:
    """The record's structure matrix in the disguised GRM's links, ratio symbols and column order."""
    subs = {}
    for a, b in rec.graph["gear_pairs"]:
        subs[ratio(a, b)] = 1 / ratio(f[b], f[a]) if (a, b) in flips else ratio(f[a], f[b])
    old = as_matrix(rec.structure_matrix).xreplace(subs)
    inv = {v: k for k, v in f.items()}
    cols = [rec.graph["inputs"].index(inv[v]) for v in new_inputs]
    return sympy.Matrix([[old[r, c] for c in cols] for r in range(old.rows)])


def stored_signatures(rec, f) -> set:
    """Each stored decomposition as a multiset of MTLs: (inputs, ((unit, primary index, local -> link), ...))."""
    out = set()
    P = rec.graph["primary"]
    for d in rec.decompositions:
        mtls = []
        for m in d["mtls"]:
            pls = []
            for p in m["placements"]:
                q = p["link"]  # the composition's primary link, numbered by its index
                assert p["links"]["p"] == P[q], (rec.key, p)
                pls.append((p["unit"], q, tuple(sorted((loc, f[v]) for loc, v in p["links"].items()))))
            mtls.append((tuple(f[v] for v in m["inputs"]), tuple(pls)))
        out.add(tuple(sorted(mtls)))
    return out


def report_signature(dec: dict):
    """The same signature for one decomposition of an analysis report (JSON form)."""
    mtls, i = [], 0
    for it, pls in zip(dec["items"], dec["placements"]):
        w = 1 if it["kind"] == "disjointed" else 2
        ins = tuple(dec["inputs"][i : i + w])
        i += w
        mtls.append((ins, tuple((p["unit"], p["primary_index"], tuple(sorted(p["links"].items()))) for p in pls)))
    return tuple(sorted(mtls))


ITEM_KEYS = ("kind", "units", "m", "ju", "upper_pre", "lower_pre", "upper_post", "lower_post")


def items_signature(dec: dict):
    """The multiset of MTL items of a decomposition (JSON form), without the link mapping."""
    return tuple(sorted(json.dumps(it, sort_keys=True) for it in dec["items"]))


def check_disguised(rec, doc, f, flips, rep) -> list[str]:
    """What is wrong with the analysis of a disguised atlas GRM (empty if nothing)."""
    bad = []
    if rep["key"] != rec.key:
        bad.append(f"key {rep['key']} != {rec.key}")
    if rep["dof"] != rec.dof or rep["links"] != rec.links or rep["inputs"] != doc["inputs"]:
        bad.append("dof/links/inputs differ")
    want = stored_signatures(rec, f)
    got = {report_signature(d) for d in rep["decompositions"]}
    if not want <= got:
        found = [d["describe"] for d in rep["decompositions"]]
        bad.append(f"stored decomposition(s) missing: {sorted(want - got)}; found {found}")
    if rep["agree"] is not True or not all(d["agrees_with_tsai"] for d in rep["decompositions"]):
        bad.append("unit by unit disagrees with Tsai")
    if rep["decompositions_truncated"] or rep["note"]:
        bad.append(f"truncated or note: {rep['note']}")
    E = expected_matrix(rec, f, flips, doc["inputs"])
    for what in ("structure_matrix", "tsai_structure_matrix"):
        if not same_matrix(as_matrix(rep[what]), E):
            bad.append(f"{what} {rep[what]} != stored {E.tolist()}")
    if rep["pattern"] != " / ".join(" ".join("0" if x == 0 else "x" for x in E.row(r)) for r in range(E.rows)):
        bad.append(f"pattern {rep['pattern']}")
    return bad


def test_atlas_export_is_consistent():
    """Preconditions of the comparison: the stored matrices use the graph's own ratio symbols."""
    recs = atlas3()
    assert len(recs) > 150
    for rec in recs:
        names = {s.name for s in as_matrix(rec.structure_matrix).free_symbols}
        assert names <= {ratio(a, b).name for a, b in rec.graph["gear_pairs"]}, rec.key
        assert rec.decompositions


def test_every_atlas_grm_disguised_is_recognised():
    """All ~190 GRMs of the 3-DOF atlas up to 10 links, each disguised, through analyse_grm; and the
    published-only decomposition of the disguised graph is exactly the stored set."""
    rng = random.Random(20010604)
    failures = []
    for rec in atlas3():
        doc, f, flips = disguise(rec.graph, rng)
        g = GRM.from_json(doc)
        rep = analyse_grm(g)
        bad = check_disguised(rec, doc, f, flips, rep)
        # With the published units (those the atlas was built from) the decompositions are exactly
        # the stored compositions. decompose() also lists the variants that differ only by an
        # automorphism (two inputs with identical MTLs swapping roles), which the atlas stores once:
        # compare the multisets of items here, the full link mappings above.
        published = {items_signature(d.to_json()) for d in decompose(g, extended=False)}
        stored = {tuple(sorted(json.dumps({k: v for k, v in m.items() if k in ITEM_KEYS}, sort_keys=True)
                               for m in d["mtls"])) for d in rec.decompositions}
        if published != stored:
            bad.append(f"published-only decompositions {sorted(published)} != stored {sorted(stored)}")
        if bad:
            failures.append((rec.key, doc, bad))
    assert not failures, f"{len(failures)} of {len(atlas3())} GRMs: " + json.dumps(failures[:3], ensure_ascii=False)[:4000]


def test_atlas_grms_disguised_through_the_cli():
    """A sample of the same, through `grm-atlas analyze --format json -` (stdin)."""
    rng = random.Random(7)
    recs = atlas3()
    failures = []
    for rec in recs[:: max(1, len(recs) // 12)]:
        doc, f, flips = disguise(rec.graph, rng)
        rep = analyze_json(["-"], input=json.dumps(doc, ensure_ascii=False))
        bad = check_disguised(rec, doc, f, flips, rep)
        if bad:
            failures.append((rec.key, doc, bad))
    assert not failures, json.dumps(failures[:3], ensure_ascii=False)[:4000]


def test_disguise_keeps_orientation_bookkeeping_honest():
    """The comparison would notice a wrong ratio orientation (guards the test itself)."""
    rec = next(r for r in atlas3() if r.structure_matrix[1][1] not in ("0", "1"))
    rng = random.Random(3)
    doc, f, flips = disguise(rec.graph, rng)
    rep = analyse_grm(GRM.from_json(doc))
    assert not check_disguised(rec, doc, f, flips, rep)
    a, b = rec.graph["gear_pairs"][0]
    wrong = flips ^ {(a, b)}
    assert check_disguised(rec, doc, f, wrong, rep)


# ============================================================================ 3. fuzzing


@functools.lru_cache(maxsize=None)
def fuzz_sources() -> tuple[tuple[str, str], ...]:
    """(JSON text, key) of valid GRMs to mutate: the paper's two, and a spread of 1-, 2- and 3-DOF
    atlas GRMs."""
    out = []
    for name in ("fig1", "fig3"):
        d = example(name)
        del d["expected"]
        out.append((json.dumps(d), canonicalize(analyse(GRM.from_json(d))).key))
    for dof, ml, step in ((1, 5, 1), (2, 8, 9), (3, 10, 8)):
        out += [(json.dumps(r.graph), r.key) for r in atlas(dof, ml)[::step]]
    return tuple(out)


JUNK = st.one_of(
    st.integers(-3, 12),
    st.sampled_from([None, True, False, 1.5, float("nan"), float("inf"), -0.0, 10**12, -(10**10), "", "a", "0",
                     "x" * 65, [], {}, [0, 1], [[0]], {"j": 1}, "e_1_2"]),
    st.text(max_size=5),
)

# edits that keep the mechanism (the key must not change) ...
PRESERVING = ["rename_axis", "reorder_inputs", "flip_gear", "flip_turning", "shuffle", "rehang"]
# ... and edits that usually break it
DESTRUCTIVE = [
    "drop_turning", "drop_gear", "add_turning", "add_gear", "relabel_edge", "merge_links", "swap_input",
    "dup_gear", "collide_label", "int_label", "junk", "drop_field", "primary", "move_gear_end",
]


@st.composite
def mutants(draw):
    """(text, ops, key): a mutated valid GRM, the edits made, and the source's key if every edit
    kept the mechanism (else None)."""
    src, key = draw(st.sampled_from(fuzz_sources()))
    d = json.loads(src)
    if draw(st.booleans()):
        d = disguise(d, random.Random(draw(st.integers(0, 2**16))), rehang=draw(st.booleans()))[0]
    preserving_only = draw(st.integers(0, 3)) == 3
    done = []
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(PRESERVING if preserving_only else PRESERVING + DESTRUCTIVE))
        done.append(op)
        if not isinstance(d, dict):
            break  # the document is no longer an object: nothing more to mutate
        tp, gp, ins = d.get("turning_pairs"), d.get("gear_pairs"), d.get("inputs")
        if not all(isinstance(x, list) for x in (tp, gp, ins, d.get("primary"))):
            op = "junk"  # an earlier edit replaced or removed a field: only junk applies now
        links = sorted(set(_all_ints(d))) or [0]
        some_link = st.one_of(st.sampled_from(links), st.integers(-2, 40))
        labels = sorted({str(e[2]) for e in tp if isinstance(e, list) and len(e) == 3}) if isinstance(tp, list) else []
        some_label = st.one_of(st.sampled_from(labels or ["a"]), st.sampled_from(["a", "b", "c", "new", "7"]))

        def pick(seq):
            return draw(st.integers(0, len(seq) - 1)) if seq else None

        if op == "drop_turning" and tp:
            del tp[pick(tp)]
        elif op == "drop_gear" and gp:
            del gp[pick(gp)]
        elif op == "add_turning":
            tp.append([draw(some_link), draw(some_link), draw(some_label)])
        elif op == "add_gear":
            gp.append([draw(some_link), draw(some_link)])
        elif op == "relabel_edge" and tp:
            i = pick(tp)
            if isinstance(tp[i], list) and len(tp[i]) == 3:
                tp[i][2] = draw(some_label)
        elif op == "rename_axis" and labels:  # consistent renaming: the same mechanism
            old, new = draw(st.sampled_from(labels)), draw(st.text(min_size=1, max_size=6))
            if new not in labels:
                for e in tp:
                    if isinstance(e, list) and len(e) == 3 and str(e[2]) == old:
                        e[2] = new
        elif op == "merge_links" and len(links) >= 2:
            a, b = draw(st.sampled_from(links)), draw(st.sampled_from(links))
            d = _replace_link(d, b, a)
        elif op == "swap_input" and ins:
            ins[pick(ins)] = draw(some_link)
        elif op == "reorder_inputs" and len(ins) >= 2:
            i, j = pick(ins), pick(ins)
            ins[i], ins[j] = ins[j], ins[i]
        elif op == "flip_gear" and gp:
            i = pick(gp)
            if isinstance(gp[i], list):
                gp[i] = gp[i][::-1]
        elif op == "flip_turning" and tp:
            i = pick(tp)
            if isinstance(tp[i], list) and len(tp[i]) == 3:
                tp[i] = [tp[i][1], tp[i][0], tp[i][2]]
        elif op == "dup_gear" and gp:
            e = gp[pick(gp)]
            gp.append(list(e)[::-1] if draw(st.booleans()) and isinstance(e, list) else copy.deepcopy(e))
        elif op == "collide_label" and len(labels) >= 2:  # two axes become one
            a, b = draw(st.sampled_from(labels)), draw(st.sampled_from(labels))
            for e in tp:
                if isinstance(e, list) and len(e) == 3 and str(e[2]) == b:
                    e[2] = a
        elif op == "int_label" and tp:  # 7 and "7" are the same axis
            i, j = pick(tp), pick(tp)
            for k, val in ((i, 7), (j, "7")):
                if isinstance(tp[k], list) and len(tp[k]) == 3:
                    tp[k][2] = val
        elif op == "junk":
            d = _put_junk(draw, d)
        elif op == "drop_field":
            key = draw(st.sampled_from(["primary", "inputs", "turning_pairs", "gear_pairs", "name"]))
            d.pop(key, None)
        elif op == "primary" and d.get("primary"):
            P = d["primary"]
            how = draw(st.sampled_from(["append", "pop", "reverse", "set"]))
            if how == "append":
                P.append(draw(some_link))
            elif how == "pop":
                P.pop()
            elif how == "reverse":
                P.reverse()
            else:
                P[pick(P)] = draw(some_link)
        elif op == "move_gear_end" and gp:
            i = pick(gp)
            if isinstance(gp[i], list) and len(gp[i]) == 2:
                gp[i][draw(st.integers(0, 1))] = draw(st.sampled_from(links))
        elif op == "shuffle":
            rng = random.Random(draw(st.integers(0, 2**16)))
            for seq in (tp, gp, ins):
                rng.shuffle(seq)
        elif op == "rehang":  # two coaxial links r-m1, r-m2: hang m2 on m1 instead (a spanning tree still)
            at = {}
            for i, e in enumerate(tp):
                if isinstance(e, list) and len(e) == 3:
                    for end in (0, 1):
                        at.setdefault((e[end], str(e[2])), []).append((i, e[1 - end]))
            hubs = sorted((k, v) for k, v in at.items() if len(v) >= 2)
            if hubs:
                _, star = draw(st.sampled_from(hubs))
                (_, m1), (j, m2) = draw(st.permutations(star))[:2]
                tp[j] = [m1, m2, tp[j][2]] if draw(st.booleans()) else [m2, m1, tp[j][2]]
    text = json.dumps(d, ensure_ascii=draw(st.booleans()))
    if not preserving_only and draw(st.integers(0, 9)) == 0:  # break the JSON text itself
        how = draw(st.sampled_from(["truncate", "insert", "replace"]))
        i = draw(st.integers(0, len(text)))
        junk_char = draw(st.sampled_from(list("{}[],:\"'x0-\\\x00 é")))
        if how == "truncate":
            text = text[:i]
        elif how == "insert":
            text = text[:i] + junk_char + text[i:]
        else:
            text = text[:i] + junk_char + text[i + 1 :]
        done.append("break_json:" + how)
    return text, done, (key if all(op in PRESERVING for op in done) else None)


def _all_ints(obj):
    if isinstance(obj, bool):
        return
    if isinstance(obj, int):
        yield obj
    elif isinstance(obj, list):
        for x in obj:
            yield from _all_ints(x)
    elif isinstance(obj, dict):
        for k in ("primary", "inputs", "gear_pairs"):
            yield from _all_ints(obj.get(k, []))
        for e in obj.get("turning_pairs", []) if isinstance(obj.get("turning_pairs"), list) else []:
            if isinstance(e, list):
                yield from _all_ints(e[:2])


def _replace_link(d, old, new):
    def rep(x, depth=0):
        if isinstance(x, bool):
            return x
        if isinstance(x, int) and x == old and depth > 0:
            return new
        if isinstance(x, list):
            return [rep(y, depth + 1) for y in x]
        return x

    out = dict(d)
    for k in ("primary", "inputs", "gear_pairs"):
        if k in out:
            out[k] = rep(out[k])
    if isinstance(out.get("turning_pairs"), list):
        out["turning_pairs"] = [
            (rep(e[:2], 1) + e[2:]) if isinstance(e, list) else e for e in out["turning_pairs"]
        ]
    return out


def _put_junk(draw, d):
    """Replace one field, one entry or one item of an entry with a junk value."""
    key = draw(st.sampled_from(["primary", "inputs", "turning_pairs", "gear_pairs", "name", "top"]))
    # a copy: sampled_from hands out the same list and dict objects every time, and later edits
    # would mutate them across examples (until one holds itself: "Circular reference detected")
    val = copy.deepcopy(draw(JUNK))
    if key == "top":
        return val if draw(st.booleans()) else [d]
    seq = d.get(key)
    if not isinstance(seq, list) or not seq or draw(st.integers(0, 3)) == 0:
        d[key] = val
        return d
    i = draw(st.integers(0, len(seq) - 1))
    if isinstance(seq[i], list) and seq[i] and draw(st.booleans()):
        seq[i][draw(st.integers(0, len(seq[i]) - 1))] = val
    else:
        seq[i] = val
    return d


def check_library_outcome(text):
    """analyse_grm on the text: a correct analysis or a one-line GRMError. (outcome, report)"""
    try:
        rep = analyse_grm(GRM.from_text(text, source="fuzz"))
    except GRMError as exc:
        msg = str(exc)
        assert msg.strip() and "\n" not in msg and "Traceback" not in msg, repr(msg)
        return "error", None
    check_valid_report(rep)
    return ("decomposable" if rep["decomposable"] else "not-decomposable"), rep


def check_valid_report(rep):
    for k in REPORT_KEYS:
        assert k in rep, k
    T = as_matrix(rep["tsai_structure_matrix"])
    assert T.shape == (rep["dof"], rep["dof"]) and sympy.cancel(T.det()) != 0
    if rep["decomposable"]:
        assert rep["agree"] is True
        assert all(d["agrees_with_tsai"] for d in rep["decompositions"])
        assert same_matrix(as_matrix(rep["structure_matrix"]), T)
    else:
        assert rep["agree"] is None and rep["structure_matrix"] is None and rep["note"]
        assert "\n" not in rep["note"]


def check_cli_outcome(text):
    r = invoke(["analyze", "--format", "json", "-"], input=text)
    if r.exit_code != 0:
        assert_one_line_error(r)
        return "error", None
    assert r.stderr == ""
    assert r.exception is None or (isinstance(r.exception, SystemExit) and r.exception.code in (0, None))
    rep = json.loads(r.stdout)
    check_valid_report(rep)
    return ("decomposable" if rep["decomposable"] else "not-decomposable"), rep


@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(case=mutants(), via_cli=st.integers(0, 9))
def test_fuzzed_grms_analyse_correctly_or_fail_cleanly(case, via_cli):
    """1,000 mutated GRMs, about one in ten (hypothesis favours 0: in practice about one in five)
    through the CLI, the rest through the library. Every outcome is a correct analysis or a clean
    one-line error; when every edit kept the mechanism, it is an analysis with the source's key."""
    text, ops, key = case
    outcome, rep = check_cli_outcome(text) if via_cli == 0 else check_library_outcome(text)
    if key is not None:
        assert rep is not None and rep["key"] == key, (ops, outcome)
    event(f"outcome: {outcome}")
    event(f"edits: {'mechanism kept' if key is not None else 'destructive'}")
    event(f"path: {'cli' if via_cli == 0 else 'library'}")


@pytest.mark.parametrize("op", ["rename_axis", "reorder_inputs", "flip_gear", "flip_turning", "shuffle", "rehang"])
def test_mechanism_preserving_mutations_keep_the_key(op):
    """The fuzzer's mechanism-preserving edits do give valid GRMs, with the same key."""
    doc = example("fig3")
    del doc["expected"]
    ref = analyze_json(["-"], input=json.dumps(doc))
    m = copy.deepcopy(doc)
    if op == "rename_axis":
        for e in m["turning_pairs"]:
            e[2] = {"a": 17, "b": "b'", "c": "ç", "d": "a"}[e[2]]
    elif op == "reorder_inputs":
        m["inputs"] = [9, 2, 5]
    elif op == "flip_gear":
        m["gear_pairs"] = [[b, a] for a, b in m["gear_pairs"]]
    elif op == "flip_turning":
        m["turning_pairs"] = [[b, a, lab] for a, b, lab in m["turning_pairs"]]
    elif op == "shuffle":
        random.Random(1).shuffle(m["turning_pairs"])
        random.Random(2).shuffle(m["gear_pairs"])
    else:  # 9 hangs on 5 about the base axis instead of on the base
        m["turning_pairs"] = [[5, 9, "a"] if e == [1, 9, "a"] else e for e in m["turning_pairs"]]
    rep = analyze_json(["-"], input=json.dumps(m))
    assert rep["key"] == ref["key"] and rep["agree"] is True and len(rep["decompositions"]) == 1
    assert len(rep["jump_over"]) == 1


# ============================================================================ 4. --db


def _columns(pattern: str):
    rows = [r.split() for r in pattern.split(" / ")]
    return sorted(tuple(r[c] for r in rows) for c in range(len(rows)))


def same_pattern_keys(pattern: str) -> set:
    """Keys of the 3-DOF atlas up to 9 links whose zero pattern is this one up to column order."""
    return {r.key for r in atlas(3, 9) if _columns(r.pattern) == _columns(pattern)}


@pytest.fixture(scope="module")
def small_atlas(tmp_path_factory):
    path = tmp_path_factory.mktemp("atlas") / "atlas.sqlite"
    r = invoke(["enumerate", "--dof", "3", "--max-links", "9", "--db", str(path), "--quiet"])
    assert r.exit_code == 0, (r.stderr, r.exception)
    return path


@pytest.mark.parametrize("name", ["fig1", "fig3"])
def test_db_paper_grm_is_in_the_atlas(small_atlas, name):
    rep = analyze_json([str(EXAMPLES / f"{name}.json"), "--db", str(small_atlas)])
    a = rep["atlas"]
    assert a["in_atlas"] is True and a["atlas_key"] == rep["key"]
    assert rep["key"] in a["same_pattern"]
    # same_pattern is exactly the atlas GRMs (3 DOF, <= 9 links) with this pattern (columns in any order)
    want = same_pattern_keys(rep["pattern"])
    assert set(a["same_pattern"]) == want and len(a["same_pattern"]) == len(want)
    text = invoke(["analyze", str(EXAMPLES / f"{name}.json"), "--db", str(small_atlas)])
    assert text.exit_code == 0 and f"atlas: in the atlas as {rep['key']}; {len(want)} atlas GRMs share" in text.stdout


def test_db_grm_outside_the_atlas(small_atlas):
    rec = next(r for r in atlas3() if r.links == 10)
    doc, _, _ = disguise(rec.graph, random.Random(5))
    # the atlas is complete up to 9 links: analyze says so (as design does)
    note = ("grm-atlas: note: the atlas holds 3-DOF GRMs only up to 9 links: run "
            "`grm-atlas enumerate --dof 3 --max-links 10` to search up to 10\n")
    rep = analyze_json(["-", "--db", str(small_atlas)], input=json.dumps(doc), stderr=note)
    a = rep["atlas"]
    assert rep["key"] == rec.key
    assert a["in_atlas"] is False and a["atlas_key"] is None and rec.key not in a["same_pattern"]
    assert set(a["same_pattern"]) == same_pattern_keys(rep["pattern"])
    text = invoke(["analyze", "-", "--db", str(small_atlas)], input=json.dumps(doc))
    assert text.exit_code == 0 and "atlas: not in the atlas;" in text.stdout


@pytest.mark.parametrize("fmt", ["text", "json"])
def test_db_missing(tmp_path, fmt):
    missing = tmp_path / "nope" / "atlas.sqlite"
    r = invoke(["analyze", "--format", fmt, str(EXAMPLES / "fig1.json"), "--db", str(missing)])
    assert_one_line_error(r, "no atlas database", str(missing))
    assert not missing.exists() and not missing.parent.exists()  # a read command creates nothing


# ============================================================================ 5. robustness


def tu1_chains(n: int) -> dict:
    """An n-DOF GRM: input 1 drives joint 1 directly; input k (k >= 2), on the base about alpha_1,
    drives joint k through a chain of TU-1 units (one idler per primary link 1..k-2).
    It has (n + 1) + (n - 1) + (n - 1)(n - 2)/2 links."""
    tp = [[i, i + 1, f"al{i + 1}"] for i in range(n)]
    gp, inputs, nxt = [], [1], n + 1
    for k in range(2, n + 1):
        x, nxt = nxt, nxt + 1
        tp.append([0, x, "al1"])
        inputs.append(x)
        prev = x
        for lvl in range(1, k - 1):
            s, nxt = nxt, nxt + 1
            tp.append([lvl, s, f"al{lvl + 1}"])
            gp.append([prev, s])
            prev = s
        gp.append([prev, k])
    return {"primary": list(range(n + 1)), "inputs": inputs, "turning_pairs": tp, "gear_pairs": gp}


def test_huge_chain_refused_quickly():
    n = 250
    doc = {
        "primary": [0, 1],
        "inputs": [1],
        "turning_pairs": [[0, 1, "a"]] + [[i, i + 1, f"x{i}"] for i in range(1, n)],
        "gear_pairs": [],
    }
    t = time.perf_counter()
    r = invoke(["analyze", "-"], input=json.dumps(doc))
    assert_one_line_error(r, "251 links", "200")
    assert time.perf_counter() - t < 5


def test_forty_dof_refused_quickly():
    """A non-singular n-DOF GRM needs O(n^2) links (each joint k needs a transmission through
    joints 1..k-1); the cheapest 40-DOF one built from units has 821 links: refused at once."""
    doc = tu1_chains(40)
    t = time.perf_counter()
    r = invoke(["analyze", "-"], input=json.dumps(doc))
    assert_one_line_error(r, "821 links", "200")
    assert time.perf_counter() - t < 5


def test_too_many_gear_pairs_refused_quickly():
    doc = example("fig1")
    # distinct pairs: a pair written twice is refused earlier, by the schema (docs/FORMAT.md)
    doc["gear_pairs"] = [[100 + i, 101 + i] for i in range(250)]
    t = time.perf_counter()
    assert_one_line_error(invoke(["analyze", "-"], input=json.dumps(doc)), "250 gear pairs", "200")
    assert time.perf_counter() - t < 5


def test_too_large_text_refused():
    doc = {"primary": [0, 1], "inputs": [1], "turning_pairs": [[0, 1, "a"]], "gear_pairs": [], "name": "x" * 10_000_001}
    text = json.dumps(doc)
    t = time.perf_counter()
    assert_one_line_error(invoke(["analyze", "-"], input=text), "10 MB")
    assert time.perf_counter() - t < 10


def test_long_primary_list_refused_quickly(monkeypatch):
    """Refused by its size (maxItems) before the schema's walk visits its items: the walk is
    given the list cut to 201 items (counted, not timed: the machine may be loaded)."""
    import atlas.schema as S

    doc = example("fig1")
    doc["primary"] = list(range(200_000))
    walked = []
    real = S._validator

    class Counting:
        def iter_errors(self, obj):
            walked.append(len(obj["primary"]))
            return real().iter_errors(obj)

    monkeypatch.setattr(S, "_validator", Counting)
    t = time.perf_counter()
    assert_one_line_error(invoke(["analyze", "-"], input=json.dumps(doc)), "primary: 200000 links", "more than the 200")
    assert walked == [201]
    assert time.perf_counter() - t < 30  # generous: the walk of every item took 7.6 s
    for field, item, what in (("inputs", 5, "5000 input links"), ("turning_pairs", [0, 1, "a"], "5000 turning pairs, so 5001 links"),
                              ("gear_pairs", [1, 2], "5000 gear pairs")):
        d = example("fig1")
        d[field] = [item] * 5000 if field != "inputs" else list(range(5000))
        assert_one_line_error(invoke(["analyze", "-"], input=json.dumps(d)), f"{field}: {what}: more than the 200")


def test_forty_dof_singular_fails_quickly():
    """40 DOF within the link bound: every actuator beyond the first meshes with primary link 2,
    so joints 3..40 are driven by nothing: a clean error, quickly."""
    n = 40
    tp = [[i, i + 1, f"al{i + 1}"] for i in range(n)] + [[0, n + k, "al1"] for k in range(1, n)]
    doc = {"primary": list(range(n + 1)), "inputs": [1] + [n + k for k in range(1, n)], "turning_pairs": tp,
           "gear_pairs": [[n + k, 2] for k in range(1, n)]}
    t = time.perf_counter()
    assert_one_line_error(invoke(["analyze", "-"], input=json.dumps(doc)), "singular", "joints 3 (link 2-3)")
    assert time.perf_counter() - t < 10


def test_large_valid_grm_in_bounded_time():
    """The largest GRM of this family under the 200-link bound: 19 DOF, 191 links (each joint on its
    own TU-1 chain), analysed completely (about 2 s)."""
    doc = tu1_chains(19)
    t = time.perf_counter()
    rep = analyze_json(["-"], input=json.dumps(doc))
    elapsed = time.perf_counter() - t
    assert rep["links"] == 191 and rep["dof"] == 19
    assert rep["agree"] is True and len(rep["decompositions"]) == 1 and not rep["decompositions_truncated"]
    A = as_matrix(rep["structure_matrix"])
    assert all(A[r, c] == 0 for c in range(19) for r in range(c + 1, 19))  # column k ends at joint k
    assert all(A[c, c] != 0 for c in range(19))
    assert rep["jump_over"] == []
    assert elapsed < 60, elapsed


def test_singular_matrix_without_zero_row_fails_quickly():
    """Regression: an 11-DOF, 97-link GRM whose A is singular with no zero row (input 83 meshes with
    the planet of input 15's IU-2) ran for more than 10 minutes in the symbolic determinant of
    kinematics.check_solvable; analyse_grm now decides it by exact modular arithmetic."""
    from atlas.compose import Disjointed, Jointed, compose

    items = [Disjointed(("IU-1",))]
    for i in range(5):
        m = 2 * i + 1
        pre = ("IU-2",) + ("TU-1",) * (m - 1)
        items.append(Jointed(m, "JU-2", pre, pre, ("TU-1",), ()))
    doc = compose(11, items).grm.to_json()
    assert analyze_json(["-"], input=json.dumps(doc))["agree"] is True  # the composed GRM is fine
    i = doc["gear_pairs"].index([17, 16])
    doc["gear_pairs"][i] = [17, 83]
    t = time.perf_counter()
    line = assert_one_line_error(invoke(["analyze", "-"], input=json.dumps(doc)), "structure matrix is singular")
    assert "input links 15, 83 cannot drive the joints independently" in line
    assert time.perf_counter() - t < 10
