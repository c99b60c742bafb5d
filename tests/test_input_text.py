"""Text that is valid JSON or looks like a number but is not what it seems, refused in one line
(exit 2): a lone surrogate escape in a GRM file (analyze and draw failed printing it), a key given
twice in one object (json keeps the last silently), digits of another script in --ratio and in
expressions ('٣' was read as 3)."""
from __future__ import annotations

import json

import pytest

from atlas.exprs import ParseError, parse, parse_number
from atlas.model import GRMError
from atlas_helpers import assert_one_line_error, invoke
from conftest import EXAMPLES, example_json


def _text_with(extra: str) -> str:
    text = json.dumps(example_json("fig3"))
    return text[:-1] + ", " + extra + "}"


@pytest.mark.parametrize("cmd", [["analyze"], ["draw", "-o", "out.svg"], ["gears", "--jump-over", "2:5"]])
def test_a_lone_surrogate_is_refused(cmd, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    obj = example_json("fig3")
    obj.pop("name", None)
    f = tmp_path / "g.json"
    f.write_text(json.dumps(obj)[:-1] + ', "name": "a\\ud800b"}')
    args = [cmd[0], str(f), *cmd[1:]]
    assert_one_line_error(invoke(*args), "g.json", "'name'", "lone surrogate")
    assert not (tmp_path / "out.svg").exists()
    # deeper in the document too, and from stdin
    obj["turning_pairs"][0][2] = "\udc00"
    r = invoke("analyze", "-", input=json.dumps(obj))
    assert_one_line_error(r, "stdin", "'turning_pairs'[0][2]", "lone surrogate")


def test_a_key_given_twice_is_refused(tmp_path):
    obj = example_json("fig3")
    f = tmp_path / "g.json"
    f.write_text(_text_with('"primary": ' + json.dumps(obj["primary"])))
    assert_one_line_error(invoke("analyze", f), "g.json", "'primary' appears twice")
    # the same key in two different objects is fine
    ok = invoke("analyze", EXAMPLES / "fig3.json", "--format", "json")
    assert ok.exit_code == 0


def test_digits_of_other_scripts_are_refused():
    for text in ("٣", "3/٢", "١.5", "৩"):
        with pytest.raises(GRMError, match="is not an exact number"):
            parse_number(text, "--ratio e_8_7")
    assert parse_number("3", "x") == 3
    with pytest.raises(ParseError):
        parse("e_2_1*٣")
    r = invoke("evaluate", EXAMPLES / "fig3.json", "--ratio", "e_8_7=٣")
    assert_one_line_error(r, "--ratio e_8_7", "'٣'", "not an exact number")
