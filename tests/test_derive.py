"""The unit atlas derived from the structural rules (docs/THEORY.md section 8; atlas.derive).

The JU derivation (7 links) takes a few seconds; everything here runs in well under a minute.
"""
import json
import subprocess
import sys
from pathlib import Path

import pytest
import sympy
from click.testing import CliRunner

from atlas import derive as D
from atlas import units
from atlas.cli.main import cli
from atlas.compose import Disjointed, Jointed, compose
from atlas.canonical import analyse
from atlas.kinematics import tsai_matrix
from atlas.model import GRMError
from atlas.unitwise import unitwise_matrix

ROOT = Path(__file__).resolve().parent.parent

IU_PUBLISHED = ["IU-1", "IU-2", "IU-3", "IU-4", "IU-5"]
TU_PUBLISHED = [f"TU-{i}" for i in range(1, 10)]
JU_TABLE_II = [f"JU-{i}" for i in range(1, 6)]


@pytest.fixture(scope="module")
def ju():
    return D.derive("JU")


def same(a, b):
    return sympy.cancel(sympy.sympify(a) - sympy.sympify(b)) == 0


@pytest.mark.parametrize(
    "kind, extended, expected",
    [
        ("IU", False, IU_PUBLISHED),
        ("IU", True, IU_PUBLISHED + ["IU-3y", "IU-5y"]),
        ("TU", False, TU_PUBLISHED),
        ("TU", True, TU_PUBLISHED + ["TU-10y"]),
    ],
)
def test_disjointed_sets_are_exact(kind, extended, expected):
    r = D.derive(kind, 5, extended)
    assert r.matched == expected
    assert r.new == []
    assert r.missing == []
    assert [d.unit.name for d in r.derived] == expected


@pytest.mark.parametrize("kind, extended", [("IU", False), ("IU", True), ("TU", False), ("TU", True)])
def test_derived_gains_equal_catalogue(kind, extended):
    cat = {u.name: u for u in units.units(extended=True)}
    for d in D.derive(kind, 5, extended).derived:
        cu = cat[d.matched]
        # derived gain in the catalogue's ratio symbols, through the link map of the isomorphism
        assert sympy.cancel(d.mapped_gain() - cu.gain) == 0, d.matched
        assert sympy.cancel(d.mapped_gain() - cu.published_gain) == 0, d.matched
        # the derived graph really is the catalogue's, relabelled
        if cu.port("x") != cu.port("y"):
            assert set(d.link_map.values()) == set(cu.local_links)
            assert {(d.link_map[a], d.link_map[b], d.axis_map[lab]) for a, b, lab in d.unit.thin} == set(D._canonical_thin(cu))


def test_jointed_comparison_with_table_ii(ju):
    assert ju.matched == JU_TABLE_II
    assert ju.missing == []
    assert [d.unit.name for d in ju.new] == ["JU-d1"]
    new = ju.new[0].unit
    # the new unit: a differential (planet 2 on carrier 1, both inputs meshing 2), carrier drives yU
    want_thin = (("p", "xU", "A"), ("p", "xL", "A"), ("p", "1", "A"), ("p", "yU", "B"), ("p", "yL", "B"), ("1", "2", "C"))
    want_gears = (("xU", "2"), ("xL", "2"), ("xL", "yL"), ("1", "yU"))
    assert D.iso_key("JU", new.thin, new.gears) == D.iso_key("JU", want_thin, want_gears)
    G = new.gain
    assert G[1, 0] == 0 and G[0, 1] != 0
    e = sympy.Symbol
    assert same(G[0, 0], e("e_yU_1") * (1 - e("e_2_xU") / e("e_2_xL")))
    assert same(G[0, 1], e("e_2_xU") * e("e_yL_xL") / e("e_2_xL"))
    assert same(G[1, 1], e("e_yL_xL"))
    # no JU with 5 or 6 links
    assert {d.unit.n_links for d in ju.derived} == {7}


def test_jointed_gains_equal_table_ii(ju):
    cat = {u.name: u for u in units.units()}
    for d in ju.derived:
        if d.matched:
            got, want = d.mapped_gain(), cat[d.matched].gain
            assert all(same(a, b) for a, b in zip(list(got), list(want))), d.matched


def test_swapping_upper_and_lower_is_not_a_symmetry():
    u = units.get("JU-1")
    swap = {"xU": "xL", "xL": "xU", "yU": "yL", "yL": "yU"}
    thin = tuple((swap.get(a, a), swap.get(b, b), lab) for a, b, lab in D._canonical_thin(u))
    gears = tuple((swap.get(a, a), swap.get(b, b)) for a, b in u.gears)
    assert D.iso_key("JU", thin, gears) != D.iso_key("JU", D._canonical_thin(u), u.gears)
    assert D.check("JU", thin, gears)[0] == D.R_G21


