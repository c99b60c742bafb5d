"""Tsai's simultaneous method (docs/THEORY.md section 2), for a whole GRM and locally for a unit.

Unknowns are the relative rotations t_v = q_{v, pivot(v)} of the canonical thin tree; one
fundamental-circuit equation q_{j,c} = e_k_j q_{k,c} per gear pair. Given the rotations of the
"driven" links (the primary links for a GRM: t = theta_i; the local outputs for a unit), the
circuit equations determine the rest.
"""
from __future__ import annotations

from fractions import Fraction
from functools import lru_cache
from typing import Iterable, Sequence

from .canonical import Circuit, Structure
from .exprs import ratio_name, sample_value, symbol
from .lazy import lazy_module
from .model import GRMError

sympy = lazy_module("sympy")  # imported at first use: the enumerator runs without it


class SingularError(GRMError):
    pass


def _rows(circuits: Sequence[Circuit]):
    """Each circuit as {link: (a, b)} meaning coefficient a + b * e on t_link, and its ratio name."""
    return [({v: (a, b) for v, a, b in c.terms if a or b}, ratio_name(c.j, c.k)) for c in circuits]


def _split(parent, driven):
    dset = set(driven)
    unknown = sorted((v for v in parent if v not in dset), key=_sortkey)
    return unknown


def _sortkey(v):
    return (0, v, "") if isinstance(v, int) else (1, 0, str(v))


def solve_symbolic(parent, circuits, driven: Sequence, what: str = "GRM") -> dict:
    """t_v for every link as a list of coefficients over the driven links (sympy expressions)."""
    unknown = _split(parent, driven)
    rows = _rows(circuits)
    if len(rows) != len(unknown):
        raise SingularError(f"{what}: {len(rows)} gear equations for {len(unknown)} unknown rotations")
    names = sorted({name for _, name in rows})
    syms = [symbol(nm) for nm in names]
    out = {v: [sympy.Integer(1) if v == d else sympy.Integer(0) for d in driven] for v in driven}
    if not unknown:
        return out
    from sympy.polys.matrices import DomainMatrix
    from sympy.polys.matrices.exceptions import DMNonInvertibleMatrixError

    K = sympy.QQ.frac_field(*syms) if syms else sympy.QQ
    col = {v: i for i, v in enumerate(unknown)}
    dcol = {v: i for i, v in enumerate(driven)}
    M = [[K.zero] * len(unknown) for _ in rows]
    N = [[K.zero] * len(driven) for _ in rows]
    for r, (coef, name) in enumerate(rows):
        e = K.from_sympy(symbol(name))
        for v, (a, b) in coef.items():
            val = K(a) + K(b) * e
            if v in col:
                M[r][col[v]] += val
            elif v in dcol:
                N[r][dcol[v]] -= val
    Md = DomainMatrix(M, (len(rows), len(unknown)), K)
    Nd = DomainMatrix(N, (len(rows), len(driven)), K)
    try:
        X = Md.lu_solve(Nd)
    except DMNonInvertibleMatrixError:
        free = _nonzero_support(Md, unknown)
        raise SingularError(
            f"{what}: the kinematic system is singular: the gear pairs do not fix the rotation of "
            f"link{'s' if len(free) > 1 else ''} {', '.join(map(str, free))} (free to turn with every joint locked)"
        ) from None
    Xl = X.to_list()
    for v, i in col.items():
        out[v] = [K.to_sympy(x) for x in Xl[i]]
    return out


def solve_factored(parent, circuits, driven: Sequence, what: str = "GRM") -> dict:
    """solve_symbolic with atlas.ratfun's factored rational functions (FR) instead of sympy: the
    same solution (a rational function has one normalised factored form), without importing
    sympy. A unit's gains are solved this way for the enumerator, which then never needs sympy.
    A system that is not square or is singular raises solve_symbolic's error."""
    from .ratfun import FR

    layout = _layout(parent, circuits, driven)
    out = None
    if layout is not None:
        out = _eliminate(layout, driven, lambda a, b, name: FR.const(a) + FR.const(b) * FR.var(name), FR.const, FR.is_zero)
    if out is None:
        solve_symbolic(parent, circuits, driven, what)  # raises, with its message
        raise AssertionError(f"{what}: singular factored, not symbolically")
    return out


def _nonzero_support(M, names: Sequence) -> list:
    """The names of the columns that some null vector of M uses (the offenders of a singular M)."""
    support = set()
    for vec in M.nullspace().to_list():
        support.update(i for i, x in enumerate(vec) if x)
    return [names[i] for i in sorted(support)] or list(names)


