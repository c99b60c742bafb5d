"""The exported atlas is byte for byte what the code of commit 3481a76 (before the enumerator was
made fast) exported for the same parameters: every optimisation of the enumerator must keep it.

The digests are sha256 of `grm-atlas export --format json` after `grm-atlas enumerate ...` into an
empty SQLite file, taken from that commit."""
from __future__ import annotations

import hashlib

import pytest

from atlas_helpers import ok

DIGESTS = {
    # (dof, max links, extra enumerate options) -> sha256 of the JSON export
    ("3", 12, ()): "5b0412fc5367e507a2345edf1bc78102bb444e20439f54041580022d2e3d48ec",
    ("1-2", 9, ()): "2632f8289fa9ac718e8441d58f48343fbbe917e1bb367c5c9d6d7581850e0ad0",
    ("2-3", 10, ("--jointed", "only")): "b91281b57f81ed6410e7c5185414b90a503abb52a9246523a9a49d7193b73791",
    ("3", 11, ("--units", "extended")): "2a3e5d3b43eeb9723324417122c79996155f7c00a943e5ce9443f2b89712d3ce",
    ("4", 13, ()): "f4e15a19ef20fee743d6f15c76e78686b153f74967fbf086444dcd54042da367",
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
