"""The compiled integrators, independent of any model (numba source), part 3 of 3: the driver.

These files are not imported from the package: :mod:`codegen.integrators` joins
``_integrators_core.py``, ``_integrators_steps.py`` and this file into one
module, copies its text into the kernel cache under a content-hashed name and imports it from
there, so numba's disk cache (``cache=True``) sits next to it in a directory
the user owns, and the integrators are compiled once per installation. A model
contributes only its kernels, passed as C function addresses (``kern``)::

    int rhs(double t, const double *x, const double *u, const double *p, double *xdot)
    int outputs(double t, const double *x, const double *u, const double *p, double *y)
    int events(double t, const double *x, const double *u, const double *p, double *g)

each returning 0 or ``1 + i`` when the mass-matrix pivot of state ``i`` is
singular, and a hybrid model's reset kernel (see :mod:`codegen._abi`, which
names every argument, option and slot). An unused kernel's address may be 0.
The call through an address is :func:`codegen._jit.call_kernel`.

Methods (``iopt[O_METHOD]``), each one step function (:mod:`codegen._integrators_steps`)
behind one driver (:func:`drive`):

0. Dormand-Prince 5(4) as scipy's ``RK45``: FSAL, error ``h * E . K``,
   norm ``rms(err / (atol + rtol * max(|y|, |y_new|)))``, step factor
   ``min(10, 0.9 * norm**-1/5)`` on acceptance (at most 1 after a rejection),
   ``max(0.2, 0.9 * norm**-1/5)`` on rejection; initial step as scipy's
   ``select_initial_step``; dense output with the 4th-order interpolant
   ``y(t + s h) = y + h * (K^T P) [s, s^2, s^3, s^4]``.
1. Rosenbrock 2(3) (Shampine & Reichelt 1997, as MATLAB's ode23s): L-stable,
   ``W = I - h d J`` with ``J = df/dx`` from the model's Jacobian kernel
   (``K_JAC``) or else by forward differences (and ``df/dt`` by a forward
   difference unless the system is autonomous), dense output
   ``y(t + s h) = y + h * (s (1 - s) k1 + s (s - 2 d) k2) / (1 - 2 d)``.
2. Radau IIA of order 5 (Hairer & Wanner, *Solving ODEs II*, IV.8; the
   controller of scipy's ``Radau``): the 3-stage collocation method with nodes
   ``c = ((4 - sqrt 6)/10, (4 + sqrt 6)/10, 1)``, L-stable, stiffly accurate.
   The stage increments ``Z`` solve ``Z = h (A (x) I) F(y + Z)`` by simplified
   Newton iterations in the variables ``W = T^-1 Z`` that diagonalise ``A^-1``
   into a real eigenvalue ``gamma`` and a complex pair ``alpha +- i beta``: one
   real LU of ``gamma/h I - J`` and one complex LU of ``(alpha - i beta)/h I - J``
   per step size (kept while the step size is unchanged and Newton converges
   fast), ``J`` from the ``K_JAC`` kernel or by forward differences, recomputed
   only when Newton converges slowly. Error ``(gamma/h I - J)^-1 (f(y) + Z^T e / h)`` (filtered, order 3),
   predictive step-size control (Gustafsson), dense output on the collocation
   polynomial ``y(t + s h) = y + Q [s, s^2, s^3]`` with ``Q = Z^T P``.

Every norm (the error test, the first step's estimate, Radau's Newton test) is taken
over the entries whose absolute tolerance is finite: an infinite ``atol[i]`` means
"not error-controlled" (the sensitivities of :mod:`codegen.sensitivity` with
``error_control="state"``); with every ``atol`` finite the arithmetic is unchanged.

Events ``g_k(t, x) = 0`` are checked after every accepted step with scipy's
sign-change rule and located on the dense interpolant with Brent's method.

Modes. One driver runs every model as a hybrid run: a plain run is one final
mode with no transitions. A mode sets parameters (``mode_p``) and its events
(``ev_cfg``). A terminal event ``k`` in mode ``m`` that is the guard of a
transition ``(m, k, m')`` ends the segment: the reset (``trans[T_RESET]``) is
evaluated at the located event state, writing the run's own copy of ``x`` and
``p``; then ``m'``'s parameter values and events apply, and a new segment
starts at the event time (a fresh start of the method: initial step, Jacobian,
as a separate run from there would). A terminal event that guards nothing ends
the run (``ST_EVENT``). The section event (``O_SECTION``) is counted at every
crossing after the start time (for a guard, with the state after its reset);
with ``O_STRIDES`` = N the run ends at the N-th (``ST_STRIDES``). Transitions in
a row within ``F_ZENO_DT`` (at least 8 ulp of t) of each other end the run
after ``O_MAX_ZENO`` of them (``ST_ZENO``); entering a mode that is not final
and has no outgoing transition ends it (``ST_NO_WAY_OUT``).

Statuses (``info[I_STATUS]``) are those of :mod:`codegen.status`.
"""