def _layout(parent, circuits, driven: Sequence):
    """(unknown links, circuit rows, column of each unknown, column of each driven link) of the
    square circuit system, or None when it is not square."""
    unknown = _split(parent, driven)
    rows = _rows(circuits)
    if len(rows) != len(unknown):
        return None
    return unknown, rows, {v: i for i, v in enumerate(unknown)}, {v: i for i, v in enumerate(driven)}


def solve_numeric(parent, circuits, driven: Sequence, values: dict) -> dict | None:
    """The same with exact rationals for the ratios; None if singular at this point."""
    layout = _layout(parent, circuits, driven)
    if layout is None:
        return None
    return _eliminate(layout, driven, lambda a, b, name: a + b * values[name], Fraction, lambda x: x == 0)


def _eliminate(layout, driven: Sequence, entry, const, is_zero) -> dict | None:
    """Gauss-Jordan elimination of the square circuit system over a field: ``entry(a, b, name)``
    is a + b * e_name, ``const(k)`` the integer k; None if singular."""
    unknown, rows, col, dcol = layout
    nu, nd = len(unknown), len(driven)
    # augmented matrix [M | -N]
    aug = []
    for coef, name in rows:
        row = [const(0)] * (nu + nd)
        for v, (a, b) in coef.items():
            val = entry(a, b, name)
            if v in col:
                row[col[v]] = row[col[v]] + val
            else:
                row[nu + dcol[v]] = row[nu + dcol[v]] - val
        aug.append(row)
    for c in range(nu):
        piv = next((r for r in range(c, nu) if not is_zero(aug[r][c])), None)
        if piv is None:
            return None
        aug[c], aug[piv] = aug[piv], aug[c]
        p = aug[c][c]
        rowc = [x / p for x in aug[c]]
        aug[c] = rowc
        for r in range(nu):
            if r != c and not is_zero(aug[r][c]):
                f = aug[r][c]
                aug[r] = [x - f * y for x, y in zip(aug[r], rowc)]
    out = {v: [const(int(v == d)) for d in driven] for v in driven}
    for v, i in col.items():
        out[v] = aug[i][nu:]
    return out


def ratio_names(st: Structure) -> list[str]:
    return sorted(ratio_name(c.j, c.k) for c in st.circuits)


def tsai_matrix(st: Structure) -> sympy.Matrix:
    """Structure matrix A (rows joints 1..n, columns the inputs in the order given)."""
    g = st.grm
    driven = list(g.primary[1:])
    sol = solve_symbolic(st.parent, st.circuits, driven)
    n = g.dof
    A = sympy.zeros(n, n)
    for c, inp in enumerate(g.inputs):
        for r in range(n):
            A[r, c] = sol[inp][r]
    return A


def tsai_numeric(st: Structure, values: dict) -> list[list[Fraction]] | None:
    g = st.grm
    driven = list(g.primary[1:])
    sol = solve_numeric(st.parent, st.circuits, driven, values)
    if sol is None:
        return None
    n = g.dof
    return [[sol[inp][r] for inp in g.inputs] for r in range(n)]


def sample_point(names: Iterable[str], seed: int = 0) -> dict:
    return {nm: sample_value(nm, seed) for nm in names}


def det_numeric(M: list[list[Fraction]]) -> Fraction:
    n = len(M)
    a = [list(r) for r in M]
    det = Fraction(1)
    for c in range(n):
        piv = next((r for r in range(c, n) if a[r][c] != 0), None)
        if piv is None:
            return Fraction(0)
        if piv != c:
            a[c], a[piv] = a[piv], a[c]
            det = -det
        det *= a[c][c]
        for r in range(c + 1, n):
            if a[r][c]:
                f = a[r][c] / a[c][c]
                a[r] = [x - f * y for x, y in zip(a[r], a[c])]
    return det


# ------------------------------------------------------------------ modular arithmetic (fast check)

PRIME = (1 << 61) - 1


def to_mod(x: Fraction) -> int:
    return x.numerator * pow(x.denominator, -1, PRIME) % PRIME


@lru_cache(maxsize=1 << 16)
def sample_mod(name: str, seed: int) -> int:
    """to_mod(sample_value(name, seed)), once per (name, seed)."""
    return to_mod(sample_value(name, seed))


def solve_mod(parent, circuits, driven: Sequence, values: dict) -> dict | None:
    """solve_numeric modulo PRIME (values: ratio name -> residue); None if singular there."""
    return solve_mod_rows(parent, circuits, driven, [values[ratio_name(c.j, c.k)] for c in circuits])


