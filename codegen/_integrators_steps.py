"""The compiled integrators, part 2 of 3: one step function per method.

Each ``*_step`` function takes one accepted step from ``(t, y)`` with
``f = f(t, y)``: it tries step sizes until the error test passes, leaving the
new point in ``y_new``/``f_new``, its time in ``ss[SS_T_NEW]``, the step in
``ss[SS_H]``, the interpolant's data in the stage rows ``s0..s6`` (see
:func:`dense_eval`) and the next proposed step size in ``ss[SS_H_ABS]``. It
returns ``(status, detail)``: ``ST_SUCCESS`` or a failure of
:mod:`codegen.status`. Counters go to ``cnt`` (``C_*``). The method's own
state between steps lives in ``ss`` (``SS_*`` slots), so the driver
(:mod:`codegen._integrators`) knows nothing of any method.
"""

import math

from codegen._abi import K_AUTONOMOUS, ST_NONFINITE, ST_SINGULAR, ST_STEP_COLLAPSE, ST_SUCCESS
from codegen._integrators_core import (
    DP_A21,
    DP_A31,
    DP_A32,
    DP_A41,
    DP_A42,
    DP_A43,
    DP_A51,
    DP_A52,
    DP_A53,
    DP_A54,
    DP_A61,
    DP_A62,
    DP_A63,
    DP_A64,
    DP_A65,
    DP_B1,
    DP_B3,
    DP_B4,
    DP_B5,
    DP_B6,
    DP_C2,
    DP_C3,
    DP_C4,
    DP_C5,
    DP_E1,
    DP_E3,
    DP_E4,
    DP_E5,
    DP_E6,
    DP_E7,
    EPS,
    MAX_FACTOR,
    MIN_FACTOR,
    RB_D,
    RB_E32,
    RD_ALPHA,
    RD_BETA,
    RD_C1,
    RD_C2,
    RD_E1,
    RD_E2,
    RD_E3,
    RD_GAMMA,
    RD_NEWTON_MAXITER,
    RD_P,
    RD_T,
    RD_TI,
    SAFETY,
    f_at,
    first_nonfinite,
    jac_at,
    lu_factor,
    lu_solve,
    rms_norm,
)
from codegen._jit import leaf_kernel


@leaf_kernel
def radau_matrices(h, J, LR, LC, piv_r, piv_c):
    """LU of gamma/h I - J (real) and (alpha - i beta)/h I - J (complex); False if singular."""
    n = J.shape[0]
    mr = RD_GAMMA / h
    mc = complex(RD_ALPHA / h, -RD_BETA / h)
    for i in range(n):
        for j in range(n):
            LR[i, j] = -J[i, j]
            LC[i, j] = -J[i, j]
        LR[i, i] += mr
        LC[i, i] += mc
    if not lu_factor(LR, piv_r):
        return False
    return lu_factor(LC, piv_c)


