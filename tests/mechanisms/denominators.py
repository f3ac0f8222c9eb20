"""Every state-dependent denominator of M and F may vanish only where the mechanism is singular.

The check, usable on any mechanism and its derived system:

1. collect the bases of every negative power in ``M`` and ``F`` that depend on states;
2. sweep each independent angle through full revolutions (the other independent coordinates
   held), assembling the mechanism at every step (Newton continuation on its loop constraints);
3. along each sweep, locate the zeros of every denominator (sign changes, refined by brentq,
   and near-zero minima of its magnitude, refined by a bounded minimiser);
4. at each zero, compute the constraint Jacobian ``J = dPhi/dq`` by central finite differences
   of the loop residuals (independently of the bond graph, and of the analytic Jacobian of
   mechanisms.kinematics), and its block ``J_D`` in the dependent coordinates: the zero is
   admissible only if ``J_D`` is singular there (``sigma_min / sigma_max < SINGULAR``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sympy as sp
from scipy.optimize import brentq, minimize_scalar

#: J_D counts as singular below this sigma_min / sigma_max (finite differences resolve ~1e-9)
SINGULAR = 1e-6


def state_denominators(system):
    """Unique bases of negative powers in M and F that depend on states."""
    states = set(system.states)
    out, seen = [], set()

    def walk(e):
        if e in seen:
            return
        seen.add(e)
        if e.is_Pow and e.exp.is_negative and e.base.free_symbols & states:
            if e.base not in out:
                out.append(e.base)
        for a in e.args:
            walk(a)

    for e in list(system.M) + list(system.F):
        walk(e)
    return out


def fd_jacobian(nk, q, h=1e-6):
    """``dPhi/dq`` by central differences of the loop residuals."""
    q = np.asarray(q, dtype=float)
    J = np.zeros((nk.n_rows, nk.n))
    for i in range(nk.n):
        e = np.zeros(nk.n)
        e[i] = h
        J[:, i] = (nk.phi(q + e) - nk.phi(q - e)) / (2 * h)
    return J


def conditioning(nk, q, dep):
    sv = np.linalg.svd(fd_jacobian(nk, q)[:, dep], compute_uv=False)
    return float(sv[-1] / sv[0])


@dataclass
class Zero:
    denominator: str
    coordinate: str
    value: float
    magnitude: float
    conditioning: float


@dataclass
class Report:
    denominators: list
    zeros: list          # every zero found, with the conditioning of J_D there
    bad: list            # zeros at regular configurations
    samples: int
    min_conditioning: float  # smallest conditioning of J_D over all samples
    jumps: list = None       # sign changes across a branch switch (no zero there)


def check(mechanism, system, *, params=None, n=720, revolutions=1, q_ref=None):
    """Run the check; returns a :class:`Report` (``bad`` empty when it holds)."""
    nk = mechanism.numeric(params)
    kin = mechanism.kinematics
    choice = mechanism.coordinate_choice
    idx = kin.coord_index
    dep = [idx[c] for c in choice.dependent]
    ind = [idx[c] for c in choice.independent]
    pv = mechanism.param_values(params)
    dens = state_denominators(system)
    coord_syms = [sp.Symbol(c.name, real=True) for c in kin.coordinates]
    subs = {p: pv[p.name] for p in system.params if p.name in pv}
    funcs = []
    for d in dens:
        dd = d.xreplace(subs)
        extra = dd.free_symbols - set(coord_syms)
        assert not extra, f"denominator {d} depends on {extra}, not only on coordinates"
        funcs.append(sp.lambdify(coord_syms, dd, "numpy"))
    if q_ref is None:
        a = mechanism.assemble(params=params)
        q_ref = np.array([a.coordinates[c.name] for c in kin.coordinates])
    zeros, bad, jumps = [], [], []
    samples = 0
    min_cond = 1.0
    for c in ind:
        if kin.coordinates[c].kind != "theta":
            continue
        held = [i for i in ind if i != c]
        sw = nk.sweep(q_ref, c, held, n=n * revolutions, span=2 * math.pi * revolutions)
        assert sw.complete, f"{kin.coordinates[c].name} did not turn a full revolution"
        samples += len(sw.values)
        for q in sw.q[:: max(1, n // 72)]:
            min_cond = min(min_cond, conditioning(nk, q, dep))
        free = [i for i in range(nk.n) if i not in held and i != c]

        def config(s, k0, sw=sw, c=c, free=free):
            """Assemble at coordinate value s by continuation from sample k0."""
            q0 = sw.q[k0].copy()
            q1 = q0.copy()
            q1[c] = s
            q1, _, ok = nk.continue_from(q0, q1, free)
            assert ok
            return q1

        for fi, f in enumerate(funcs):
            vals = np.array([f(*q) for q in sw.q], dtype=float)
            scale = np.max(np.abs(vals))
            cands = []
            for k in range(len(vals) - 1):
                if vals[k] == 0 or vals[k] * vals[k + 1] < 0:
                    s = brentq(lambda s, k=k, f=f: f(*config(s, k)), sw.values[k], sw.values[k + 1],
                               xtol=1e-14)
                    cands.append((s, k))
            for k in range(1, len(vals) - 1):
                a = abs(vals[k])
                if a <= abs(vals[k - 1]) and a <= abs(vals[k + 1]) and a < 1e-3 * scale:
                    r = minimize_scalar(lambda s, k=k, f=f: abs(f(*config(s, k))),
                                        bounds=(sw.values[k - 1], sw.values[k + 1]),
                                        method="bounded", options={"xatol": 1e-13})
                    if r.fun < 1e-8 * scale:
                        cands.append((r.x, k))
            for s, k in cands:
                q = config(s, k)
                z = Zero(str(dens[fi]), kin.coordinates[c].name, float(s),
                         float(abs(f(*q)) / scale), conditioning(nk, q, dep))
                if z.magnitude > 1e-6:
                    # a sign change without a zero: the sweep jumped between assembly branches
                    # (at a change point, where J_D is singular); not a zero of the denominator
                    jumps.append(z)
                    continue
                zeros.append(z)
                if z.conditioning >= SINGULAR:
                    bad.append(z)
    return Report([str(d) for d in dens], zeros, bad, samples, min_cond, jumps)
