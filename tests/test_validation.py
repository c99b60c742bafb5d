"""Every invalid input is rejected by the CLI with one line on stderr, exit code 2, no traceback.

Each case starts from the paper's Fig. 1a GRM (atlas/data/examples/fig1.json) and mutates it, or
is a small hand-made GRM; the message must name the offending link(s), edge or field.
"""
import copy
import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from atlas.cli import cli

EXAMPLES = Path(__file__).resolve().parent.parent / "atlas" / "data" / "examples"
FIG1 = json.loads((EXAMPLES / "fig1.json").read_text())
PREFIX = "grm-atlas: error:"


def _runner():
    # click >= 8.2 always keeps stderr apart; 8.1 needs mix_stderr=False (removed in 8.2).
    try:
        return CliRunner(mix_stderr=False)
    except TypeError:
        return CliRunner()


def invoke(args, input=None):
    return _runner().invoke(cli, args, input=input)


def assert_one_line_error(result, *needles):
    """Exit 2, exactly one stderr line 'grm-atlas: error: ...' naming every needle, no traceback."""
    assert result.exit_code == 2, (result.exit_code, result.output, result.exception)
    # A clean exit: click's runner saw SystemExit(2), not an escaped exception.
    assert isinstance(result.exception, SystemExit), repr(result.exception)
    assert result.stdout == "", result.stdout
    err = result.stderr
    assert err.endswith("\n")
    lines = err.splitlines()
    assert len(lines) == 1, err
    line = lines[0]
    assert line.startswith(PREFIX + " "), line
    assert len(line) > len(PREFIX) + 5
    assert "Traceback" not in result.output
    for needle in needles:
        assert needle in line, f"{needle!r} not in {line!r}"
    return line


def mutated(**changes):
    """fig1.json with fields replaced (a callable value mutates the whole document in place)."""
    d = copy.deepcopy(FIG1)
    for key, val in changes.items():
        if callable(val):
            val(d)
        else:
            d[key] = val
    return d


def with_pair(kind, i, value):
    def f(d):
        d[kind][i] = value

    return f


def appended(kind, value):
    def f(d):
        d[kind].append(value)

    return f


def removed(kind, i):
    def f(d):
        del d[kind][i]

    return f


# Singular kinematics, built by hand:
# - structure matrix identically singular: input 1 is direct drive of joint 1 and input 3 drives
#   joint 1 too (through IU-2: 3 -> 4 -> 1); nothing drives joint 2.
SINGULAR_MATRIX = {
    "primary": [0, 1, 2],
    "inputs": [1, 3],
    "turning_pairs": [[0, 1, "a"], [1, 2, "b"], [0, 3, "a"], [0, 4, "c"]],
    "gear_pairs": [[3, 4], [4, 1]],
}
# - no zero row, but two dependent columns: inputs 1 and 4 both end at joint 1, input 6 drives
#   joints 1..3 (a composition IU-1 | IU-2 | IU-1, TU-1, TU-1).
DEPENDENT_COLUMNS = {
    "primary": [0, 1, 2, 3],
    "inputs": [1, 4, 6],
    "turning_pairs": [[0, 1, "P1"], [0, 4, "P1"], [0, 5, "F1"], [0, 6, "P1"], [1, 2, "P2"], [1, 7, "P2"], [2, 3, "P3"]],
    "gear_pairs": [[4, 5], [5, 1], [6, 7], [7, 3]],
}
# - gear equations dependent: the only gear pair meshes the base with primary link 2 (a relation
#   among joint angles alone), so input link 3 is free to turn with every joint locked.
SINGULAR_SYSTEM = {
    "primary": [0, 1, 2],
    "inputs": [1, 3],
    "turning_pairs": [[0, 1, "a"], [1, 2, "b"], [0, 3, "c"]],
    "gear_pairs": [[0, 2]],
}