@leaf_kernel
def radau_newton(kern, t, y, h, Z, W, Fs, dW, scale, newton_tol, LR, LC, piv_r, piv_c, p, ut,
                 uv, hint, u, yt, vr, vc, res):
    """Simplified Newton iterations for the stage increments Z (in place, from the guess in Z).

    res[0] = 1 if converged, res[1] = iterations, res[2] = last rate (-1: none),
    res[3] = rhs evaluations. Returns the rhs status (0, or 1 + singular state).
    """
    n = y.shape[0]
    mr = RD_GAMMA / h
    mc = complex(RD_ALPHA / h, -RD_BETA / h)
    for i in range(n):
        W[0, i] = RD_TI[0, 0] * Z[0, i] + RD_TI[0, 1] * Z[1, i] + RD_TI[0, 2] * Z[2, i]
        W[1, i] = RD_TI[1, 0] * Z[0, i] + RD_TI[1, 1] * Z[1, i] + RD_TI[1, 2] * Z[2, i]
        W[2, i] = RD_TI[2, 0] * Z[0, i] + RD_TI[2, 1] * Z[1, i] + RD_TI[2, 2] * Z[2, i]
    dw_old = -1.0
    rate = -1.0
    converged = False
    nf = 0
    k = 0
    st = 0
    while k < RD_NEWTON_MAXITER:
        finite = True
        for s in range(3):
            cs = RD_C1 if s == 0 else (RD_C2 if s == 1 else 1.0)
            for i in range(n):
                yt[i] = y[i] + Z[s, i]
            st = f_at(kern, t + cs * h, yt, p, ut, uv, hint, u, Fs[s])
            nf += 1
            if st != 0:
                break
            for i in range(n):
                if not math.isfinite(Fs[s, i]):
                    finite = False
        if st != 0 or not finite:
            break
        for i in range(n):
            vr[i] = (RD_TI[0, 0] * Fs[0, i] + RD_TI[0, 1] * Fs[1, i] + RD_TI[0, 2] * Fs[2, i]
                     - mr * W[0, i])
            fc_re = RD_TI[1, 0] * Fs[0, i] + RD_TI[1, 1] * Fs[1, i] + RD_TI[1, 2] * Fs[2, i]
            fc_im = RD_TI[2, 0] * Fs[0, i] + RD_TI[2, 1] * Fs[1, i] + RD_TI[2, 2] * Fs[2, i]
            vc[i] = complex(fc_re, fc_im) - mc * complex(W[1, i], W[2, i])
        lu_solve(LR, piv_r, vr)
        lu_solve(LC, piv_c, vc)
        acc = 0.0
        m = 0
        for i in range(n):
            dW[0, i] = vr[i]
            dW[1, i] = vc[i].real
            dW[2, i] = vc[i].imag
            if scale[i] == math.inf:  # not error-controlled
                continue
            r0 = dW[0, i] / scale[i]
            r1 = dW[1, i] / scale[i]
            r2 = dW[2, i] / scale[i]
            acc += r0 * r0 + r1 * r1 + r2 * r2
            m += 1
        dw = math.sqrt(acc / (3 * m)) if m > 0 else 0.0
        if not math.isfinite(dw):
            break
        if dw_old >= 0.0:
            rate = dw / dw_old
        if rate >= 0.0 and (rate >= 1.0 or
                            rate ** (RD_NEWTON_MAXITER - k) / (1.0 - rate) * dw > newton_tol):
            break
        for i in range(n):
            W[0, i] += dW[0, i]
            W[1, i] += dW[1, i]
            W[2, i] += dW[2, i]
            Z[0, i] = RD_T[0, 0] * W[0, i] + RD_T[0, 1] * W[1, i] + RD_T[0, 2] * W[2, i]
            Z[1, i] = RD_T[1, 0] * W[0, i] + RD_T[1, 1] * W[1, i] + RD_T[1, 2] * W[2, i]
            Z[2, i] = RD_T[2, 0] * W[0, i] + RD_T[2, 1] * W[1, i] + RD_T[2, 2] * W[2, i]
        if dw == 0.0 or (rate >= 0.0 and rate / (1.0 - rate) * dw < newton_tol):
            converged = True
            k += 1
            break
        dw_old = dw
        k += 1
    res[0] = 1.0 if converged else 0.0
    res[1] = float(k if converged else min(k + 1, RD_NEWTON_MAXITER))
    res[2] = rate
    res[3] = float(nf)
    return st


@leaf_kernel
def radau_factor(h_abs, h_abs_old, err, err_old):
    """Step factor of the predictive (Gustafsson) controller, before safety and limits."""
    if err_old < 0.0 or h_abs_old <= 0.0 or err == 0.0:
        mult = 1.0
    else:
        mult = h_abs / h_abs_old * (err_old / err) ** 0.25
    if err == 0.0:
        return math.inf
    return min(1.0, mult) * err ** -0.25



