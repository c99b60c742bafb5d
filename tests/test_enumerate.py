"""Enumerator: the paper's GRMs found, no duplicates (independent VF2 check), unit-by-unit = Tsai."""
import json
from collections import defaultdict

import networkx as nx
import pytest
import sympy

from atlas.canonical import analyse, canonicalize, networkx_encoding
from atlas.enumerate import GRMRecord, Stats, enumerate_grms
from atlas.exprs import parse
from atlas.kinematics import tsai_matrix
from atlas.model import GRM, load_example


@pytest.fixture(scope="module")
def atlas_3_10():
    st = Stats()
    recs = enumerate_grms(3, 10, stats_out=st)
    return recs, st


@pytest.fixture(scope="module")
def atlas_2_9():
    st = Stats()
    return enumerate_grms(2, 9, stats_out=st), st


def test_paper_grms_found_with_their_decompositions():
    recs = {r.key: r for r in enumerate_grms(3, 9)}
    want = {
        "fig1": "input 1: disjointed MTL [IU-1] ending at joint 1; inputs {u} and {l}: jointed MTLs, upper [IU-1, JU-1 on link 1, TU-1 on link 2] ending at joint 3, lower [IU-1, JU-1 on link 1] ending at joint 2",
        "fig3": "input 1: disjointed MTL [IU-1] ending at joint 1; inputs {u} and {l}: jointed MTLs, upper [IU-1, JU-3 on link 1, TU-1 on link 2] ending at joint 3, lower [IU-1, JU-3 on link 1] ending at joint 2",
    }
    for name, text in want.items():
        g = load_example(name)
        key = canonicalize(analyse(g)).key
        assert key in recs, name
        r = recs[key]
        assert r.links == 9 and r.dof == 3 and r.jointed
        texts = [d["text"] for d in r.decompositions]
        assert len(texts) == 1
        d = r.decompositions[0]
        jointed = [m for m in d["mtls"] if m["kind"] == "jointed"][0]
        u, l = jointed["inputs"]
        assert texts[0] == text.format(u=u, l=l)
        # the paper's figure and the stored record are the same mechanism: same key from its graph
        assert canonicalize(analyse(GRM.from_json(r.graph))).key == key


def _nx_encoding(rec):
    return networkx_encoding(analyse(GRM.from_json(rec.graph)))


@pytest.mark.parametrize("which", ["atlas_2_9", "atlas_3_10"])
def test_no_two_isomorphic_vf2(which, request):
    recs, _ = request.getfixturevalue(which)
    buckets = defaultdict(list)
    for r in recs:
        G = _nx_encoding(r)
        inv = (r.dof, r.links, tuple(sorted(d for _, d in G.degree())), tuple(sorted(str(c) for _, c in G.nodes(data="c"))))
        buckets[inv].append(G)
    nm = lambda a, b: a["c"] == b["c"]
    pairs = 0
    for gs in buckets.values():
        for i in range(len(gs)):
            for j in range(i + 1, len(gs)):
                pairs += 1
                assert not nx.is_isomorphic(gs[i], gs[j], node_match=nm)
    assert len({r.key for r in recs}) == len(recs)


@pytest.mark.parametrize("which", ["atlas_2_9", "atlas_3_10"])
def test_unitwise_equals_tsai_exactly(which, request):
    recs, _ = request.getfixturevalue(which)
    for r in recs:
        g = GRM.from_json(r.graph)
        T = tsai_matrix(analyse(g))
        for row in range(r.dof):
            for col in range(r.dof):
                assert sympy.cancel(parse(r.structure_matrix[row][col]) - T[row, col]) == 0, (r.key, row, col)


def _table(recs):
    return sorted((r.dof, r.links, r.jointed, r.key) for r in recs)


def test_counts_identical_across_runs_and_jobs(atlas_3_10):
    recs, st = atlas_3_10
    again = enumerate_grms(3, 10, with_jump_over=True)
    par = enumerate_grms(3, 10, jobs=2)
    odd = enumerate_grms(3, 10, shards=7)
    dump = lambda rs: json.dumps([r.to_json() for r in rs], sort_keys=True)
    assert dump(recs) == dump(again) == dump(par) == dump(odd)
    assert st.stored == len(recs)


def test_statistics_add_up(atlas_3_10):
    recs, st = atlas_3_10
    ok = st.candidates - st.invalid_singular - st.invalid_repeated_input
    assert ok == st.stored + st.duplicates
    assert sum(st.by_size.values()) == len(recs)
    assert sum(len(r.decompositions) for r in recs) == ok


def test_only_and_none_partition_the_atlas():
    allr = {r.key: r for r in enumerate_grms(3, 10)}
    none = {r.key for r in enumerate_grms(3, 10, jointed="none")}
    only = {r.key: r for r in enumerate_grms(3, 10, jointed="only")}
    assert none == {k for k, r in allr.items() if any(d["all_disjointed"] for d in r.decompositions)}
    # --jointed only keeps exactly the mechanisms classified jointed (no all-disjointed composition)
    assert set(only) == {k for k, r in allr.items() if r.jointed}
    assert all(r.jointed for r in only.values())
    assert set(only) | none == set(allr) and not set(only) & none
    assert enumerate_grms(3, 10, jointed="only", shards=5, jobs=2)[0].key == sorted(only.values(), key=lambda r: (r.dof, r.links, r.key))[0].key