def _solve_mod_rows(parent, circuits, driven: Sequence, row_values: Sequence[int], want: Sequence | None = None):
    """solve_mod_rows for the links ``want`` only (None: every link): their solutions in that order
    (a list), or the dict of every link; None if singular. Back-substitution runs only over the
    unknowns those solutions depend on.

    Elimination on sparse rows: a circuit equation names only the links of its path (those of one
    item of a composition), so dense rows of every unknown would cost more than the elimination.
    Rows are bucketed by their first unknown (the columns in link order); a column's pivot is the
    first row of its bucket and only the other rows of that bucket need eliminating: the circuits
    of an MTL form a chain, so the system is nearly triangular and little is eliminated."""
    dset = set(driven)
    unknown = [v for v in parent if v not in dset]
    nu = len(unknown)
    if len(circuits) != nu:
        return None
    try:
        order = sorted(unknown)  # GRM links are ints: the same order as _sortkey's
    except TypeError:
        order = sorted(unknown, key=_sortkey)
    col = {v: i for i, v in enumerate(order)}
    dcol = {v: t for t, v in enumerate(driven)}
    nd = len(driven)
    P = PRIME
    buckets: list[list] = [[] for _ in range(nu)]
    for c, e in zip(circuits, row_values):
        # q_{j,c} - e q_{k,c} = 0 in the edge variables of the two paths: M t_unknown = -N t_driven
        row: dict = {}
        rhs = [0] * nd
        for v, a, b in c.terms:
            x = a + b * e
            i = col.get(v)
            if i is None:
                rhs[dcol[v]] = -x % P
            else:
                x %= P
                if x:
                    row[i] = x
        if not row:
            return None  # an equation among the driven rotations alone
        buckets[min(row)].append((row, rhs))
    pivots: list = [None] * nu
    for c in range(nu):
        bucket = buckets[c]
        if not bucket:
            return None
        rowc, rhsc = bucket[0]
        x = rowc[c]
        pivots[c] = (rowc, rhsc)
        for ar, rr in bucket[1:]:
            # x * ar - ar[c] * rowc: a multiple of the row, without inverting the pivot
            f = ar[c]
            for i in ar:
                ar[i] = ar[i] * x % P
            for i, y in rowc.items():
                z = (ar.get(i, 0) - f * y) % P
                if z:
                    ar[i] = z
                else:
                    del ar[i]
            if not ar:
                return None
            rr[:] = [(x * a - f * b) % P for a, b in zip(rr, rhsc)]
            buckets[min(ar)].append((ar, rr))
    if want is None:
        cols = range(nu - 1, -1, -1)
    else:  # the unknowns the wanted ones depend on: a pivot row names only later columns
        need = [False] * nu
        for v in want:
            i = col.get(v)
            if i is not None:
                need[i] = True
        for c in range(nu):
            if need[c]:
                for i in pivots[c][0]:
                    need[i] = True
        cols = [c for c in range(nu - 1, -1, -1) if need[c]]
    # every pivot's inverse from one modular inversion (Montgomery's batch trick): an inversion
    # modulo the 61-bit prime costs about 30 multiplications
    pre, acc = [], 1
    for c in cols:
        pre.append(acc)
        acc = acc * pivots[c][0][c] % P
    if not acc:  # (the pivots are non-zero residues of a prime: cannot happen)
        return None
    inv_all = pow(acc, -1, P)
    invs = {}
    for t in range(len(cols) - 1, -1, -1):
        c = cols[t]
        invs[c] = inv_all * pre[t] % P
        inv_all = inv_all * pivots[c][0][c] % P
    sol: list = [None] * nu
    for c in cols:
        rowc, acc = pivots[c]
        for i, y in rowc.items():
            if i > c:
                acc = [a - y * b for a, b in zip(acc, sol[i])]
        inv = invs[c]
        sol[c] = [a * inv % P for a in acc]
    if want is not None:
        return [sol[col[v]] if v in col else [int(v == d) for d in driven] for v in want]
    out = {v: [int(v == d) for d in driven] for v in driven}
    for v in unknown:
        out[v] = sol[col[v]]
    return out


def solve_mod_rows(parent, circuits, driven: Sequence, row_values: Sequence[int]) -> dict | None:
    """solve_mod with the ratio residue of each circuit given in circuit order: every link's
    solution (how: _solve_mod_rows)."""
    return _solve_mod_rows(parent, circuits, driven, row_values)


def tsai_mod(st: Structure, values: dict) -> list[list[int]] | None:
    return tsai_mod_rows(st, [values[ratio_name(c.j, c.k)] for c in st.circuits])


def tsai_mod_rows(st: Structure, row_values: Sequence[int]) -> list[list[int]] | None:
    """tsai_mod with the residue of each circuit's ratio in circuit (= gear pair) order."""
    g = st.grm
    sol = _solve_mod_rows(st.parent, st.circuits, g.primary[1:], row_values, g.inputs)
    if sol is None:
        return None
    return [list(r) for r in zip(*sol)] if sol else []


