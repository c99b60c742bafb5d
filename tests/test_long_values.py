"""A 10,000-digit value for a gears option is refused in one short line that names the option and
shows the value's start only (as --ratio's numbers are), never the whole value."""
from __future__ import annotations

import pytest

from atlas_helpers import assert_one_line_error, invoke
from conftest import EXAMPLES

HUGE = "9" * 10_000


@pytest.mark.parametrize("option, value", [
    ("--teeth", f"17-{HUGE}"), ("--limit", HUGE), ("--max-idlers", HUGE), ("--gain-tolerance", HUGE),
    ("--gain", f"2,5={HUGE}{HUGE}"),
])
def test_a_huge_value_is_cut_in_the_message(option, value):
    err = assert_one_line_error(invoke("gears", "--example", "fig3", "--jump-over", "2:5", option, value),
                                option, "characters")
    assert len(err) < 200, err
    assert f"({len(value)} characters)" in err
    assert "9" * 30 not in err


def test_evaluate_ratio_is_cut_alike():
    r = invoke("evaluate", EXAMPLES / "fig3.json", "--ratio", f"e_8_7={HUGE}")
    err = assert_one_line_error(r, "--ratio e_8_7", "characters")
    assert len(err) < 200 and "9" * 30 not in err
