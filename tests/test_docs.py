"""The project's documentation is true: the links resolve, the JSON Schema is the one grm-atlas
applies, a GRM file written from docs/FORMAT.md alone is valid, and the SQL of docs/DATABASE.md
answers its questions on a real atlas.

(a) every repository path mentioned in README.md, docs/*.md, db/*.md, the CLI help texts and the
    module docstrings exists;
(b) the schema (docs/grm.schema.json, the same file as the package's atlas/data/grm.schema.json)
    accepts both shipped examples and GRM files built from the documented fields;
(c) it rejects each invalid case of tests/test_validation.py that a JSON Schema can express, and
    accepts exactly the others, which `analyze` rejects (exit 2) by the rules docs/FORMAT.md lists;
(d) the SQL blocks of docs/DATABASE.md run on a small atlas and return what the CLI's export says.
"""
from __future__ import annotations

import ast
import copy
import json
import re
import sqlite3
from pathlib import Path

import pytest
import sympy
from jsonschema import Draft202012Validator

import test_validation as V
from atlas.canonical import MAX_LINKS, analyse, canonicalize
from atlas.cli import cli
from atlas.exprs import parse
from atlas.model import load_example
from atlas_helpers import built_db, ok, runner

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
SCHEMA_PATH = DOCS / "grm.schema.json"
SCHEMA = json.loads(SCHEMA_PATH.read_text())
VALIDATOR = Draft202012Validator(SCHEMA)
EXAMPLES = ROOT / "atlas" / "data" / "examples"

# Files the documentation names that are not in the repository: the atlas a run creates, and the
# file db/README.md tells a developer to create when the schema gets a version 2.
NOT_IN_REPO = {"db/atlas.sqlite"}  # made by the first enumerate, not committed


def schema_valid(doc) -> bool:
    return VALIDATOR.is_valid(doc)


def same_matrix(rows_a, rows_b) -> bool:
    A = sympy.Matrix([[parse(x) if isinstance(x, str) else x for x in r] for r in rows_a])
    B = sympy.Matrix([[parse(x) if isinstance(x, str) else x for x in r] for r in rows_b])
    return A.shape == B.shape and all(sympy.cancel(a - b) == 0 for a, b in zip(A, B))


# ============================================================================ (a) links

TOP = {p.name for p in ROOT.iterdir() if not p.name.startswith(".git")}
EXT = r"(?:md|py|json|sql|toml|sh|svg|png|txt|html)"
MD_LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
BACKTICK = re.compile(r"`([^`\n]+)`")
# a path in running text: dir/dir/file.ext or dir/ (a known top-level entry first), or a bare
# page name file.md (bare index.html or OUT.svg in a help text are names of files to write)
PLAIN_PATH = re.compile(r"(?<![\w./*-])((?:[\w.-]+/)+[\w.-]*|[\w-]+\.md)(?![\w/*-])")


def _looks_like_path(tok: str, where: Path) -> bool:
    """A repository path: its first directory is a top-level entry (or a directory beside the
    mentioning file, or in the package: README's `data/units.json`); or a bare file name with a
    source or documentation extension. Placeholders (`DIR/index.html`) and URLs are not paths."""
    tok = tok.split("::")[0]
    if not tok or any(c in tok for c in " :$*<>{}|=,'\"()[]?&\\") or tok.startswith(("-", "/", "~", "http")):
        return False
    first = tok.split("/")[0]
    if "/" in tok:
        return first in TOP or first in ("..", ".") or (where / first).is_dir() or (ROOT / "atlas" / first).is_dir()
    return bool(re.fullmatch(r"[\w.-]+\." + EXT, tok))


def _resolves(tok: str, where: Path) -> bool:
    tok = tok.split("::")[0].split("#")[0]
    if tok in NOT_IN_REPO:
        return True
    # relative to the file that mentions it, to the repository root, or (README's module list:
    # `model.py`, `data/units.json`) to the package
    return any((base / tok).exists() for base in (where, ROOT, ROOT / "atlas"))


def _markdown_files():
    return [ROOT / "README.md", *sorted(DOCS.glob("*.md")), *sorted((ROOT / "db").glob("*.md"))]