def det_mod(M: list[list[int]]) -> int:
    P = PRIME
    n = len(M)
    if n <= 3:  # the expansion: no modular inversion (each costs ~30 multiplications)
        if n == 3:
            (a, b, c), (d, e, f), (g, h, i) = M
            return (a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)) % P
        if n == 2:
            (a, b), (c, d) = M
            return (a * d - b * c) % P
        return M[0][0] % P if n else 1
    a = [list(r) for r in M]
    det = 1
    for c in range(n):
        piv = next((r for r in range(c, n) if a[r][c]), None)
        if piv is None:
            return 0
        if piv != c:
            a[c], a[piv] = a[piv], a[c]
            det = -det
        det = det * a[c][c] % P
        inv = pow(a[c][c], -1, P)
        for r in range(c + 1, n):
            if a[r][c]:
                f = a[r][c] * inv % P
                a[r] = [(x - f * y) % P for x, y in zip(a[r], a[c])]
    return det % P


# Random points at which a GRM must be singular before it is refused as singular.
SINGULAR_POINTS = 4


def check_solvable(st: Structure) -> None:
    """Raise SingularError unless the circuit system and A are non-singular (not identically), in
    time polynomial in the size of the graph.

    A symbolic confirmation of a singular case (``A.det()``, a fraction-free nullspace over the
    field of ratios) can take many minutes: an 11-DOF, 97-link GRM with an 11x11 singular A was
    still running after 10 minutes. So everything here is exact arithmetic
    modulo a 61-bit prime at deterministic pseudo-random points. A non-zero determinant at one point
    proves non-singularity exactly; singular at SINGULAR_POINTS independent points is taken as
    identically singular (a non-zero rational function of degree D vanishes at such a point with
    probability about D / 10^8, and D is at most a few hundred here)."""
    names = ratio_names(st)
    g = st.grm
    singular_A = []
    points = []
    for s in range(1, SINGULAR_POINTS + 1):
        vals = {nm: to_mod(sample_value(nm, s)) for nm in names}
        points.append(vals)
        A = tsai_mod(st, vals)
        if A is None:
            continue
        if det_mod(A) != 0:
            return
        singular_A.append(A)
    if not singular_A:
        unknown = _split(st.parent, list(g.primary[1:]))
        rows = _rows(st.circuits)
        if len(rows) != len(unknown):  # pragma: no cover - analyse() checks the gear-pair count
            raise SingularError(f"GRM: {len(rows)} gear equations for {len(unknown)} unknown rotations")
        col = {v: i for i, v in enumerate(unknown)}
        M = []
        for coef, name in rows:
            e = points[0][name]
            row = [0] * len(unknown)
            for v, (a, b) in coef.items():
                if v in col:
                    row[col[v]] = (row[col[v]] + a + b * e) % PRIME
            M.append(row)
        free = [unknown[i] for i in _null_support_mod(M)] or unknown
        raise SingularError(
            f"GRM: the kinematic system is singular: the gear pairs do not fix the rotation of "
            f"link{'s' if len(free) > 1 else ''} {', '.join(map(str, free))} (free to turn with every joint locked)"
        )
    zero = [r for r in range(g.dof) if all(not any(A[r]) for A in singular_A)]
    if zero:
        joints = ", ".join(f"{r + 1} (link {g.primary[r]}-{g.primary[r + 1]})" for r in zero)
        detail = f"no actuator drives joint{'s' if len(zero) > 1 else ''} {joints}"
    else:
        A = max(singular_A, key=_rank_mod)  # the most generic of the points
        dep = [g.inputs[i] for i in _null_support_mod(A)] or list(g.inputs)
        detail = f"the actuators on input links {', '.join(map(str, dep))} cannot drive the joints independently"
    raise SingularError("the structure matrix is singular: " + detail)


def _rref_mod(M):
    a = [list(r) for r in M]
    rows, cols = len(a), (len(a[0]) if a else 0)
    pivots, r = [], 0
    for c in range(cols):
        piv = next((i for i in range(r, rows) if a[i][c]), None)
        if piv is None:
            continue
        a[r], a[piv] = a[piv], a[r]
        inv = pow(a[r][c], -1, PRIME)
        a[r] = [x * inv % PRIME for x in a[r]]
        for i in range(rows):
            if i != r and a[i][c]:
                f = a[i][c]
                a[i] = [(x - f * y) % PRIME for x, y in zip(a[i], a[r])]
        pivots.append(c)
        r += 1
        if r == rows:
            break
    return a, pivots


def _rank_mod(M) -> int:
    return len(_rref_mod(M)[1])


def _null_support_mod(M) -> list[int]:
    """The columns that some vector of the (right) null space of M uses."""
    a, pivots = _rref_mod(M)
    cols = len(a[0]) if a else 0
    free = [c for c in range(cols) if c not in set(pivots)]
    support = set(free)
    for i, c in enumerate(pivots):
        if any(a[i][f] for f in free):
            support.add(c)
    return sorted(support)
