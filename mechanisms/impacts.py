"""Plastic impacts of a mechanism: the velocity jump from its mass matrix and a contact Jacobian.

A point of a mechanism strikes a ground line and sticks (a perfectly inelastic, no-slip
collision; or, with ``friction="frictionless"``, it may slide along the line). With
generalised velocities ``v`` in which the point is free, the velocities just after the
impact solve one linear system::

    M(q) (v+ - v-) = J(q)^T Lambda,       J(q) v+ = 0

``M`` the mechanism's mass matrix (``sum m_b J_b^T J_b + I_b e_b e_b^T`` over its bodies,
``J_b`` the Jacobian of body ``b``'s centre of mass, ``e_b`` its angle's row), ``J`` the
Jacobian of the striking point along the line's normal (and tangent), ``Lambda`` the
impulse. The point must be free in ``v``: on a floating base it is; for a point of a chain
pinned to the ground (a walker's swing foot), the pin given as ``release`` is freed for the
impact: its displacement ``(X, Y)`` joins ``v`` (zero before the impact: the pin held),
every body beyond the pin moves with it, and its velocity after the impact is the trailing
foot's (it must leave the line: a checked unknown). The result is a
:class:`bondgraph.model.LinearReset` whose unknowns are the rate states after the impact
(then the auxiliary ``<p>_release_vx``, ``<p>_release_vy``, ``<p>_impulse_n``,
``<p>_impulse_t``, ``<p>_release_vn``), with the normal impulse and the trailing foot's
normal speed ``nonnegative``. The kinetic energy lost,
``1/2 (v- - v+)^T M (v- - v+)``, is never negative.

Open chains only (every coordinate independent): a mechanism with closed loops is refused.
"""

from __future__ import annotations

import re

import sympy as sp

from bondgraph.errors import ModelError
from bondgraph.expressions import contract_str
from bondgraph.model import LinearReset

__all__ = ["plastic_impact", "impact_matrices", "FRICTIONS"]

FRICTIONS = ("stick", "frictionless")


def _mass(mech, b):
    m = b.mass
    return sp.Symbol(m if isinstance(m, str) and m in mech.parameters else f"{b.name}_m",
                     real=True)


def _inertia(mech, b):
    J = b.inertia
    return sp.Symbol(J if isinstance(J, str) and J in mech.parameters else f"{b.name}_J",
                     real=True)


def _subtree(kin, top) -> set:
    """The bodies at or beyond `top` in the kinematic tree."""
    out, grew = {top}, True
    while grew:
        grew = False
        for body, (_i, parent, _pp, _own) in kin.parent_edge.items():
            if parent in out and body not in out:
                out.add(body)
                grew = True
    return out


def prefix_of(name: str) -> str:
    """An identifier from a transition name (``heel-strike`` -> ``heel_strike``)."""
    p = re.sub(r"\W", "_", name).strip("_") or "impact"
    return p if not p[0].isdigit() else f"t_{p}"


def _errors(where, err):
    if err is not None:
        return err
    return lambda f, msg: ModelError(f"{where}{'.' + f if f else ''}: {msg}")