# (id, document, substrings the one-line message must contain)
STRUCTURAL = [
    # thin edges not a spanning tree
    ("cycle", mutated(turning_pairs=appended("turning_pairs", [5, 6, "d"])), ["cycle", "[5, 6, 'd']", "5-0-4-6"]),
    ("duplicate-turning-pair", mutated(turning_pairs=appended("turning_pairs", [0, 1, "a"])), ["turning_pairs[8]", "[0, 1, 'a']", "repeated", "turning_pairs[0]"]),
    ("disconnected-link", mutated(turning_pairs=appended("turning_pairs", [20, 21, "z"])), ["link 20", "not connected"]),
    ("link-only-in-gear-pairs", mutated(gear_pairs=with_pair("gear_pairs", 0, [5, 99])), ["gear pair [5, 99]", "link 99"]),
    ("link-only-in-gear-pairs-first", mutated(gear_pairs=with_pair("gear_pairs", 2, [42, 8])), ["[42, 8]", "link 42"]),
    ("turning-pair-self-loop", mutated(turning_pairs=with_pair("turning_pairs", 1, [5, 5, "a"])), ["[5, 5, 'a']", "link 5"]),
    # gear pair whose circuit lacks exactly one transfer vertex
    ("coaxial-gears", mutated(gear_pairs=with_pair("gear_pairs", 4, [4, 5])), ["gear pair [4, 5]", "coaxial", "'a'"]),
    ("circuit-three-axes", mutated(gear_pairs=with_pair("gear_pairs", 4, [6, 2])), ["gear pair [6, 2]", "3 axes", "6-4-0-1-2"]),
    ("circuit-four-axes", mutated(gear_pairs=with_pair("gear_pairs", 4, [6, 3])), ["gear pair [6, 3]", "4 axes"]),
    ("gear-self-mesh", mutated(gear_pairs=with_pair("gear_pairs", 0, [5, 5])), ["gear pair [5, 5]", "link 5"]),
    ("gear-repeated", mutated(gear_pairs=with_pair("gear_pairs", 0, [7, 6])), ["gear pair [6, 7]", "repeated"]),
    # labels whose edges are not contiguous
    ("label-not-contiguous", mutated(turning_pairs=with_pair("turning_pairs", 7, [2, 3, "a"])), ["axis 'a'", "contiguous", "link 2"]),
    ("label-not-contiguous-deep", mutated(turning_pairs=with_pair("turning_pairs", 4, [4, 6, "b"])), ["axis 'b'", "contiguous"]),
    # primary chain
    ("primary-not-thin-path", mutated(primary=[0, 1, 8, 3]), ["primary", "link 3", "link 8"]),
    ("primary-not-from-base", mutated(primary=[0, 2, 3]), ["primary", "link 2", "link 0"]),
    ("primary-repeats-axis", mutated(turning_pairs=with_pair("turning_pairs", 5, [1, 2, "a"])), ["primary", "axis 'a'", "joint 2", "1-2"]),
    ("primary-repeats-link", mutated(primary=[0, 1, 2, 1]), ["primary", "repeats link 1"]),
    ("primary-only-base", mutated(primary=[0]), ["primary:", "the base and at least one more link"]),
    ("primary-unknown-link", mutated(primary=[0, 1, 2, 99]), ["primary", "link 99"]),
    # inputs
    ("input-not-on-base", mutated(inputs=[1, 5, 6]), ["input link 6", "base 0", "link 4"]),
    ("input-on-primary-2", mutated(inputs=[1, 5, 2]), ["input link 2", "base 0"]),
    ("input-repeated", mutated(inputs=[1, 5, 5]), ["input link 5", "repeated"]),
    ("input-too-few", mutated(inputs=[1, 5]), ["3 inputs", "got 2"]),
    ("input-too-many", mutated(inputs=[1, 5, 4, 7]), ["3 inputs", "got 4"]),
    ("input-is-base", mutated(inputs=[0, 5, 4]), ["input link 0", "base"]),
    ("input-unknown-link", mutated(inputs=[1, 5, 99]), ["inputs", "link 99"]),
    # gear-pair count
    ("gear-count-low", mutated(gear_pairs=removed("gear_pairs", 3)), ["9 links", "3 DOF", "5 gear pairs", "got 4"]),
    ("gear-count-high", mutated(gear_pairs=appended("gear_pairs", [5, 2])), ["5 gear pairs", "got 6"]),
    # singular kinematics
    ("singular-matrix-zero-row", SINGULAR_MATRIX, ["structure matrix is singular", "joint 2", "link 1-2"]),
    ("singular-matrix-dependent-columns", DEPENDENT_COLUMNS, ["structure matrix is singular", "input links 1, 4"]),
    ("singular-system", SINGULAR_SYSTEM, ["singular", "link 3"]),
]