import math

import numpy as np

from codegen._abi import (
    EV_ACTIVE,
    EV_DIRECTION,
    EV_TERMINAL,
    F_H_FIRST,
    F_H_MAX,
    F_RTOL,
    F_ZENO_DT,
    FI_H,
    FI_T,
    I_DETAIL,
    I_DETAIL2,
    I_MODE,
    I_NEVENTS,
    I_NJAC,
    I_NOUT,
    I_NREJECT,
    I_NRHS,
    I_NSECTION,
    I_NSTEPS,
    I_NTRANS,
    I_STATUS,
    K_EVENTS,
    K_OUTPUTS,
    K_RESET,
    K_RHS,
    M_FINAL,
    METHOD_DOPRI5,
    METHOD_ROSENBROCK23,
    O_DENSE,
    O_MAX_STEPS,
    O_MAX_ZENO,
    O_METHOD,
    O_MODE0,
    O_RESET_WORK,
    O_SECTION,
    O_STRIDES,
    O_WANT_Y,
    RESET_OK,
    RESET_SIGN,
    RESET_SINGULAR,
    ST_EVENT,
    ST_IMPULSE_SIGN,
    ST_MAX_STEPS,
    ST_NO_WAY_OUT,
    ST_NONFINITE,
    ST_SINGULAR,
    ST_SINGULAR_IMPACT,
    ST_STRIDES,
    ST_STRIDES_INCOMPLETE,
    ST_SUCCESS,
    ST_ZENO,
    T_EVENT,
    T_RESET,
    T_SOURCE,
    T_TARGET,
)
from codegen._integrators_core import (
    dense_eval,
    dense_eval_inline,
    dp_dense_coeffs,
    event_at,
    f_at,
    first_nonfinite,
    interp_u,
    locate_root,
    rms_norm,
    write_outputs,
)
from codegen._integrators_steps import (
    C_KNOT,
    C_NEVENTS,
    C_NFEV,
    C_NJAC,
    C_NOUT,
    C_NREJ,
    C_NSECTION,
    C_NSTEP,
    C_NTRANS,
    N_CNT,
    N_SS,
    N_WORK,
    ORDER_DOPRI5,
    ORDER_RADAU5,
    ORDER_ROSENBROCK23,
    SS_H,
    SS_H_ABS,
    SS_T_NEW,
    W_DC,
    W_F,
    W_F_NEW,
    W_S0,
    W_Y,
    W_Y_NEW,
    W_YE,
    W_YQ,
    W_YT,
    dp_step,
    radau_start,
    radau_step,
    rb_step,
)
from codegen._jit import call_kernel, call_reset, inline_kernel, kernel, leaf_kernel


@leaf_kernel
def initial_step(kern, method, t, tf, h_first, h_max, rtol, atol, y, f, p, ut, uv, hint, u,
                 work, cnt):
    """The first step size of a segment: h_first, else scipy's ``select_initial_step``.

    Returns ``(h_abs, rhs status)``.
    """
    n = y.shape[0]
    span = tf - t
    if h_first > 0.0:
        return min(h_first, span), 0
    if method == METHOD_DOPRI5:
        order = ORDER_DOPRI5
    elif method == METHOD_ROSENBROCK23:
        order = ORDER_ROSENBROCK23
    else:
        order = ORDER_RADAU5
    scale = work[14]
    yt = work[W_YT]
    f_new = work[W_F_NEW]
    err = work[13]
    for i in range(n):
        scale[i] = atol[i] + abs(y[i]) * rtol
    d0 = rms_norm(y, scale)
    d1 = rms_norm(f, scale)
    if d0 < 1e-5 or d1 < 1e-5:
        h0 = 1e-6
    else:
        h0 = 0.01 * d0 / d1
    h0 = min(h0, span)
    for i in range(n):
        yt[i] = y[i] + h0 * f[i]
    st = f_at(kern, t + h0, yt, p, ut, uv, hint, u, f_new)
    cnt[C_NFEV] += 1
    if st != 0:
        return 0.0, st
    for i in range(n):
        err[i] = f_new[i] - f[i]
    d2 = rms_norm(err, scale) / h0
    if not math.isfinite(d2):
        d2 = 1e300
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / (order + 1.0))
    return min(100.0 * h0, h1, span, h_max), 0


