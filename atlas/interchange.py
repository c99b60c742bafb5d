"""The underlying graph of a GRM in formats other graph tools read: GraphML, GML, DOT, graph6.

One graph per GRM (:func:`to_networkx`): links are nodes, with ``role`` (base, primary, input,
secondary; a primary link driven directly is ``primary`` with an ``input_column``),
``primary_index`` (position on the primary chain, -1 off it) and ``input_column`` (the
structure-matrix column of an input link, -1 otherwise). Turning pairs are edges with
``kind="turning"``, their ``axis`` label and ``pivot`` (the link nearer the base); gear pairs are
edges with ``kind="gear"`` and their ``ratio`` symbol ``e_k_j``. The graph carries ``key`` and
``dof``. A turning pair and a gear pair never join the same two links, so a simple graph holds it.

Several GRMs: GraphML puts one ``<graph>`` element per GRM in one document; GML and DOT write one
graph block after another; graph6 one line per GRM, nodes numbered 0.. in increasing link id (it
keeps the adjacency only: no roles, kinds or labels). Output is deterministic (insertion order is
the links' and pairs' order in the canonical graph)."""
from __future__ import annotations

from typing import TYPE_CHECKING, Iterable, TextIO

if TYPE_CHECKING:  # imported where used: networkx is slow to import
    import networkx as nx

from .exprs import ratio_name
from .model import GRM

FORMATS = ("graphml", "gml", "dot", "graph6")


def to_networkx(grm: GRM, key: str = "") -> "nx.Graph":
    import networkx as nx

    G = nx.Graph(key=key, dof=grm.dof)
    primary = {v: i for i, v in enumerate(grm.primary)}
    inputs = {v: i for i, v in enumerate(grm.inputs)}
    for v in grm.links:
        if v == grm.base:
            role = "base"
        elif v in primary:
            role = "primary"
        elif v in inputs:
            role = "input"
        else:
            role = "secondary"
        G.add_node(v, role=role, primary_index=primary.get(v, -1), input_column=inputs.get(v, -1))
    for a, b, axis in grm.turning_pairs:
        G.add_edge(a, b, kind="turning", axis=str(axis), pivot=a)
    for j, k in grm.gear_pairs:
        G.add_edge(j, k, kind="gear", ratio=ratio_name(j, k))
    return G


def _dot_id(x) -> str:
    return '"' + str(x).replace("\\", "\\\\").replace('"', '\\"') + '"'


def dot_text(G: "nx.Graph") -> str:
    """DOT (Graphviz) text of one graph, written directly (no pygraphviz/pydot needed): gear pairs
    bold, turning pairs labelled with their axis, input links as boxes."""
    out = [f"graph {_dot_id(G.graph.get('key') or 'grm')} {{", f"  dof={G.graph.get('dof', 0)};"]
    shape = {"base": "circle", "primary": "circle", "input": "box", "secondary": "circle"}
    for v, d in G.nodes(data=True):
        attrs = {**d, "shape": shape[d["role"]] if d["input_column"] < 0 else "box",
                 "style": "filled" if d["role"] != "secondary" else "solid"}
        out.append(f"  {v} [" + ", ".join(f"{k}={_dot_id(x)}" for k, x in attrs.items()) + "];")
    for a, b, d in G.edges(data=True):
        extra = {"label": d["axis"]} if d["kind"] == "turning" else {"penwidth": 4}
        out.append(f"  {a} -- {b} [" + ", ".join(f"{k}={_dot_id(x)}" for k, x in {**d, **extra}.items()) + "];")
    out.append("}")
    return "\n".join(out) + "\n"


def graph6_line(G: "nx.Graph") -> str:
    import networkx as nx

    H = nx.convert_node_labels_to_integers(G, ordering="sorted")
    return nx.to_graph6_bytes(H, nodes=sorted(H), header=False).decode("ascii")


# The GraphML keys of to_networkx's attributes, one per (element, name): declared once in the
# header, so that each graph is written as it comes (networkx's GraphMLWriter keeps every graph's
# attributes and appends them again to all earlier graphs at each add_graph_element: quadratic,
# and the earlier graphs' <data> elements repeated). Ids and layout as networkx writes one graph.
GRAPHML_KEYS = (("graph", "key", "string"), ("graph", "dof", "long"), ("node", "role", "string"),
                ("node", "primary_index", "long"), ("node", "input_column", "long"), ("edge", "kind", "string"),
                ("edge", "axis", "string"), ("edge", "pivot", "long"), ("edge", "ratio", "string"))
_KEY_ID = {(elem, name): f"d{i}" for i, (elem, name, _) in enumerate(GRAPHML_KEYS)}
GRAPHML_HEAD = (
    '<graphml xmlns="http://graphml.graphdrawing.org/xmlns" xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" '
    'xsi:schemaLocation="http://graphml.graphdrawing.org/xmlns http://graphml.graphdrawing.org/xmlns/1.0/graphml.xsd">\n'
    + "".join(f'  <key id="{_KEY_ID[e, nm]}" for="{e}" attr.name="{nm}" attr.type="{t}" />\n'
              for e, nm, t in reversed(GRAPHML_KEYS)))


def _xml(x) -> str:
    from xml.sax.saxutils import escape

    return escape(str(x), {'"': "&quot;"})


def _graphml_data(elem: str, data: dict, indent: str) -> list[str]:
    return [f'{indent}<data key="{_KEY_ID[elem, k]}">{_xml(v)}</data>\n' for k, v in data.items()]


def graphml_graph(G: "nx.Graph") -> str:
    """One ``<graph>`` element of to_networkx's graph (its key as the element's id)."""
    out = [f'  <graph edgedefault="undirected" id="{_xml(G.graph["key"])}">\n']
    for v, d in G.nodes(data=True):
        out += [f'    <node id="{_xml(v)}">\n', *_graphml_data("node", d, "      "), "    </node>\n"]
    for a, b, d in G.edges(data=True):
        out += [f'    <edge source="{_xml(a)}" target="{_xml(b)}">\n', *_graphml_data("edge", d, "      "), "    </edge>\n"]
    out += _graphml_data("graph", G.graph, "    ")
    out.append("  </graph>\n")
    return "".join(out)


def write(fmt: str, grms: Iterable[tuple[str, GRM]], out: TextIO) -> int:
    """Write (key, GRM) pairs to ``out`` in ``fmt``; returns how many were written."""
    import networkx as nx

    if fmt not in FORMATS:
        raise ValueError(f"unknown graph format {fmt!r} (have: {', '.join(FORMATS)})")
    n = 0
    if fmt == "graphml":
        out.write(GRAPHML_HEAD)
        for key, g in grms:
            out.write(graphml_graph(to_networkx(g, key)))
            n += 1
        out.write("</graphml>\n")
        return n
    for key, g in grms:
        G = to_networkx(g, key)
        if fmt == "gml":
            out.write("\n".join(nx.generate_gml(G)) + "\n")
        elif fmt == "dot":
            out.write(dot_text(G))
        else:
            out.write(graph6_line(G))
        n += 1
    return n
