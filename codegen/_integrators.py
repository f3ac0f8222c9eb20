"""The compiled integrators, independent of any model (numba source).

This file is not imported from the package: :mod:`codegen.integrators` copies
its text into the kernel cache under a content-hashed name and imports it from
there, so numba's disk cache (``cache=True``) sits next to it in a directory
the user owns, and the integrators are compiled once per installation. A model
contributes only its kernels, passed as C function addresses (``kern``)::

    int rhs(double t, const double *x, const double *u, const double *p, double *xdot)
    int outputs(double t, const double *x, const double *u, const double *p, double *y)
    int events(double t, const double *x, const double *u, const double *p, double *g)

each returning 0 or ``1 + i`` when the mass-matrix pivot of state ``i`` is
singular. ``kern`` = ``[rhs, outputs, events, autonomous]`` (int64; an unused
kernel may be 0). The call through an address is :func:`codegen._jit.call_kernel`.

Methods (``method`` argument):

0. Dormand-Prince 5(4) as scipy's ``RK45``: FSAL, error ``h * E . K``,
   norm ``rms(err / (atol + rtol * max(|y|, |y_new|)))``, step factor
   ``min(10, 0.9 * norm**-1/5)`` on acceptance (at most 1 after a rejection),
   ``max(0.2, 0.9 * norm**-1/5)`` on rejection; initial step as scipy's
   ``select_initial_step``; dense output with the 4th-order interpolant
   ``y(t + s h) = y + h * (K^T P) [s, s^2, s^3, s^4]``.
1. Rosenbrock 2(3) (Shampine & Reichelt 1997, as MATLAB's ode23s): L-stable,
   ``W = I - h d J`` with a finite-difference Jacobian ``J = df/dx`` (and
   ``df/dt`` unless the system is autonomous), dense output
   ``y(t + s h) = y + h * (s (1 - s) k1 + s (s - 2 d) k2) / (1 - 2 d)``.
2. Radau IIA of order 5 (Hairer & Wanner, *Solving ODEs II*, IV.8; the
   controller of scipy's ``Radau``): the 3-stage collocation method with nodes
   ``c = ((4 - sqrt 6)/10, (4 + sqrt 6)/10, 1)``, L-stable, stiffly accurate.
   The stage increments ``Z`` solve ``Z = h (A (x) I) F(y + Z)`` by simplified
   Newton iterations in the variables ``W = T^-1 Z`` that diagonalise ``A^-1``
   into a real eigenvalue ``gamma`` and a complex pair ``alpha +- i beta``: one
   real LU of ``gamma/h I - J`` and one complex LU of ``(alpha - i beta)/h I - J``
   per step size (kept while the step size is unchanged and Newton converges
   fast), ``J`` by forward differences, recomputed only when Newton converges
   slowly. Error ``(gamma/h I - J)^-1 (f(y) + Z^T e / h)`` (filtered, order 3),
   predictive step-size control (Gustafsson), dense output on the collocation
   polynomial ``y(t + s h) = y + Q [s, s^2, s^3]`` with ``Q = Z^T P``.

Events ``g_k(t, x) = 0`` are checked after every accepted step with scipy's
sign-change rule and located on the dense interpolant with Brent's method.

Status codes (``info[0]``), mapped to messages by :data:`codegen.model.MESSAGES`::

     0  reached the end of t_eval
     1  a terminal event occurred
    -1  singular mass matrix (info[1] = state index of the row)
    -2  step size collapsed below 10 ulp of t
    -3  step limit `max_steps` reached
    -4  non-finite state or derivative (info[1] = state index)
"""

import math
import types

import numpy as np

from codegen._jit import call_kernel, inline_kernel, kernel, leaf_kernel, parallel_kernel, prange

ST_SUCCESS = 0
ST_EVENT = 1
ST_SINGULAR = -1
ST_STEP_COLLAPSE = -2
ST_MAX_STEPS = -3
ST_NONFINITE = -4

# info[] layout
I_STATUS = 0
I_DETAIL = 1
I_NRHS = 2
I_NSTEPS = 3
I_NOUT = 4
I_NEVENTS = 5
I_NREJECT = 6
I_NJAC = 7
N_INFO = 8

# kern[] layout
K_RHS = 0
K_OUTPUTS = 1
K_EVENTS = 2
K_AUTONOMOUS = 3

