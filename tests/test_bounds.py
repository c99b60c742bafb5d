"""Bounded numbers: every number read from text -- ratios, torques, integer
options, patterns, JSON link ids, expression literals -- is checked on its text before anything
is converted. Huge values are one line on stderr, exit 2, at once (each CLI case also asserts a
generous 10 s bound, to catch a hang such as Fraction('1e999999999'))."""
from __future__ import annotations

import json
import subprocess
import sys
import time
from fractions import Fraction
from pathlib import Path

import pytest
import sympy

from atlas.exprs import MAX_DIGITS, MAX_EXPONENT, MAX_NUMBER_CHARS, ParseError, parse, parse_number
from atlas.model import GRM, GRMError
from atlas.pattern import MAX_ROWS, parse_pattern

from atlas_helpers import assert_one_line_error, invoke

ROOT = Path(__file__).resolve().parent.parent
FIG3 = str(ROOT / "atlas" / "data" / "examples" / "fig3.json")
FIG3_RATIOS = {"e_3_9": "2", "e_4_8": "3", "e_8_7": "5", "e_9_6": "1/2", "e_6_7": "3"}
HUGE_DIGITS = "9" * 5000
BIG_JSON = '{"primary": [%s, 2], "inputs": [2], "turning_pairs": [], "gear_pairs": []}' % HUGE_DIGITS

# ------------------------------------------------------------------ parse_number


@pytest.mark.parametrize("text, value", [
    ("3/2", Fraction(3, 2)), ("-2", Fraction(-2)), ("0.25", Fraction(1, 4)), (" 7 ", Fraction(7)),
    ("+5", Fraction(5)), ("-6/4", Fraction(-3, 2)), ("3/-4", Fraction(-3, 4)), (".5", Fraction(1, 2)), ("5.", Fraction(5)),
    ("1.5e3", Fraction(1500)), ("2E-2", Fraction(1, 50)), (f"1e{MAX_EXPONENT}", Fraction(10**MAX_EXPONENT)),
    (f"1e-{MAX_EXPONENT}", Fraction(1, 10**MAX_EXPONENT)), ("9" * MAX_DIGITS, Fraction(int("9" * MAX_DIGITS))),
    ("1e" + "0" * 30 + "7", Fraction(10**7)), ("0" * 50 + "1", Fraction(1)),  # leading zeros are not digits of the value (but count as characters)
])
def test_parse_number_accepts_exact_numbers(text, value):
    assert parse_number(text, "x") == value


@pytest.mark.parametrize("text, needle", [
    ("1e5000", f"outside +-{MAX_EXPONENT}"),
    ("1e-5000", f"outside +-{MAX_EXPONENT}"),
    ("1e999999999", f"outside +-{MAX_EXPONENT}"),
    (f"1e{MAX_EXPONENT + 1}", f"outside +-{MAX_EXPONENT}"),
    (HUGE_DIGITS, f"longer than {MAX_NUMBER_CHARS} characters"),
    ("9" * (MAX_DIGITS + 1), f"more than {MAX_DIGITS} digits"),
    ("1/" + "7" * (MAX_DIGITS + 1), f"more than {MAX_DIGITS} digits"),
    ("0." + "3" * (MAX_DIGITS + 1), f"more than {MAX_DIGITS} digits"),
    ("3/0", "divides by zero"),
    ("abc", "not an exact number"), ("", "not an exact number"), (".", "not an exact number"), ("1e", "not an exact number"),
    ("inf", "not an exact number"), ("nan", "not an exact number"), ("1_000", "not an exact number"),
    ("1.5/2", "not an exact number"), ("0x10", "not an exact number"), ("1/2/3", "not an exact number"),
])
def test_parse_number_refuses_before_converting(text, needle):
    t0 = time.perf_counter()
    with pytest.raises(GRMError, match=None) as exc:
        parse_number(text, "--ratio e_8_7")
    assert time.perf_counter() - t0 < 10
    msg = str(exc.value)
    assert msg.startswith("--ratio e_8_7: ") and needle in msg and "\n" not in msg
    assert len(msg) < 200  # a 5000-digit argument is not echoed


def test_expression_literals_are_bounded():
    assert parse("9" * MAX_DIGITS + "*e_1_2") == int("9" * MAX_DIGITS) * sympy.Symbol("e_1_2")
    for text, needle in [(HUGE_DIGITS, f"more than {MAX_DIGITS} digits"), ("e_1_2 + 1." + "5" * 60, "digits"),
                         ("((9**64)**64)**64", "more than 1000 digits"), ("(99**64)**64", "more than 1000 digits")]:
        t0 = time.perf_counter()
        with pytest.raises(ParseError, match=needle) as exc:
            parse(text)
        assert time.perf_counter() - t0 < 10 and len(str(exc.value)) < 200
    # powers of symbols stay symbolic and cheap; small numeric powers are exact
    assert parse("(e_1_2**64)**64") == sympy.Symbol("e_1_2") ** 4096
    assert parse("(2**64)**2") == 2**128


