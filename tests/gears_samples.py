SAMPLE_TRAIN = {"primary": [1,2,3,4], "inputs": [2,5,9],
 "groups": [{"group": 0, "carrier": 2, "axes": ["a","b"], "pairs": [[7,8],[9,3]], "link_length": 2},
            {"group": 1, "carrier": 5, "axes": ["a","d"], "pairs": [[7,6],[6,9]], "link_length": None},
            {"group": 2, "carrier": 3, "axes": ["b","c"], "pairs": [[8,4]], "link_length": 3}],
 "planet_links": [{"link": 6, "carrier": 5, "axis": "d", "central_axis": "a"}]}
SAMPLE_DESIGN = {"rank": 1,
 "pairs": [
   {"pair": [7,8], "group": 0, "teeth": [20,60], "kind": "external", "idlers": 0, "idler_teeth": [],
    "carrier": 2, "axes": ["a","b"], "ratio": "-3", "module": "1", "gears": [0, 1]},
   {"pair": [9,3], "group": 0, "teeth": [32,96], "kind": "internal", "ring": 3, "idlers": 0, "idler_teeth": [],
    "carrier": 2, "axes": ["a","b"], "ratio": "3", "module": "1.25", "gears": [2, 3]},
   {"pair": [7,6], "group": 1, "teeth": [18,18], "kind": "bevel", "idlers": 0, "idler_teeth": [],
    "carrier": 5, "axes": ["a","d"], "ratio": "-1", "module": "1", "gears": [4, 5]},
   {"pair": [6,9], "group": 1, "teeth": [18,18], "kind": "bevel", "idlers": 0, "idler_teeth": [],
    "carrier": 5, "axes": ["d","a"], "ratio": "1", "module": "1", "gears": [5, 6]},
   {"pair": [8,4], "group": 2, "teeth": [18,18], "kind": "external", "idlers": 0, "idler_teeth": [],
    "carrier": 3, "axes": ["b","c"], "ratio": "-1", "module": "1", "gears": [7, 8]}],
 "gears": [
   {"gear": 0, "link": 7, "teeth": 20, "kind": "spur", "axis": "a", "module": "1", "pairs": [[7,8]]},
   {"gear": 1, "link": 8, "teeth": 60, "kind": "spur", "axis": "b", "module": "1", "pairs": [[7,8]]},
   {"gear": 2, "link": 9, "teeth": 32, "kind": "spur", "axis": "a", "module": "1.25", "pairs": [[9,3]]},
   {"gear": 3, "link": 3, "teeth": 96, "kind": "ring", "axis": "b", "module": "1.25", "pairs": [[9,3]]},
   {"gear": 4, "link": 7, "teeth": 18, "kind": "bevel", "axis": "a", "module": "1", "pairs": [[7,6]]},
   {"gear": 5, "link": 6, "teeth": 18, "kind": "bevel", "axis": "d", "module": "1", "pairs": [[7,6],[6,9]]},
   {"gear": 6, "link": 9, "teeth": 18, "kind": "bevel", "axis": "a", "module": "1", "pairs": [[6,9]]},
   {"gear": 7, "link": 8, "teeth": 18, "kind": "spur", "axis": "b", "module": "1", "pairs": [[8,4]]},
   {"gear": 8, "link": 4, "teeth": 18, "kind": "spur", "axis": "c", "module": "1", "pairs": [[8,4]]}],
 "groups": [{"group": 0, "kind": "spur", "centre_distance_mm": "40"},
            {"group": 1, "kind": "bevel", "shaft_angle_deg": "90"},
            {"group": 2, "kind": "spur", "centre_distance_mm": "18"}],
 "planets": 1,
 "structure_matrix": [["1","1","1"],["0","0","3"],["0","3/2","0"]], "det": "-9/2",
 "ratios": {"e_8_7": "-3", "e_3_9": "3", "e_6_7": "-1", "e_9_6": "1", "e_4_8": "-1"},
 "idlers": 0, "distinct_gears": 9, "total_teeth": 298}
SAMPLE_OPTIONS = {"pressure_angle_deg": "20", "shaft_angle_deg": "90", "modules": ["1","1.25","1.5","2"],
 "planets": 1, "teeth": [18, 100], "max_idlers": 2, "addendum": "1", "dedendum": "1.25", "clearance_mm": "0.5", "lengths": []}


# --------------------------------------------------------------------------- builders for tests
from fractions import Fraction as _F

from atlas.canonical import analyse as _analyse
from atlas.exprs import ratio_name as _ratio_name
from atlas.gears.model import train_of as _train_of


def train_json(grm, planet_links=()):
    """The ``train`` record (grm-atlas gears --format json) of a GRM (planet links given by the test)."""
    tr = _train_of(_analyse(grm))
    groups = [{"group": g.index, "carrier": g.carrier, "axes": list(g.axes),
               "pairs": [[tr.pairs[i].j, tr.pairs[i].k] for i in g.pairs], "link_length": None} for g in tr.groups]
    return {"primary": list(grm.primary), "inputs": list(grm.inputs), "groups": groups,
            "planet_links": [dict(p) for p in planet_links]}


def build_design(grm, specs, shares=(), centre=None, planets=1, shaft_angle="90"):
    """A design record from per-pair specs {pair, teeth, kind, module, ring?, idler_teeth?, sign?
    (bevel)}; ``shares``: (link, [pair, ...]) one gear on link for those pairs; ``centre``: group ->
    centre distance text (else the first idler-free pair's)."""
    tr = _train_of(_analyse(grm))
    by_pair = {(p.j, p.k): p for p in tr.pairs}
    pairs, ratios = [], {}
    for s in specs:
        j, k = s["pair"]
        tp = by_pair[(j, k)]
        idl = list(s.get("idler_teeth", []))
        n = len(idl)
        kind = s["kind"]
        sign = s.get("sign") if kind == "bevel" else ((-1) ** (n + 1) if kind == "external" else (-1) ** n)
        r = sign * _F(s["teeth"][1], s["teeth"][0])
        rs = str(r)
        p = {"pair": [j, k], "group": tp.group, "teeth": list(s["teeth"]), "kind": kind, "idlers": n,
             "idler_teeth": idl, "carrier": tp.carrier, "axes": [tp.axis_j, tp.axis_k], "ratio": rs,
             "module": s.get("module", "1")}
        if kind == "internal":
            p["ring"] = s["ring"]
        pairs.append(p)
        ratios[_ratio_name(j, k)] = rs
    owner = {}
    for link, plist in shares:
        for pr in plist:
            owner[(tuple(pr), link)] = (link, tuple(tuple(x) for x in plist))
    gears, index = [], {}
    for p in pairs:
        p["gears"] = []
        for side, link in enumerate(p["pair"]):
            key = owner.get((tuple(p["pair"]), link), (link, (tuple(p["pair"]),)))
            if key not in index:
                kind = "bevel" if p["kind"] == "bevel" else ("ring" if p.get("ring") == link else "spur")
                index[key] = len(gears)
                gears.append({"gear": len(gears), "link": link, "teeth": p["teeth"][side], "kind": kind,
                              "axis": p["axes"][side], "module": p["module"], "pairs": [list(x) for x in key[1]]})
            p["gears"].append(index[key])
    groups = []
    for g in tr.groups:
        mine = [p for p in pairs if p["group"] == g.index]
        if mine[0]["kind"] == "bevel":
            groups.append({"group": g.index, "kind": "bevel", "shaft_angle_deg": shaft_angle})
            continue
        cd = (centre or {}).get(g.index)
        if cd is None:
            p = next(q for q in mine if not q["idlers"])
            m = _F(p["module"])
            a, b = p["teeth"]
            cd = str(m * (a + b) / 2 if p["kind"] == "external" else m * abs(a - b) / 2)
        groups.append({"group": g.index, "kind": "spur", "centre_distance_mm": cd})
    return {"rank": 1, "pairs": pairs, "gears": gears, "groups": groups, "planets": planets, "ratios": ratios,
            "structure_matrix": [], "idlers": sum(p["idlers"] for p in pairs)}


# Designs the search returned for the paper's GRMs (teeth, kinds, sharing; module 1), with their
# exactly checked structure matrices: [target, [[pair, teeth, kind, ring, idlers, ratio], ...],
# [[link, pairs], ...], A].
SEARCH_DESIGNS = [
    ["fig1", [[[5, 6], [17, 17], "external", None, 0, "-1"], [[6, 7], [17, 17], "external", None, 0, "-1"], [[7, 8], [17, 17], "external", None, 0, "-1"], [[8, 3], [17, 17], "external", None, 0, "-1"], [[4, 2], [17, 17], "external", None, 0, "-1"]], [[6, [[5, 6], [6, 7]]], [7, [[6, 7], [7, 8]]], [8, [[7, 8], [8, 3]]]], [["1", "1", "1"], ["0", "-1", "-1"], ["0", "1", "0"]]],
    ["fig1", [[[5, 6], [17, 17], "bevel", None, 0, "-1"], [[6, 7], [17, 17], "bevel", None, 0, "1"], [[7, 8], [17, 17], "bevel", None, 0, "-1"], [[8, 3], [17, 17], "bevel", None, 0, "-1"], [[4, 2], [17, 17], "bevel", None, 0, "-1"]], [[6, [[5, 6], [6, 7]]]], [["1", "1", "1"], ["0", "-1", "-1"], ["0", "-1", "0"]]],
    ["fig3", [[[7, 8], [18, 18], "bevel", None, 0, "-1"], [[7, 6], [18, 18], "bevel", None, 0, "-1"], [[6, 9], [18, 18], "bevel", None, 0, "1"], [[9, 3], [18, 18], "bevel", None, 0, "1"], [[8, 4], [18, 18], "external", None, 0, "-1"]], [], [["1", "1", "1"], ["0", "0", "1"], ["0", "1/2", "0"]]],
    ["fig3", [[[7, 8], [18, 19], "external", None, 0, "-19/18"], [[7, 6], [18, 19], "external", None, 0, "-19/18"], [[6, 9], [18, 19], "external", None, 0, "-19/18"], [[9, 3], [19, 18], "external", None, 0, "-18/19"], [[8, 4], [18, 18], "external", None, 0, "-1"]], [], [["1", "1", "1"], ["0", "0", "-18/19"], ["0", "-342/37", "0"]]],
    ["fig3", [[[7, 8], [17, 17], "external", None, 0, "-1"], [[7, 6], [17, 17], "external", None, 0, "-1"], [[6, 9], [17, 51], "internal", 9, 0, "3"], [[9, 3], [51, 17], "internal", 9, 0, "1/3"], [[8, 4], [17, 17], "external", None, 0, "-1"]], [[7, [[7, 8], [7, 6]]], [8, [[7, 8], [8, 4]]], [6, [[7, 6], [6, 9]]], [9, [[6, 9], [9, 3]]]], [["1", "1", "1"], ["0", "0", "1/3"], ["0", "1/4", "0"]]],
    ["fig3", [[[7, 8], [17, 17], "bevel", None, 0, "-1"], [[7, 6], [17, 17], "bevel", None, 0, "-1"], [[6, 9], [17, 17], "bevel", None, 0, "1"], [[9, 3], [17, 17], "bevel", None, 0, "1"], [[8, 4], [17, 17], "bevel", None, 0, "-1"]], [[6, [[7, 6], [6, 9]]]], [["1", "1", "1"], ["0", "0", "1"], ["0", "1/2", "0"]]],
]


def search_design(entry):
    """(grm, design) of a SEARCH_DESIGNS entry as a design record."""
    from atlas.model import load_example

    target, pairs, shared, A = entry
    grm = load_example(target)
    specs = []
    for pair, teeth, kind, ring, idlers, ratio in pairs:
        s = {"pair": pair, "teeth": teeth, "kind": kind}
        if ring is not None:
            s["ring"] = ring
        if kind == "bevel":
            s["sign"] = -1 if ratio.startswith("-") else 1
        specs.append(s)
    d = build_design(grm, specs, shares=shared)
    assert d["ratios"] == {_ratio_name(p[0][0], p[0][1]): p[5] for p in pairs}
    d["structure_matrix"] = A
    return grm, d
