"""The enumerator's sympy-free path: unit gains solved as factored rational functions
(atlas.ratfun.FR), printed and evaluated modulo p without sympy, equal to the sympy ones."""
import json
import random
import subprocess
import sys
from fractions import Fraction

import pytest
import sympy

from atlas import units as U
from atlas.derive import derived_catalogue
from atlas.exprs import ratio_name
from atlas.kinematics import SingularError, solve_factored, solve_symbolic
from atlas.model import GRM
from atlas.canonical import analyse
from atlas.ratfun import FR
from atlas.unitwise import PRIME, _compiled_mod_positional


def _compile_mod(expr, index=None):
    """The reference: a sympy expression compiled modulo PRIME (the library's compiler before
    the factored one), a function of env (ratio name -> residue; with ``index``, a sequence of
    residues in which the ratio named nm is env[index[nm]])."""
    if expr.is_Symbol:
        name = expr.name if index is None else index[expr.name]
        return lambda env: env[name]
    if expr.is_Rational:
        val = int(expr.p) * pow(int(expr.q), -1, PRIME) % PRIME
        return lambda env: val
    args = [_compile_mod(a, index) for a in expr.args]
    if expr.is_Add:
        return lambda env: sum(a(env) for a in args) % PRIME
    if expr.is_Mul:
        def f(env):
            s = 1
            for a in args:
                s = s * a(env) % PRIME
            return s
        return f
    if expr.is_Pow and expr.exp.is_Integer:
        b, e = args[0], int(expr.exp)
        if e >= 0:
            return lambda env: pow(b(env), e, PRIME)
        return lambda env: pow(pow(b(env), -1, PRIME), -e, PRIME)
    raise ValueError(f"cannot compile {expr}")


def every_unit():
    out = {u.name: u for u in U.units(extended=True)}
    for ext in (False, True):
        for u in derived_catalogue(extended=ext):
            out.setdefault(u.name, u)
    return sorted(out.values(), key=lambda u: u.name)


UNITS = every_unit()


@pytest.mark.parametrize("u", UNITS, ids=lambda u: u.name)
def test_factored_gains_equal_the_symbolic_ones(u):
    got = u.gain_factored
    want = u.gain_entries()
    assert len(got) == len(want) == (4 if u.kind == "JU" else 1)
    for g, w in zip(got, want):
        assert g.key() == FR.from_sympy(w).key()
        assert sympy.cancel(g.to_sympy() - w) == 0


@pytest.mark.parametrize("u", UNITS, ids=lambda u: u.name)
def test_catalogue_gain_text_is_sympys_factor_text(u):
    # what `sync_units` stores for the unit: the same text as before the sympy-free path
    want = [str(sympy.factor(x)) for x in u.gain_entries()]
    assert u.to_json()["gain"] == (want if u.kind == "JU" else want[0])


def test_published_gains_are_parsed_when_asked_for():
    u = U.get("TU-2")
    assert isinstance(u.published, str)
    assert sympy.cancel(u.published_gain - u.gain) == 0
    ju = U.get("JU-1")
    assert isinstance(ju.published, tuple) and len(ju.published) == 4
    assert hash(ju) == hash(U.get("JU-1"))  # still hashable: the text is kept as a tuple


@pytest.mark.parametrize("u", UNITS, ids=lambda u: u.name)
def test_modular_gains_from_the_factored_form_equal_sympys(u):
    index = {ratio_name(j, k): i for i, (j, k) in enumerate(u.gears)}
    old = [_compile_mod(sympy.sympify(g), index) for g in u.gain_entries()]
    new = _compiled_mod_positional(u.name)
    rnd = random.Random(u.name)
    points = [tuple(rnd.randrange(1, PRIME) for _ in u.gears) for _ in range(20)]
    points += [tuple(rnd.choice([1, PRIME - 1, 2]) for _ in u.gears) for _ in range(30)]  # some denominators vanish

    def value(f, env):
        try:
            return f(env)
        except ValueError:  # a vanishing denominator: both must refuse the point
            return "refused"

    for env in points:
        assert [value(f, env) for f in new] == [value(f, env) for f in old]


def _grm(path):
    from importlib import resources

    return GRM.from_json(json.loads((resources.files("atlas.data.examples") / path).read_text()))


@pytest.mark.parametrize("example", ["fig1.json", "fig3.json"])
def test_solve_factored_equals_solve_symbolic_on_the_papers_grms(example):
    st = analyse(_grm(example))
    driven = list(st.grm.primary[1:])
    fac = solve_factored(st.parent, st.circuits, driven)
    sym = solve_symbolic(st.parent, st.circuits, driven)
    assert fac.keys() == sym.keys()
    for v in sym:
        assert [x.key() for x in fac[v]] == [FR.from_sympy(y).key() for y in sym[v]]


def test_solve_factored_refuses_a_singular_system_with_the_symbolic_message():
    # two gear pairs on one link pair: the rotation of link 2 is not fixed (the same circuit twice)
    u = U.get("TU-2")
    parent, _, _, _, circuits = u.structure
    y = u.port("y")
    with pytest.raises(SingularError) as sym:
        solve_symbolic(parent, circuits + circuits[:1], [y], what="test")
    with pytest.raises(SingularError) as fac:
        solve_factored(parent, circuits + circuits[:1], [y], what="test")
    assert str(fac.value) == str(sym.value)


def test_fr_subtraction_and_division():
    a, b = FR.var("e_1_2"), FR.const(1) + FR.var("e_2_3")
    assert ((a - b) + b).key() == a.key()
    assert ((a / b) * b).key() == a.key()
    assert (a / 2).c == Fraction(1, 2)


def test_the_enumerator_never_imports_sympy(tmp_path):
    """Neither the main process nor a worker: sympy's import was a third of `enumerate`'s serial
    start, and each worker solved the unit gains with it."""
    db = tmp_path / "a.sqlite"
    code = (
        "import sys, multiprocessing as mp\n"
        "from click.testing import CliRunner\n"
        "import atlas.enumerate.shards as E\n"  # (where the pool looks run_shard up)
        "from atlas.cli import cli\n"
        "_run = E.run_shard\n"
        "def run_shard(*a, **k):\n"
        "    out = _run(*a, **k)\n"
        "    assert 'sympy' not in sys.modules, 'a worker imported sympy'\n"
        "    return out\n"
        "E.run_shard = run_shard\n"
        f"r = CliRunner().invoke(cli, ['enumerate', '--dof', '1-4', '--max-links', '11', '--jobs', '2', '--db', {str(db)!r}, '-q'])\n"
        "assert r.exit_code == 0, r.output\n"
        "print('sympy' in sys.modules)\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "False"