def _markdown_refs(path: Path):
    text = path.read_text(encoding="utf-8")
    for target in MD_LINK.findall(text):
        if re.match(r"[a-z]+:", target) or target.startswith("#"):
            continue
        yield target.split("#")[0], True
    for tok in BACKTICK.findall(text):
        if _looks_like_path(tok.strip(), path.parent):
            yield tok.strip(), False
    # and paths in running text (db/JOINTED_UNITS.md: "Rules: docs/THEORY.md section 8")
    prose = BACKTICK.sub(" ", re.sub(r"```.*?```", " ", text, flags=re.S))
    prose = MD_LINK.sub(" ", prose)
    for tok in _plain_refs(prose, path.parent):
        yield tok, False


def _plain_refs(text: str, where: Path = ROOT):
    for tok in PLAIN_PATH.findall(text):
        tok = tok.rstrip(".")
        if _looks_like_path(tok, where):
            yield tok


def _command_names():
    import click

    # list_commands, not cli.commands: a lazily loading group registers commands on demand
    return sorted(cli.list_commands(click.Context(cli)))


def _help_texts():
    out = {"grm-atlas --help": ok("--help").stdout}
    for name in _command_names():
        out[f"grm-atlas {name} --help"] = ok(name, "--help").stdout
    return out


def _docstrings():
    out = {}
    for path in sorted([*(ROOT / "atlas").rglob("*.py"), *(ROOT / "scripts").glob("*.py"), *(ROOT / "tests").glob("*.py")]):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in [tree, *ast.walk(tree)]:
            if isinstance(node, (ast.Module, ast.FunctionDef, ast.ClassDef, ast.AsyncFunctionDef)):
                doc = ast.get_docstring(node)
                if doc:
                    out.setdefault(path, []).append(doc)
    return out


