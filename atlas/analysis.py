"""Analysis of one GRM given as a graph (the paper's title: kinematic analysis):

validate -> canonical form and key -> decompose into catalogue units -> structure matrix unit by
unit (each decomposition) and by Tsai's simultaneous solve -> agreement -> torques -> jump-over.
"""
from __future__ import annotations

import sympy

from .canonical import analyse, canonicalize
from .decompose import DecompositionBudgetError, decompose, undecomposable_links, unitwise_in_file_numbering
from .jumpover import find_jump_overs
from .kinematics import check_solvable, tsai_matrix
from .model import GRM
from .ratfun import entry_text


def matrix_text(A) -> list[list[str]]:
    return [[entry_text(A[r, c]) for c in range(A.cols)] for r in range(A.rows)]


def pattern_of(rows: list[list[str]]) -> str:
    return " / ".join(" ".join("0" if x == "0" else "x" for x in row) for row in rows)


def analyse_grm(grm: GRM, extended: bool = True, limit: int = 100) -> dict:
    st = analyse(grm)
    check_solvable(st)
    T = tsai_matrix(st)
    canon = canonicalize(st)
    tsai_rows = matrix_text(T)
    note = None
    try:
        decs = decompose(grm, extended=extended, limit=limit)
        truncated = getattr(decs, "truncated", False)
    except DecompositionBudgetError as exc:
        decs, truncated = list(exc.found), True
        note = str(exc)
    agree = True
    unit_rows = None
    dec_out = []
    for d in decs:
        U = unitwise_in_file_numbering(grm, d)
        ok = all(sympy.cancel(U[i] - T[i]) == 0 for i in range(len(T)))
        agree = agree and ok
        if unit_rows is None:
            unit_rows = matrix_text(U)
        j = d.to_json()
        j["agrees_with_tsai"] = ok
        dec_out.append(j)
    unassigned = None
    if not decs and note is None:  # the search was complete: say what does not fit
        try:
            u = undecomposable_links(grm, extended=extended)
        except DecompositionBudgetError as exc:  # a second search may run out where the first did not
            u, truncated, note = None, True, str(exc)
        else:
            unassigned = u.to_json() if u is not None else None
            note = (u.message() if u is not None else "no decomposition into catalogue units")
    jump_over = [j.to_json() for j in find_jump_overs(T, list(grm.inputs))]
    return {
        "name": grm.name,
        "valid": True,
        "key": canon.key,
        "dof": grm.dof,
        "links": len(st.links),
        "gear_pairs": len(grm.gear_pairs),
        "primary": list(grm.primary),
        "inputs": list(grm.inputs),
        "canonical_form": st.canonical_grm().to_json(),
        "canonical_numbering": {str(k): v for k, v in sorted(canon.link_map.items())},
        # None: the search ran out of budget before finding any decomposition (unknown)
        "decomposable": True if decs else (None if truncated else False),
        "decompositions": dec_out,
        "decompositions_truncated": truncated,
        "note": note,
        "unassigned": unassigned,
        "structure_matrix": unit_rows,
        "tsai_structure_matrix": tsai_rows,
        "agree": agree if decs else None,
        "pattern": pattern_of(tsai_rows),
        "torque_relation": torque_relation(T, grm),
        "jump_over": jump_over,
        "jump_over_capable": bool(jump_over),
    }


def torque_relation(A, grm: GRM) -> list[str]:
    """tau = A xi, one line per joint."""
    out = []
    for r in range(A.rows):
        terms = []
        for c, inp in enumerate(grm.inputs):
            e = entry_text(A[r, c])
            if e != "0":
                terms.append(f"({e})*xi_{inp}" if e != "1" else f"xi_{inp}")
        out.append(f"tau_{r + 1} = " + (" + ".join(terms) if terms else "0"))
    return out


def pretty_matrix(rows: list[list[str]]) -> str:
    w = [max(len(rows[r][c]) for r in range(len(rows))) for c in range(len(rows[0]))]
    return "\n".join("[ " + "  ".join(x.ljust(w[c]) for c, x in enumerate(row)) + " ]" for row in rows)