def test_small_counts():
    """1 DOF: exactly the five input units, each a GRM of its own (IU-1 direct drive, 2 links)."""
    recs = enumerate_grms(1, 6)
    assert [(r.links, r.unit_names) for r in recs] == [
        (2, ["IU-1"]), (4, ["IU-2"]), (4, ["IU-3"]), (5, ["IU-4"]), (5, ["IU-5"])
    ] or sorted((r.links, tuple(r.unit_names)) for r in recs) == [
        (2, ("IU-1",)), (4, ("IU-2",)), (4, ("IU-3",)), (5, ("IU-4",)), (5, ("IU-5",))
    ]


def test_ju_lower_output_next_primary_is_also_disjointed(atlas_3_10):
    """docs/THEORY.md section 4: JU-2/4/5 with the lower output as the next primary link duplicate
    a disjointed GRM: such GRMs carry both compositions and count as disjointed."""
    recs, _ = atlas_3_10
    both = [r for r in recs if any(d["all_disjointed"] for d in r.decompositions) and any(not d["all_disjointed"] for d in r.decompositions)]
    assert both
    for r in both:
        assert not r.jointed
        jus = {p["unit"] for d in r.decompositions for m in d["mtls"] for p in m["placements"] if p["unit"].startswith("JU")}
        assert jus <= {"JU-2", "JU-4", "JU-5"}
        tus = {p["unit"] for d in r.decompositions if d["all_disjointed"] for m in d["mtls"] for p in m["placements"]}
        assert tus & {"TU-5", "TU-7", "TU-8"}


def test_extended_units_add_grms():
    pub = {r.key for r in enumerate_grms(2, 8)}
    ext = {r.key for r in enumerate_grms(2, 8, units="extended")}
    assert pub < ext


def test_atlas_on_derived_units():
    """The atlas can be built on the unit set derived from the rules; it contains the
    published atlas and adds the GRMs of the derived jointed unit JU-d1."""
    pub = {r.key for r in enumerate_grms(3, 9)}
    der = enumerate_grms(3, 9, units="derived")
    keys = {r.key for r in der}
    assert pub < keys
    new = [r for r in der if r.key not in pub]
    assert new and all("JU-d1" in r.unit_names for r in new)


def _shape(o):
    """The value with its container types: equal only if equal and built of the same types."""
    if isinstance(o, dict):
        return ("dict", sorted((k, _shape(v)) for k, v in o.items()))
    if isinstance(o, (list, tuple)):
        return (type(o).__name__, [_shape(v) for v in o])
    return (type(o).__name__, o)


def test_records_pickle_through_one_json_text_unchanged():
    """Workers send records pickled as one orjson text (GRMRecord.__reduce__): every field comes
    back equal and of the same types (lists stay lists, no tuple becomes a list), the entry
    classes too; a record orjson cannot encode pickles field by field."""
    import pickle

    recs = enumerate_grms(3, 11) + enumerate_grms(2, 8, units="extended")
    for r in recs:
        blob = pickle.dumps(r)
        back = pickle.loads(blob)
        assert b"orjson" not in blob and b"_record_from_json" in blob
        assert back == r and back.entry_classes == r.entry_classes
        for a, b in ((r.graph, back.graph), (r.structure_matrix, back.structure_matrix), (r.decompositions, back.decompositions),
                     (r.jump_over, back.jump_over), (r.entry_classes, back.entry_classes)):
            assert _shape(a) == _shape(b)
    odd = GRMRecord("k", 1, 2, {2: "int key"}, [["x"]], [], [{"big": 2**70}])
    back = pickle.loads(pickle.dumps(odd))
    assert back == odd and list(back.graph) == [2]


def test_stages_import_only_earlier_stages():
    """atlas/enumerate/ is one module per stage; each imports (at top level or inside a function)
    only the stages before it, so any stage is usable without the later ones' code."""
    import ast
    from pathlib import Path

    import atlas.enumerate as E

    order = ["params", "items", "generate", "evaluate", "records", "shards"]
    pkg = Path(E.__file__).parent
    assert sorted(p.stem for p in pkg.glob("*.py")) == sorted(order + ["__init__"])
    for k, stage in enumerate(order):
        tree = ast.parse((pkg / f"{stage}.py").read_text(encoding="utf-8"))
        used = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.level == 1}
        assert None not in used, f"{stage} imports the package itself"
        assert used <= set(order[:k]), f"{stage} imports {sorted(used - set(order[:k]))}"
        assert not any(isinstance(n, ast.Import) and any(a.name.startswith("atlas.enumerate") for a in n.names) for n in ast.walk(tree))
    # the package's names are the stages' own objects (pickles name the stage module)
    assert E.GRMRecord.__module__ == "atlas.enumerate.records" and E.run_shard is E.shards.run_shard
