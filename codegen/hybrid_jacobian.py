"""The Jacobian of a hybrid run's stride (return map): variational equations and saltation.

For a stride from the section to its next crossing, ``Phi = dX_next/dX`` is built
segment by segment along the orbit:

- in each mode the variational system ``Phi' = J_x Phi + J_p Pi`` is integrated with
  the state (the compiled ``var`` kernel of :mod:`codegen.derivatives`, error
  controlled with it); ``Pi = dp/dX`` belongs to the parameters a reset wrote (a
  foot placed where the body was at touchdown), constant within a mode;
- at a transition at ``tau`` with guard ``g`` and reset ``x+ = R(x-, p-)``,
  ``p+ = Q(x-, p-)`` (``f-``, ``f+`` the rates before and after, in their modes)::

      dtau = -(g_x Phi- + g_p Pi-) / (g_x f-)
      Phi+ = R_x Phi- + R_p Pi- + (R_x f- - f+) dtau
      Pi+  = Q_x (Phi- + f- dtau) + Q_p Pi-

  (the saltation matrix); ``g_x``, ``g_p`` from the compiled events Jacobian
  (``jac_ev``), ``R_x, R_p, Q_x, Q_p`` by central differences of the compiled reset
  kernel (algebraic maps evaluated once per transition; a step of 1e-6 relative
  gives them to about 1e-10);
- at the section crossing at ``T`` (guard ``s``): ``Phi = (I - f s_x / (s_x f)) Phi(T)
  - f (s_p Pi) / (s_x f)``, the derivative of the state where the crossing moves.

:func:`stride_jacobian` has the shape of the ``jacobian`` callable of
:class:`gaits.ReturnMap`: ``(X_next, Phi, period, status)``.
"""

from __future__ import annotations

import ctypes

import numpy as np

from . import _abi, _run
from .errors import CodegenError
from .status import Status

__all__ = ["stride_jacobian", "StrideJacobian"]

# the reset kernel, its arrays passed as addresses (``ndarray.ctypes.data``: a pointer object
# per argument costs more than the kernel)
_RESET = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_long, ctypes.c_double,
                          *(ctypes.c_void_p,) * 4)