@pytest.mark.parametrize("path", _markdown_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_markdown_links_exist(path):
    refs = list(_markdown_refs(path))
    assert refs, f"{path} names no file at all: the scan is broken"
    missing = [t for t, _ in refs if not _resolves(t, path.parent)]
    assert not missing, f"{path.relative_to(ROOT)} points to missing files: {missing}"


def test_help_texts_name_existing_files():
    texts = _help_texts()
    assert len(texts) == len(_command_names()) + 1 >= 13
    found = 0
    for cmd, text in texts.items():
        text = " ".join(text.split())  # click wraps help lines
        for tok in _plain_refs(text):
            found += 1
            assert _resolves(tok, ROOT), f"`{cmd}` names a missing file: {tok}"
    assert found >= 2  # at least `units --help` -> docs/THEORY.md and --db's db/atlas.sqlite


def test_units_help_points_to_the_theory_page():
    text = " ".join(ok("units", "--help").stdout.split())
    assert "docs/THEORY.md section 8" in text


def test_module_docstrings_name_existing_files():
    found = 0
    for path, docs in _docstrings().items():
        for doc in docs:
            for tok in _plain_refs(doc, path.parent):
                found += 1
                assert _resolves(tok, path.parent), f"{path.relative_to(ROOT)} names a missing file: {tok}"
    assert found >= 15


def test_link_checker_catches_a_dangling_reference(tmp_path):
    """The checker itself: a dangling link, backticked path and docstring path are all caught."""
    md = tmp_path / "x.md"
    md.write_text("See [the theory](THEORY.md), `atlas/nowhere.py` and `docs/FORMAT.md`.\n"
                  "Rules: db/NOTES.md section 8, e.g. and/or 1/e_k_j.\n")
    refs = [t for t, _ in _markdown_refs(md)]
    assert refs == ["THEORY.md", "atlas/nowhere.py", "docs/FORMAT.md", "db/NOTES.md"]
    assert [_resolves(t, tmp_path) for t in refs] == [False, False, True, False]
    assert list(_plain_refs("Rules: THEORY.md section 8, see atlas/derive.py.")) == ["THEORY.md", "atlas/derive.py"]
    assert not _resolves("THEORY.md", ROOT / "atlas")


def test_readme_documentation_section_lists_the_pages():
    text = (ROOT / "README.md").read_text()
    sec = text.split("## Documentation", 1)[1].split("\n## ", 1)[0]
    for page in ("docs/THEORY.md", "docs/FORMAT.md", "docs/grm.schema.json", "docs/DATABASE.md", "db/README.md"):
        assert f"]({page})" in sec, page


README_MAX_LINES = 320  # the README is for users: about 300 lines, figures in docs/PERFORMANCE.md
# Development history in a document: work periods, history sections, issue numbers.
HISTORY = re.compile(r"\bsessions? \d|\(history\)|\bissues? \d", re.I)


def test_readme_is_short():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert 200 < len(lines) <= README_MAX_LINES, len(lines)


@pytest.mark.parametrize("path", _markdown_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_docs_tell_no_development_history(path):
    text = path.read_text(encoding="utf-8")
    found = [(n, line.strip()) for n, line in enumerate(text.splitlines(), 1) if HISTORY.search(line)]
    assert not found, f"{path.relative_to(ROOT)} tells development history (the git log's job): {found}"


def test_history_check_catches_what_it_should():
    assert all(HISTORY.search(t) for t in ("in session 8", "Sessions 4 to 6", "### Targets (history)", "issue 12's"))
    assert not any(HISTORY.search(t) for t in ("the session rolls back", "an issue with 3 DOF", "9 sessions"))


def test_readme_names_the_docs_pages():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    for page in sorted(DOCS.glob("*.md")):
        assert f"](docs/{page.name})" in text, page.name
    assert "](docs/PERFORMANCE.md)" in text.split("## Performance", 1)[1].split("\n## ", 1)[0]


def test_readme_test_command_is_what_ci_runs():
    """The README's second command is .ci/run's last line, byte for byte; the README says what
    .ci/run adds (Chromium, its driver and fonts, PostgreSQL) and names the tests that need them."""
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    block = readme.split("```bash\n", 1)[1].split("```", 1)[0].splitlines()
    assert len(block) == 2 and block[0].startswith("pip install -e . && grm-atlas enumerate")
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8").strip().splitlines()
    assert ci[-1] == block[1] == "pip install -e '.[test]' && python -m pytest"
    intro = " ".join(readme.split("```", 2)[2].split("\n## ", 1)[0].split())
    for word in ("chromium", "chromium-driver", "fonts-dejavu-extra", ".ci/postgres.sh", "ATLAS_TEST_PG_URL",
                 "tests/test_postgres.py", "test_views_on_postgresql", "test_postgresql_same_code",
                 "test_report_in_headless_chromium", "test_serve_in_headless_chromium"):
        assert word in intro, word
        if word.startswith("chromium") or word.startswith("fonts"):
            assert word in " ".join(ci)


def test_one_postgresql_variable():
    """One environment variable names the tests' PostgreSQL server, in code, tests, CI and docs."""
    import atlas_helpers

    names = set()
    files = [*ROOT.glob("*.md"), *(ROOT / ".ci").iterdir(), *(ROOT / "db").glob("*.md"), *DOCS.glob("*.md"),
             *(ROOT / "tests").glob("*.py"), *(ROOT / "atlas").rglob("*.py"), *(ROOT / "scripts").glob("*.py")]
    for f in files:
        names |= set(re.findall(r"ATLAS_TEST_\w*_URL", f.read_text(encoding="utf-8")))
    assert names == {"ATLAS_TEST_PG_URL"}
    assert atlas_helpers.needs_postgres.kwargs["reason"].endswith("set ATLAS_TEST_PG_URL (see .ci/postgres.sh)")


def test_readme_command_table_lists_every_unit_set():
    import click

    from atlas.cli import cli as group

    enum = group.get_command(click.Context(group), "enumerate")
    [units] = [p for p in enum.params if "--units" in p.opts]
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    row = next(line for line in readme.splitlines() if line.startswith("| `grm-atlas enumerate "))
    assert "[--units " + "\\|".join(units.type.choices) + "]" in row


def _readme_counts_rows():
    text = (ROOT / "README.md").read_text(encoding="utf-8").split("\n## Counts", 1)[1].split("\n## ", 1)[0]
    lines = [line for line in text.splitlines() if line.startswith("|")]
    assert lines[1].startswith("|---")
    return lines[0], {tuple(line.strip("| ").split(" | ")[:2]): line for line in lines[2:]}


def test_readme_counts_table_is_what_the_script_and_counts_print(small_atlas):
    """The README's counts table is scripts/counts_table.py's output (header and rows, checked on
    the sizes of a small atlas); its columns other than the 2+ jointed one are `grm-atlas counts`'."""
    import subprocess
    import sys

    db, _ = small_atlas
    p = subprocess.run([sys.executable, str(ROOT / "scripts" / "counts_table.py"), "--db", str(db)],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert p.returncode == 0, p.stderr
    out = [line for line in p.stdout.splitlines() if line.startswith("|")]
    header, rows = _readme_counts_rows()
    assert out[0] == header
    script_rows = [line for line in out[2:] if not line.startswith("| all ")]
    assert len(script_rows) == 12  # 1-3 DOF up to 9 links
    for line in script_rows:
        assert rows[tuple(line.strip("| ").split(" | ")[:2])] == line
    counts = json.loads(ok("counts", "--db", db, "--format", "json").stdout)
    cols = header.strip("| ").split(" | ")
    assert [c for c in counts[0] if c not in ("dof", "links")] == ["total", "disjointed", "jointed", "jump_over_capable"]
    for r in counts:
        cells = rows[(str(r["dof"]), str(r["links"]))].strip("| ").split(" | ")
        got = dict(zip(cols, cells))
        assert [int(got[c]) for c in ("total", "disjointed", "jointed", "jump-over capable")] == \
            [r["total"], r["disjointed"], r["jointed"], r["jump_over_capable"]]


def test_db_readme_names_the_runs_columns_as_they_are():
    from atlas.store.models import Run

    text = (ROOT / "db" / "README.md").read_text()
    row = next(line for line in text.splitlines() if line.startswith("| `runs` |"))
    assert "`stats`" in row and "summary" not in row
    assert "stats" in Run.__table__.columns and "summary" not in Run.__table__.columns
    assert "](../docs/DATABASE.md)" in text


# ============================================================================ (b) the schema

def test_one_schema_file():
    """docs/grm.schema.json is the package's schema, byte for byte, and a valid draft 2020-12 schema."""
    assert SCHEMA_PATH.read_bytes() == (ROOT / "atlas" / "data" / "grm.schema.json").read_bytes()
    from atlas.schema import schema

    assert schema() == SCHEMA
    assert SCHEMA["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    Draft202012Validator.check_schema(SCHEMA)


@pytest.mark.parametrize("name", ["fig1", "fig3"])
def test_schema_accepts_the_examples(name):
    doc = json.loads((EXAMPLES / f"{name}.json").read_text())
    assert list(VALIDATOR.iter_errors(doc)) == []


def test_schema_documents_every_field_the_model_reads():
    """The fields of docs/FORMAT.md's table are the schema's properties, required ones marked."""
    text = (DOCS / "FORMAT.md").read_text()
    rows = {m.group(1): m.group(2) for m in re.finditer(r"^\| `(\w+)` \| (yes|no) \|", text, re.M)}
    assert set(rows) == set(SCHEMA["properties"])
    assert {k for k, v in rows.items() if v == "yes"} == set(SCHEMA["required"])
    assert set(SCHEMA["required"]) == {"primary", "inputs", "turning_pairs", "gear_pairs"}


def _format_blocks(lang):
    return re.findall(r"```" + lang + r"\n(.*?)```", (DOCS / "FORMAT.md").read_text(), re.S)


def test_format_worked_file_is_valid_and_analyses_as_documented(tmp_path):
    """The minimal file of docs/FORMAT.md: schema-valid, and `analyze` prints the matrix docs/FORMAT.md shows."""
    [doc_text] = _format_blocks("json")
    doc = json.loads(doc_text)
    assert schema_valid(doc)
    path = tmp_path / "mini.json"
    path.write_text(doc_text)
    rep = json.loads(ok("analyze", "--format", "json", path).stdout)
    shown = _format_blocks("text")[0]
    rows = [line.strip().strip("[]").split() for line in shown.strip().splitlines()]
    assert same_matrix(rep["structure_matrix"], rows)
    assert rep["structure_matrix"] == [["1", "1"], ["0", "e_2_3"]]
    text = (DOCS / "FORMAT.md").read_text()
    assert rep["decompositions"][0]["describe"] in " ".join(text.split())
    # "the only 2-DOF GRM with 4 links"
    assert rep["dof"] == 2 and rep["links"] == 4


def test_a_grm_written_from_the_documentation_alone(tmp_path):
    """A new 3-DOF GRM (not one of the examples) written from docs/FORMAT.md's rules: base 10, primary
    links 11-13 on axes j1, j2, j3; actuator 11 drives joint 1 directly; actuator 20 (on the base,
    about j1) meshes link 12; actuator 30 (about j1) meshes 31, which turns on 11 about j2 and
    meshes the end-effector 13. By the circuit equations q_{j,c} = e_k_j q_{k,c}:
    q_20,10 = th1 + e_12_20 th2 and q_30,10 = th1 + e_31_30 th2 + e_31_30 e_13_31 th3."""
    fields = SCHEMA["properties"]
    doc = {"name": "written from docs/FORMAT.md"}
    doc["primary"] = [10, 11, 12, 13]
    doc["inputs"] = [11, 20, 30]
    doc["turning_pairs"] = [[10, 11, "j1"], [11, 12, "j2"], [12, 13, "j3"], [10, 20, "j1"], [10, 30, "j1"], [11, 31, "j2"]]
    doc["gear_pairs"] = [[20, 12], [30, 31], [31, 13]]
    assert set(doc) <= set(fields) and set(SCHEMA["required"]) <= set(doc)
    tp, gp = SCHEMA["$defs"]["turning_pair"], SCHEMA["$defs"]["gear_pair"]
    assert all(len(e) == len(tp["prefixItems"]) for e in doc["turning_pairs"])
    assert all(len(e) == len(gp["prefixItems"]) for e in doc["gear_pairs"])
    n_links = len({v for e in doc["turning_pairs"] for v in e[:2]})
    assert len(doc["turning_pairs"]) == n_links - 1 and len(doc["gear_pairs"]) == n_links - 1 - 3
    assert schema_valid(doc)
    path = tmp_path / "mine.json"
    path.write_text(json.dumps(doc))
    rep = json.loads(ok("analyze", "--format", "json", path).stdout)
    assert rep["valid"] and rep["dof"] == 3 and rep["links"] == 7 and rep["agree"] is True
    want = [["1", "1", "1"], ["0", "e_12_20", "e_31_30"], ["0", "0", "e_31_30*e_13_31"]]
    assert same_matrix(rep["tsai_structure_matrix"], want)
    assert same_matrix(rep["structure_matrix"], want)
    # the same file with a pair written the other way round: e_20_12 = 1/e_12_20 (docs/FORMAT.md)
    flipped = copy.deepcopy(doc)
    flipped["gear_pairs"][0] = [12, 20]
    path.write_text(json.dumps(flipped))
    rep2 = json.loads(ok("analyze", "--format", "json", path).stdout)
    assert rep2["key"] == rep["key"]
    assert same_matrix(rep2["tsai_structure_matrix"], [["1", "1", "1"], ["0", "1/e_20_12", "e_31_30"], ["0", "0", "e_31_30*e_13_31"]])


def test_theory_examples_are_what_the_tool_computes():
    """docs/THEORY.md's keys and the Fig. 1a matrix it derives unit by unit."""
    text = (DOCS / "THEORY.md").read_text()
    for name, key in (("fig1", "8084ba1d8135d4d9fabc6c17"), ("fig3", "e94d14ddb22100e3da463e03")):
        assert canonicalize(analyse(load_example(name))).key == key
        assert f"`{key}`" in text
    fig1 = load_example("fig1")
    assert same_matrix(fig1.extra["expected"]["structure_matrix_rows_joints_cols_inputs"],
                       [["1", "1", "1"], ["0", "e_6_5*e_7_6*e_8_7 + e_2_4*(1 - e_6_5*e_7_6)", "e_2_4"],
                        ["0", "e_6_5*e_7_6*e_8_7*e_3_8", "0"]])


def test_theory_catalogue_entry_and_its_placement_in_fig1():
    """docs/THEORY.md section 4 quotes JU-1's catalogue entry and places it in Fig. 1a by hand."""
    text = (DOCS / "THEORY.md").read_text()
    [block] = re.findall(r"```json\n(.*?)```", text, re.S)
    catalogue = json.loads((ROOT / "atlas" / "data" / "units.json").read_text())
    assert json.loads(block) == catalogue["JU-1"]
    links = {"p": 1, "xU": 5, "xL": 4, "1": 6, "2": 7, "yU": 8, "yL": 2}
    axes = {"A": "a", "B": "b", "C": "d"}
    fig1 = load_example("fig1")
    gears = [(links[j], links[k]) for j, k in catalogue["JU-1"]["gears"]]
    assert set(gears) < set(fig1.gear_pairs) and set(fig1.gear_pairs) - set(gears) == {(8, 3)}
    placed = [(links[a], links[b], axes[lab]) for a, b, lab in catalogue["JU-1"]["thin"]]
    st = analyse(fig1)  # canonical form: parent and axis of every link
    for pivot, link, lab in placed:
        assert st.plabel[link] == lab
        # a link on axis a (the base's joint axis) is re-hung on the base; the others stay
        assert st.parent[link] == (fig1.base if lab == "a" else pivot)
    flat = " ".join(text.split())
    assert "`[5, 6] [6, 7] [7, 8] [4, 2]`" in flat and "`[0, 5, a] [0, 4, a] [0, 7, a]`" in flat


# ============================================================================ (c) what the schema rejects

# The cases of tests/test_validation.py a JSON Schema expresses: types, shapes, required fields,
# ranges, lengths and repeated items.
SCHEMA_EXPRESSIBLE = {
    "duplicate-turning-pair", "primary-repeats-link", "primary-only-base", "input-repeated",
    "string-link-id", "bool-link-id", "bool-link-id-gear", "nan-link-id", "null-link-id", "huge-link-id",
    "turning-pair-two-items", "turning-pair-four-items", "turning-pair-not-list",
    "gear-pair-three-items", "gear-pair-object",
    "label-bool", "label-null", "label-list", "label-empty", "label-too-long",
    "missing-gear-pairs", "missing-primary", "missing-inputs", "missing-turning-pairs",
    "inputs-not-list", "primary-object", "name-not-string",
    "top-level-list", "top-level-null", "top-level-string", "top-level-number",
}
# The others, each with the words of docs/FORMAT.md's list of rules beyond a schema that covers it.
BEYOND_SCHEMA = {
    "cycle": "no cycle", "disconnected-link": "every link connected to the base",
    "link-only-in-gear-pairs": "every link named in `primary`, `inputs` or `gear_pairs` is joined",
    "link-only-in-gear-pairs-first": "every link named in `primary`, `inputs` or `gear_pairs` is joined",
    "turning-pair-self-loop": "no link turning on itself",
    "coaxial-gears": "two coaxial links cannot mesh", "circuit-three-axes": "a circuit over three axes",
    "circuit-four-axes": "exactly one transfer vertex", "gear-self-mesh": "no link meshes with itself",
    "gear-repeated": "no gear pair twice in either order", "label-not-contiguous": "each axis label is contiguous",
    "label-not-contiguous-deep": "each axis label is contiguous",
    "primary-not-thin-path": "`primary` is a thin path from the base",
    "primary-not-from-base": "`primary` is a thin path from the base",
    "primary-repeats-axis": "all joint axes different", "primary-unknown-link": "every link named in `primary`",
    "input-not-on-base": "each is pivoted on the base", "input-on-primary-2": "each is pivoted on the base",
    "input-too-few": "`inputs` has exactly DOF entries", "input-too-many": "`inputs` has exactly DOF entries",
    "input-is-base": "none is the base", "input-unknown-link": "every link named in `primary`, `inputs`",
    "gear-count-low": "`gear_pairs` has exactly `links - 1 - DOF` entries",
    "gear-count-high": "`gear_pairs` has exactly `links - 1 - DOF` entries",
    "singular-matrix-zero-row": "not identically singular", "singular-matrix-dependent-columns": "not identically singular",
    "singular-system": "the kinematics are solvable", "float-link-id": "(`1.0`)",
}
CASES = {c[0]: c for c in V.STRUCTURAL + V.TYPES}


def test_every_invalid_case_is_classified():
    assert set(CASES) == SCHEMA_EXPRESSIBLE | set(BEYOND_SCHEMA)
    assert not SCHEMA_EXPRESSIBLE & set(BEYOND_SCHEMA)


@pytest.mark.parametrize("case_id", sorted(SCHEMA_EXPRESSIBLE))
def test_schema_rejects(case_id):
    assert not schema_valid(CASES[case_id][1])


@pytest.mark.parametrize("case_id", sorted(SCHEMA_EXPRESSIBLE))
def test_schema_violation_message_names_the_field(case_id, tmp_path):
    """`analyze` reports a schema violation as one line: the file, then the failing field."""
    path = tmp_path / "fig.json"
    path.write_text(json.dumps(CASES[case_id][1]))
    r = runner().invoke(cli, ["analyze", str(path)])
    line = V.assert_one_line_error(r, *CASES[case_id][2])
    assert line.startswith(f"{V.PREFIX} {path}: ")


def test_the_briefs_example_message(tmp_path):
    doc = json.loads((EXAMPLES / "fig1.json").read_text())
    doc["gear_pairs"][2] = [7, 8, 9]
    path = tmp_path / "fig.json"
    path.write_text(json.dumps(doc))
    V.assert_one_line_error(runner().invoke(cli, ["analyze", str(path)]), f"{path}: gear_pairs[2]: expected 2 link numbers")


FORMAT_TEXT = (DOCS / "FORMAT.md").read_text()
BEYOND_SECTION = " ".join(FORMAT_TEXT.split("**checked by grm-atlas after the schema**", 1)[1].split())


@pytest.mark.parametrize("case_id", sorted(BEYOND_SCHEMA))
def test_beyond_the_schema_checked_by_analyze(case_id):
    """The schema accepts these; docs/FORMAT.md lists the rule; `analyze` rejects them, exit 2."""
    _, doc, needles = CASES[case_id]
    assert schema_valid(doc)
    assert BEYOND_SCHEMA[case_id] in BEYOND_SECTION
    r = runner().invoke(cli, ["analyze", "-"], input=json.dumps(doc))
    V.assert_one_line_error(r, *needles)


def test_size_bounds_match_the_validator():
    assert f"at most {MAX_LINKS} links and {MAX_LINKS} gear pairs" in BEYOND_SECTION


# ============================================================================ (d) docs/DATABASE.md's SQL

def _queries():
    text = (DOCS / "DATABASE.md").read_text()
    out = {}
    for sec in text.split("\n### ")[1:]:
        title = sec.split("\n", 1)[0].strip()
        blocks = re.findall(r"```sql\n(.*?)```", sec, re.S)
        assert len(blocks) == 1, title
        out[title] = blocks[0]
    assert text.count("```sql") == len(out)
    return out


QUERIES = _queries()


@pytest.fixture(scope="module")
def small_atlas(tmp_path_factory):
    db = built_db(tmp_path_factory, "1-3", 9)
    export = json.loads(ok("export", "--db", db, "--format", "json").stdout)
    return db, export


def _run(db, sql):
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    try:
        cur = con.execute(sql)
        cols = [d[0] for d in cur.description]
        return [dict(zip(cols, row)) for row in cur.fetchall()]
    finally:
        con.close()


def test_every_question_has_a_query():
    assert set(QUERIES) == {
        "How many GRMs per DOF and links", "All jump-over capable GRMs with their conditions",
        "GRMs that use a given unit", "A GRM's structure matrix by key", "Which runs are incomplete",
    }


def test_stored_graphs_are_grm_files(small_atlas):
    """docs/DATABASE.md: `grms.graph` is a GRM file (docs/FORMAT.md) in canonical numbering."""
    db, export = small_atlas
    graphs = [json.loads(r["graph"]) for r in _run(db, "SELECT graph FROM grms ORDER BY id")]
    assert len(graphs) == len(export) > 200
    assert all(schema_valid(g) for g in graphs)
    assert all(g["primary"] == list(range(len(g["primary"]))) for g in graphs)


def test_sql_counts_per_dof_and_links(small_atlas):
    db, export = small_atlas
    rows = _run(db, QUERIES["How many GRMs per DOF and links"])
    want = {}
    for r in export:
        c = want.setdefault((r["dof"], r["links"]), {"total": 0, "disjointed": 0, "jointed": 0, "jump_over_capable": 0})
        c["total"] += 1
        c["jointed" if r["jointed"] else "disjointed"] += 1
        c["jump_over_capable"] += bool(r["jump_over_capable"])
    assert [(r["dof"], r["links"]) for r in rows] == sorted(want)
    assert {(r["dof"], r["links"]): {k: r[k] for k in ("total", "disjointed", "jointed", "jump_over_capable")} for r in rows} == want
    # the README's counts table for these sizes
    got = {(r["dof"], r["links"]): (r["total"], r["jointed"], r["jump_over_capable"]) for r in rows}
    assert got[(3, 9)] == (43, 7, 4) and got[(2, 9)] == (120, 15, 6) and got[(1, 5)] == (2, 0, 0)


def test_sql_jump_over_conditions(small_atlas):
    db, export = small_atlas
    rows = _run(db, QUERIES["All jump-over capable GRMs with their conditions"])
    want = [(r["key"], j["joint"], j["input"], j["condition"], j["side_conditions"])
            for r in sorted(export, key=lambda r: (r["dof"], r["links"], r["key"])) for j in r["jump_over"]]
    got = [(r["key"], r["joint"], r["input"], r["condition"], json.loads(r["side_conditions"])) for r in rows]
    assert got == want and len(got) >= 14
    fig3 = [g for g in got if g[0] == "e94d14ddb22100e3da463e03"]
    assert fig3 == [("e94d14ddb22100e3da463e03", 2, 4, "e_2_5 = e_6_5*e_7_6*e_8_7", ["e_6_5*e_7_6 != 1"])]
    text = (DOCS / "DATABASE.md").read_text()
    assert "condition `e_2_5 = e_6_5*e_7_6*e_8_7`" in text and '`["e_6_5*e_7_6 != 1"]`' in text


def test_sql_grms_using_a_unit(small_atlas):
    db, export = small_atlas
    rows = _run(db, QUERIES["GRMs that use a given unit"])
    want = [r["key"] for r in sorted(export, key=lambda r: (r["dof"], r["links"], r["key"])) if "JU-3" in r["units"]]
    assert [r["key"] for r in rows] == want
    assert "e94d14ddb22100e3da463e03" in want  # the paper's Fig. 3c uses JU-3
    assert all(r["pattern"] == next(e["pattern"] for e in export if e["key"] == r["key"]) for r in rows)


def test_sql_matrix_by_key(small_atlas):
    db, export = small_atlas
    rows = _run(db, QUERIES["A GRM's structure matrix by key"])
    rec = next(r for r in export if r["key"] == "8084ba1d8135d4d9fabc6c17")
    assert [(r["joint"], r["col"]) for r in rows] == [(i, j) for i in (1, 2, 3) for j in (0, 1, 2)]
    assert [r["input"] for r in rows[:3]] == rec["graph"]["inputs"] == [1, 4, 5]
    assert [[r["expr"] for r in rows[i:i + 3]] for i in (0, 3, 6)] == rec["structure_matrix"]
    # Fig. 1a keeps its link numbers in canonical form; its columns 1, 5, 4 become 1, 4, 5
    c = canonicalize(analyse(load_example("fig1")))
    assert c.link_map == {v: v for v in range(9)}
    expected = load_example("fig1").extra["expected"]["structure_matrix_rows_joints_cols_inputs"]
    assert same_matrix([[r["expr"] for r in rows[i:i + 3]] for i in (0, 3, 6)],
                       [[row[k] for k in c.column_order] for row in expected])
    assert [r["cls"] for r in rows] == ["monomial"] * 3 + ["zero", "monomial", "can_vanish", "zero", "zero", "monomial"]


def test_sql_incomplete_runs(small_atlas, tmp_path):
    db, _ = small_atlas
    sql = QUERIES["Which runs are incomplete"]
    assert _run(db, sql) == []  # the build finished
    copy_path = tmp_path / "copy.sqlite"
    copy_path.write_bytes(Path(db).read_bytes())
    con = sqlite3.connect(copy_path)
    with con:
        con.execute("UPDATE runs SET status = 'interrupted', finished_at = NULL")
    con.close()
    rows = _run(copy_path, sql)
    assert [(r["id"], r["command"], r["status"], r["finished_at"]) for r in rows] == [(1, "enumerate", "interrupted", None)]
    assert json.loads(rows[0]["params"])["max_links"] == 9
