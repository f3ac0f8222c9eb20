"""Independent references for the mechanism examples (no bondgraph, codegen, leg_models, bondleg).

Closed-form kinematics (circle intersections, as one draws a linkage with a compass) and a
minimal-coordinate Lagrangian in the crank angle ``phi`` of each 1-DOF mechanism::

    T = 1/2 M(phi) phi'^2,   M(phi) = sum_b m_b |dc_b/dphi|^2 + J_b (dtheta_b/dphi)^2
    V = sum_b m_b g y_b(phi)
    M(phi) phi'' + 1/2 M'(phi) phi'^2 + V'(phi) = Q(phi, phi')

with ``Q`` the generalised force of the motor (and of viscous friction). Derivatives are taken by
sympy from the closed forms; the ODE is integrated by scipy's solve_ivp (DOP853, rtol 1e-12).
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

PHI = sp.Symbol("phi", real=True)
PHID = sp.Symbol("phid", real=True)


def circle_meet(P, rP, Q, rQ, left, lib=sp):
    """The intersection of the circles (P, rP) and (Q, rQ) left (or right) of the line P -> Q."""
    dx, dy = Q[0] - P[0], Q[1] - P[1]
    D2 = dx**2 + dy**2
    D = lib.sqrt(D2)
    a = (rP**2 - rQ**2 + D2) / (2 * D)
    h = lib.sqrt(rP**2 - a**2)
    ux, uy = dx / D, dy / D
    s = 1 if left else -1
    return (P[0] + a * ux - s * h * uy, P[1] + a * uy + s * h * ux)


def third_vertex(P, Q, rP, rQ, left, lib=sp):
    """The third vertex of a triangle on P -> Q with sides rP (from P) and rQ (from Q)."""
    return circle_meet(P, rP, Q, rQ, left, lib)


# ---------------------------------------------------------------------- closed-form kinematics
def fourbar_points(phi, A, D, lc, lk, lr, lib=sp, up=True):
    """Crank pin B and coupler-rocker joint C of a four-bar (elbow-up: C left of B -> D)."""
    B = (A[0] + lc * lib.cos(phi), A[1] + lc * lib.sin(phi))
    C = circle_meet(B, lk, D, lr, up, lib)
    return B, C


def fourbar_bodies(A, D, lc, lk, lr, mc, mk, mr):
    """``[(m, J, x, y, theta)]`` of crank, coupler and rocker (slender bars) as functions of PHI."""
    B, C = fourbar_points(PHI, A, D, lc, lk, lr)
    th_c = PHI
    th_k = sp.atan2(C[1] - B[1], C[0] - B[0])
    th_r = sp.atan2(C[1] - D[1], C[0] - D[0])
    return [
        (mc, mc * lc**2 / 12, (A[0] + B[0]) / 2, (A[1] + B[1]) / 2, th_c),
        (mk, mk * lk**2 / 12, (B[0] + C[0]) / 2, (B[1] + C[1]) / 2, th_k),
        (mr, mr * lr**2 / 12, (D[0] + C[0]) / 2, (D[1] + C[1]) / 2, th_r),
    ], dict(coupler=th_k, rocker=th_r)


def slider_crank_bodies(r, L, e, mc, mr, mp):
    """Crank OA, rod AB, piston B on the line y = e (B to the right of A)."""
    Ax, Ay = r * sp.cos(PHI), r * sp.sin(PHI)
    xB = Ax + sp.sqrt(L**2 - (e - Ay) ** 2)
    th_rod = sp.atan2(e - Ay, xB - Ax)
    return [
        (mc, mc * r**2 / 12, Ax / 2, Ay / 2, PHI),
        (mr, mr * L**2 / 12, (Ax + xB) / 2, (Ay + e) / 2, th_rod),
        (mp, 0, xB, sp.S(e), sp.S(0)),
    ], dict(rod=th_rod, piston_x=xB)


JANSEN_CM = dict(a=38.0, b=41.5, c=39.3, d=40.1, e=55.8, f=39.4, g=36.7, h=65.7, i=49.0,
                 j=50.0, k=61.9, l=7.8, m=15.0)


def jansen_points(phi, L, lib=sp):
    """Jansen's leg by compass construction (lengths `L` in metres, keys a..m).

    Crank axle Z = (0, 0), fixed pivot Y = (-a, -l), crank pin X; W: |XW| = j, |YW| = b, above;
    V: |XV| = k, |YV| = c, below; U: |YU| = d, |WU| = e, left of Y -> W; T: |UT| = f, |VT| = g,
    right of U -> V; the foot S: |VS| = i, |TS| = h, left of V -> T.
    """
    Y = (-L["a"], -L["l"])
    X = (L["m"] * lib.cos(phi), L["m"] * lib.sin(phi))
    if lib is np:
        Y = (np.full_like(X[0], Y[0]), np.full_like(X[0], Y[1]))
    W = circle_meet(X, L["j"], Y, L["b"], False, lib)
    V = circle_meet(X, L["k"], Y, L["c"], True, lib)
    U = third_vertex(Y, W, L["d"], L["e"], True, lib)
    T = circle_meet(U, L["f"], V, L["g"], False, lib)
    S = third_vertex(V, T, L["i"], L["h"], True, lib)
    return dict(Z=(0, 0), Y=Y, X=X, W=W, V=V, U=U, T=T, S=S)


def jansen_bodies(L, rho, phi=PHI, lib=sp):
    """Bodies ``[(m, J, x, y, theta)]`` of the Jansen leg with the masses of jansen.toml.

    Bars are slender (``m = rho L``); the triangles are uniform plates of mass rho times
    their perimeter, ``J = m (s1^2 + s2^2 + s3^2) / 36`` about the centroid.
    """
    P = jansen_points(phi, L, lib)

    def ang(a, b):
        return lib.atan2(P[b][1] - P[a][1], P[b][0] - P[a][0])

    def bar(a, b, length):
        m = rho * length
        return (m, m * length**2 / 12, (P[a][0] + P[b][0]) / 2, (P[a][1] + P[b][1]) / 2, ang(a, b))

    def plate(a, b, c, s1, s2, s3):
        m = rho * (s1 + s2 + s3)
        cx = (P[a][0] + P[b][0] + P[c][0]) / 3
        cy = (P[a][1] + P[b][1] + P[c][1]) / 3
        return (m, m * (s1**2 + s2**2 + s3**2) / 36, cx, cy, ang(a, b))

    bodies = [
        bar("Z", "X", L["m"]), bar("X", "W", L["j"]), bar("X", "V", L["k"]),
        bar("Y", "V", L["c"]), bar("U", "T", L["f"]),
        plate("Y", "W", "U", L["b"], L["d"], L["e"]), plate("V", "T", "S", L["g"], L["h"], L["i"]),
    ]
    return bodies, P


# ---------------------------------------------------------------------- dynamics
class OneDofLagrangian:
    """``M(phi) phi'' + 1/2 M'(phi) phi'^2 + V'(phi) = Q(phi, phi')`` from body kinematics."""

    def __init__(self, bodies, g, Q):
        M = sp.S(0)
        V = sp.S(0)
        for m, J, x, y, th in bodies:
            M += m * (sp.diff(x, PHI) ** 2 + sp.diff(y, PHI) ** 2) + J * sp.diff(th, PHI) ** 2
            V += m * g * y
        self._f = sp.lambdify((PHI, PHID), [M, sp.diff(M, PHI), sp.diff(V, PHI), Q], "numpy",
                              cse=True)

    def rhs(self, t, z):
        phi, phid = z
        M, dM, dV, Q = self._f(phi, phid)
        return [phid, (Q - dV - 0.5 * dM * phid**2) / M]

    def solve(self, z0, t_eval, rtol=1e-12, atol=1e-12):
        sol = solve_ivp(self.rhs, (t_eval[0], t_eval[-1]), z0, t_eval=t_eval, method="DOP853",
                        rtol=rtol, atol=atol)
        assert sol.success, sol.message
        return sol.y.T


class Jet:
    """A number with its first and second derivatives along phi (Taylor arithmetic, order 2)."""

    __slots__ = ("v", "d1", "d2")

    def __init__(self, v, d1=0.0, d2=0.0):
        self.v, self.d1, self.d2 = v, d1, d2

    @staticmethod
    def of(x):
        return x if isinstance(x, Jet) else Jet(float(x))

    def __add__(self, o):
        o = Jet.of(o)
        return Jet(self.v + o.v, self.d1 + o.d1, self.d2 + o.d2)

    __radd__ = __add__

    def __neg__(self):
        return Jet(-self.v, -self.d1, -self.d2)

    def __sub__(self, o):
        return self + (-Jet.of(o))

    def __rsub__(self, o):
        return Jet.of(o) - self

    def __mul__(self, o):
        o = Jet.of(o)
        return Jet(self.v * o.v, self.d1 * o.v + self.v * o.d1,
                   self.d2 * o.v + 2 * self.d1 * o.d1 + self.v * o.d2)

    __rmul__ = __mul__

    def __truediv__(self, o):
        o = Jet.of(o)
        c = self.v / o.v
        c1 = (self.d1 - c * o.d1) / o.v
        c2 = (self.d2 - 2 * c1 * o.d1 - c * o.d2) / o.v
        return Jet(c, c1, c2)

    def __rtruediv__(self, o):
        return Jet.of(o) / self

    def __pow__(self, n):
        assert n == 2
        return self * self


class JetLib:
    """sqrt, sin, cos, atan2 on :class:`Jet` (the `lib` argument of the kinematics)."""

    @staticmethod
    def sqrt(a):
        a = Jet.of(a)
        s = math.sqrt(a.v)
        s1 = a.d1 / (2 * s)
        return Jet(s, s1, (a.d2 - 2 * s1 * s1) / (2 * s))

    @staticmethod
    def sin(a):
        return Jet(math.sin(a.v), math.cos(a.v) * a.d1,
                   -math.sin(a.v) * a.d1**2 + math.cos(a.v) * a.d2)

    @staticmethod
    def cos(a):
        return Jet(math.cos(a.v), -math.sin(a.v) * a.d1,
                   -math.cos(a.v) * a.d1**2 - math.sin(a.v) * a.d2)

    @staticmethod
    def atan2(y, x):
        y, x = Jet.of(y), Jet.of(x)
        d = x.v**2 + y.v**2
        n = x.v * y.d1 - y.v * x.d1
        n1 = x.v * y.d2 - y.v * x.d2
        d1 = 2 * (x.v * x.d1 + y.v * y.d1)
        return Jet(math.atan2(y.v, x.v), n / d, (n1 * d - n * d1) / d**2)


class JetLagrangian:
    """The same equation as :class:`OneDofLagrangian`, with derivatives by Taylor arithmetic.

    `bodies(phi, lib)` returns ``[(m, J, x, y, theta)]`` with ``x, y, theta`` built with
    `lib` (sqrt, sin, cos, atan2) from ``phi``; it is called with ``phi`` a :class:`Jet`.
    """

    def __init__(self, bodies, g, Q):
        self.bodies, self.g, self.Q = bodies, g, Q

    def terms(self, phi):
        M = dM = dV = 0.0
        for m, J, x, y, th in self.bodies(Jet(phi, 1.0, 0.0), JetLib):
            x, y, th = Jet.of(x), Jet.of(y), Jet.of(th)
            M += m * (x.d1**2 + y.d1**2) + J * th.d1**2
            dM += 2 * m * (x.d1 * x.d2 + y.d1 * y.d2) + 2 * J * th.d1 * th.d2
            dV += m * self.g * y.d1
        return M, dM, dV

    def rhs(self, t, z):
        phi, phid = z
        M, dM, dV = self.terms(phi)
        return [phid, (self.Q(phi, phid) - dV - 0.5 * dM * phid**2) / M]

    def solve(self, z0, t_eval, rtol=1e-12, atol=1e-12):
        sol = solve_ivp(self.rhs, (t_eval[0], t_eval[-1]), z0, t_eval=t_eval, method="DOP853",
                        rtol=rtol, atol=atol)
        assert sol.success, sol.message
        return sol.y.T


def wrap(a):
    """Angles to (-pi, pi]."""
    return np.angle(np.exp(1j * np.asarray(a)))
