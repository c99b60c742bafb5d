"""An efficiency estimate per actuator and warnings for near-locked trains.

For input ``i`` driving alone, the ideal statics and kinematics of the GRM are solved exactly
(Fractions) from its canonical form (:func:`atlas.canonical.analyse`): the unknowns are the
rotations of every link about its pivot; each gear pair ``p = [j, k]`` with carrier ``c`` is the
constraint ``q_{j,c} - e_k_j q_{k,c} = 0`` (``Circuit.terms``), whose Lagrange multiplier
``lambda_p`` is the torque of the mesh on ``j`` relative to ``c``.

* Kinematics: input ``i`` turns at 1 rad/s, the other inputs are held.
* Statics: a unit torque on input ``i``, no torque on the other inputs, the joints loaded so that
  the train is in equilibrium (the load ``tau = A xi`` of docs/THEORY.md section 2, so the held
  inputs carry no reaction).
* Each mesh's power in its carrier's frame (the latent or virtual power) is
  ``P_p = lambda_p * dq_{j,c}/dt``, and ``eta_i = 1 - sum_p (1 - eta_p) |P_p| / P_in``:
  first order in the mesh losses (Chen & Angeles 2007, "Virtual-power flow and mechanical
  gear-mesh power losses of epicyclic gear trains", J. Mech. Des. 129(1); Mueller's basic-ratio
  method, "Epicyclic Drive Trains", 1982). A pair with idlers has one mesh more per idler, each
  carrying the same power in the carrier frame.
"""
from __future__ import annotations

from fractions import Fraction

from ..canonical import analyse
from ..exprs import ratio_name
from ..model import GRM, GRMError
from .geometry import frac

# Typical efficiencies of one well-lubricated mesh of ground or shaved gears (handbook ranges,
# e.g. Niemann & Winter, Maschinenelemente II; Mueller 1982): estimates, not measurements.
MESH_EFFICIENCY = {"external": Fraction(98, 100), "internal": Fraction(99, 100), "bevel": Fraction(97, 100)}
GAIN_BOUND = Fraction(20)  # |A entry| above this: warned (torque amplification of a near-locked train)
POWER_BOUND = Fraction(20)  # a mesh carrying more than this many times the input power: warned
MIN_EFFICIENCY = Fraction(1, 2)  # an estimate below this: warned


def _fr(x: Fraction) -> str:
    return str(x.numerator) if x.denominator == 1 else f"{x.numerator}/{x.denominator}"


def _solve(M: list[list[Fraction]], B: list[list[Fraction]]) -> list[list[Fraction]]:
    """X with M X = B (B given by rows, one column per right-hand side), by exact Gauss-Jordan
    elimination; raises ZeroDivisionError when M is singular."""
    n = len(M)
    k = len(B[0]) if B else 0
    A = [row[:] + B[i][:] for i, row in enumerate(M)]
    for col in range(n):
        piv = next((r for r in range(col, n) if A[r][col] != 0), None)
        if piv is None:
            raise ZeroDivisionError("singular")
        A[col], A[piv] = A[piv], A[col]
        pr = A[col]
        inv = 1 / pr[col]
        for c2 in range(col, n + k):
            pr[c2] *= inv
        for r in range(n):
            if r != col and A[r][col] != 0:
                f = A[r][col]
                row = A[r]
                for c2 in range(col, n + k):
                    if pr[c2]:
                        row[c2] -= f * pr[c2]
    return [A[i][n:] for i in range(n)]


def mesh_efficiencies(options: dict | None = None) -> dict[str, Fraction]:
    """Efficiency of one mesh by kind: the defaults, overridden by ``options["mesh_efficiency"]``."""
    eff = dict(MESH_EFFICIENCY)
    for k, v in ((options or {}).get("mesh_efficiency") or {}).items():
        if k not in eff:
            raise GRMError(f"mesh_efficiency: unknown mesh kind {k!r} (external, internal, bevel)")
        eff[k] = frac(v)
    return eff


def pair_losses(design: dict, options: dict | None = None) -> dict[tuple[int, int], Fraction]:
    """(j, k) -> the pair's first-order loss ``sum over its meshes of (1 - eta_mesh)``."""
    eff = mesh_efficiencies(options)
    out = {}
    for p in design["pairs"]:
        n = int(p.get("idlers") or 0)
        if p["kind"] == "bevel":
            loss = 1 - eff["bevel"]
        elif p["kind"] == "internal":
            loss = n * (1 - eff["external"]) + (1 - eff["internal"])
        else:
            loss = (n + 1) * (1 - eff["external"])
        out[tuple(p["pair"])] = loss
    return out