@leaf_kernel
def dp_dense_rows(t_eval, j, t_stop, t, h, t_new, work, out_x):
    """Rows j, j + 1, ... of an accepted Dormand-Prince step [t, t_new] up to t_stop into
    out_x (y_new at t_new, else :func:`dense_eval`'s operations on the rows r1..r4 in work);
    returns the next row. For 8 states or more, once per step, four rows at a time (their
    chains overlap: 7.5 against 12 ns a row, 13 states), with LLVM's loop vectorizer on
    (codegen.prebuild.VECTORIZED)."""
    n_t = t_eval.shape[0]
    n = work.shape[1]
    y = work[W_Y]
    y_new = work[W_Y_NEW]
    c0 = work[W_DC]
    c1 = work[W_DC + 1]
    c2 = work[W_DC + 2]
    c3 = work[W_DC + 3]
    while j + 3 < n_t and t_eval[j + 3] < t_new and t_eval[j + 3] <= t_stop:
        sa = (t_eval[j] - t) / h
        sb = (t_eval[j + 1] - t) / h
        sc = (t_eval[j + 2] - t) / h
        sd = (t_eval[j + 3] - t) / h
        ua = 1.0 - sa
        ub = 1.0 - sb
        uc = 1.0 - sc
        ud = 1.0 - sd
        xa = out_x[j]
        xb = out_x[j + 1]
        xc = out_x[j + 2]
        xd = out_x[j + 3]
        for i in range(n):
            a0 = c0[i]
            a1 = c1[i]
            a2 = c2[i]
            a3 = c3[i]
            yi = y[i]
            xa[i] = yi + sa * (a0 + ua * (a1 + sa * (a2 + ua * a3)))
            xb[i] = yi + sb * (a0 + ub * (a1 + sb * (a2 + ub * a3)))
            xc[i] = yi + sc * (a0 + uc * (a1 + sc * (a2 + uc * a3)))
            xd[i] = yi + sd * (a0 + ud * (a1 + sd * (a2 + ud * a3)))
        j += 4
    while j < n_t and t_eval[j] <= t_stop:
        te = t_eval[j]
        xr = out_x[j]
        if te == t_new:
            for i in range(n):
                xr[i] = y_new[i]
        else:
            dense_eval_inline(METHOD_DOPRI5, t, h, y, c0, c1, c2, c3, (te - t) / h, xr)
        j += 1
    return j