TYPES = [
    ("string-link-id", mutated(turning_pairs=with_pair("turning_pairs", 1, ["0", 5, "a"])), ["turning_pairs[1][0]", "integer", '"0"']),
    ("bool-link-id", mutated(inputs=[True, 5, 4]), ["inputs[0]", "integer", "boolean"]),
    ("bool-link-id-gear", mutated(gear_pairs=with_pair("gear_pairs", 2, [7, False])), ["gear_pairs[2][1]", "boolean"]),
    ("float-link-id", mutated(primary=[0, 1.0, 2, 3]), ["primary[1]", "integer"]),
    ("nan-link-id", mutated(primary=[float("nan"), 1, 2, 3]), ["primary[0]", "integer", "NaN"]),
    ("null-link-id", mutated(primary=[0, None, 2, 3]), ["primary[1]", "integer", "null"]),
    ("huge-link-id", mutated(primary=[0, 1, 2, 10**12]), ["primary[3]", "out of range"]),
    ("turning-pair-two-items", mutated(turning_pairs=with_pair("turning_pairs", 1, [0, 5])), ["turning_pairs[1]", "2 items"]),
    ("turning-pair-four-items", mutated(turning_pairs=with_pair("turning_pairs", 1, [0, 5, "a", "b"])), ["turning_pairs[1]", "4 items"]),
    ("turning-pair-not-list", mutated(turning_pairs=with_pair("turning_pairs", 2, "0-4")), ["turning_pairs[2]", "list", "string"]),
    ("gear-pair-three-items", mutated(gear_pairs=with_pair("gear_pairs", 1, [0, 5, 6])), ["gear_pairs[1]", "3 items"]),
    ("gear-pair-object", mutated(gear_pairs=with_pair("gear_pairs", 1, {"j": 6, "k": 7})), ["gear_pairs[1]", "list", "object"]),
    ("label-bool", mutated(turning_pairs=with_pair("turning_pairs", 2, [0, 4, True])), ["turning_pairs[2][2]", "axis label"]),
    ("label-null", mutated(turning_pairs=with_pair("turning_pairs", 2, [0, 4, None])), ["turning_pairs[2][2]", "axis label", "null"]),
    ("label-list", mutated(turning_pairs=with_pair("turning_pairs", 2, [0, 4, ["a"]])), ["turning_pairs[2][2]", "axis label"]),
    ("label-empty", mutated(turning_pairs=with_pair("turning_pairs", 2, [0, 4, ""])), ["turning_pairs[2][2]", "1 to 64"]),
    ("label-too-long", mutated(turning_pairs=with_pair("turning_pairs", 2, [0, 4, "x" * 65])), ["turning_pairs[2][2]", "1 to 64"]),
    ("missing-gear-pairs", mutated(gear_pairs=lambda d: d.pop("gear_pairs")), ["missing field 'gear_pairs'"]),
    ("missing-primary", mutated(primary=lambda d: d.pop("primary")), ["missing field 'primary'"]),
    ("missing-inputs", mutated(inputs=lambda d: d.pop("inputs")), ["missing field 'inputs'"]),
    ("missing-turning-pairs", mutated(turning_pairs=lambda d: d.pop("turning_pairs")), ["missing field 'turning_pairs'"]),
    ("inputs-not-list", mutated(inputs=5), ["inputs:", "list", "integer 5"]),
    ("primary-object", mutated(primary={"base": 0}), ["primary:", "list", "object"]),
    ("name-not-string", mutated(name=5), ["name:", "string", "integer 5"]),
    ("top-level-list", [FIG1], ["JSON object", "list"]),
    ("top-level-null", None, ["JSON object", "null"]),
    ("top-level-string", "fig1", ["JSON object", "string"]),
    ("top-level-number", 3, ["JSON object"]),
]


def _ids(cases):
    return [c[0] for c in cases]


@pytest.fixture(params=["file", "stdin"])
def run_doc(request, tmp_path):
    """Run `grm-atlas analyze` on a JSON document, from a file or from stdin."""

    def run(text, extra=()):
        if request.param == "file":
            path = tmp_path / "grm.json"
            path.write_text(text, encoding="utf-8")
            return invoke(["analyze", *extra, str(path)]), str(path)
        return invoke(["analyze", *extra, "-"], input=text), "stdin"

    return run


