"""The exported atlas is byte for byte the reference export of schema version 3 (entries in their
canonical text, atlas.ratfun FR.text) for the same parameters: every optimisation of the
enumerator must keep it.

The digests are sha256 of `grm-atlas export --format json` after `grm-atlas enumerate ...` into an
empty SQLite file."""
from __future__ import annotations

import hashlib

import pytest

from atlas_helpers import ok

DIGESTS = {
    # (dof, max links, extra enumerate options) -> sha256 of the JSON export
    ("3", 12, ()): "0a61b4889902e3e51f7a1275fa39608426c7f0dceb0ebb5c21a9cc62b542b4b7",
    ("1-2", 9, ()): "039ecc790d9e62af4f878f917e068bffe10cf1a066e6c7b6c98f920bd497fc8d",
    ("2-3", 10, ("--jointed", "only")): "c52a03bdf2323f8af0049eaa191737fb8b1f8b7e3aed38927e6bcf217e1c31c0",
    ("3", 11, ("--units", "extended")): "aef87863873652288d6185df1588746aab0042367e693dc66996caf3fe0a0f50",
    ("4", 13, ()): "68bbe02525fdcd7845f002da6f2e8911b7341cccab954c6789f4be4ab16434d1",
}


@pytest.mark.parametrize("case", sorted(DIGESTS), ids=lambda c: f"{c[0]}dof-{c[1]}links{''.join(c[2])}")
def test_export_identical_to_reference(tmp_path, case):
    dof, links, extra = case
    db = tmp_path / "atlas.sqlite"
    ok("enumerate", "--dof", dof, "--max-links", links, "--db", db, "--quiet", *extra)
    out = ok("export", "--db", db, "--format", "json").stdout_bytes
    assert hashlib.sha256(out).hexdigest() == DIGESTS[case]


def test_export_identical_with_two_jobs(tmp_path):
    db = tmp_path / "atlas.sqlite"
    ok("enumerate", "--dof", "3", "--max-links", 12, "--db", db, "--quiet", "--jobs", 2)
    out = ok("export", "--db", db, "--format", "json").stdout_bytes
    assert hashlib.sha256(out).hexdigest() == DIGESTS[("3", 12, ())]


def test_flint_and_sympy_factor_alike():
    """atlas.ratfun factors sums with python-flint; sympy's factor_list gives the same normalised
    factorisation (unique factorisation), here on products of known irreducibles."""
    from atlas.ratfun import _factor_terms, _pmul

    x = lambda n: {((n, 1),): 1}
    f1 = {(("e_3_9", 1), ("e_6_7", 1)): 1, (("e_8_7", 1),): -1}  # e_3_9*e_6_7 - e_8_7
    f2 = {(("e_6_7", 1),): 2, (): 3}  # 2*e_6_7 + 3
    polys = [f1, f2, _pmul(f1, f2), _pmul(_pmul(f1, f1), x("e_10_2")), {k: -3 * v for k, v in _pmul(f2, x("e_3_9")).items()}]
    for p in polys:
        a, b = _factor_terms(p, use_flint=True), _factor_terms(p, use_flint=False)
        assert a.key() == b.key() and a.text() == b.text()
    assert _factor_terms(_pmul(f1, f2), use_flint=True).text() == "(2*e_6_7 + 3)*(e_3_9*e_6_7 - e_8_7)"