# Dormand-Prince 5(4) tableau
DP_C2 = 1.0 / 5.0
DP_C3 = 3.0 / 10.0
DP_C4 = 4.0 / 5.0
DP_C5 = 8.0 / 9.0
DP_A21 = 1.0 / 5.0
DP_A31 = 3.0 / 40.0
DP_A32 = 9.0 / 40.0
DP_A41 = 44.0 / 45.0
DP_A42 = -56.0 / 15.0
DP_A43 = 32.0 / 9.0
DP_A51 = 19372.0 / 6561.0
DP_A52 = -25360.0 / 2187.0
DP_A53 = 64448.0 / 6561.0
DP_A54 = -212.0 / 729.0
DP_A61 = 9017.0 / 3168.0
DP_A62 = -355.0 / 33.0
DP_A63 = 46732.0 / 5247.0
DP_A64 = 49.0 / 176.0
DP_A65 = -5103.0 / 18656.0
DP_B1 = 35.0 / 384.0
DP_B3 = 500.0 / 1113.0
DP_B4 = 125.0 / 192.0
DP_B5 = -2187.0 / 6784.0
DP_B6 = 11.0 / 84.0
# error weights E = b5 - b4 (7 stages, FSAL)
DP_E1 = -71.0 / 57600.0
DP_E3 = 71.0 / 16695.0
DP_E4 = -71.0 / 1920.0
DP_E5 = 17253.0 / 339200.0
DP_E6 = -22.0 / 525.0
DP_E7 = 1.0 / 40.0
# dense output: y(t + s h) = y + h * sum_i K_i * sum_j P[i, j] s^(j+1)
DP_P = np.array([
    [1.0, -8048581381.0 / 2820520608.0, 8663915743.0 / 2820520608.0,
     -12715105075.0 / 11282082432.0],
    [0.0, 0.0, 0.0, 0.0],
    [0.0, 131558114200.0 / 32700410799.0, -68118460800.0 / 10900136933.0,
     87487479700.0 / 32700410799.0],
    [0.0, -1754552775.0 / 470086768.0, 14199869525.0 / 1410260304.0,
     -10690763975.0 / 1880347072.0],
    [0.0, 127303824393.0 / 49829197408.0, -318862633887.0 / 49829197408.0,
     701980252875.0 / 199316789632.0],
    [0.0, -282668133.0 / 205662961.0, 2019193451.0 / 616988883.0,
     -1453857185.0 / 822651844.0],
    [0.0, 40617522.0 / 29380423.0, -110615467.0 / 29380423.0, 69997945.0 / 29380423.0],
])

# Rosenbrock 2(3): d = 1 / (2 + sqrt 2), e32 = 6 + sqrt 2
RB_D = 1.0 / (2.0 + math.sqrt(2.0))
RB_E32 = 6.0 + math.sqrt(2.0)

# Radau IIA, 3 stages, order 5
RD_S6 = math.sqrt(6.0)
RD_C1 = (4.0 - RD_S6) / 10.0
RD_C2 = (4.0 + RD_S6) / 10.0
# error weights e (Z^T e / h is the filtered local-error source)
RD_E1 = (-13.0 - 7.0 * RD_S6) / 3.0
RD_E2 = (-13.0 + 7.0 * RD_S6) / 3.0
RD_E3 = -1.0 / 3.0
# eigenvalues of A^-1: gamma and alpha +- i beta
RD_GAMMA = 3.0 + 3.0 ** (2.0 / 3.0) - 3.0 ** (1.0 / 3.0)
RD_ALPHA = 3.0 + 0.5 * (3.0 ** (1.0 / 3.0) - 3.0 ** (2.0 / 3.0))
RD_BETA = 0.5 * (3.0 ** (5.0 / 6.0) + 3.0 ** (7.0 / 6.0))
# T^-1 A^-1 T = [[gamma, 0, 0], [0, alpha, beta], [0, -beta, alpha]]: W1 + i W2 sees alpha - i beta
RD_T = np.array([
    [0.09443876248897524, -0.14125529502095421, 0.03002919410514742],
    [0.25021312296533332, 0.20412935229379994, -0.38294211275726192],
    [1.0, 1.0, 0.0]])
RD_TI = np.array([
    [4.17871859155190428, 0.32768282076106237, 0.52337644549944951],
    [-4.17871859155190428, -0.32768282076106237, 0.47662355450055044],
    [0.50287263494578682, -2.57192694985560522, 0.59603920482822492]])
# collocation polynomial: Q = Z^T P, y(t + s h) = y + Q [s, s^2, s^3]
RD_P = np.array([
    [13.0 / 3.0 + 7.0 * RD_S6 / 3.0, -23.0 / 3.0 - 22.0 * RD_S6 / 3.0, 10.0 / 3.0 + 5.0 * RD_S6],
    [13.0 / 3.0 - 7.0 * RD_S6 / 3.0, -23.0 / 3.0 + 22.0 * RD_S6 / 3.0, 10.0 / 3.0 - 5.0 * RD_S6],
    [1.0 / 3.0, -8.0 / 3.0, 10.0 / 3.0]])
RD_NEWTON_MAXITER = 6

SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0
EPS = 2.220446049250313e-16

# rows of the (N_WORK, n) work array of integrate_core
N_WORK = 33


@leaf_kernel
def interp_u(t, ut, uv, hint, u):
    """u(t) from the piecewise-linear table (ut, uv), held constant outside it."""
    m = ut.shape[0]
    nu = uv.shape[1]
    if nu == 0:
        return
    if m == 1 or t <= ut[0]:
        for j in range(nu):
            u[j] = uv[0, j]
        return
    if t >= ut[m - 1]:
        for j in range(nu):
            u[j] = uv[m - 1, j]
        return
    k = hint[0]
    if k < 0 or k > m - 2:
        k = 0
    while k > 0 and ut[k] > t:
        k -= 1
    while k < m - 2 and ut[k + 1] < t:
        k += 1
    hint[0] = k
    dt = ut[k + 1] - ut[k]
    s = (t - ut[k]) / dt if dt > 0.0 else 1.0
    for j in range(nu):
        u[j] = uv[k, j] + s * (uv[k + 1, j] - uv[k, j])


@inline_kernel
def f_at(kern, t, y, p, ut, uv, hint, u, out):
    """rhs at (t, y) into out, with u interpolated at t when the model has inputs."""
    if uv.shape[1] > 0:
        interp_u(t, ut, uv, hint, u)
    return call_kernel(kern[K_RHS], t, y, u, p, out)