@inline_kernel
def segment(kern, t, p, t_eval, ut, uv, atol, fopt, iopt, mode, t_run0, watch, ev_cfg, out_x,
            out_y, out_m, elog, slog, work, mwork, cwork, cvec, ework, iwork, rres, u, ss, cnt):
    """Integrate in one mode from (t, work[W_Y]) until t_eval[-1], a terminal event or the
    last stride; returns ``(status, detail, t reached, the terminal event or -1)``.

    The state where it stopped is left in work[W_Y] (at a terminal event: the event state).
    Inlined into :func:`drive` (numba IR): compiled separately, its machine code was made
    and optimised once more for nothing (measured 2.5 s of LLVM time). Its arguments stay
    at most 30: CPython passes a call with more as ``f(*args)``, which numba cannot inline.
    """
    rtol = fopt[F_RTOL]
    h_max = fopt[F_H_MAX]
    h_first = fopt[F_H_FIRST]
    method = iopt[O_METHOD]
    max_steps = iopt[O_MAX_STEPS]
    want_y = iopt[O_WANT_Y] != 0
    dense = iopt[O_DENSE] != 0
    section = iopt[O_SECTION]
    strides = iopt[O_STRIDES]
    ev_term = ev_cfg[mode, EV_TERMINAL]
    ev_dir = ev_cfg[mode, EV_DIRECTION]
    ev_act = ev_cfg[mode, EV_ACTIVE]
    n = work.shape[1]
    n_t = t_eval.shape[0]
    tf = t_eval[n_t - 1]
    y = work[W_Y]
    y_new = work[W_Y_NEW]
    f = work[W_F]
    f_new = work[W_F_NEW]
    s0 = work[W_S0]
    s1 = work[W_S0 + 1]
    s2 = work[W_S0 + 2]
    s3 = work[W_S0 + 3]
    s4 = work[W_S0 + 4]
    s5 = work[W_S0 + 5]
    s6 = work[W_S0 + 6]
    # the rows the interpolant reads: Dormand-Prince's r1..r4, formed once per step when a
    # row or an event needs them; Rosenbrock's and Radau's own stage rows
    if method == METHOD_DOPRI5:
        c0 = work[W_DC]
        c1 = work[W_DC + 1]
        c2 = work[W_DC + 2]
        c3 = work[W_DC + 3]
    else:
        c0 = s0
        c1 = s1
        c2 = s2
        c3 = s3
    yq = work[W_YQ]
    ye = work[W_YE]
    n_events_k = ev_term.shape[0]
    n_ev = max(n_events_k, 1)
    g_old = ework[0]
    g_new = ework[1]
    g_tmp = ework[2]
    ev_root = ework[3]
    g_mid = ework[4]
    disarmed = ework[5]
    ev_order = iwork[0:n_ev]
    piv = iwork[n_ev:n_ev + n]
    piv_c = iwork[n_ev + n:n_ev + 2 * n]
    hint = iwork[n_ev + 2 * n:n_ev + 2 * n + 1]
    hint[0] = 0
    n_knots = ut.shape[0] if uv.shape[1] > 0 else 0
    cnt[C_KNOT] = 0
    for j in range(u.shape[0]):
        u[j] = 0.0
    max_ev = elog.shape[0]
    max_sec = slog.shape[0]
    any_event = False
    for k in range(n_events_k):
        if ev_act[k] != 0:
            any_event = True
    st = f_at(kern, t, y, p, ut, uv, hint, u, f)
    cnt[C_NFEV] += 1
    if st != 0:
        return ST_SINGULAR, st - 1, t, -1
    bad = first_nonfinite(f)
    if bad >= 0:
        return ST_NONFINITE, bad, t, -1
    if any_event:
        interp_u(t, ut, uv, hint, u)
        st = call_kernel(kern[K_EVENTS], t, y, u, p, g_old)
        if st != 0:
            return ST_SINGULAR, st - 1, t, -1
    # a hybrid run's directional event that starts on the side it does not fire from (a
    # touchdown height right after lift-off) may cross twice within one step, out and back:
    # until it is on its firing side, the interpolant's midpoint is checked too
    for k in range(n_events_k):
        disarmed[k] = 0.0
        if watch and ev_act[k] != 0 and ((ev_dir[k] < 0 and g_old[k] < 0.0)
                                         or (ev_dir[k] > 0 and g_old[k] > 0.0)):
            disarmed[k] = 1.0
    h_abs, st = initial_step(kern, method, t, tf, h_first, h_max, rtol, atol, y, f, p, ut, uv,
                             hint, u, work, cnt)
    if st != 0:
        return ST_SINGULAR, st - 1, t, -1
    ss[SS_H_ABS] = h_abs
    if method == 2:
        st = radau_start(kern, t, y, f, p, ut, uv, hint, u, work, mwork, ss, cnt)
        if st != 0:
            return ST_SINGULAR, st - 1, t, -1
    while True:
        if t >= tf:
            return ST_SUCCESS, 0, t, -1
        if cnt[C_NSTEP] >= max_steps:
            return ST_MAX_STEPS, 0, t, -1
        min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
        if method == METHOD_DOPRI5:
            status, detail = dp_step(kern, t, tf, h_max, min_step, rtol, atol, p, ut, uv, hint,
                                     u, n_knots, work, ss, cnt)
        elif method == METHOD_ROSENBROCK23:
            status, detail = rb_step(kern, t, tf, h_max, min_step, rtol, atol, p, ut, uv, hint,
                                     u, n_knots, work, mwork, piv, ss, cnt)
        else:
            status, detail = radau_step(kern, t, tf, h_max, min_step, rtol, atol, p, ut, uv,
                                        hint, u, n_knots, work, mwork, cwork, cvec, piv, piv_c,
                                        rres, ss, cnt)
        if status != ST_SUCCESS:
            return status, detail, t, -1
        t_new = ss[SS_T_NEW]
        h = ss[SS_H]
        cnt[C_NSTEP] += 1
        if method == METHOD_DOPRI5 and (any_event or (dense and cnt[C_NOUT] < n_t
                                                      and t_eval[cnt[C_NOUT]] < t_new)):
            dp_dense_coeffs(h, y, y_new, s0, s2, s3, s4, s5, s6, c0, c1, c2, c3)
        # ---------------------------------------------------------------- events
        t_stop = t_new
        k_stop = -1
        stop = ST_SUCCESS
        if any_event:
            interp_u(t_new, ut, uv, hint, u)
            st = call_kernel(kern[K_EVENTS], t_new, y_new, u, p, g_new)
            if st != 0:
                return ST_SINGULAR, st - 1, t, -1
            n_found = 0
            have_mid = False
            for k in range(n_events_k):
                if ev_act[k] == 0:
                    continue
                up = g_old[k] <= 0.0 and g_new[k] >= 0.0
                down = g_old[k] >= 0.0 and g_new[k] <= 0.0
                if (up and ev_dir[k] > 0) or (down and ev_dir[k] < 0) or \
                        ((up or down) and ev_dir[k] == 0):
                    # skip the trivial zero at the start of a step that ended on it
                    if g_old[k] == 0.0 and g_new[k] == 0.0:
                        continue
                    ev_root[k] = locate_root(kern, method, t, h, y, c0, c1, c2, c3,
                                             k, t, t_new, g_old[k], g_new[k], p, ut, uv, hint,
                                             u, yq, g_tmp)
                elif disarmed[k] != 0.0:
                    if (ev_dir[k] < 0 and g_new[k] > 0.0) or (ev_dir[k] > 0 and g_new[k] < 0.0):
                        disarmed[k] = 0.0  # on its firing side now: the ends tell
                        continue
                    tm = t + 0.5 * h
                    if not have_mid:
                        st = event_at(kern, method, t, h, y, c0, c1, c2, c3, tm, p,
                                      ut, uv, hint, u, yq, g_mid)
                        if st != 0:
                            return ST_SINGULAR, st - 1, t, -1
                        have_mid = True
                    gm = g_mid[k]
                    if not ((ev_dir[k] < 0 and gm > 0.0) or (ev_dir[k] > 0 and gm < 0.0)):
                        continue
                    # out and back within the step: the crossing that fires is in its second half
                    disarmed[k] = 0.0
                    ev_root[k] = locate_root(kern, method, t, h, y, c0, c1, c2, c3,
                                             k, tm, t_new, gm, g_new[k], p, ut, uv, hint, u, yq,
                                             g_tmp)
                else:
                    continue
                # insertion by time
                j = n_found
                while j > 0 and ev_root[ev_order[j - 1]] > ev_root[k]:
                    ev_order[j] = ev_order[j - 1]
                    j -= 1
                ev_order[j] = k
                n_found += 1
            for j in range(n_found):
                k = ev_order[j]
                te = ev_root[k]
                n_events = cnt[C_NEVENTS]
                if n_events < max_ev:
                    elog[n_events, 0] = te
                    elog[n_events, 1] = k
                    dense_eval(method, t, h, y, c0, c1, c2, c3, (te - t) / h, yq)
                    for i in range(n):
                        elog[n_events, 2 + i] = yq[i]
                cnt[C_NEVENTS] = n_events + 1
                if ev_term[k] != 0:
                    stop = ST_EVENT
                elif k == section and te > t_run0:
                    # a section crossing (a terminal one is counted by the driver)
                    n_sec = cnt[C_NSECTION]
                    if n_sec < max_sec:
                        dense_eval(method, t, h, y, c0, c1, c2, c3, (te - t) / h,
                                   yq)
                        slog[n_sec, 0] = te
                        for i in range(n):
                            slog[n_sec, 1 + i] = yq[i]
                    cnt[C_NSECTION] = n_sec + 1
                    if strides > 0 and n_sec + 1 >= strides:
                        stop = ST_STRIDES
                if stop != ST_SUCCESS:
                    t_stop = te
                    k_stop = k
                    dense_eval(method, t, h, y, c0, c1, c2, c3, (te - t) / h, ye)
                    break
            for k in range(n_events_k):
                g_old[k] = g_new[k]
        # --------------------------------------------------- dense output on t_eval
        n_out = cnt[C_NOUT]
        if dense and method == METHOD_DOPRI5 and n >= 8 and n_out < n_t and \
                t_eval[n_out] <= t_stop:
            # the step's rows in one call (vectorised over the states), then their modes
            # and outputs
            n_end = dp_dense_rows(t_eval, n_out, t_stop, t, h, t_new, work, out_x)
            while n_out < n_end:
                out_m[n_out] = mode
                if want_y:
                    st = write_outputs(kern, t_eval[n_out], out_x[n_out], n_out, p, ut, uv,
                                       hint, u, out_y)
                    if st != 0:
                        cnt[C_NOUT] = n_out
                        return ST_SINGULAR, st - 1, t, -1
                n_out += 1
        while n_out < n_t and t_eval[n_out] <= t_stop:
            te = t_eval[n_out]
            if dense:
                out_m[n_out] = mode
                if te == t_new:
                    for i in range(n):
                        out_x[n_out, i] = y_new[i]
                    st = 0
                    if want_y:
                        st = write_outputs(kern, te, y_new, n_out, p, ut, uv, hint, u, out_y)
                else:
                    xr = out_x[n_out]  # the row itself: no copy through yq
                    dense_eval_inline(method, t, h, y, c0, c1, c2, c3, (te - t) / h, xr)
                    st = 0
                    if want_y:
                        st = write_outputs(kern, te, xr, n_out, p, ut, uv, hint, u, out_y)
                if st != 0:
                    cnt[C_NOUT] = n_out
                    return ST_SINGULAR, st - 1, t, -1
            n_out += 1
        cnt[C_NOUT] = n_out
        if stop != ST_SUCCESS:
            for i in range(n):
                y[i] = ye[i]
            return stop, 0, t_stop, k_stop
        t = t_new
        for i in range(n):
            y[i] = y_new[i]
            f[i] = f_new[i]


