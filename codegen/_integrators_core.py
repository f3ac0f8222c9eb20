"""The compiled integrators, part 1 of 3: tableaux and the helpers every method shares.

The integrator source is three files, joined in the order ``_integrators_core``,
``_integrators_steps``, ``_integrators`` (their imports of each other dropped)
into one module that :mod:`codegen.integrators` writes into the kernel cache
under a content hash and compiles once per installation; see
:mod:`codegen._integrators` for the methods and :mod:`codegen._abi` for the
calling convention. Nothing here is imported from the package at run time.
"""

import math

import numpy as np

from codegen._abi import K_EVENTS, K_JAC, K_OUTPUTS, K_RHS
from codegen._jit import call_kernel, inline_kernel, leaf_kernel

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
# the same quartic interpolant in Hairer's nested form (DOPRI5's CONTD5), which costs 4
# multiplications and 4 additions per state and output row, against 7 and 6 of the P form:
#   y(t + s h) = y + s (r1 + (1 - s) (r2 + s (r3 + (1 - s) r4)))
#   r1 = y_new - y, r2 = h K1 - r1, r3 = r1 - h K7 - r2, r4 = h sum_i D_i K_i,
# with D_i = P[i, 3] (the s^4 column); r1..r4 are formed once per step (dp_dense_coeffs)
DP_D1, DP_D3, DP_D4, DP_D5, DP_D6, DP_D7 = (float(DP_P[i, 3]) for i in (0, 2, 3, 4, 5, 6))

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
    """rhs at (t, y) into out, with u interpolated at t when the model has inputs (a
    one-row table, a constant input, is copied here: no call of :func:`interp_u`)."""
    nu = uv.shape[1]
    if nu > 0:
        if ut.shape[0] == 1:
            for j in range(nu):
                u[j] = uv[0, j]
        else:
            interp_u(t, ut, uv, hint, u)
    return call_kernel(kern[K_RHS], t, y, u, p, out)


@leaf_kernel
def rms_norm(v, scale):
    """rms(v / scale) over the entries whose scale is finite (an infinite absolute
    tolerance takes an entry out of every norm: not error-controlled); 0 if none is."""
    n = v.shape[0]
    acc = 0.0
    m = 0
    for i in range(n):
        if scale[i] == math.inf:
            continue
        r = v[i] / scale[i]
        acc += r * r
        m += 1
    return math.sqrt(acc / m) if m > 0 else 0.0


@leaf_kernel
def first_nonfinite(v):
    for i in range(v.shape[0]):
        if not math.isfinite(v[i]):
            return i
    return -1


@leaf_kernel
def dp_dense_coeffs(h, y, y_new, s0, s2, s3, s4, s5, s6, r1, r2, r3, r4):
    """The dense-output rows r1..r4 of an accepted Dormand-Prince step (s0..s6: its stages)."""
    for i in range(y.shape[0]):
        a0 = s0[i]
        a6 = s6[i]
        d1 = y_new[i] - y[i]
        d2 = h * a0 - d1
        r1[i] = d1
        r2[i] = d2
        r3[i] = d1 - h * a6 - d2
        r4[i] = h * (DP_D1 * a0 + DP_D3 * s2[i] + DP_D4 * s3[i] + DP_D5 * s4[i]
                     + DP_D6 * s5[i] + DP_D7 * a6)


@leaf_kernel
def dense_eval(method, t_old, h, y_old, c0, c1, c2, c3, s, y):
    """Interpolant at t_old + s h into y.

    c0..c3: DP the rows r1..r4 of :func:`dp_dense_coeffs`; RB: k1, k2; Radau: the columns
    of Q.
    """
    n = y.shape[0]
    if method == 0:
        s1 = 1.0 - s
        for i in range(n):
            y[i] = y_old[i] + s * (c0[i] + s1 * (c1[i] + s * (c2[i] + s1 * c3[i])))
    elif method == 1:
        c1_ = s * (1.0 - s) / (1.0 - 2.0 * RB_D)
        c2_ = s * (s - 2.0 * RB_D) / (1.0 - 2.0 * RB_D)
        for i in range(n):
            y[i] = y_old[i] + h * (c1_ * c0[i] + c2_ * c1[i])
    else:
        sq = s * s
        sc = sq * s
        for i in range(n):
            y[i] = y_old[i] + s * c0[i] + sq * c1[i] + sc * c2[i]


dense_eval_inline = inline_kernel(dense_eval.py_func)


@leaf_kernel
def event_at(kern, method, t_old, h, y_old, c0, c1, c2, c3, tau, p, ut, uv, hint, u, yq, g):
    """g(tau) on the interpolant of the current step; returns the events status."""
    dense_eval(method, t_old, h, y_old, c0, c1, c2, c3, (tau - t_old) / h, yq)
    interp_u(tau, ut, uv, hint, u)
    return call_kernel(kern[K_EVENTS], tau, yq, u, p, g)


@leaf_kernel
def locate_root(kern, method, t_old, h, y_old, c0, c1, c2, c3, k, ta, tb, ga, gb, p, ut, uv,
                hint, u, yq, g):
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
        event_at(kern, method, t_old, h, y_old, c0, c1, c2, c3, b, p, ut, uv, hint, u, yq, g)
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
def jac_at(kern, t, y, f, p, ut, uv, hint, u, yt, J):
    """J = df/dx at (t, y): the model's Jacobian kernel (``K_JAC``) when it has one, else
    :func:`fd_jacobian`; returns ``(rhs status, rhs evaluations spent)``."""
    if kern[K_JAC] != 0:
        interp_u(t, ut, uv, hint, u)
        return call_kernel(kern[K_JAC], t, y, u, p, J), 0
    return fd_jacobian(kern, t, y, f, p, ut, uv, hint, u, yt, J), y.shape[0]

@leaf_kernel
def write_outputs(kern, t, y, n_out, p, ut, uv, hint, u, out_y):
    """The outputs at y into out_y[n_out]; returns the outputs status."""
    interp_u(t, ut, uv, hint, u)
    return call_kernel(kern[K_OUTPUTS], t, y, u, p, out_y[n_out])