@leaf_kernel
def rms_norm(v, scale):
    n = v.shape[0]
    acc = 0.0
    for i in range(n):
        r = v[i] / scale[i]
        acc += r * r
    return math.sqrt(acc / n)


@leaf_kernel
def first_nonfinite(v):
    for i in range(v.shape[0]):
        if not math.isfinite(v[i]):
            return i
    return -1


@leaf_kernel
def dense_eval(method, t_old, h, y_old, s0, s1, s2, s3, s4, s5, s6, s, y):
    """Interpolant at t_old + s h into y.

    s0..s6: DP stage derivatives; RB: k1, k2; Radau: the columns of Q.
    """
    n = y.shape[0]
    if method == 0:
        s2_ = s * s
        s3_ = s2_ * s
        s4_ = s3_ * s
        q0 = DP_P[0, 0] * s + DP_P[0, 1] * s2_ + DP_P[0, 2] * s3_ + DP_P[0, 3] * s4_
        q2 = DP_P[2, 0] * s + DP_P[2, 1] * s2_ + DP_P[2, 2] * s3_ + DP_P[2, 3] * s4_
        q3 = DP_P[3, 0] * s + DP_P[3, 1] * s2_ + DP_P[3, 2] * s3_ + DP_P[3, 3] * s4_
        q4 = DP_P[4, 0] * s + DP_P[4, 1] * s2_ + DP_P[4, 2] * s3_ + DP_P[4, 3] * s4_
        q5 = DP_P[5, 0] * s + DP_P[5, 1] * s2_ + DP_P[5, 2] * s3_ + DP_P[5, 3] * s4_
        q6 = DP_P[6, 0] * s + DP_P[6, 1] * s2_ + DP_P[6, 2] * s3_ + DP_P[6, 3] * s4_
        for i in range(n):
            y[i] = y_old[i] + h * (q0 * s0[i] + q2 * s2[i] + q3 * s3[i] + q4 * s4[i]
                                   + q5 * s5[i] + q6 * s6[i])
    elif method == 1:
        c1 = s * (1.0 - s) / (1.0 - 2.0 * RB_D)
        c2 = s * (s - 2.0 * RB_D) / (1.0 - 2.0 * RB_D)
        for i in range(n):
            y[i] = y_old[i] + h * (c1 * s0[i] + c2 * s1[i])
    else:
        sq = s * s
        sc = sq * s
        for i in range(n):
            y[i] = y_old[i] + s * s0[i] + sq * s1[i] + sc * s2[i]


dense_eval_inline = inline_kernel(dense_eval.py_func)


@leaf_kernel
def event_at(kern, method, t_old, h, y_old, s0, s1, s2, s3, s4, s5, s6, tau, p, ut, uv, hint,
             u, yq, g):
    """g(tau) on the interpolant of the current step; returns the events status."""
    dense_eval(method, t_old, h, y_old, s0, s1, s2, s3, s4, s5, s6, (tau - t_old) / h, yq)
    interp_u(tau, ut, uv, hint, u)
    return call_kernel(kern[K_EVENTS], tau, yq, u, p, g)


@leaf_kernel
def locate_root(kern, method, t_old, h, y_old, s0, s1, s2, s3, s4, s5, s6, k, ta, tb, ga, gb,
                p, ut, uv, hint, u, yq, g):
    """Brent's method for g_k = 0 on [ta, tb] with g_k(ta) ga <= 0 <= ... gb.

    Returns the root; the bracket is narrowed to 4 eps |t| + 1e-13.
    """
    a = ta
    b = tb
    fa = ga
    fb = gb
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    c = a
    fc = fa
    d = b - a
    e = d
    for _ in range(200):
        if (fb > 0.0) == (fc > 0.0):
            c = a
            fc = fa
            d = b - a
            e = d
        if abs(fc) < abs(fb):
            a = b
            b = c
            c = a
            fa = fb
            fb = fc
            fc = fa
        tol = 4.0 * EPS * abs(b) + 0.5e-13
        m = 0.5 * (c - b)
        if abs(m) <= tol or fb == 0.0:
            return b
        if abs(e) >= tol and abs(fa) > abs(fb):
            s = fb / fa
            if a == c:
                pp = 2.0 * m * s
                q = 1.0 - s
            else:
                q = fa / fc
                r = fb / fc
                pp = s * (2.0 * m * q * (q - r) - (b - a) * (r - 1.0))
                q = (q - 1.0) * (r - 1.0) * (s - 1.0)
            if pp > 0.0:
                q = -q
            else:
                pp = -pp
            if 2.0 * pp < min(3.0 * m * q - abs(tol * q), abs(e * q)):
                e = d
                d = pp / q
            else:
                d = m
                e = m
        else:
            d = m
            e = m
        a = b
        fa = fb
        if abs(d) > tol:
            b += d
        elif m > 0.0:
            b += tol
        else:
            b -= tol
        event_at(kern, method, t_old, h, y_old, s0, s1, s2, s3, s4, s5, s6, b, p, ut, uv, hint,
                 u, yq, g)
        fb = g[k]
    return b


@leaf_kernel
def lu_factor(A, piv):
    """In-place LU with partial pivoting (real or complex); False if a pivot is zero."""
    n = A.shape[0]
    for k in range(n):
        im = k
        vm = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > vm:
                vm = abs(A[i, k])
                im = i
        piv[k] = im
        if vm == 0.0 or not math.isfinite(vm):
            return False
        if im != k:
            for j in range(n):
                tmp = A[k, j]
                A[k, j] = A[im, j]
                A[im, j] = tmp
        inv = 1.0 / A[k, k]
        for i in range(k + 1, n):
            A[i, k] *= inv
            lik = A[i, k]
            if lik != 0.0:
                for j in range(k + 1, n):
                    A[i, j] -= lik * A[k, j]
    return True


@leaf_kernel
def lu_solve(A, piv, b):
    """Solve A x = b in place with the factors of lu_factor."""
    n = A.shape[0]
    for k in range(n):
        im = piv[k]
        if im != k:
            tmp = b[k]
            b[k] = b[im]
            b[im] = tmp
    for i in range(n):
        acc = b[i]
        for j in range(i):
            acc -= A[i, j] * b[j]
        b[i] = acc
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= A[i, j] * b[j]
        b[i] = acc / A[i, i]


@leaf_kernel
def fd_jacobian(kern, t, y, f, p, ut, uv, hint, u, yt, J):
    """J = df/dx at (t, y) by forward differences (f = f(t, y)); returns the rhs status.

    Column j steps ``sqrt(eps) max(1e-5, |y_j|)``. (scipy's adaptive rule, a step
    along sign(f_j) with per-column factors, was measured worse on the Linkage
    Leg sweep: 21-30 against 18-26 failed swing subsets, 2.4-3.6x the evaluations.)
    """
    n = y.shape[0]
    for j in range(n):
        dj = math.sqrt(EPS) * max(1e-5, abs(y[j]))
        yj = y[j]
        y[j] = yj + dj
        dj = y[j] - yj
        st = f_at(kern, t, y, p, ut, uv, hint, u, yt)
        y[j] = yj
        if st != 0:
            return st
        for i in range(n):
            J[i, j] = (yt[i] - f[i]) / dj
    return 0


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
        for i in range(n):
            dW[0, i] = vr[i]
            dW[1, i] = vc[i].real
            dW[2, i] = vc[i].imag
            r0 = dW[0, i] / scale[i]
            r1 = dW[1, i] / scale[i]
            r2 = dW[2, i] / scale[i]
            acc += r0 * r0 + r1 * r1 + r2 * r2
        dw = math.sqrt(acc / (3 * n))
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


@leaf_kernel
def write_outputs(kern, t, y, n_out, p, ut, uv, hint, u, out_y):
    """The outputs at y into out_y[n_out]; returns the outputs status."""
    interp_u(t, ut, uv, hint, u)
    return call_kernel(kern[K_OUTPUTS], t, y, u, p, out_y[n_out])


@kernel
def integrate(kern, x0, p, t_eval, ut, uv, rtol, atol, h_max, h_first, max_steps, method,
              ev_term, ev_dir, ev_act, want_y, out_x, out_y, ev_t, ev_k, ev_x, info, finfo):
    """Integrate from t_eval[0] to t_eval[-1]; see the module docstring for the layout.

    Allocates the work arrays and runs :func:`integrate_core`, which is compiled
    without reference counting (no atomic increments in the step loop).
    """
    n = x0.shape[0]
    n_ev = max(ev_term.shape[0], 1)
    work = np.empty((N_WORK, n))
    mwork = np.empty((3, n, n))
    cwork = np.empty((n, n), dtype=np.complex128)
    cvec = np.empty(n, dtype=np.complex128)
    ework = np.zeros((4, n_ev))
    iwork = np.zeros(n_ev + 2 * n + 1, dtype=np.int64)
    rwork = np.zeros(4)
    u = np.zeros(max(uv.shape[1], 1))
    if n >= VEC_MIN_STATES:
        integrate_core_vec(kern, x0, p, t_eval, ut, uv, rtol, atol, h_max, h_first, max_steps,
                           method, ev_term, ev_dir, ev_act, want_y, out_x, out_y, ev_t, ev_k,
                           ev_x, info, finfo, work, mwork, cwork, cvec, ework, iwork, rwork, u)
    else:
        integrate_core(kern, x0, p, t_eval, ut, uv, rtol, atol, h_max, h_first, max_steps,
                       method, ev_term, ev_dir, ev_act, want_y, out_x, out_y, ev_t, ev_k, ev_x,
                       info, finfo, work, mwork, cwork, cvec, ework, iwork, rwork, u)