def test_rules_reject_what_they_should(ju):
    # two TU-2 side by side on p: fractionated at p, G12 = 0
    thin = (("p", "xU", "A"), ("p", "xL", "A"), ("p", "yU", "B"), ("p", "yL", "B"), ("p", "1", "C"), ("p", "2", "D"))
    gears = (("xU", "1"), ("1", "yU"), ("xL", "2"), ("2", "yL"))
    assert D.check("JU", thin, gears)[0] == D.R_G12
    assert D.fractionation("JU", thin, gears)[0] == "p"
    for nm in JU_TABLE_II + ["JU-d1"]:
        u = units.get(nm) if nm != "JU-d1" else ju.new[0].unit
        assert D.fractionation("JU", D._canonical_thin(u), u.gears) is None
    # the extended units break exactly the rule 'the output y carries nothing'
    for nm in ("IU-3y", "IU-5y", "TU-10y"):
        assert D.explain(nm, extended=False) == D.R_YCARRIES
        assert D.explain(nm, extended=True) is None
    for u in units.units():
        assert D.explain(u.name, extended=False) is None, u.name
    # coaxial gears: no transfer vertex
    assert D.check("TU", (("p", "x", "A"), ("p", "y", "B"), ("p", "1", "A")), (("x", "1"), ("1", "y")))[0] == D.R_TRANSFER
    # a dangling private link
    assert D.check("TU", (("p", "x", "A"), ("p", "y", "B"), ("p", "1", "C")), (("x", "y"), ("1", "y")))[0] == D.R_PRIVATE
    # IU on axis A
    assert D.check("IU", (("p", "x", "A"), ("p", "y", "B")), (("x", "y"),))[0] == D.R_PORTS


def test_canonical_trees_are_canonical_and_contiguous():
    from atlas.canonical import build_tree

    n = 0
    for thin in D.canonical_trees("TU", 2):
        links = {"p"} | {b for _, b, _ in thin}
        parent, plabel, _, _ = build_tree("p", links, thin)
        assert {(parent[v], v, plabel[v]) for v in parent} == set(thin)
        n += 1
    assert n > 0


def test_new_names_are_stable_across_modes():
    pub = D.derive("TU", 6, False)
    ext = D.derive("TU", 6, True)
    pub_new = {d.unit.name: d.key for d in pub.new}
    ext_new = {d.unit.name: d.key for d in ext.new}
    assert pub_new and all(ext_new[nm] == k for nm, k in pub_new.items())
    assert all(nm.endswith("y") for nm in set(ext_new) - set(pub_new))


def test_max_links_bounds():
    with pytest.raises(GRMError):
        D.derive("TU", 9)
    assert D.derive("TU", 3).matched == ["TU-1"]


def test_derived_catalogue_units_behave_like_catalogue_units():
    us = D.derived_catalogue(extended=False, jointed=True)
    names = [u.name for u in us]
    assert names == IU_PUBLISHED + TU_PUBLISHED + JU_TABLE_II + ["JU-d1"]
    for u in us:
        assert units.get(u.name) is u  # registered: names resolve
    ext = [u.name for u in D.derived_catalogue(extended=True, jointed=False)]
    assert ext == IU_PUBLISHED + ["IU-3y", "IU-5y"] + TU_PUBLISHED + ["TU-10y"]
    new = units.get("JU-d1")
    ref = units.get("JU-1")
    assert type(new) is type(ref)
    assert new.kind == "JU" and new.cost == ref.cost == 4 and new.n_links == 7
    assert new.private_links == ("1", "2") and new.private_axes == ("C",)
    assert new.input_ports == ref.input_ports and new.output_ports == ref.output_ports
    assert new.gain.shape == (2, 2) and new.gain[1, 0] == 0
    json.dumps(new.to_json())
    # re-registering the same graph is harmless; another graph under a used name is refused
    units.register([new])
    with pytest.raises(ValueError):
        units.register([units.Unit("JU-d1", "JU", "x", ref.thin, ref.gears, ())])
    with pytest.raises(ValueError):
        units.register([units.Unit("TU-1", "TU", "x", units.get("TU-2").thin, units.get("TU-2").gears, ())])


def test_derived_ju_composes_and_unitwise_equals_tsai():
    D.derived_catalogue(jointed=True)  # registers JU-d1
    items = [Disjointed(("IU-1",)), Jointed(1, "JU-d1", ("IU-1",), ("IU-2",), ("TU-1",), ())]
    c = compose(3, items)
    st = analyse(c.grm)
    A = tsai_matrix(st)
    B = unitwise_matrix(c)
    assert all(same(a, b) for a, b in zip(list(A), list(B)))


def test_cli_units_derive():
    r = CliRunner().invoke(cli, ["units", "--derive"])
    assert r.exit_code == 0, r.output
    assert "matched: IU-1, IU-2, IU-3, IU-4, IU-5" in r.output
    assert "matched: " + ", ".join(TU_PUBLISHED) in r.output
    assert r.output.count("new: none") == 2

    r = CliRunner().invoke(cli, ["units", "--derive", "--extended", "--format", "json"])
    assert r.exit_code == 0, r.output
    data = json.loads(r.output)
    assert [d["kind"] for d in data] == ["IU", "TU"]
    assert data[0]["matched"] == IU_PUBLISHED + ["IU-3y", "IU-5y"]
    assert data[1]["matched"] == TU_PUBLISHED + ["TU-10y"]
    assert data[0]["new"] == [] and data[1]["new"] == []

    r = CliRunner().invoke(cli, ["units", "--derive", "--jointed"])
    assert r.exit_code == 0, r.output
    assert "matched: " + ", ".join(JU_TABLE_II) in r.output
    assert "JU-d1" in r.output and "[xU,2] [xL,2] [xL,yL] [1,yU]" in r.output

    r = CliRunner().invoke(cli, ["units", "--derive", "--max-links", "4", "--format", "json"])
    assert r.exit_code == 0, r.output
    assert json.loads(r.output)[1]["matched"] == ["TU-1", "TU-2"]


def test_cli_derive_usage_errors():
    r = CliRunner().invoke(cli, ["units", "--jointed"])
    assert r.exit_code == 2 and "need --derive" in r.output
    r = CliRunner().invoke(cli, ["units", "--derive", "--max-links", "12"])
    assert r.exit_code == 2 and "outside" in r.output


def test_jointed_units_md_is_current():
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "derive_units.py"), "--check"],
                       capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr
