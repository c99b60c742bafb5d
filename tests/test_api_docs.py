"""docs/API.md and examples/atlas_tour.ipynb cannot rot: every example of the API document runs
as a doctest (it builds its own small atlas in a temporary directory), and the tour notebook runs
top to bottom on a fresh kernel (nbclient), its outputs checked against the command line's."""
from __future__ import annotations

import doctest
import json
import os
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

from atlas_helpers import _isolated, db310, ok  # noqa: F401 (fixtures)

ROOT = Path(__file__).resolve().parent.parent


def test_every_example_of_the_api_document_runs():
    res = doctest.testfile(str(ROOT / "docs" / "API.md"), module_relative=False, optionflags=doctest.ELLIPSIS,
                           verbose=False, report=True)
    assert res.failed == 0, res
    assert res.attempted >= 40, res  # the examples were found


@pytest.fixture(scope="module")
def tour(tmp_path_factory):
    nb = nbformat.read(ROOT / "examples" / "atlas_tour.ipynb", as_version=4)
    run_dir = tmp_path_factory.mktemp("tour")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    env.pop("MPLBACKEND", None)  # the kernel's own inline backend shows the plot
    old = os.environ.copy()
    os.environ.clear()
    os.environ.update(env)  # the kernel is started with this environment
    try:
        NotebookClient(nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(run_dir)}}).execute()
    finally:
        os.environ.clear()
        os.environ.update(old)
    return nb


def _outputs(cell) -> str:
    out = []
    for o in cell.outputs:
        if o.output_type == "stream":
            out.append(o.text)
        elif "data" in o:
            out.append(o.data.get("text/plain", ""))
    return "".join(out)


def test_the_tour_notebook_runs_and_says_what_the_command_line_says(tour, db310):
    code = [c for c in tour.cells if c.cell_type == "code"]
    errors = [o for c in code for o in c.outputs if o.output_type == "error"]
    assert not errors, errors
    final = json.loads(_outputs(code[-1]).strip().splitlines()[-1])
    counts = json.loads(ok("counts", "--db", db310, "--format", "json").stdout)
    assert final["total"] == sum(r["total"] for r in counts) == 193
    design = json.loads(ok("design", "--pattern", "x x x / 0 0 x / 0 x 0", "--db", db310, "--format", "json").stdout)
    assert final["designs"] == [d["key"] for d in design]
    assert final["fig3_key"] == "e94d14ddb22100e3da463e03" == design[1]["key"]
    shown = json.loads(ok("show", final["fig3_key"], "--db", db310, "--format", "json").stdout)
    assert final["A_2_3"] == shown["structure_matrix"][1][2] == "e_2_5"
    texts = [_outputs(c) for c in code]
    assert any("193 distinct GRMs, 193 new" in t for t in texts)
    assert any("e_2_5 = e_6_5*e_7_6*e_8_7" in t for t in texts)
    # the plot, the drawing of the GRM (as SVG) and the tables were made
    assert any("image/png" in o.get("data", {}) for c in code for o in c.outputs)
    assert any(o.get("data", {}).get("image/svg+xml", "").lstrip().startswith("<svg") for c in code for o in c.outputs)
    assert sum("text/html" in o.get("data", {}) for c in code for o in c.outputs) >= 4
