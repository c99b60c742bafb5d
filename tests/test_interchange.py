"""Interchange: export --format graphml|gml|dot|graph6. The GraphML of the paper's
Fig. 3 GRM reads back with networkx into a graph isomorphic to the stored one, roles, edge kinds,
axes and ratio symbols included; GML reads back too; DOT and graph6 are checked line by line."""
import json

import networkx as nx
import pytest
from click.testing import CliRunner
from networkx.algorithms.isomorphism import categorical_edge_match, categorical_node_match
from networkx.readwrite.graphml import GraphMLReader

from atlas.canonical import analyse, canonicalize
from atlas.cli import cli
from atlas.interchange import to_networkx
from atlas.model import GRM, load_example

NODE = categorical_node_match(["role", "primary_index", "input_column"], [None] * 3)
EDGE = categorical_edge_match(["kind", "axis", "ratio"], [None] * 3)


@pytest.fixture(scope="module")
def atlas9(tmp_path_factory):
    db = str(tmp_path_factory.mktemp("ix") / "a.sqlite")
    r = CliRunner().invoke(cli, ["enumerate", "--dof", "3", "--max-links", "9", "--db", db, "--quiet"])
    assert r.exit_code == 0, r.output
    return db


def _export(db, fmt, *args):
    r = CliRunner().invoke(cli, ["export", "--db", db, "--format", fmt, *args])
    assert r.exit_code == 0, r.output
    return r.stdout


def _stored(db, key):
    r = CliRunner().invoke(cli, ["show", key, "--db", db, "--format", "json"])
    assert r.exit_code == 0, r.output
    return GRM.from_json(json.loads(r.stdout)["graph"])


def test_graphml_of_fig3_reads_back_isomorphic(atlas9, tmp_path):
    fig3 = load_example("fig3")
    key = canonicalize(analyse(fig3)).key
    text = _export(atlas9, "graphml", "--links", "9")
    assert text == _export(atlas9, "graphml", "--links", "9")  # deterministic
    path = tmp_path / "a.graphml"
    path.write_text(text)
    graphs = list(GraphMLReader(node_type=int)(path=str(path)))
    assert len(graphs) == 43  # 3 DOF, 9 links
    (G,) = [g for g in graphs if g.graph["key"] == key]
    stored = to_networkx(_stored(atlas9, key), key)
    assert G.graph["dof"] == 3 and G.number_of_nodes() == 9 and G.number_of_edges() == 13
    assert nx.is_isomorphic(G, stored, node_match=NODE, edge_match=EDGE)
    assert {d["kind"] for _, _, d in G.edges(data=True)} == {"turning", "gear"}
    assert sum(d["kind"] == "gear" for _, _, d in G.edges(data=True)) == 5
    # and it is the paper's graph (numbered differently): same roles, kinds, axes up to renaming
    paper = to_networkx(fig3, key)
    assert nx.is_isomorphic(G, paper, node_match=NODE, edge_match=categorical_edge_match(["kind"], [None]))
    assert sorted(d["ratio"] for _, _, d in paper.edges(data=True) if d["kind"] == "gear") == \
        ["e_3_9", "e_4_8", "e_6_7", "e_8_7", "e_9_6"]


def test_gml_dot_graph6(atlas9):
    gml = _export(atlas9, "gml", "--links", "8")
    blocks = ["graph [" + b for b in gml.split("graph [")[1:]]
    assert len(blocks) == 5
    for b in blocks:
        G = nx.parse_gml(b, label="id")
        g = _stored(atlas9, G.graph["key"])
        assert nx.is_isomorphic(G, to_networkx(g), node_match=NODE, edge_match=EDGE)
    dot = _export(atlas9, "dot", "--links", "8")
    assert dot.count("graph \"") == 5 and dot.count(" -- ") == 5 * 11
    assert dot.count('kind="gear"') == 5 * 4 and 'penwidth="4"' in dot
    lines = _export(atlas9, "graph6", "--links", "8").splitlines()
    assert len(lines) == 5
    keys = [json.loads(x)["key"] for x in _export(atlas9, "jsonl", "--links", "8").splitlines()]
    for line, key in zip(lines, keys):
        H = nx.from_graph6_bytes(line.encode())
        assert nx.is_isomorphic(H, nx.Graph(to_networkx(_stored(atlas9, key)).edges()))


def test_the_cli_names_the_graph_formats_of_the_core():
    from atlas.cli.atlas_cmd import GRAPH_FORMATS
    from atlas.interchange import FORMATS

    assert GRAPH_FORMATS == FORMATS


def test_graphml_streams_each_graph_once(atlas9, tmp_path):
    """Every GRM's <graph> holds its own <data> only, the same whatever graphs precede it (the
    document grows linearly), and every graph reads back isomorphic to its stored GRM."""
    text = _export(atlas9, "graphml")
    records = [json.loads(x) for x in _export(atlas9, "jsonl", "--fields", "key,graph").splitlines()]
    n = len(records)
    assert n > 40
    assert text.count("<graph ") == n
    assert text.count('<data key="d2">base</data>') == n  # one base link per graph
    head = text[:text.index("  <graph ")]
    assert head.count("<key ") == 9
    # the last graph alone is written exactly as within the whole document
    last = _export(atlas9, "graphml", "--dof", "3", "--links", "9")
    tail = last[last.rindex("  <graph "):]
    assert text.endswith(tail)
    path = tmp_path / "all.graphml"
    path.write_text(text)
    graphs = list(GraphMLReader(node_type=int)(path=str(path)))
    assert [g.graph["key"] for g in graphs] == [r["key"] for r in records]
    for G, r in zip(graphs, records):
        want = to_networkx(GRM.from_json(r["graph"]), r["key"])
        assert nx.is_isomorphic(G, want, node_match=NODE, edge_match=EDGE)
        assert G.graph["dof"] == want.graph["dof"]
        # no attribute repeated: each node's and edge's data is exactly the GRM's
        assert dict(G.nodes(data=True)) == dict(want.nodes(data=True))