def impact_matrices(mech, point: str, *, release: str | None = None, slope=0.0,
                    friction: str = "stick", where: str = "impact", err=None):
    """The pieces of the impact law as sympy matrices in the mechanism's coordinates.

    Returns
    -------
    dict
        ``v`` (symbols: ``X, Y`` of the released pin first, then the coordinates),
        ``rates`` (the rate state of each coordinate), ``M`` (n x n), ``Jn`` and ``Jt``
        (1 x n), ``n`` (the line's normal), ``released`` (bool).
    """
    err = _errors(where, err)
    kin = mech.kinematics
    if kin.loops:
        raise err("", "plastic impacts are derived for open chains; this mechanism has closed "
                  f"loop(s) {[lp.name for lp in kin.loops]}")
    if friction not in FRICTIONS:
        raise err("friction", f"`friction` must be one of {', '.join(FRICTIONS)}, got "
                  f"{friction!r}")
    try:
        body, pname = mech._ref(point, "point", ground=False)
    except ModelError as e:
        raise err("point", str(e).split("`: ", 1)[-1]) from None
    pn = mech._param_names()
    try:
        s = mech._parse(slope, pn, "slope")
    except ModelError as e:
        raise err("slope", str(e).split("`: ", 1)[-1]) from None
    coords = [kin.symbols[c.name] for c in kin.coordinates]
    shift = set()
    X, Y = sp.Symbol("impact_X", real=True), sp.Symbol("impact_Y", real=True)
    if release is not None:
        if release not in mech._joint_index:
            raise err("release", f"no joint {release!r}; joints: {', '.join(mech.joint_names)}")
        i = mech._joint_index[release]
        j = mech.joints[i]
        a, b = j.a.split(".")[0], j.b.split(".")[0]
        if j.type != "revolute" or "ground" not in (a, b):
            raise err("release", f"joint {release!r} must be a revolute joint to the ground (the "
                      "pin the impact frees)")
        top = b if a == "ground" else a
        shift = _subtree(kin, top)
        if body not in shift:
            raise err("point", f"the striking point {point!r} does not move with the released "
                      f"pin {release!r}")
        v = [X, Y, *coords]
    else:
        v = list(coords)
    n = len(v)

    def pos(p, bname):
        if bname in shift:
            return p[0] + X, p[1] + Y
        return p

    M = sp.zeros(n, n)
    for b in mech.bodies:
        c = sp.Matrix(pos(kin.com(b.name), b.name))
        Jb = c.jacobian(v)
        M += _mass(mech, b) * (Jb.T * Jb)
        if b.rotates:
            e = sp.Matrix([[sp.diff(kin.angle(b.name), x) for x in v]])
            M += _inertia(mech, b) * (e.T * e)
    P = sp.Matrix(pos(kin.point(body, pname), body))
    JP = P.jacobian(v)
    nv = sp.Matrix([[sp.sin(s), sp.cos(s)]])
    tv = sp.Matrix([[sp.cos(s), -sp.sin(s)]])
    if not any(JP[:, k] != sp.zeros(2, 1) for k in range(n)):
        raise err("point", f"the point {point!r} cannot move in these coordinates (it is "
                  "pinned); name the pin to free with `release`")
    rates = [c.rate for c in kin.coordinates]
    return dict(v=v, rates=rates, M=M.applyfunc(sp.expand), Jn=nv * JP, Jt=tv * JP,
                n=(sp.sin(s), sp.cos(s)), released=release is not None)


def plastic_impact(mech, point: str, *, name: str, release: str | None = None, slope=0.0,
                   friction: str = "stick", where: str = "impact", err=None) -> LinearReset:
    """The :class:`LinearReset` of a plastic impact of `point` (see the module docstring).

    Parameters
    ----------
    mech : Mechanism
    point : str
        ``"body.P"``, the striking point.
    name : str
        The transition's name (its auxiliary unknowns are ``<prefix>_...``).
    release : str, optional
        A revolute joint to the ground freed for the impact (the trailing foot's pin).
    slope : number or str
        The ground line's angle (rad, descending in +x): normal ``(sin s, cos s)``.
    friction : {"stick", "frictionless"}
        ``stick``: the point stops; ``frictionless``: only its normal velocity does.
    """
    parts = impact_matrices(mech, point, release=release, slope=slope, friction=friction,
                            where=where, err=err)
    v, M, Jn, Jt = parts["v"], parts["M"], parts["Jn"], parts["Jt"]
    released = parts["released"]
    pre = prefix_of(name)
    n_c = len(mech.kinematics.coordinates)
    rate_syms = [sp.Symbol(r, real=True) for r in parts["rates"]]
    vminus = ([sp.S(0), sp.S(0)] if released else []) + rate_syms
    rows = [Jn] + ([Jt] if friction == "stick" else [])
    k = len(rows)
    n = len(v)
    extra = 1 if released else 0
    size = n + k + extra
    A = sp.zeros(size, size)
    A[:n, :n] = M
    for r, J in enumerate(rows):
        A[:n, n + r] = -J.T
        A[n + r, :n] = J
    bvec = sp.zeros(size, 1)
    bvec[:n, 0] = M * sp.Matrix(vminus)
    unknowns = ([f"{pre}_release_vx", f"{pre}_release_vy"] if released else [])
    unknowns += list(parts["rates"]) + [f"{pre}_impulse_n"]
    if friction == "stick":
        unknowns.append(f"{pre}_impulse_t")
    nonneg = [f"{pre}_impulse_n"]
    if released:  # the trailing foot's normal speed after the impact: it must leave
        nx, ny = parts["n"]
        A[size - 1, 0], A[size - 1, 1], A[size - 1, size - 1] = -nx, -ny, 1
        unknowns.append(f"{pre}_release_vn")
        nonneg.append(f"{pre}_release_vn")
    assert len(unknowns) == size and n_c + (2 if released else 0) == n
    # the coordinates' own symbols are the derived system's coordinate states
    text = tuple(tuple(contract_str(sp.simplify(A[i, j]) if A[i, j].is_number else A[i, j])
                       for j in range(size)) for i in range(size))
    btext = tuple(contract_str(bvec[i, 0]) for i in range(size))
    return LinearReset(unknowns=tuple(unknowns), A=text, b=btext, nonnegative=tuple(nonneg),
                       doc=f"plastic impact of {point} ({friction})")