def _integrate_core(kern, x0, p, t_eval, ut, uv, rtol, atol, h_max, h_first, max_steps, method,
                   ev_term, ev_dir, ev_act, want_y, out_x, out_y, ev_t, ev_k, ev_x, info, finfo,
                   work, mwork, cwork, cvec, ework, iwork, rwork, u):
    """The integrator of :func:`integrate` on caller-provided work arrays (no allocation)."""
    n = x0.shape[0]
    n_t = t_eval.shape[0]
    autonomous = kern[K_AUTONOMOUS] != 0
    y = work[0]
    y_new = work[1]
    f = work[2]
    f_new = work[3]
    s0 = work[4]
    s1 = work[5]
    s2 = work[6]
    s3 = work[7]
    s4 = work[8]
    s5 = work[9]
    s6 = work[10]
    yt = work[11]
    yq = work[12]
    err = work[13]
    scale = work[14]
    f1 = work[15]
    k3 = work[16]
    dfdt = work[17]
    # Radau work: Z, W, stage derivatives, Newton updates (3 rows each), error source
    Z = work[18:21]
    W = work[21:24]
    Fs = work[24:27]
    dW = work[27:30]
    Z0 = work[30:33]  # the Newton guess of a step, kept for a retry with a new Jacobian
    n_events_k = ev_term.shape[0]
    n_ev = max(n_events_k, 1)
    g_old = ework[0]
    g_new = ework[1]
    g_tmp = ework[2]
    ev_root = ework[3]
    ev_order = iwork[0:n_ev]
    piv = iwork[n_ev:n_ev + n]
    piv_c = iwork[n_ev + n:n_ev + 2 * n]
    hint = iwork[n_ev + 2 * n:n_ev + 2 * n + 1]
    hint[0] = 0
    n_knots = ut.shape[0] if uv.shape[1] > 0 else 0
    knot = 0
    for j in range(u.shape[0]):
        u[j] = 0.0
    # Rosenbrock / Radau work
    J = mwork[0]
    Wm = mwork[1]
    LR = mwork[2]
    LC = cwork
    rres = rwork  # Newton results of radau_newton
    for i in range(info.shape[0]):
        info[i] = 0
    max_ev = ev_t.shape[0]
    status = ST_SUCCESS
    detail = 0
    nfev = 0
    nstep = 0
    nrej = 0
    njac = 0
    n_events = 0
    for i in range(n):
        y[i] = x0[i]
    t0 = t_eval[0]
    tf = t_eval[n_t - 1]
    t = t0
    h_abs = 0.0
    any_event = False
    for k in range(n_events_k):
        if ev_act[k] != 0:
            any_event = True
    n_out = 0
    while True:  # single pass; `break` leaves with a status
        bad = first_nonfinite(y)
        if bad >= 0:
            status = ST_NONFINITE
            detail = bad
            break
        for i in range(n):
            out_x[0, i] = y[i]
        st = 0
        if want_y:
            st = write_outputs(kern, t0, y, 0, p, ut, uv, hint, u, out_y)
        if st != 0:
            status = ST_SINGULAR
            detail = st - 1
            break
        n_out = 1
        if n_t == 1 or tf <= t0:
            break
        st = f_at(kern, t, y, p, ut, uv, hint, u, f)
        nfev += 1
        if st != 0:
            status = ST_SINGULAR
            detail = st - 1
            break
        bad = first_nonfinite(f)
        if bad >= 0:
            status = ST_NONFINITE
            detail = bad
            break
        if any_event:
            interp_u(t, ut, uv, hint, u)
            st = call_kernel(kern[K_EVENTS], t, y, u, p, g_old)
            if st != 0:
                status = ST_SINGULAR
                detail = st - 1
                break
        # initial step (scipy select_initial_step), error order 4 (DP), 2 (RB) or 3 (Radau)
        span = tf - t0
        order = 4.0 if method == 0 else (2.0 if method == 1 else 3.0)
        if h_first > 0.0:
            h_abs = min(h_first, span)
        else:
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
            nfev += 1
            if st != 0:
                status = ST_SINGULAR
                detail = st - 1
                break
            for i in range(n):
                err[i] = f_new[i] - f[i]
            d2 = rms_norm(err, scale) / h0
            if not math.isfinite(d2):
                d2 = 1e300
            if d1 <= 1e-15 and d2 <= 1e-15:
                h1 = max(1e-6, h0 * 1e-3)
            else:
                h1 = (0.01 / max(d1, d2)) ** (1.0 / (order + 1.0))
            h_abs = min(100.0 * h0, h1, span, h_max)
        err_exp = -1.0 / (order + 1.0)
        have_jac = False
        error_norm = 0.0
        # Radau state: previous step size and error (-1: none), Jacobian at the current
        # point, LU factors valid for h_lu, a previous interpolant for the Newton guess
        rd_h_old = -1.0
        rd_err_old = -1.0
        rd_current_jac = False
        rd_lu_ok = False
        rd_lu_h = 0.0
        rd_have_sol = False
        rd_t_old = t
        rd_h_prev = 0.0
        rd_safety = SAFETY
        rd_n_iter = 0
        rd_rate = -1.0
        newton_tol = max(10.0 * EPS / rtol, min(0.03, math.sqrt(rtol)))
        if method == 2:
            st = fd_jacobian(kern, t, y, f, p, ut, uv, hint, u, yt, J)
            nfev += n
            njac += 1
            if st != 0:
                status = ST_SINGULAR
                detail = st - 1
                break
            rd_current_jac = True
        # ------------------------------------------------------------ steps
        while status == ST_SUCCESS:
            if t >= tf:
                break
            if nstep >= max_steps:
                status = ST_MAX_STEPS
                break
            min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
            rd_h_start = h_abs  # the proposed step (Radau's predictive control uses it)
            if h_abs > h_max:
                h_abs = h_max
                rd_h_old = -1.0
                rd_err_old = -1.0
            elif h_abs < min_step:
                h_abs = min_step
                rd_h_old = -1.0
                rd_err_old = -1.0
            accepted = False
            rejected = False
            n_bad = 0
            h = 0.0
            t_new = t
            if method == 1 and not have_jac:
                # J = df/dx by forward differences, df/dt unless autonomous
                st = fd_jacobian(kern, t, y, f, p, ut, uv, hint, u, yt, J)
                nfev += n
                if st != 0:
                    status = ST_SINGULAR
                    detail = st - 1
                    break
                if autonomous:
                    for i in range(n):
                        dfdt[i] = 0.0
                else:
                    dt_ = math.sqrt(EPS) * max(abs(t), 1e-3)
                    st = f_at(kern, t + dt_, y, p, ut, uv, hint, u, yt)
                    nfev += 1
                    if st != 0:
                        status = ST_SINGULAR
                        detail = st - 1
                        break
                    for i in range(n):
                        dfdt[i] = (yt[i] - f[i]) / dt_
                njac += 1
                have_jac = True
            while not accepted:
                if h_abs < min_step:
                    status = ST_STEP_COLLAPSE
                    break
                t_new = t + h_abs
                if t_new > tf:
                    t_new = tf
                # a step ends at the next knot of a piecewise-linear input table: u has a
                # kink there, which a step across would smear (its error estimate misses it)
                if n_knots > 1:
                    while knot < n_knots and ut[knot] <= t + 4.0 * EPS * max(abs(t), 1.0):
                        knot += 1
                    if knot < n_knots and t_new > ut[knot]:
                        t_new = ut[knot]
                h = t_new - t
                h_abs = abs(h)
                st = 0
                finite = True
                if method == 0:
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
                            yt[i] = y[i] + h * (DP_A41 * s0[i] + DP_A42 * s1[i]
                                                + DP_A43 * s2[i])
                        st = f_at(kern, t + DP_C4 * h, yt, p, ut, uv, hint, u, s3)
                    if st == 0:
                        for i in range(n):
                            yt[i] = y[i] + h * (DP_A51 * s0[i] + DP_A52 * s1[i]
                                                + DP_A53 * s2[i] + DP_A54 * s3[i])
                        st = f_at(kern, t + DP_C5 * h, yt, p, ut, uv, hint, u, s4)
                    if st == 0:
                        for i in range(n):
                            yt[i] = y[i] + h * (DP_A61 * s0[i] + DP_A62 * s1[i]
                                                + DP_A63 * s2[i] + DP_A64 * s3[i]
                                                + DP_A65 * s4[i])
                        st = f_at(kern, t + h, yt, p, ut, uv, hint, u, s5)
                    if st == 0:
                        for i in range(n):
                            y_new[i] = y[i] + h * (DP_B1 * s0[i] + DP_B3 * s2[i]
                                                   + DP_B4 * s3[i] + DP_B5 * s4[i]
                                                   + DP_B6 * s5[i])
                        st = f_at(kern, t + h, y_new, p, ut, uv, hint, u, s6)
                    nfev += 6
                    if st == 0:
                        for i in range(n):
                            f_new[i] = s6[i]
                            err[i] = h * (DP_E1 * s0[i] + DP_E3 * s2[i] + DP_E4 * s3[i]
                                          + DP_E5 * s4[i] + DP_E6 * s5[i] + DP_E7 * s6[i])
                elif method == 1:
                    # W = I - h d J
                    hd = h * RB_D
                    for i in range(n):
                        for j in range(n):
                            Wm[i, j] = -hd * J[i, j]
                        Wm[i, i] += 1.0
                    ok = lu_factor(Wm, piv)
                    if not ok:
                        finite = False
                    else:
                        # k1 = W \ (f0 + h d T)
                        for i in range(n):
                            s0[i] = f[i] + hd * dfdt[i]
                        lu_solve(Wm, piv, s0)
                        for i in range(n):
                            yt[i] = y[i] + 0.5 * h * s0[i]
                        st = f_at(kern, t + 0.5 * h, yt, p, ut, uv, hint, u, f1)
                        nfev += 1
                        if st == 0:
                            # k2 = W \ (f1 - k1) + k1
                            for i in range(n):
                                s1[i] = f1[i] - s0[i]
                            lu_solve(Wm, piv, s1)
                            for i in range(n):
                                s1[i] += s0[i]
                                y_new[i] = y[i] + h * s1[i]
                            st = f_at(kern, t + h, y_new, p, ut, uv, hint, u, f_new)
                            nfev += 1
                        if st == 0:
                            # k3 = W \ (f2 - e32 (k2 - f1) - 2 (k1 - f0) + h d T)
                            for i in range(n):
                                k3[i] = (f_new[i] - RB_E32 * (s1[i] - f1[i])
                                         - 2.0 * (s0[i] - f[i]) + hd * dfdt[i])
                            lu_solve(Wm, piv, k3)
                            for i in range(n):
                                err[i] = h / 6.0 * (s0[i] - 2.0 * s1[i] + k3[i])
                else:
                    # ---- Radau IIA 5: Newton guess from the previous collocation polynomial
                    if rd_have_sol:
                        for s in range(3):
                            cs = RD_C1 if s == 0 else (RD_C2 if s == 1 else 1.0)
                            x_ = (t + cs * h - rd_t_old) / rd_h_prev
                            xq = x_ * x_
                            xc = xq * x_
                            for i in range(n):
                                # y_prev(t + c h) - y, with y = y_prev(1)
                                Z0[s, i] = ((x_ - 1.0) * s0[i] + (xq - 1.0) * s1[i]
                                            + (xc - 1.0) * s2[i])
                    else:
                        for s in range(3):
                            for i in range(n):
                                Z0[s, i] = 0.0
                    for i in range(n):
                        scale[i] = atol[i] + abs(y[i]) * rtol
                    converged = False
                    lu_ok = True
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
                        st = radau_newton(kern, t, y, h, Z, W, Fs, dW, scale, newton_tol, LR,
                                          LC, piv, piv_c, p, ut, uv, hint, u, yt, err, cvec,
                                          rres)
                        nfev += int(rres[3])
                        if st != 0:
                            break
                        converged = rres[0] > 0.0
                        rd_n_iter = int(rres[1])
                        rd_rate = rres[2]
                        if converged or rd_current_jac:
                            break
                        st = fd_jacobian(kern, t, y, f, p, ut, uv, hint, u, yt, J)
                        nfev += n
                        njac += 1
                        if st != 0:
                            break
                        rd_current_jac = True
                        rd_lu_ok = False
                    if st == 0 and not converged:
                        # Newton failed (or a singular iteration matrix): halve the step
                        h_abs *= 0.5
                        rd_lu_ok = False
                        nrej += 1
                        continue
                    if st == 0:
                        for i in range(n):
                            y_new[i] = y[i] + Z[2, i]
                            # error source f + Z^T e / h, solved with the real factors
                            err[i] = f[i] + (RD_E1 * Z[0, i] + RD_E2 * Z[1, i]
                                             + RD_E3 * Z[2, i]) / h
                            f_new[i] = err[i]  # keep f + Z^T e / h for a second estimate
                        lu_solve(LR, piv, err)
                        rd_safety = SAFETY * (2 * RD_NEWTON_MAXITER + 1) / (
                            2 * RD_NEWTON_MAXITER + rd_n_iter)
                        # f_new is evaluated after acceptance; finiteness of y_new only here
                        acc = 0.0
                        all_finite = True
                        for i in range(n):
                            sc = atol[i] + max(abs(y[i]), abs(y_new[i])) * rtol
                            scale[i] = sc
                            r = err[i] / sc
                            acc += r * r
                            if not math.isfinite(y_new[i]):
                                all_finite = False
                        error_norm = math.sqrt(acc / n)
                        if rejected and error_norm > 1.0 and all_finite:
                            # a second, filtered estimate after a rejection (Hairer & Wanner)
                            for i in range(n):
                                yt[i] = y[i] + err[i]
                            st = f_at(kern, t, yt, p, ut, uv, hint, u, f1)
                            nfev += 1
                            if st == 0:
                                for i in range(n):
                                    err[i] = f1[i] + (f_new[i] - f[i])
                                lu_solve(LR, piv, err)
                                acc = 0.0
                                for i in range(n):
                                    r = err[i] / scale[i]
                                    acc += r * r
                                error_norm = math.sqrt(acc / n)
                        if st == 0:
                            if not (all_finite and math.isfinite(error_norm)):
                                finite = False
                            elif error_norm > 1.0:
                                fac = radau_factor(h_abs, rd_h_old, error_norm, rd_err_old)
                                h_abs *= max(MIN_FACTOR, rd_safety * fac)
                                rd_lu_ok = False
                                rejected = True
                                nrej += 1
                                continue
                            else:
                                st = f_at(kern, t_new, y_new, p, ut, uv, hint, u, f_new)
                                nfev += 1
                                if st == 0:
                                    if first_nonfinite(f_new) >= 0:
                                        finite = False
                                    else:
                                        accepted = True
                                        continue
                if st != 0:
                    status = ST_SINGULAR
                    detail = st - 1
                    break
                if finite and method != 2:
                    # rms_norm(err, scale) with scale = atol + rtol max(|y|, |y_new|),
                    # and the finiteness of y_new and f_new, in one pass
                    acc = 0.0
                    all_finite = True
                    for i in range(n):
                        sc = atol[i] + max(abs(y[i]), abs(y_new[i])) * rtol
                        r = err[i] / sc
                        acc += r * r
                        if not (math.isfinite(y_new[i]) and math.isfinite(f_new[i])):
                            all_finite = False
                    error_norm = math.sqrt(acc / n)
                    finite = math.isfinite(error_norm) and all_finite
                if not finite:
                    # a non-finite trial step: shrink and retry, give up after 60 tries
                    n_bad += 1
                    nrej += 1
                    if n_bad > 60:
                        status = ST_NONFINITE
                        bad = first_nonfinite(f_new)
                        if bad < 0:
                            bad = first_nonfinite(y_new)
                        detail = max(bad, 0)
                        break
                    h_abs *= MIN_FACTOR
                    rd_lu_ok = False
                    rejected = True
                    continue
                if error_norm < 1.0:
                    if error_norm == 0.0:
                        factor = MAX_FACTOR
                    else:
                        factor = min(MAX_FACTOR, SAFETY * error_norm ** err_exp)
                    if rejected:
                        factor = min(1.0, factor)
                    h_abs *= factor
                    accepted = True
                else:
                    h_abs *= max(MIN_FACTOR, SAFETY * error_norm ** err_exp)
                    rejected = True
                    nrej += 1
            if not accepted:
                break
            if method == 2:
                # after acceptance: the next step size, Jacobian and LU reuse
                recompute_jac = rd_n_iter > 2 and rd_rate > 1e-3
                fac = min(MAX_FACTOR,
                          rd_safety * radau_factor(h_abs, rd_h_old, error_norm, rd_err_old))
                if not recompute_jac and fac < 1.2:
                    fac = 1.0
                else:
                    rd_lu_ok = False
                rd_h_old = rd_h_start
                rd_err_old = error_norm
                # Q = Z^T P into s0, s1, s2 (the interpolant of this step)
                for i in range(n):
                    s0[i] = Z[0, i] * RD_P[0, 0] + Z[1, i] * RD_P[1, 0] + Z[2, i] * RD_P[2, 0]
                    s1[i] = Z[0, i] * RD_P[0, 1] + Z[1, i] * RD_P[1, 1] + Z[2, i] * RD_P[2, 1]
                    s2[i] = Z[0, i] * RD_P[0, 2] + Z[1, i] * RD_P[1, 2] + Z[2, i] * RD_P[2, 2]
                rd_have_sol = True
                rd_t_old = t
                rd_h_prev = h
                h_next = h_abs * fac
                if recompute_jac:
                    st = fd_jacobian(kern, t_new, y_new, f_new, p, ut, uv, hint, u, yt, J)
                    nfev += n
                    njac += 1
                    if st != 0:
                        status = ST_SINGULAR
                        detail = st - 1
                        break
                    rd_current_jac = True
                else:
                    rd_current_jac = False
            nstep += 1
            # ---------------------------------------------------- events
            t_stop = t_new
            terminal = False
            if any_event:
                interp_u(t_new, ut, uv, hint, u)
                st = call_kernel(kern[K_EVENTS], t_new, y_new, u, p, g_new)
                if st != 0:
                    status = ST_SINGULAR
                    detail = st - 1
                    break
                n_found = 0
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
                        ev_root[k] = locate_root(kern, method, t, h, y, s0, s1, s2, s3, s4, s5,
                                                 s6, k, t, t_new, g_old[k], g_new[k], p, ut, uv,
                                                 hint, u, yq, g_tmp)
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
                    if n_events < max_ev:
                        ev_t[n_events] = te
                        ev_k[n_events] = k
                        dense_eval(method, t, h, y, s0, s1, s2, s3, s4, s5, s6, (te - t) / h, yq)
                        for i in range(n):
                            ev_x[n_events, i] = yq[i]
                    n_events += 1
                    if ev_term[k] != 0:
                        terminal = True
                        t_stop = te
                        break
                for k in range(n_events_k):
                    g_old[k] = g_new[k]
            # ------------------------------------------- dense output on t_eval
            while n_out < n_t and t_eval[n_out] <= t_stop:
                te = t_eval[n_out]
                if te == t_new:
                    for i in range(n):
                        out_x[n_out, i] = y_new[i]
                    st = 0
                    if want_y:
                        st = write_outputs(kern, te, y_new, n_out, p, ut, uv, hint, u, out_y)
                else:
                    dense_eval_inline(method, t, h, y, s0, s1, s2, s3, s4, s5, s6, (te - t) / h,
                                      yq)
                    for i in range(n):
                        out_x[n_out, i] = yq[i]
                    st = 0
                    if want_y:
                        st = write_outputs(kern, te, yq, n_out, p, ut, uv, hint, u, out_y)
                if st != 0:
                    status = ST_SINGULAR
                    detail = st - 1
                    break
                n_out += 1
            if status != ST_SUCCESS:
                break
            if terminal:
                status = ST_EVENT
                t = t_stop
                break
            t = t_new
            for i in range(n):
                y[i] = y_new[i]
                f[i] = f_new[i]
            have_jac = False
            if method == 2:
                h_abs = h_next
        break
    info[I_STATUS] = status
    info[I_DETAIL] = detail
    info[I_NRHS] = nfev
    info[I_NSTEPS] = nstep
    info[I_NOUT] = n_out
    info[I_NEVENTS] = n_events
    info[I_NREJECT] = nrej
    info[I_NJAC] = njac
    finfo[0] = t
    finfo[1] = h_abs