def _dump(doc):
    return json.dumps(doc)


@pytest.mark.parametrize("case_id,doc,needles", STRUCTURAL, ids=_ids(STRUCTURAL))
def test_structural_error(run_doc, case_id, doc, needles):
    result, _ = run_doc(_dump(doc))
    assert_one_line_error(result, *needles)


@pytest.mark.parametrize("case_id,doc,needles", STRUCTURAL, ids=_ids(STRUCTURAL))
def test_structural_error_json_format(case_id, doc, needles):
    """--format json does not change the error path."""
    result = invoke(["analyze", "--format", "json", "-"], input=_dump(doc))
    assert_one_line_error(result, *needles)


@pytest.mark.parametrize("case_id,doc,needles", TYPES, ids=_ids(TYPES))
def test_type_error(run_doc, case_id, doc, needles):
    result, _ = run_doc(_dump(doc))
    assert_one_line_error(result, *needles)


def test_too_many_links(run_doc):
    """A huge (but well-formed) chain is refused up front, not analysed for minutes."""
    n = 250
    doc = {
        "primary": [0, 1],
        "inputs": [1],
        "turning_pairs": [[0, 1, "a"]] + [[i, i + 1, f"x{i}"] for i in range(1, n)],
        "gear_pairs": [],
    }
    result, _ = run_doc(_dump(doc))
    assert_one_line_error(result, "251 links", "200")


# ----------------------------------------------------------------------------- malformed text

MALFORMED = [
    ("truncated", _dump(FIG1)[:-3], ["malformed JSON", "line 1"]),
    ("unclosed-brace", "{", ["malformed JSON", "line 1 column 2"]),
    ("trailing-garbage", _dump(FIG1) + " x", ["malformed JSON", "Extra data"]),
    ("single-quotes", "{'primary': [0, 1]}", ["malformed JSON"]),
    ("trailing-comma", '{"primary": [0, 1,], "inputs": [1], "turning_pairs": [], "gear_pairs": []}', ["malformed JSON"]),
    ("second-line", '{\n  "primary": [0, 1]\n  "inputs": [1]\n}', ["malformed JSON", "line 3"]),
    ("deeply-nested", "[" * 100000, ["nested too deeply"]),
    ("empty", "", ["empty"]),
    ("whitespace-only", "  \n\t\n", ["empty"]),
]


@pytest.mark.parametrize("case_id,text,needles", MALFORMED, ids=_ids(MALFORMED))
def test_malformed_text(run_doc, case_id, text, needles):
    result, source = run_doc(text)
    assert_one_line_error(result, *needles, source)


def test_empty_file(tmp_path):
    path = tmp_path / "empty.json"
    path.write_bytes(b"")
    assert_one_line_error(invoke(["analyze", str(path)]), str(path), "empty")


def test_not_utf8(tmp_path):
    path = tmp_path / "latin1.json"
    path.write_bytes(b'{"name": "\xe9", "primary": [0, 1]}\xff')
    assert_one_line_error(invoke(["analyze", str(path)]), str(path), "UTF-8")


def test_directory(tmp_path):
    assert_one_line_error(invoke(["analyze", str(tmp_path)]), str(tmp_path), "directory")


def test_missing_file(tmp_path):
    path = tmp_path / "nope" / "grm.json"
    assert_one_line_error(invoke(["analyze", str(path)]), str(path), "no such file")


# ----------------------------------------------------------------------------- usage errors

USAGE = [
    ("unknown-option", ["analyze", "--bogus", "x.json"], ["--bogus"]),
    ("bad-format", ["analyze", "--format", "xml", "-"], ["--format", "xml"]),
    ("format-without-value", ["analyze", "-", "--format"], ["--format"]),
    ("unknown-example", ["analyze", "--example", "fig9"], ["--example", "fig9"]),
    ("no-file", ["analyze"], ["FILE"]),
    ("file-and-example", ["analyze", "x.json", "--example", "fig1"], ["FILE", "--example"]),
    ("extra-argument", ["analyze", "a.json", "b.json"], ["b.json"]),
    ("unknown-command", ["frobnicate"], ["frobnicate"]),
    ("unknown-global-option", ["--bogus", "analyze"], ["--bogus"]),
]