def efficiency(grm: GRM, design: dict, options: dict | None = None) -> dict:
    """Per input link: the estimated efficiency (float and exact) and each mesh's power in its
    carrier's frame relative to the input power. An input whose equations are singular gets
    ``efficiency: null``."""
    st = analyse(grm)
    ratios = {k: frac(v) for k, v in design["ratios"].items()}
    losses = pair_losses(design, options)
    variables = [v for v in st.links if v != st.base]
    col = {v: i for i, v in enumerate(variables)}
    C = []
    for c in st.circuits:
        name = ratio_name(c.j, c.k)
        if name not in ratios:
            raise GRMError(f"design has no ratio {name} for gear pair [{c.j}, {c.k}]")
        e = ratios[name]
        row = [Fraction(0)] * len(variables)
        for v, a, b in c.terms:
            row[col[v]] += a + b * e
        C.append(row)
    P = len(C)
    joints = [col[v] for v in grm.primary[1:]]
    inputs = [col[v] for v in grm.inputs]
    free = [i for i in range(len(variables)) if i not in inputs]
    nv, nin = len(variables), len(inputs)
    try:
        # kinematics: each input at 1 with the others held (one right-hand side per input)
        kin = _solve([[C[p][f] for f in free] for p in range(P)], [[-C[p][inputs[ci]] for ci in range(nin)] for p in range(P)])
        # statics: C^T lambda + (joint loads) = -(unit torque on the input)
        M = [[C[p][v] for p in range(P)] + [Fraction(1 if joints[r] == v else 0) for r in range(len(joints))] for v in range(nv)]
        sta = _solve(M, [[Fraction(-1 if v == inputs[ci] else 0) for ci in range(nin)] for v in range(nv)])
    except ZeroDivisionError:
        kin = sta = None
    out = []
    for ci, link in enumerate(grm.inputs):
        entry = {"input": link, "column": ci}
        if kin is None:
            entry.update({"efficiency": None, "efficiency_exact": None, "meshes": [], "joint_torques": None})
            out.append(entry)
            continue
        w = [Fraction(0)] * nv
        w[inputs[ci]] = Fraction(1)
        for f, row in zip(free, kin):
            w[f] = row[ci]
        lam = [sta[p][ci] for p in range(P)]
        loads = [sta[P + r][ci] for r in range(len(joints))]
        meshes, loss, worst = [], Fraction(0), Fraction(0)
        for p, c in enumerate(st.circuits):
            qdot = sum((s * w[col[v]] for v, s in c.path_j), Fraction(0))
            power = abs(lam[p] * qdot)  # P_in = 1 W
            lp = losses.get((c.j, c.k), losses.get((c.k, c.j), Fraction(0)))
            loss += lp * power
            worst = max(worst, power)
            meshes.append({"pair": [c.j, c.k], "power_ratio": _fr(power), "loss": _fr(lp * power)})
        eta = 1 - loss
        entry.update({"efficiency": round(float(eta), 6), "efficiency_exact": _fr(eta),
                      "largest_power_ratio": _fr(worst), "meshes": meshes,
                      # the joint torques of a unit input torque: column ci of A (a cross-check)
                      "joint_torques": [_fr(-t) for t in loads]})
        out.append(entry)
    return {
        "method": "first-order virtual power: eta = 1 - sum (1 - eta_mesh) |P_mesh in carrier frame| / P_in",
        "mesh_efficiency": {k: _fr(v) for k, v in sorted(mesh_efficiencies(options).items())},
        "inputs": out,
    }


def warnings(design: dict, efficiency: dict, options: dict | None = None) -> list[str]:
    """One line per concern: a mesh carrying more than ``power_bound`` (default 20) times the
    input power, an estimate below ``min_efficiency`` (default 1/2), a structure-matrix entry
    above ``gain_bound`` (default 20) in magnitude; each sign of a near-locked train."""
    o = options or {}
    gain_bound = frac(o.get("gain_bound", GAIN_BOUND))
    power_bound = frac(o.get("power_bound", POWER_BOUND))
    min_eff = frac(o.get("min_efficiency", MIN_EFFICIENCY))
    out = []
    for e in efficiency["inputs"]:
        if e["efficiency"] is None:
            out.append(f"input {e['input']}: no efficiency estimate, its equations are singular")
            continue
        eta = frac(e["efficiency_exact"])
        worst = max(e["meshes"], key=lambda m: frac(m["power_ratio"]), default=None)
        if worst is not None and frac(worst["power_ratio"]) > power_bound:
            out.append(f"input {e['input']}: mesh {worst['pair']} carries {float(frac(worst['power_ratio'])):.4g} times the input "
                       f"power (estimated efficiency {float(eta):.3g}): a near-locked train")
        elif eta < min_eff:
            out.append(f"input {e['input']}: estimated efficiency {float(eta):.3g} is below {float(min_eff):g}")
    cols = [e["input"] for e in efficiency["inputs"]]
    for r, row in enumerate(design.get("structure_matrix") or []):
        for c, x in enumerate(row):
            v = frac(x)
            if abs(v) > gain_bound:
                who = f"input {cols[c]}" if c < len(cols) else f"column {c + 1}"
                out.append(f"joint {r + 1}, {who}: torque gain {_fr(v)} is above {_fr(gain_bound)} in magnitude")
    return out