def _drive(kern, x0, p, t_eval, ut, uv, atol, fopt, iopt, ev_cfg, modes, mode_p, trans, out_x,
           out_y, out_m, elog, tlog, slog, info, finfo, xf, work, mwork, cwork, cvec, ework,
           iwork, rres, u, ss, cnt, pw, rbuf):
    """The driver of :func:`integrate` on caller-provided work arrays (no allocation)."""
    n = x0.shape[0]
    n_p = pw.shape[0]
    n_t = t_eval.shape[0]
    want_y = iopt[O_WANT_Y] != 0
    dense = iopt[O_DENSE] != 0
    section = iopt[O_SECTION]
    strides = iopt[O_STRIDES]
    max_zeno = iopt[O_MAX_ZENO]
    n_trans = trans.shape[0]
    for i in range(info.shape[0]):
        info[i] = 0
    for i in range(cnt.shape[0]):
        cnt[i] = 0
    y = work[W_Y]
    for i in range(n):
        y[i] = x0[i]
    for i in range(n_p):
        pw[i] = p[i]
    mode = iopt[O_MODE0]
    for i in range(n_p):
        v = mode_p[mode, i]
        if not math.isnan(v):
            pw[i] = v
    t0 = t_eval[0]
    tf = t_eval[n_t - 1]
    t = t0
    status = ST_SUCCESS
    detail = 0
    detail2 = 0
    t_last = -np.inf
    n_quick = 0
    n_ev = max(ev_cfg.shape[2], 1)
    hint = iwork[n_ev + 2 * n:n_ev + 2 * n + 1]
    while True:  # single pass; `break` leaves with a status
        bad = first_nonfinite(y)
        if bad >= 0:
            status = ST_NONFINITE
            detail = bad
            break
        if dense:
            out_m[0] = mode
            for i in range(n):
                out_x[0, i] = y[i]
        st = 0
        if want_y:
            st = write_outputs(kern, t0, y, 0, pw, ut, uv, hint, u, out_y)
        if st != 0:
            status = ST_SINGULAR
            detail = st - 1
            break
        cnt[C_NOUT] = 1
        if n_t == 1 or tf <= t0:
            break
        while True:  # one segment per mode visited
            if modes[mode, M_FINAL] == 0:
                way_out = False
                for j in range(n_trans):
                    if trans[j, T_SOURCE] == mode:
                        way_out = True
                if not way_out:
                    status = ST_NO_WAY_OUT
                    detail = mode
                    break
            status, detail, t, k = segment(
                kern, t, pw, t_eval, ut, uv, atol, fopt, iopt, mode, t0, n_trans > 0, ev_cfg,
                out_x, out_y, out_m, elog, slog, work, mwork, cwork, cvec, ework, iwork, rres, u,
                ss, cnt)
            if status != ST_EVENT:
                break
            tr = -1
            for j in range(n_trans):
                if trans[j, T_SOURCE] == mode and trans[j, T_EVENT] == k:
                    tr = j
                    break
            if tr >= 0:
                # the reset at the event state, into the run's own x and p
                n_tr = cnt[C_NTRANS]
                if n_tr < tlog.shape[0]:
                    tlog[n_tr, 0] = t
                    tlog[n_tr, 1] = tr
                    for i in range(n):
                        tlog[n_tr, 2 + i] = y[i]
                r = trans[tr, T_RESET]
                if r >= 0:
                    interp_u(t, ut, uv, hint, u)
                    rs = call_reset(kern[K_RESET], r, t, y, u, pw, rbuf)
                    if rs != RESET_OK:
                        status = ST_SINGULAR_IMPACT if rs == RESET_SINGULAR else ST_IMPULSE_SIGN
                        detail = tr
                        detail2 = rs - RESET_SIGN
                        break
                    for i in range(n):
                        y[i] = rbuf[i]
                    for i in range(n_p):
                        pw[i] = rbuf[n + i]
                if n_tr < tlog.shape[0]:
                    for i in range(n):
                        tlog[n_tr, 2 + n + i] = y[i]
                cnt[C_NTRANS] = n_tr + 1
                mode = trans[tr, T_TARGET]
                for i in range(n_p):
                    v = mode_p[mode, i]
                    if not math.isnan(v):
                        pw[i] = v
                bad = first_nonfinite(y)
                if bad >= 0:
                    status = ST_NONFINITE
                    detail = bad
                    break
            if k == section and t > t0:
                n_sec = cnt[C_NSECTION]
                if n_sec < slog.shape[0]:
                    slog[n_sec, 0] = t
                    for i in range(n):
                        slog[n_sec, 1 + i] = y[i]
                cnt[C_NSECTION] = n_sec + 1
                if strides > 0 and n_sec + 1 >= strides:
                    status = ST_STRIDES
                    break
            if tr < 0:
                break  # a terminal event that guards nothing ends the run
            # Zeno: transitions in a row without time advancing
            if t - t_last <= max(fopt[F_ZENO_DT], 8.0 * abs(np.nextafter(t, np.inf) - t)):
                n_quick += 1
                if n_quick >= max_zeno:
                    status = ST_ZENO
                    detail = tr
                    break
            else:
                n_quick = 0
            t_last = t
            status = ST_SUCCESS
        break
    if status == ST_SUCCESS and strides > 0:
        status = ST_STRIDES_INCOMPLETE
    for i in range(n):
        xf[i] = y[i]
    info[I_STATUS] = status
    info[I_DETAIL] = detail
    info[I_DETAIL2] = detail2
    info[I_NRHS] = cnt[C_NFEV]
    info[I_NSTEPS] = cnt[C_NSTEP]
    info[I_NOUT] = cnt[C_NOUT]
    info[I_NEVENTS] = cnt[C_NEVENTS]
    info[I_NREJECT] = cnt[C_NREJ]
    info[I_NJAC] = cnt[C_NJAC]
    info[I_NTRANS] = cnt[C_NTRANS]
    info[I_NSECTION] = cnt[C_NSECTION]
    info[I_MODE] = mode
    finfo[FI_T] = t
    finfo[FI_H] = ss[SS_H_ABS]