def _renamed(fn, name):
    """``fn`` under another name (numba caches a function by its name: two builds, two files)."""
    g = types.FunctionType(fn.__code__, fn.__globals__, name, fn.__defaults__, fn.__closure__)
    g.__qualname__ = name
    g.__doc__ = fn.__doc__
    return g


# Two builds of one integrator: the loops over the states run scalar (compiled without the
# loop vectorizer, which codegen.integrators arranges) for small n, vectorised for larger n.
# Measured (Dormand-Prince, whole simulations): the double pendulum (n = 4) 0.245 ms scalar
# against 0.33-0.44 ms vectorised (runtime alias checks, a vector body that never runs); the
# Linkage Leg swing (n = 13) 23-75 us vectorised against 29-84 us scalar.
VEC_MIN_STATES = 8
integrate_core = leaf_kernel(_renamed(_integrate_core, "integrate_core"))
integrate_core_vec = leaf_kernel(_renamed(_integrate_core, "integrate_core_vec"))


@parallel_kernel
def integrate_batch(kern, X0, P, t_eval, ut, uv, rtol, atol, h_max, h_first, max_steps, method,
                    ev_term, ev_dir, ev_act, want_y, out_x, out_y, ev_t, ev_k, ev_x, info, finfo):
    """integrate() for every row b of X0 and P, in parallel; one bad run stops only itself."""
    B = X0.shape[0]
    for b in prange(B):
        integrate(kern, X0[b], P[b], t_eval, ut, uv, rtol, atol, h_max, h_first, max_steps,
                  method, ev_term, ev_dir, ev_act, want_y, out_x[b], out_y[b], ev_t[b], ev_k[b],
                  ev_x[b], info[b], finfo[b])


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
