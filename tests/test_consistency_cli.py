"""The commands agree with each other: the same inputs (--example), the same output conventions
(-o -), the same option ranges and forms, messages that say why a filter found nothing, help
and suggestions, singular nouns for one."""
from __future__ import annotations

import json
from pathlib import Path

import atlas
from atlas_helpers import assert_one_line_error, invoke, ok

EXAMPLES = Path(atlas.__file__).parent / "data" / "examples"
FIG3_RATIOS = ["--ratio", "e_3_9=2", "--ratio", "e_4_8=-3", "--ratio", "e_6_7=5/2", "--ratio", "e_9_6=-1/3",
               "--ratio", "e_8_7=4"]


def test_evaluate_takes_an_example_as_analyze_does():
    by_example = json.loads(ok("evaluate", "--example", "fig3", *FIG3_RATIOS, "--format", "json").stdout)
    by_file = json.loads(ok("evaluate", EXAMPLES / "fig3.json", *FIG3_RATIOS, "--format", "json").stdout)
    assert by_example["structure_matrix"] == by_file["structure_matrix"] and by_example["target"] == "fig3"
    assert len(by_example["structure_matrix"]) == 3
    r = invoke("evaluate", "--example", "fig3", EXAMPLES / "fig3.json", *FIG3_RATIOS)
    assert r.exit_code == 2 and "not both" in r.stderr
    r = invoke("evaluate", *FIG3_RATIOS)
    assert r.exit_code == 2 and "--example" in r.stderr


def test_draw_to_stdout():
    svg = ok("draw", "--example", "fig1", "-o", "-").stdout_bytes
    assert svg.startswith(b"<?xml") and b"</svg>" in svg and b"wrote" not in svg
    png = ok("draw", "--example", "fig1", "-o", "-", "--format", "png").stdout_bytes
    assert png.startswith(b"\x89PNG\r\n\x1a\n")