class StrideJacobian:
    """``jacobian(X, P) -> (X_next, Phi, period, status)`` of a compiled hybrid's strides.

    Parameters
    ----------
    hybrid : CompiledHybrid
    derivs_var : CompiledDerivatives
        With the ``var`` kernel (``sens_params``: the parameters the resets write).
    derivs_ev : CompiledDerivatives
        With ``jac_ev`` and ``jac`` (the rates' Jacobian is not needed, only ``f``).
    section : str, optional
        Default: the hybrid's.
    t_max, rtol, atol, method, max_steps
        As :meth:`CompiledHybrid.strides`.
    """

    def __init__(self, hybrid, derivs_var, derivs_ev, *, section=None, t_max=None, rtol=1e-9,
                 atol=1e-12, method="dopri5", max_steps=1_000_000, reset_step=1e-6):
        self.ch = hybrid
        self.cm = hybrid.model
        self.dv = derivs_var
        self.de = derivs_ev
        self.section = hybrid.section if section is None else section
        if self.section is None:
            raise CodegenError("a stride needs a section event; give `section`")
        self.t_max = float(hybrid.hybrid.t_max if t_max is None else t_max)
        self.rtol, self.atol, self.method, self.max_steps = rtol, atol, method, max_steps
        self.reset_step = reset_step
        self.tables = hybrid.tables(self.section)
        self.sec = self.cm._all_events.index(self.section)
        if any(int(t) == self.sec for t in self.tables.trans[:, _abi.T_EVENT]):
            raise CodegenError(f"section {self.section!r} is also a guard; take a section "
                               "inside a mode (an apex)")
        self.sel = list(derivs_var.sens_params)
        addr = hybrid._reset_address()
        self._reset = _RESET(addr) if addr else None

    # -- pieces -----------------------------------------------------------------------------
    def _segment(self, mode, t0, z0, pe, u):
        cm, tb = self.cm, self.tables
        n = cm.n_states
        term = tb.ev_cfg[mode, _abi.EV_TERMINAL].copy()
        dirs = tb.ev_cfg[mode, _abi.EV_DIRECTION].copy()
        act = tb.ev_cfg[mode, _abi.EV_ACTIVE].copy()
        term[self.sec] = 0
        act[self.sec] = 1  # counted by the driver after the start (a stride starts on it)
        ut, uv = cm._u_table(u)
        kern = cm._kern_for(False, True).copy()
        kern[_abi.K_RHS] = self.dv.address("var")
        kern[_abi.K_JAC] = 0
        te = np.array([t0, t0 + self.t_max])
        atol = np.full(n * (1 + n), self.atol)
        r = _run.execute(kern, z0, pe, te, ut, uv, atol, self.rtol,
                         _abi_method(self.method), self.max_steps, np.inf, 0.0,
                         _run.plain_tables(term, dirs, act, pe.shape[0]), want_y=False,
                         n_outputs=0, dense=False, section=self.sec, strides=1, max_events=64,
                         max_transitions=1, max_sections=1)
        info = r["info"]
        st = int(info[_abi.I_STATUS])
        nev = int(info[_abi.I_NEVENTS])
        k = int(r["elog"][min(nev, 64) - 1, 1]) if nev else -1
        if st == int(Status.STRIDES):
            st, k = int(Status.EVENT), self.sec
        return st, float(r["finfo"][_abi.FI_T]), r["xf"].copy(), k

    def _reset_map(self, j, t, x, p, u):
        n, n_p = self.cm.n_states, max(self.cm.n_params, 1)
        out = np.zeros(n + n_p + self.tables.reset_work)
        xx = np.ascontiguousarray(x, dtype=float)
        pp = np.ascontiguousarray(p, dtype=float)
        uu = np.ascontiguousarray(u, dtype=float)
        st = self._reset(j, t, xx.ctypes.data, uu.ctypes.data, pp.ctypes.data, out.ctypes.data)
        return st, out[:n].copy(), out[n:n + n_p].copy()

    def _reset_jacobian(self, j, t, x, p, u):
        """``(R_x, R_p, Q_x, Q_p)`` by central differences of the reset kernel. The columns of
        ``R_p`` and ``Q_p`` are those of the parameters a reset writes (``sel``), the only
        rows of ``Pi`` that are not zero; the others are left 0."""
        n, n_p = self.cm.n_states, max(self.cm.n_params, 1)
        cols = [("x", c) for c in range(n)] + [("p", c) for c in self.sel]
        k = len(cols)
        # every perturbed point in one pair of arrays, the kernel called on each row
        Xs = np.repeat(np.ascontiguousarray(x, dtype=float)[None], 2 * k, axis=0)
        Ps = np.repeat(np.ascontiguousarray(p, dtype=float)[None], 2 * k, axis=0)
        H = np.empty(k)
        for i, (kind, c) in enumerate(cols):
            v = x[c] if kind == "x" else p[c]
            H[i] = self.reset_step * max(1.0, abs(v))
            A = Xs if kind == "x" else Ps
            A[2 * i, c] += H[i]
            A[2 * i + 1, c] -= H[i]
        w = n + n_p + self.tables.reset_work
        out = np.zeros((2 * k, w))
        uu = np.ascontiguousarray(u, dtype=float)
        ua = uu.ctypes.data
        xa, pa, oa = Xs.ctypes.data, Ps.ctypes.data, out.ctypes.data
        sx, sp_, so = Xs.strides[0], Ps.strides[0], out.strides[0]
        for r in range(2 * k):
            self._reset(j, t, xa + r * sx, ua, pa + r * sp_, oa + r * so)
        D = (out[0::2] - out[1::2]) / (2 * H[:, None])  # (k, w)
        Rx, Qx = np.zeros((n, n)), np.zeros((n_p, n))
        Rp, Qp = np.zeros((n, n_p)), np.zeros((n_p, n_p))
        Rx[:, :] = D[:n, :n].T
        Qx[:, :] = D[:n, n:n + n_p].T
        for i, c in enumerate(self.sel):
            Rp[:, c] = D[n + i, :n]
            Qp[:, c] = D[n + i, n:n + n_p]
        return Rx, Rp, Qx, Qp

    def _guard(self, k, t, x, p, u):
        gx, _gu, gp = self.de.events_jacobian(t, x, p, u)
        return gx[k], gp[k]

    # -- one stride -------------------------------------------------------------------------
    def one(self, x0, p0, u=None):
        """``(X_next, Phi, period, status)`` of one stride from `x0` with parameters `p0`."""
        cm, tb = self.cm, self.tables
        n = cm.n_states
        n_p = max(cm.n_params, 1)
        uvec = np.zeros(max(cm.n_inputs, 1))
        mode = int(tb.mode0)
        p = np.array(p0, dtype=float).reshape(-1)[:n_p].copy()
        _apply_mode(tb, mode, p)
        x = np.array(x0, dtype=float)
        Phi = np.eye(n)
        Pi = np.zeros((n_p, n))  # dp/dx0 of every parameter (only resets make it nonzero)
        t = 0.0
        for _ in range(256):
            pe = np.concatenate([p, Pi[self.sel].ravel()]) if self.sel else p.copy()
            z0 = np.concatenate([x, Phi.ravel()])
            st, t_end, z, k = self._segment(mode, t, z0, pe, u)
            x, Phi = z[:n], z[n:].reshape(n, n)
            if st != int(Status.EVENT):
                return x, Phi, t_end, st if st < 0 else int(Status.STRIDES_INCOMPLETE)
            f = cm.rhs(t_end, x, p, u)
            if k == self.sec:
                gx, gp = self._guard(k, t_end, x, p, u)
                denom = float(gx @ f)
                row = (gx @ Phi + gp @ Pi) / denom
                return x, Phi - np.outer(f, row), t_end, int(Status.STRIDES)
            tr = [j for j in range(tb.trans.shape[0])
                  if tb.trans[j, _abi.T_SOURCE] == mode and tb.trans[j, _abi.T_EVENT] == k]
            if not tr:
                return x, Phi, t_end, int(Status.EVENT)
            j = tr[0]
            gx, gp = self._guard(k, t_end, x, p, u)
            dtau = -(gx @ Phi + gp @ Pi) / float(gx @ f)  # (n,)
            r = int(tb.trans[j, _abi.T_RESET])
            if r >= 0:
                st, xn, pn = self._reset_map(r, t_end, x, p, uvec)
                if st != _abi.RESET_OK:
                    return x, Phi, t_end, int(Status.SINGULAR_IMPACT)
                Rx, Rp, Qx, Qp = self._reset_jacobian(r, t_end, x, p, uvec)
            else:
                xn, pn = x.copy(), p.copy()
                Rx, Rp = np.eye(n), np.zeros((n, n_p))
                Qx, Qp = np.zeros((n_p, n)), np.eye(n_p)
            mode = int(tb.trans[j, _abi.T_TARGET])
            _apply_mode(tb, mode, pn)
            fn = cm.rhs(t_end, xn, pn, u)
            fixed = ~np.isnan(tb.mode_p[mode])  # a mode's own values do not move
            Phi_new = Rx @ Phi + Rp @ Pi + np.outer(Rx @ f - fn, dtau)
            Pi = Qx @ (Phi + np.outer(f, dtau)) + Qp @ Pi
            Pi[fixed] = 0.0
            Phi, x, p, t = Phi_new, xn, pn, t_end
        return x, Phi, t, int(Status.ZENO)

    def __call__(self, X, P):
        X = np.atleast_2d(np.asarray(X, dtype=float))
        P = np.atleast_2d(np.asarray(P, dtype=float))
        B = X.shape[0]
        if P.shape[0] == 1:
            P = np.repeat(P, B, axis=0)
        n = self.cm.n_states
        Xn, Phis = np.full((B, n), np.nan), np.full((B, n, n), np.nan)
        per, st = np.full(B, np.nan), np.zeros(B, dtype=np.int64)
        for b in range(B):
            xn, Phi, t, s = self.one(X[b], P[b])
            st[b] = 0 if s == int(Status.STRIDES) else s
            if st[b] == 0:
                Xn[b], Phis[b], per[b] = xn, Phi, t
        return Xn, Phis, per, st