drive = leaf_kernel(_drive)


@kernel
def integrate(kern, x0, p, t_eval, ut, uv, atol, fopt, iopt, ev_cfg, modes, mode_p, trans,
              out_x, out_y, out_m, elog, tlog, slog, info, finfo, xf):
    """One run from t_eval[0] to t_eval[-1]; see :mod:`codegen._abi` for the arguments.

    Allocates the work arrays and runs :func:`drive`, which is compiled without
    reference counting (no atomic increments in the step loop).
    """
    n = x0.shape[0]
    n_ev = max(ev_cfg.shape[2], 1)
    work = np.empty((N_WORK, n))
    mwork = np.empty((3, n, n))
    cwork = np.empty((n, n), dtype=np.complex128)
    cvec = np.empty(n, dtype=np.complex128)
    ework = np.zeros((6, n_ev))
    iwork = np.zeros(n_ev + 2 * n + 1, dtype=np.int64)
    rres = np.zeros(4)
    u = np.zeros(max(uv.shape[1], 1))
    ss = np.zeros(N_SS)
    cnt = np.zeros(N_CNT, dtype=np.int64)
    pw = np.empty(p.shape[0])
    rbuf = np.zeros(n + p.shape[0] + iopt[O_RESET_WORK])
    drive(kern, x0, p, t_eval, ut, uv, atol, fopt, iopt, ev_cfg, modes, mode_p, trans, out_x,
          out_y, out_m, elog, tlog, slog, info, finfo, xf, work, mwork, cwork, cvec, ework, iwork,
          rres, u, ss, cnt, pw, rbuf)