def test_pattern_size_is_bounded():
    assert parse_pattern(" / ".join([" ".join(["x"] * MAX_ROWS)] * MAX_ROWS)).dof == MAX_ROWS
    n = MAX_ROWS + 1
    with pytest.raises(GRMError, match=f"has {n} rows; at most {MAX_ROWS}"):
        parse_pattern(" / ".join([" ".join(["x"] * n)] * n))
    with pytest.raises(GRMError, match="longer than"):
        parse_pattern("x " * 5000)


def test_json_integers_are_bounded():
    text = BIG_JSON
    with pytest.raises(GRMError, match="an integer with 5000 digits") as exc:
        GRM.from_text(text, source="big.json")
    assert str(exc.value).startswith("big.json: ") and len(str(exc.value)) < 200


# ------------------------------------------------------------------ the command line


def _timed(*args):
    t0 = time.perf_counter()
    r = invoke(*args)
    assert time.perf_counter() - t0 < 10, args[:3]
    return r


def _ratios(**over):
    vals = dict(FIG3_RATIOS, **over)
    return [a for k, v in vals.items() for a in ("--ratio", f"{k}={v}")]


@pytest.mark.parametrize("value, needle", [
    ("1e5000", "exponent"), ("1e-5000", "exponent"), ("1e999999999", "exponent"),
    (HUGE_DIGITS, "longer than"), ("9" * 41, "more than 40 digits"), ("1/0", "divides by zero"),
])
def test_evaluate_huge_ratio(value, needle):
    err = assert_one_line_error(_timed("evaluate", FIG3, *_ratios(e_8_7=value)), "--ratio e_8_7", needle)
    assert len(err) < 200


@pytest.mark.parametrize("value", ["1e5000", "1e-5000", "1e999999999", HUGE_DIGITS])
def test_evaluate_huge_torque(value):
    err = assert_one_line_error(_timed("evaluate", FIG3, *_ratios(), "--torque", f"1,{value},1"), "--torque of input 5")
    assert len(err) < 200


def test_evaluate_bounded_values_still_work():
    r = _timed("evaluate", FIG3, *_ratios(e_8_7="5e0", e_3_9="2.0"), "--torque", "1,1e1,1/10", "--format", "json")
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    assert out["structure_matrix"][1] == ["0", "-4", "2"]  # as tests/test_design.py with e_8_7 = 5
    assert out["torques"][1] == str(Fraction(-4 * 10) + Fraction(2, 10))


@pytest.mark.parametrize("args, needle", [
    (["list", "--limit", HUGE_DIGITS], "--limit"),
    (["list", "--limit", "1e5"], "--limit"),
    (["list", "--limit", str(10**9 + 1)], "--limit"),
    (["list", "--links", HUGE_DIGITS], "--links"),
    (["export", "--max-links", HUGE_DIGITS], "--max-links"),
    (["list", "--dof", HUGE_DIGITS], "--dof"),
    (["list", "--dof", "1-" + HUGE_DIGITS], "--dof"),
    (["list", "--pattern", "x " * 5000], "--pattern"),
    (["enumerate", "--dof", "3", "--max-links", HUGE_DIGITS], "--max-links"),
    (["enumerate", "--dof", HUGE_DIGITS, "--max-links", "9"], "--dof"),
    (["enumerate", "--dof", "3", "--max-links", "9", "--jobs", HUGE_DIGITS], "--jobs"),
    (["enumerate", "--dof", "3", "--max-links", "9", "--shards", "1e9"], "--shards"),
    (["design", "--pattern", "x x / 0 x", "--dof", HUGE_DIGITS], "--dof"),
    (["design", "--pattern", "x x / 0 x", "--limit", HUGE_DIGITS], "--limit"),
    (["design", "--pattern", " / ".join(["x " * 13] * 13)], "at most 12"),
    (["units", "--derive", "--max-links", HUGE_DIGITS], "--max-links"),
])
def test_integer_options_and_patterns_are_bounded(tmp_path, args, needle):
    db = tmp_path / "never.sqlite"
    err = assert_one_line_error(_timed(*args, "--db", db) if args[0] != "units" else _timed(*args), needle)
    assert len(err) < 300, err
    assert not db.exists()  # refused before the atlas is opened


def test_huge_json_integer_in_a_file(tmp_path):
    p = tmp_path / "big.json"
    p.write_text(BIG_JSON)
    err = assert_one_line_error(_timed("analyze", p), "big.json", "5000 digits")
    assert len(err) < 300


def test_huge_ratio_in_a_real_process():
    """The installed entry point, not CliRunner: exit 2, one line, no traceback, promptly."""
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "atlas.cli", "evaluate", FIG3, *_ratios(e_8_7="1e999999999")],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert time.perf_counter() - t0 < 10
    assert p.returncode == 2 and p.stdout == ""
    assert p.stderr.count("\n") == 1 and "Traceback" not in p.stderr and "exponent" in p.stderr