def _apply_mode(tables, mode, p):
    v = tables.mode_p[mode, :p.shape[0]]
    set_ = ~np.isnan(v)
    p[set_] = v[set_]


def _abi_method(method):
    from ._checks import METHODS

    m = METHODS.get(method)
    if m is None:
        raise CodegenError(f"unknown `method` {method!r}")
    return m


def stride_jacobian(hybrid, system, *, events=None, section=None, **kwargs) -> StrideJacobian:
    """The ``jacobian(X, P)`` callable of `hybrid`'s strides (kernels compiled from `system`).

    Parameters
    ----------
    hybrid : CompiledHybrid
    system : bondgraph.system.DerivedSystem
        The model's equations (the derivative kernels are generated once, then cached).
    events : as :func:`codegen.compile_model`
        The events the model was compiled with.
    section, t_max, rtol, atol, method, max_steps
        See :class:`StrideJacobian`.
    """
    from .derivatives import compile_derivatives

    cm = hybrid.model
    written = sorted({k for tr in hybrid.hybrid.transitions for k in (tr.reset or {})
                      if k in cm.param_index}, key=cm.param_index.get)
    dv = compile_derivatives(system, cm, ("var",), events=events, sens_params=written or ())
    de = compile_derivatives(system, cm, ("jac_ev",), events=events)
    return StrideJacobian(hybrid, dv, de, section=section, **kwargs)