@kernel
def integrate_batch(kern, X0, P, t_eval, ut, uv, atol, fopt, iopt, ev_cfg, modes, mode_p, trans,
                    out_x, out_y, out_m, elog, tlog, slog, info, finfo, xf, lo, hi):
    """integrate() for the rows lo..hi-1 of X0 and P (and of the outputs); one bad run stops
    only itself.

    Compiled without the GIL: the caller runs row ranges on several threads at once
    (:func:`codegen._run.execute`). A serial loop calling :func:`drive` compiles in a few
    seconds, where numba's parallel loop took as long again as the integrators (measured:
    43 s of a 131 s warm-up under load). It calls ``drive`` and not :func:`integrate`, so
    that the two compile independently of each other (on two processes,
    :mod:`codegen.prebuild`). The work arrays are allocated once for the rows and those that
    :func:`integrate` allocates zeroed are zeroed before each row: every row starts as a
    separate ``integrate`` call would.
    """
    n = X0.shape[1]
    n_ev = max(ev_cfg.shape[2], 1)
    work = np.empty((N_WORK, n))
    mwork = np.empty((3, n, n))
    cwork = np.empty((n, n), dtype=np.complex128)
    cvec = np.empty(n, dtype=np.complex128)
    ework = np.zeros((6, n_ev))
    iwork = np.zeros(n_ev + 2 * n + 1, dtype=np.int64)
    rres = np.zeros(4)
    u = np.zeros(max(uv.shape[1], 1))
    ss = np.zeros(N_SS)
    cnt = np.zeros(N_CNT, dtype=np.int64)
    pw = np.empty(P.shape[1])
    rbuf = np.zeros(n + P.shape[1] + iopt[O_RESET_WORK])
    for b in range(lo, hi):
        if b > lo:
            ework[:] = 0.0
            iwork[:] = 0
            rres[:] = 0.0
            u[:] = 0.0
            ss[:] = 0.0
            cnt[:] = 0
            rbuf[:] = 0.0
        drive(kern, X0[b], P[b], t_eval, ut, uv, atol, fopt, iopt, ev_cfg, modes, mode_p, trans,
              out_x[b], out_y[b], out_m[b], elog[b], tlog[b], slog[b], info[b], finfo[b], xf[b],
              work, mwork, cwork, cvec, ework, iwork, rres, u, ss, cnt, pw, rbuf)


@kernel
def rhs_many(kern, t, X, ut, uv, p, XD, status):
    """xdot at every row of X (times t), u interpolated; status per row."""
    u = np.zeros(max(uv.shape[1], 1))
    hint = np.zeros(1, dtype=np.int64)
    for r in range(X.shape[0]):
        interp_u(t[r], ut, uv, hint, u)
        status[r] = call_kernel(kern[K_RHS], t[r], X[r], u, p, XD[r])


@kernel
def outputs_many(kern, t, X, ut, uv, p, Y, status):
    """Outputs at every row of X (times t), u interpolated; status per row."""
    u = np.zeros(max(uv.shape[1], 1))
    hint = np.zeros(1, dtype=np.int64)
    for r in range(X.shape[0]):
        interp_u(t[r], ut, uv, hint, u)
        status[r] = call_kernel(kern[K_OUTPUTS], t[r], X[r], u, p, Y[r])


@kernel
def rhs_loop(kern, n_calls, t, x, u, p, xdot):
    """Benchmark helper: n_calls RHS evaluations, perturbing t so none is hoisted."""
    acc = 0.0
    for k in range(n_calls):
        call_kernel(kern[K_RHS], t + k * 1e-9, x, u, p, xdot)
        acc += xdot[0]
    return acc
