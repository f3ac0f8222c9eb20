"""The choice of a mechanism's independent coordinates (its states), and block-triangular
Cramer's rule for the loops' symbolic solves.

See :func:`choose_coordinates`.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from bondgraph.digraph import DiGraph, bipartite_matching
from bondgraph.errors import ModelError

__all__ = ["CoordinateChoice", "choose_coordinates", "block_cramer", "SINGULAR", "REGULAR"]


@dataclass(frozen=True)
class CoordinateChoice:
    """The independent coordinates (states) and the dependent ones, and why.

    Attributes
    ----------
    independent, dependent : tuple of str
        Coordinate names.
    dof : int
        Degrees of freedom at the reference configuration (``n_coords - rank J``).
    grubler : int
        The structural count ``3 n_rotating + 2 n_translating - 2 n_joints``.
    conditioning : float
        Smallest ``sigma_min / sigma_max`` of the dependent block of ``J`` over
        the sweeps, where the mechanism itself is regular (1 without loops).
    notes : tuple of str
        What was tried and rejected, and any warning.
    """

    independent: tuple
    dependent: tuple
    dof: int
    grubler: int
    conditioning: float = 1.0
    notes: tuple = field(default_factory=tuple)


#: below this ``sigma_min / sigma_max`` a Jacobian block counts as singular
SINGULAR = 1e-7
#: the full Jacobian counts as regular above this ratio (its rank-th singular value)
REGULAR = 1e-4


def _ratio(sv, k=None):
    if sv.size == 0:
        return 1.0
    k = sv.size if k is None else k
    if k == 0:
        return 1.0
    if sv[0] == 0:
        return 0.0
    return float(sv[k - 1] / sv[0]) if k <= sv.size else 0.0


def _rank(sv, scale):
    return int(np.sum(sv > 1e-9 * max(scale, 1.0)))


def choose_coordinates(nk, q_ref, preference, *, grubler: int, forced=(),
                       sweep_n: int = 72, where=None, label: str = "the mechanism"
                       ) -> CoordinateChoice:
    """Choose the independent coordinates at the configuration `q_ref`.

    Rule (documented in docs/model-files.md):

    1. The number of degrees of freedom is ``n_coords - rank J(q_ref)``. A rank
       below the number of loop rows means redundant loops: a
       :class:`ModelError` names the first loop whose rows add nothing.
    2. Candidates are taken in the order of `preference` (drivers, floating-base
       positions, driven bodies, declaration order). Sets of ``dof`` candidates
       are tried in that (lexicographic) order; a set is admissible when the
       dependent block ``J_D`` is regular at `q_ref`.
    3. An admissible set is kept when, along a full revolution of each of its
       angles (the other independent coordinates held), ``J_D`` stays regular
       wherever the whole ``J`` is (a limit position of a driver, or
       ``sigma_min(J_D) / sigma_max(J_D) < SINGULAR`` there, rejects it).
       When none passes, the best set is kept and the reason is in ``notes``.
    `forced` coordinates (user drivers) are always independent.
    """
    n = nk.n
    q_ref = np.asarray(q_ref, dtype=float)
    scale = nk.length_scale
    names = [c.name for c in nk.kin.coordinates]
    if nk.n_rows == 0:
        return CoordinateChoice(tuple(names), (), n, grubler)
    sv = nk.singular_values(q_ref)
    r = _rank(sv, scale)
    if r < nk.n_rows:
        # the first loop whose rows add no rank
        J = nk.jac(q_ref)
        acc = np.zeros((0, n))
        rank = 0
        for k, lp in enumerate(nk.kin.loops):
            o, nr = nk.offsets[k], len(lp.rows)
            acc = np.vstack([acc, J[o:o + nr]])
            rk = _rank(np.linalg.svd(acc, compute_uv=False), scale)
            if rk < rank + nr:
                bodies = ", ".join(b for b in lp.bodies)
                loc = where(lp.joint) if where else f"joint `{lp.name}`"
                raise ModelError(
                    f"{loc}: over-constrained: the loop "
                    f"closed by joint `{lp.name}` (bodies {bodies}) repeats "
                    f"{rank + nr - rk} constraint(s) of the joints before it (Grübler count "
                    f"{grubler}, but the mechanism has {n - r} degree(s) of freedom at the "
                    f"assembled configuration); remove a joint of that loop, or turn a revolute "
                    f"joint of it into a prismatic one")
            rank = rk
    dof = n - r
    if dof <= 0:
        raise ModelError(
            f"{label}: the mechanism cannot move: Grübler count {grubler}, {dof} degrees of "
            f"freedom at the assembled configuration (a structure, not a mechanism); remove a "
            f"joint")
    pref = list(dict.fromkeys([*forced, *preference, *range(n)]))
    forced = [int(f) for f in forced]

    best = None
    notes = []
    tried = 0
    for combo in itertools.combinations(pref, dof):
        if not all(f in combo for f in forced):
            continue
        dep = [i for i in range(n) if i not in combo]
        svd = nk.singular_values(q_ref, dep)
        if _ratio(svd) < SINGULAR * 10:
            continue
        tried += 1
        score, reason = _sweep_score(nk, q_ref, combo, dep, sweep_n)
        label = ", ".join(names[i] for i in combo)
        if reason is None:
            return CoordinateChoice(tuple(names[i] for i in combo), tuple(names[i] for i in dep),
                                    dof, grubler, score, tuple(notes))
        notes.append(f"independent ({label}) rejected: {reason}")
        if best is None or score > best[0]:
            best = (score, combo, dep)
        if tried >= 40:
            break
    if best is None:
        raise ModelError(
            f"{label}: no choice of {dof} independent coordinate(s) leaves the loops solvable at the "
            f"assembled configuration (Grübler count {grubler}); check the joints of the loops "
            f"{', '.join(lp.name for lp in nk.kin.loops)}")
    score, combo, dep = best
    notes.append("no choice stays regular along full revolutions; kept the best conditioned one "
                 f"({', '.join(names[i] for i in combo)})")
    return CoordinateChoice(tuple(names[i] for i in combo), tuple(names[i] for i in dep), dof,
                            grubler, score, tuple(notes))


def _sweep_score(nk, q_ref, combo, dep, n):
    """Worst conditioning of ``J_D`` along full revolutions of the angles in `combo`."""
    names = [c.name for c in nk.kin.coordinates]
    worst = 1.0
    for c in combo:
        if nk.kin.coordinates[c].kind != "theta":
            continue
        held = [i for i in combo if i != c]
        for span in (2 * math.pi, -2 * math.pi):
            sw = nk.sweep(q_ref, c, held, n=n, span=span)
            for q in sw.q:
                full = nk.singular_values(q)
                if _ratio(full, nk.n_rows) < REGULAR:
                    continue  # the mechanism itself is singular here
                worst = min(worst, _ratio(nk.singular_values(q, dep)))
            if sw.complete:
                break
            qlim = sw.q[-1]
            full = nk.singular_values(qlim)
            if _ratio(full, nk.n_rows) >= REGULAR:
                return worst * 0.0, (f"`{names[c]}` cannot turn a full revolution: the "
                                     f"dependent coordinates lock at {names[c]} = "
                                     f"{sw.limit:.6g} rad, a regular configuration of the "
                                     f"mechanism")
    if worst < SINGULAR:
        return worst, f"the dependent block is singular along the sweep (conditioning {worst:.2g})"
    return worst, None


# ---------------------------------------------------------------------- symbolic solves
def block_cramer(A: sp.Matrix, b: sp.Matrix, what: str = "system"):
    """Solve ``A x = b`` symbolically by block-triangular Cramer's rule.

    The structure of `A` is permuted to block lower-triangular form (a perfect
    matching of rows to columns, then the strongly connected components of the
    dependency graph); each diagonal block is solved by fraction-free Cramer's
    rule in order. The denominators are the blocks' determinants, whose product
    is ``det A``: nothing else can vanish.
    """
    n = A.shape[0]
    if n == 0:
        return sp.zeros(0, 1)
    pattern = np.array([[1 if A[i, j] != 0 else 0 for j in range(n)] for i in range(n)])
    # the matching decides the order of the columns in each block (the form of the
    # solution), and is the one scipy.sparse.csgraph found here before (no scipy: its
    # import took longer than the solve)
    match = bipartite_matching([np.flatnonzero(pattern[i]).tolist() for i in range(n)], n)
    if any(c < 0 for c in match):
        raise ModelError(f"{what}: structurally singular (no perfect matching)")
    col_of = {i: int(match[i]) for i in range(n)}
    row_of_col = {c: r for r, c in col_of.items()}
    # row i needs row k when A[i, col_of[k]] != 0
    adj = np.zeros((n, n), dtype=int)
    dep = DiGraph(range(n))
    for i in range(n):
        for j in range(n):
            if pattern[i, j] and row_of_col[j] != i:
                adj[i, row_of_col[j]] = 1
                dep.add_edge(i, row_of_col[j])
    # the blocks (strongly connected rows); the solution does not depend on their numbering
    labels = [0] * n
    ncomp = 0
    for ncomp, comp in enumerate(dep.strongly_connected_components(), start=1):
        for i in comp:
            labels[i] = ncomp - 1
    comp_rows = {c: [i for i in range(n) if labels[i] == c] for c in range(ncomp)}
    deps = {c: set() for c in range(ncomp)}
    for i in range(n):
        for k in range(n):
            if adj[i, k] and labels[i] != labels[k]:
                deps[labels[i]].add(labels[k])
    order, done = [], set()

    def visit(c):
        if c in done:
            return
        done.add(c)
        for d in sorted(deps[c]):
            visit(d)
        order.append(c)

    for c in range(ncomp):
        visit(c)
    x = [None] * n
    for c in order:
        rows = comp_rows[c]
        cols = [col_of[r] for r in rows]
        rhs = []
        for r in rows:
            v = b[r]
            for j in range(n):
                if j not in cols and pattern[r, j]:
                    v = v - A[r, j] * x[j]
            rhs.append(v)
        blk = sp.Matrix([[A[r, j] for j in cols] for r in rows])
        if len(rows) == 1:
            sol = [rhs[0] / blk[0, 0]]
        else:
            det = blk.det(method="bareiss")
            if det == 0:
                raise ModelError(f"{what}: a block of the system is singular")
            adj_b = blk.adjugate(method="bareiss")
            sol = [sum(adj_b[i, k] * rhs[k] for k in range(len(rows))) / det
                   for i in range(len(rows))]
        for j, v in zip(cols, sol):
            x[j] = v
    return sp.Matrix(x)