@pytest.mark.parametrize("case_id,args,needles", USAGE, ids=_ids(USAGE))
def test_usage_error(case_id, args, needles):
    result = invoke(args, input="")
    line = assert_one_line_error(result, *needles)
    assert "Usage:" not in line and "Try '" not in result.stderr


# ----------------------------------------------------------------------------- valid input


def test_valid_file_exits_zero(tmp_path):
    path = tmp_path / "fig1.json"
    path.write_text(_dump(FIG1))
    result = invoke(["analyze", str(path)])
    assert result.exit_code == 0, result.output
    assert result.exception is None or (isinstance(result.exception, SystemExit) and result.exception.code in (0, None))
    assert result.stderr == ""
    assert "valid 3-DOF GRM" in result.stdout
    assert "key: " in result.stdout


@pytest.mark.parametrize("name", ["fig1", "fig3"])
def test_valid_stdin_json_exits_zero(name):
    text = (EXAMPLES / f"{name}.json").read_text()
    result = invoke(["analyze", "--format", "json", "-"], input=text)
    assert result.exit_code == 0, result.output
    assert result.stderr == ""
    rep = json.loads(result.stdout)
    assert rep["valid"] is True and rep["dof"] == 3 and rep["links"] == 9


def test_valid_example_matches_file():
    a = invoke(["analyze", "--format", "json", "--example", "fig1"])
    b = invoke(["analyze", "--format", "json", "-"], input=(EXAMPLES / "fig1.json").read_text())
    assert a.exit_code == b.exit_code == 0
    assert json.loads(a.stdout)["key"] == json.loads(b.stdout)["key"]


def test_valid_non_canonical_input_accepted():
    """A coaxial link re-hung on another member of its group (not the canonical star) is valid."""
    doc = mutated(turning_pairs=with_pair("turning_pairs", 1, [1, 5, "a"]))
    result = invoke(["analyze", "--format", "json", "-"], input=_dump(doc))
    assert result.exit_code == 0, result.stderr
    ref = invoke(["analyze", "--format", "json", "-"], input=_dump(FIG1))
    assert json.loads(result.stdout)["key"] == json.loads(ref.stdout)["key"]


# ----------------------------------------------------------------------------- fuzzing

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

SMALL_LINK = st.integers(-1, 10)
JSONISH = st.one_of(SMALL_LINK, st.sampled_from(["a", "b", "d", "z", "", None, True, 1.5, [], {}, [0, 1]]))


@st.composite
def fig1_mutants(draw):
    """fig1.json with a few random edits: any outcome must be a clean accept or a one-line error."""
    d = copy.deepcopy(FIG1)
    del d["expected"]
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["set", "set", "add", "drop", "relabel"]))
        field = draw(st.sampled_from(["primary", "inputs", "turning_pairs", "gear_pairs"]))
        seq = d[field]
        if op == "add":
            if field == "turning_pairs":
                seq.append([draw(SMALL_LINK), draw(SMALL_LINK), draw(st.sampled_from("abcdz"))])
            elif field == "gear_pairs":
                seq.append([draw(SMALL_LINK), draw(SMALL_LINK)])
            else:
                seq.append(draw(SMALL_LINK))
        elif not seq:
            continue
        elif op == "drop":
            del seq[draw(st.integers(0, len(seq) - 1))]
        else:
            i = draw(st.integers(0, len(seq) - 1))
            if isinstance(seq[i], list) and seq[i]:
                items = list(seq[i])
                if op == "relabel" and field == "turning_pairs":
                    items[2] = draw(st.sampled_from("abcdz"))
                else:
                    items[draw(st.integers(0, len(items) - 1))] = draw(JSONISH)
                seq[i] = items
            else:
                seq[i] = draw(JSONISH)
    return d


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(doc=fig1_mutants())
def test_fuzzed_input_is_clean(doc):
    result = invoke(["analyze", "-"], input=json.dumps(doc))
    if result.exit_code == 0:
        assert result.stderr == "" and "valid" in result.stdout
    else:
        assert_one_line_error(result)