# -- the state of a segment between steps (ss, float64) and its counters (cnt, int64) -----
SS_H_ABS = 0  # the step size to try next
SS_T_NEW = 1  # the accepted step's end
SS_H = 2  # the accepted step (t_new - t)
SS_ERR = 3  # its error norm
SS_RD_H_OLD = 4  # Radau: the previous step's proposed size (-1: none)
SS_RD_ERR_OLD = 5  # Radau: the previous error norm (-1: none)
SS_RD_CURRENT_JAC = 6  # Radau: 1 when J is at the current point
SS_RD_LU_OK = 7  # Radau: 1 when the LU factors are valid for SS_RD_LU_H
SS_RD_LU_H = 8
SS_RD_HAVE_SOL = 9  # Radau: 1 when s0..s2 hold the previous collocation polynomial
SS_RD_T_OLD = 10
SS_RD_H_PREV = 11
SS_RD_SAFETY = 12
SS_RD_N_ITER = 13
SS_RD_RATE = 14
N_SS = 15

C_NFEV = 0
C_NREJ = 1
C_NJAC = 2
C_KNOT = 3  # the next knot of the input table
C_NSTEP = 4
C_NOUT = 5
C_NEVENTS = 6
C_NSECTION = 7
C_NTRANS = 8
N_CNT = 9

# rows of the work array (N_WORK, n)
W_Y = 0
W_Y_NEW = 1
W_F = 2
W_F_NEW = 3
W_S0 = 4  # s0..s6: rows 4..10
W_YT = 11
W_YQ = 12
W_ERR = 13
W_SCALE = 14
W_F1 = 15
W_K3 = 16
W_DFDT = 17
W_Z = 18  # Radau Z, W, Fs, dW, Z0: three rows each, from 18
W_DC = 18  # Dormand-Prince: the dense-output rows r1..r4 (18..21; Radau's rows otherwise)
W_YE = 33  # the state at a located event
N_WORK = 34

ORDER_DOPRI5 = 4.0
ORDER_ROSENBROCK23 = 2.0
ORDER_RADAU5 = 3.0


@leaf_kernel
def step_end(t, h_abs, tf, ut, n_knots, cnt):
    """The end of a step of size h_abs from t: at most tf, and at most the next input knot.

    A step ends at the next knot of a piecewise-linear input table: u has a kink
    there, which a step across would smear (its error estimate misses it).
    """
    t_new = t + h_abs
    if t_new > tf:
        t_new = tf
    if n_knots > 1:
        knot = cnt[C_KNOT]
        while knot < n_knots and ut[knot] <= t + 4.0 * EPS * max(abs(t), 1.0):
            knot += 1
        cnt[C_KNOT] = knot
        if knot < n_knots and t_new > ut[knot]:
            t_new = ut[knot]
    return t_new


@leaf_kernel
def explicit_error(err, y, y_new, f_new, atol, rtol):
    """rms(err / scale), scale = atol + rtol max(|y|, |y_new|), and whether y_new, f_new are finite."""
    n = y.shape[0]
    acc = 0.0
    m = 0
    all_finite = True
    for i in range(n):
        if not (math.isfinite(y_new[i]) and math.isfinite(f_new[i])):
            all_finite = False
        if atol[i] == math.inf:  # not error-controlled
            continue
        sc = atol[i] + max(abs(y[i]), abs(y_new[i])) * rtol
        r = err[i] / sc
        acc += r * r
        m += 1
    return (math.sqrt(acc / m) if m > 0 else 0.0), all_finite


@leaf_kernel
def nonfinite_detail(y_new, f_new):
    """The state to blame for a non-finite step: the first in f_new, else in y_new, else 0."""
    bad = first_nonfinite(f_new)
    if bad < 0:
        bad = first_nonfinite(y_new)
    return max(bad, 0)


@leaf_kernel
def dp_step(kern, t, tf, h_max, min_step, rtol, atol, p, ut, uv, hint, u, n_knots, work, ss,
            cnt):
    """One accepted Dormand-Prince 5(4) step (scipy's RK45 controller)."""
    n = work.shape[1]
    y = work[W_Y]
    y_new = work[W_Y_NEW]
    f_new = work[W_F_NEW]
    s0 = work[W_S0]
    s1 = work[W_S0 + 1]
    s2 = work[W_S0 + 2]
    s3 = work[W_S0 + 3]
    s4 = work[W_S0 + 4]
    s5 = work[W_S0 + 5]
    s6 = work[W_S0 + 6]
    yt = work[W_YT]
    err = work[W_ERR]
    f = work[W_F]
    err_exp = -1.0 / (ORDER_DOPRI5 + 1.0)
    h_abs = ss[SS_H_ABS]
    if h_abs > h_max:
        h_abs = h_max
    elif h_abs < min_step:
        h_abs = min_step
    rejected = False
    n_bad = 0
    while True:
        if h_abs < min_step:
            ss[SS_H_ABS] = h_abs
            return ST_STEP_COLLAPSE, 0
        t_new = step_end(t, h_abs, tf, ut, n_knots, cnt)
        h = t_new - t
        h_abs = abs(h)
        for i in range(n):
            s0[i] = f[i]
        for i in range(n):
            yt[i] = y[i] + h * DP_A21 * s0[i]
        st = f_at(kern, t + DP_C2 * h, yt, p, ut, uv, hint, u, s1)
        if st == 0:
            for i in range(n):
                yt[i] = y[i] + h * (DP_A31 * s0[i] + DP_A32 * s1[i])
            st = f_at(kern, t + DP_C3 * h, yt, p, ut, uv, hint, u, s2)
        if st == 0:
            for i in range(n):
                yt[i] = y[i] + h * (DP_A41 * s0[i] + DP_A42 * s1[i] + DP_A43 * s2[i])
            st = f_at(kern, t + DP_C4 * h, yt, p, ut, uv, hint, u, s3)
        if st == 0:
            for i in range(n):
                yt[i] = y[i] + h * (DP_A51 * s0[i] + DP_A52 * s1[i] + DP_A53 * s2[i]
                                    + DP_A54 * s3[i])
            st = f_at(kern, t + DP_C5 * h, yt, p, ut, uv, hint, u, s4)
        if st == 0:
            for i in range(n):
                yt[i] = y[i] + h * (DP_A61 * s0[i] + DP_A62 * s1[i] + DP_A63 * s2[i]
                                    + DP_A64 * s3[i] + DP_A65 * s4[i])
            st = f_at(kern, t + h, yt, p, ut, uv, hint, u, s5)
        if st == 0:
            for i in range(n):
                y_new[i] = y[i] + h * (DP_B1 * s0[i] + DP_B3 * s2[i] + DP_B4 * s3[i]
                                       + DP_B5 * s4[i] + DP_B6 * s5[i])
            st = f_at(kern, t + h, y_new, p, ut, uv, hint, u, s6)
        cnt[C_NFEV] += 6
        if st != 0:
            ss[SS_H_ABS] = h_abs
            return ST_SINGULAR, st - 1
        for i in range(n):
            f_new[i] = s6[i]
            err[i] = h * (DP_E1 * s0[i] + DP_E3 * s2[i] + DP_E4 * s3[i] + DP_E5 * s4[i]
                          + DP_E6 * s5[i] + DP_E7 * s6[i])
        error_norm, all_finite = explicit_error(err, y, y_new, f_new, atol, rtol)
        if not (math.isfinite(error_norm) and all_finite):
            # a non-finite trial step: shrink and retry, give up after 60 tries
            n_bad += 1
            cnt[C_NREJ] += 1
            if n_bad > 60:
                ss[SS_H_ABS] = h_abs
                return ST_NONFINITE, nonfinite_detail(y_new, f_new)
            h_abs *= MIN_FACTOR
            rejected = True
            continue
        if error_norm < 1.0:
            if error_norm == 0.0:
                factor = MAX_FACTOR
            else:
                factor = min(MAX_FACTOR, SAFETY * error_norm ** err_exp)
            if rejected:
                factor = min(1.0, factor)
            ss[SS_H_ABS] = h_abs * factor
            ss[SS_T_NEW] = t_new
            ss[SS_H] = h
            ss[SS_ERR] = error_norm
            return ST_SUCCESS, 0
        h_abs *= max(MIN_FACTOR, SAFETY * error_norm ** err_exp)
        rejected = True
        cnt[C_NREJ] += 1


@leaf_kernel
def rb_step(kern, t, tf, h_max, min_step, rtol, atol, p, ut, uv, hint, u, n_knots, work, mwork,
            piv, ss, cnt):
    """One accepted Rosenbrock 2(3) step (Shampine & Reichelt); J analytic (``K_JAC``) or by
    forward differences."""
    n = work.shape[1]
    y = work[W_Y]
    y_new = work[W_Y_NEW]
    f = work[W_F]
    f_new = work[W_F_NEW]
    s0 = work[W_S0]
    s1 = work[W_S0 + 1]
    yt = work[W_YT]
    err = work[W_ERR]
    f1 = work[W_F1]
    k3 = work[W_K3]
    dfdt = work[W_DFDT]
    J = mwork[0]
    Wm = mwork[1]
    err_exp = -1.0 / (ORDER_ROSENBROCK23 + 1.0)
    h_abs = ss[SS_H_ABS]
    if h_abs > h_max:
        h_abs = h_max
    elif h_abs < min_step:
        h_abs = min_step
    ss[SS_H_ABS] = h_abs
    # J = df/dx at (t, y) (the K_JAC kernel, else forward differences), df/dt unless autonomous
    st, nf = jac_at(kern, t, y, f, p, ut, uv, hint, u, yt, J)
    cnt[C_NFEV] += nf
    if st != 0:
        return ST_SINGULAR, st - 1
    if kern[K_AUTONOMOUS] != 0:
        for i in range(n):
            dfdt[i] = 0.0
    else:
        dt_ = math.sqrt(EPS) * max(abs(t), 1e-3)
        st = f_at(kern, t + dt_, y, p, ut, uv, hint, u, yt)
        cnt[C_NFEV] += 1
        if st != 0:
            return ST_SINGULAR, st - 1
        for i in range(n):
            dfdt[i] = (yt[i] - f[i]) / dt_
    cnt[C_NJAC] += 1
    rejected = False
    n_bad = 0
    while True:
        if h_abs < min_step:
            ss[SS_H_ABS] = h_abs
            return ST_STEP_COLLAPSE, 0
        t_new = step_end(t, h_abs, tf, ut, n_knots, cnt)
        h = t_new - t
        h_abs = abs(h)
        st = 0
        finite = True
        # W = I - h d J
        hd = h * RB_D
        for i in range(n):
            for j in range(n):
                Wm[i, j] = -hd * J[i, j]
            Wm[i, i] += 1.0
        if not lu_factor(Wm, piv):
            finite = False
        else:
            # k1 = W \ (f0 + h d T)
            for i in range(n):
                s0[i] = f[i] + hd * dfdt[i]
            lu_solve(Wm, piv, s0)
            for i in range(n):
                yt[i] = y[i] + 0.5 * h * s0[i]
            st = f_at(kern, t + 0.5 * h, yt, p, ut, uv, hint, u, f1)
            cnt[C_NFEV] += 1
            if st == 0:
                # k2 = W \ (f1 - k1) + k1
                for i in range(n):
                    s1[i] = f1[i] - s0[i]
                lu_solve(Wm, piv, s1)
                for i in range(n):
                    s1[i] += s0[i]
                    y_new[i] = y[i] + h * s1[i]
                st = f_at(kern, t + h, y_new, p, ut, uv, hint, u, f_new)
                cnt[C_NFEV] += 1
            if st == 0:
                # k3 = W \ (f2 - e32 (k2 - f1) - 2 (k1 - f0) + h d T)
                for i in range(n):
                    k3[i] = (f_new[i] - RB_E32 * (s1[i] - f1[i]) - 2.0 * (s0[i] - f[i])
                             + hd * dfdt[i])
                lu_solve(Wm, piv, k3)
                for i in range(n):
                    err[i] = h / 6.0 * (s0[i] - 2.0 * s1[i] + k3[i])
        if st != 0:
            ss[SS_H_ABS] = h_abs
            return ST_SINGULAR, st - 1
        error_norm = 0.0
        if finite:
            error_norm, all_finite = explicit_error(err, y, y_new, f_new, atol, rtol)
            finite = math.isfinite(error_norm) and all_finite
        if not finite:
            n_bad += 1
            cnt[C_NREJ] += 1
            if n_bad > 60:
                ss[SS_H_ABS] = h_abs
                return ST_NONFINITE, nonfinite_detail(y_new, f_new)
            h_abs *= MIN_FACTOR
            rejected = True
            continue
        if error_norm < 1.0:
            if error_norm == 0.0:
                factor = MAX_FACTOR
            else:
                factor = min(MAX_FACTOR, SAFETY * error_norm ** err_exp)
            if rejected:
                factor = min(1.0, factor)
            ss[SS_H_ABS] = h_abs * factor
            ss[SS_T_NEW] = t_new
            ss[SS_H] = h
            ss[SS_ERR] = error_norm
            return ST_SUCCESS, 0
        h_abs *= max(MIN_FACTOR, SAFETY * error_norm ** err_exp)
        rejected = True
        cnt[C_NREJ] += 1


@leaf_kernel
def radau_start(kern, t, y, f, p, ut, uv, hint, u, work, mwork, ss, cnt):
    """Radau's state at the start of a segment, and J there; returns the rhs status."""
    ss[SS_RD_H_OLD] = -1.0
    ss[SS_RD_ERR_OLD] = -1.0
    ss[SS_RD_CURRENT_JAC] = 0.0
    ss[SS_RD_LU_OK] = 0.0
    ss[SS_RD_LU_H] = 0.0
    ss[SS_RD_HAVE_SOL] = 0.0
    ss[SS_RD_T_OLD] = t
    ss[SS_RD_H_PREV] = 0.0
    ss[SS_RD_SAFETY] = SAFETY
    ss[SS_RD_N_ITER] = 0.0
    ss[SS_RD_RATE] = -1.0
    st, nf = jac_at(kern, t, y, f, p, ut, uv, hint, u, work[W_YT], mwork[0])
    cnt[C_NFEV] += nf
    cnt[C_NJAC] += 1
    if st == 0:
        ss[SS_RD_CURRENT_JAC] = 1.0
    return st


@leaf_kernel
def radau_step(kern, t, tf, h_max, min_step, rtol, atol, p, ut, uv, hint, u, n_knots, work,
               mwork, cwork, cvec, piv, piv_c, rres, ss, cnt):
    """One accepted Radau IIA 5 step: simplified Newton, predictive step-size control.

    After acceptance: the collocation polynomial Q = Z^T P into s0..s2, the next
    step size, and J at the new point when Newton converged slowly.
    """
    n = work.shape[1]
    y = work[W_Y]
    y_new = work[W_Y_NEW]
    f = work[W_F]
    f_new = work[W_F_NEW]
    s0 = work[W_S0]
    s1 = work[W_S0 + 1]
    s2 = work[W_S0 + 2]
    yt = work[W_YT]
    err = work[W_ERR]
    scale = work[W_SCALE]
    f1 = work[W_F1]
    Z = work[W_Z:W_Z + 3]
    W = work[W_Z + 3:W_Z + 6]
    Fs = work[W_Z + 6:W_Z + 9]
    dW = work[W_Z + 9:W_Z + 12]
    Z0 = work[W_Z + 12:W_Z + 15]  # the Newton guess of a step, kept for a retry with a new J
    J = mwork[0]
    LR = mwork[2]
    LC = cwork
    newton_tol = max(10.0 * EPS / rtol, min(0.03, math.sqrt(rtol)))
    h_abs = ss[SS_H_ABS]
    rd_h_start = h_abs  # the proposed step (the predictive control uses it)
    if h_abs > h_max:
        h_abs = h_max
        ss[SS_RD_H_OLD] = -1.0
        ss[SS_RD_ERR_OLD] = -1.0
    elif h_abs < min_step:
        h_abs = min_step
        ss[SS_RD_H_OLD] = -1.0
        ss[SS_RD_ERR_OLD] = -1.0
    rd_lu_ok = ss[SS_RD_LU_OK] != 0.0
    rd_lu_h = ss[SS_RD_LU_H]
    rd_current_jac = ss[SS_RD_CURRENT_JAC] != 0.0
    rd_have_sol = ss[SS_RD_HAVE_SOL] != 0.0
    rd_t_old = ss[SS_RD_T_OLD]
    rd_h_prev = ss[SS_RD_H_PREV]
    rd_safety = ss[SS_RD_SAFETY]
    rd_n_iter = int(ss[SS_RD_N_ITER])
    rd_rate = ss[SS_RD_RATE]
    rejected = False
    n_bad = 0
    h = 0.0
    t_new = t
    error_norm = 0.0
    st = 0
    while True:
        if h_abs < min_step:
            st = -1
            break
        t_new = step_end(t, h_abs, tf, ut, n_knots, cnt)
        h = t_new - t
        h_abs = abs(h)
        finite = True
        # the Newton guess from the previous collocation polynomial
        if rd_have_sol:
            for s in range(3):
                cs = RD_C1 if s == 0 else (RD_C2 if s == 1 else 1.0)
                x_ = (t + cs * h - rd_t_old) / rd_h_prev
                xq = x_ * x_
                xc = xq * x_
                for i in range(n):
                    # y_prev(t + c h) - y, with y = y_prev(1)
                    Z0[s, i] = (x_ - 1.0) * s0[i] + (xq - 1.0) * s1[i] + (xc - 1.0) * s2[i]
        else:
            for s in range(3):
                for i in range(n):
                    Z0[s, i] = 0.0
        for i in range(n):
            scale[i] = atol[i] + abs(y[i]) * rtol
        converged = False
        while True:
            if not rd_lu_ok or abs(h - rd_lu_h) > 1e-10 * h:
                lu_ok = radau_matrices(h, J, LR, LC, piv, piv_c)
                rd_lu_ok = lu_ok
                rd_lu_h = h
                if not lu_ok:
                    break
            for s in range(3):
                for i in range(n):
                    Z[s, i] = Z0[s, i]
            st = radau_newton(kern, t, y, h, Z, W, Fs, dW, scale, newton_tol, LR, LC, piv,
                              piv_c, p, ut, uv, hint, u, yt, err, cvec, rres)
            cnt[C_NFEV] += int(rres[3])
            if st != 0:
                break
            converged = rres[0] > 0.0
            rd_n_iter = int(rres[1])
            rd_rate = rres[2]
            if converged or rd_current_jac:
                break
            st, nf = jac_at(kern, t, y, f, p, ut, uv, hint, u, yt, J)
            cnt[C_NFEV] += nf
            cnt[C_NJAC] += 1
            if st != 0:
                break
            rd_current_jac = True
            rd_lu_ok = False
        if st == 0 and not converged:
            # Newton failed (or a singular iteration matrix): halve the step
            h_abs *= 0.5
            rd_lu_ok = False
            cnt[C_NREJ] += 1
            continue
        if st == 0:
            for i in range(n):
                y_new[i] = y[i] + Z[2, i]
                # error source f + Z^T e / h, solved with the real factors
                err[i] = f[i] + (RD_E1 * Z[0, i] + RD_E2 * Z[1, i] + RD_E3 * Z[2, i]) / h
                f_new[i] = err[i]  # keep f + Z^T e / h for a second estimate
            lu_solve(LR, piv, err)
            rd_safety = SAFETY * (2 * RD_NEWTON_MAXITER + 1) / (2 * RD_NEWTON_MAXITER
                                                                 + rd_n_iter)
            # f_new is evaluated after acceptance; finiteness of y_new only here
            all_finite = True
            for i in range(n):
                scale[i] = atol[i] + max(abs(y[i]), abs(y_new[i])) * rtol
                if not math.isfinite(y_new[i]):
                    all_finite = False
            error_norm = rms_norm(err, scale)
            if rejected and error_norm > 1.0 and all_finite:
                # a second, filtered estimate after a rejection (Hairer & Wanner)
                for i in range(n):
                    yt[i] = y[i] + err[i]
                st = f_at(kern, t, yt, p, ut, uv, hint, u, f1)
                cnt[C_NFEV] += 1
                if st == 0:
                    for i in range(n):
                        err[i] = f1[i] + (f_new[i] - f[i])
                    lu_solve(LR, piv, err)
                    error_norm = rms_norm(err, scale)
            if st == 0:
                if not (all_finite and math.isfinite(error_norm)):
                    finite = False
                elif error_norm > 1.0:
                    fac = radau_factor(h_abs, ss[SS_RD_H_OLD], error_norm, ss[SS_RD_ERR_OLD])
                    h_abs *= max(MIN_FACTOR, rd_safety * fac)
                    rd_lu_ok = False
                    rejected = True
                    cnt[C_NREJ] += 1
                    continue
                else:
                    st = f_at(kern, t_new, y_new, p, ut, uv, hint, u, f_new)
                    cnt[C_NFEV] += 1
                    if st == 0:
                        if first_nonfinite(f_new) >= 0:
                            finite = False
                        else:
                            break  # accepted
        if st != 0:
            break
        if not finite:
            # a non-finite trial step: shrink and retry, give up after 60 tries
            n_bad += 1
            cnt[C_NREJ] += 1
            if n_bad > 60:
                st = -2
                break
            h_abs *= MIN_FACTOR
            rd_lu_ok = False
            rejected = True
            continue
    ss[SS_RD_LU_OK] = 1.0 if rd_lu_ok else 0.0
    ss[SS_RD_LU_H] = rd_lu_h
    ss[SS_RD_CURRENT_JAC] = 1.0 if rd_current_jac else 0.0
    ss[SS_RD_SAFETY] = rd_safety
    ss[SS_RD_N_ITER] = float(rd_n_iter)
    ss[SS_RD_RATE] = rd_rate
    ss[SS_H_ABS] = h_abs
    if st == -1:
        return ST_STEP_COLLAPSE, 0
    if st == -2:
        return ST_NONFINITE, nonfinite_detail(y_new, f_new)
    if st != 0:
        return ST_SINGULAR, st - 1
    # accepted: the next step size, Jacobian and LU reuse
    recompute_jac = rd_n_iter > 2 and rd_rate > 1e-3
    fac = min(MAX_FACTOR, rd_safety * radau_factor(h_abs, ss[SS_RD_H_OLD], error_norm,
                                                   ss[SS_RD_ERR_OLD]))
    if not recompute_jac and fac < 1.2:
        fac = 1.0
    else:
        ss[SS_RD_LU_OK] = 0.0
    ss[SS_RD_H_OLD] = rd_h_start
    ss[SS_RD_ERR_OLD] = error_norm
    # Q = Z^T P into s0, s1, s2 (the interpolant of this step)
    for i in range(n):
        s0[i] = Z[0, i] * RD_P[0, 0] + Z[1, i] * RD_P[1, 0] + Z[2, i] * RD_P[2, 0]
        s1[i] = Z[0, i] * RD_P[0, 1] + Z[1, i] * RD_P[1, 1] + Z[2, i] * RD_P[2, 1]
        s2[i] = Z[0, i] * RD_P[0, 2] + Z[1, i] * RD_P[1, 2] + Z[2, i] * RD_P[2, 2]
    ss[SS_RD_HAVE_SOL] = 1.0
    ss[SS_RD_T_OLD] = t
    ss[SS_RD_H_PREV] = h
    ss[SS_H_ABS] = h_abs * fac
    ss[SS_T_NEW] = t_new
    ss[SS_H] = h
    ss[SS_ERR] = error_norm
    if recompute_jac:
        st, nf = jac_at(kern, t_new, y_new, f_new, p, ut, uv, hint, u, yt, J)
        cnt[C_NFEV] += nf
        cnt[C_NJAC] += 1
        if st != 0:
            return ST_SINGULAR, st - 1
        ss[SS_RD_CURRENT_JAC] = 1.0
    else:
        ss[SS_RD_CURRENT_JAC] = 0.0
    return ST_SUCCESS, 0
