"""Source text of the compiled integrators, appended to every generated kernel module.

The text below is not imported as code here (this module does not import
numba); :mod:`codegen.generate` appends it to a model's kernels, where the
names ``rhs``, ``outputs``, ``events``, ``N_STATES``, ``N_INPUTS``,
``N_OUTPUTS``, ``N_EVENTS``, ``N_PARAMS`` and ``AUTONOMOUS`` are defined.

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

SOURCE = r'''
# ---------------------------------------------------------------------------
# integrators (codegen._integrator_src)
# ---------------------------------------------------------------------------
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
    """Interpolant at t_old + s h into y (s0..s6: DP stage derivatives; RB: k1, k2)."""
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
    else:
        c1 = s * (1.0 - s) / (1.0 - 2.0 * RB_D)
        c2 = s * (s - 2.0 * RB_D) / (1.0 - 2.0 * RB_D)
        for i in range(n):
            y[i] = y_old[i] + h * (c1 * s0[i] + c2 * s1[i])


dense_eval_inline = inline_kernel(dense_eval.py_func)


@leaf_kernel
def event_at(method, t_old, h, y_old, s0, s1, s2, s3, s4, s5, s6, tau, p, ut, uv, hint, u, yq, g):
    """g(tau) on the interpolant of the current step; returns the events status."""
    dense_eval(method, t_old, h, y_old, s0, s1, s2, s3, s4, s5, s6, (tau - t_old) / h, yq)
    interp_u(tau, ut, uv, hint, u)
    return events(tau, yq, u, p, g)


@leaf_kernel
def locate_root(method, t_old, h, y_old, s0, s1, s2, s3, s4, s5, s6, k, ta, tb, ga, gb, p, ut, uv, hint, u, yq, g):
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
        event_at(method, t_old, h, y_old, s0, s1, s2, s3, s4, s5, s6, b, p, ut, uv, hint, u, yq, g)
        fb = g[k]
    return b


@leaf_kernel
def lu_factor(A, piv):
    """In-place LU with partial pivoting; returns False if a pivot is zero."""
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
def write_outputs(t, y, n_out, p, ut, uv, hint, u, out_y):
    """The outputs at y into out_y[n_out]; returns the outputs status."""
    interp_u(t, ut, uv, hint, u)
    return outputs(t, y, u, p, out_y[n_out])


# rows of the (N_WORK, n) work array of integrate_core
N_WORK = 18


@kernel
def integrate(x0, p, t_eval, ut, uv, rtol, atol, h_max, h_first, max_steps, method,
              ev_term, ev_dir, ev_act, want_y, out_x, out_y, ev_t, ev_k, ev_x, info, finfo):
    """Integrate from t_eval[0] to t_eval[-1]; see the module docstring for the layout.

    Allocates the work arrays and runs :func:`integrate_core`, which is compiled
    without reference counting (no atomic increments in the step loop).
    """
    n = N_STATES
    n_ev = max(N_EVENTS, 1)
    work = np.empty((N_WORK, n))
    mwork = np.empty((2, n, n))
    ework = np.zeros((4, n_ev))
    iwork = np.zeros(n + n_ev + 1, dtype=np.int64)
    u = np.zeros(max(N_INPUTS, 1))
    integrate_core(x0, p, t_eval, ut, uv, rtol, atol, h_max, h_first, max_steps, method,
                   ev_term, ev_dir, ev_act, want_y, out_x, out_y, ev_t, ev_k, ev_x, info, finfo,
                   work, mwork, ework, iwork, u)


@leaf_kernel
def integrate_core(x0, p, t_eval, ut, uv, rtol, atol, h_max, h_first, max_steps, method,
                   ev_term, ev_dir, ev_act, want_y, out_x, out_y, ev_t, ev_k, ev_x, info, finfo,
                   work, mwork, ework, iwork, u):
    """The integrator of :func:`integrate` on caller-provided work arrays (no allocation)."""
    n = N_STATES
    n_t = t_eval.shape[0]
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
    n_ev = max(N_EVENTS, 1)
    g_old = ework[0]
    g_new = ework[1]
    g_tmp = ework[2]
    ev_root = ework[3]
    ev_order = iwork[0:n_ev]
    piv = iwork[n_ev:n_ev + n]
    hint = iwork[n_ev + n:n_ev + n + 1]
    hint[0] = 0
    for j in range(u.shape[0]):
        u[j] = 0.0
    # Rosenbrock work
    J = mwork[0]
    W = mwork[1]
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
    for k in range(N_EVENTS):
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
            st = write_outputs(t0, y, 0, p, ut, uv, hint, u, out_y)
        if st != 0:
            status = ST_SINGULAR
            detail = st - 1
            break
        n_out = 1
        if n_t == 1 or tf <= t0:
            break
        if N_INPUTS > 0:
            interp_u(t, ut, uv, hint, u)
        st = rhs(t, y, u, p, f)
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
            st = events(t, y, u, p, g_old)
            if st != 0:
                status = ST_SINGULAR
                detail = st - 1
                break
        # initial step (scipy select_initial_step), error order 4 (DP) or 2 (RB)
        span = tf - t0
        order = 4.0 if method == 0 else 2.0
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
            tc = t + h0
            if N_INPUTS > 0:
                interp_u(tc, ut, uv, hint, u)
            st = rhs(tc, yt, u, p, f_new)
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
        # ------------------------------------------------------------ steps
        while status == ST_SUCCESS:
            if t >= tf:
                break
            if nstep >= max_steps:
                status = ST_MAX_STEPS
                break
            min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
            if h_abs > h_max:
                h_abs = h_max
            elif h_abs < min_step:
                h_abs = min_step
            accepted = False
            rejected = False
            n_bad = 0
            h = 0.0
            t_new = t
            if method == 1 and not have_jac:
                # J = df/dx by forward differences, df/dt unless autonomous
                for j in range(n):
                    dj = math.sqrt(EPS) * max(1e-5, abs(y[j]))
                    yj = y[j]
                    y[j] = yj + dj
                    dj = y[j] - yj
                    if N_INPUTS > 0:
                        interp_u(t, ut, uv, hint, u)
                    st = rhs(t, y, u, p, yt)
                    nfev += 1
                    y[j] = yj
                    if st != 0:
                        status = ST_SINGULAR
                        detail = st - 1
                        break
                    for i in range(n):
                        J[i, j] = (yt[i] - f[i]) / dj
                if status != ST_SUCCESS:
                    break
                if AUTONOMOUS:
                    for i in range(n):
                        dfdt[i] = 0.0
                else:
                    dt_ = math.sqrt(EPS) * max(abs(t), 1e-3)
                    tc = t + dt_
                    if N_INPUTS > 0:
                        interp_u(tc, ut, uv, hint, u)
                    st = rhs(tc, y, u, p, yt)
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
                h = t_new - t
                h_abs = abs(h)
                st = 0
                finite = True
                if method == 0:
                    for i in range(n):
                        s0[i] = f[i]
                    for i in range(n):
                        yt[i] = y[i] + h * DP_A21 * s0[i]
                    tc = t + DP_C2 * h
                    if N_INPUTS > 0:
                        interp_u(tc, ut, uv, hint, u)
                    st = rhs(tc, yt, u, p, s1)
                    if st == 0:
                        for i in range(n):
                            yt[i] = y[i] + h * (DP_A31 * s0[i] + DP_A32 * s1[i])
                        tc = t + DP_C3 * h
                        if N_INPUTS > 0:
                            interp_u(tc, ut, uv, hint, u)
                        st = rhs(tc, yt, u, p, s2)
                    if st == 0:
                        for i in range(n):
                            yt[i] = y[i] + h * (DP_A41 * s0[i] + DP_A42 * s1[i]
                                                + DP_A43 * s2[i])
                        tc = t + DP_C4 * h
                        if N_INPUTS > 0:
                            interp_u(tc, ut, uv, hint, u)
                        st = rhs(tc, yt, u, p, s3)
                    if st == 0:
                        for i in range(n):
                            yt[i] = y[i] + h * (DP_A51 * s0[i] + DP_A52 * s1[i]
                                                + DP_A53 * s2[i] + DP_A54 * s3[i])
                        tc = t + DP_C5 * h
                        if N_INPUTS > 0:
                            interp_u(tc, ut, uv, hint, u)
                        st = rhs(tc, yt, u, p, s4)
                    if st == 0:
                        for i in range(n):
                            yt[i] = y[i] + h * (DP_A61 * s0[i] + DP_A62 * s1[i]
                                                + DP_A63 * s2[i] + DP_A64 * s3[i]
                                                + DP_A65 * s4[i])
                        tc = t + h
                        if N_INPUTS > 0:
                            interp_u(tc, ut, uv, hint, u)
                        st = rhs(tc, yt, u, p, s5)
                    if st == 0:
                        for i in range(n):
                            y_new[i] = y[i] + h * (DP_B1 * s0[i] + DP_B3 * s2[i]
                                                   + DP_B4 * s3[i] + DP_B5 * s4[i]
                                                   + DP_B6 * s5[i])
                        tc = t + h
                        if N_INPUTS > 0:
                            interp_u(tc, ut, uv, hint, u)
                        st = rhs(tc, y_new, u, p, s6)
                    nfev += 6
                    if st == 0:
                        for i in range(n):
                            f_new[i] = s6[i]
                            err[i] = h * (DP_E1 * s0[i] + DP_E3 * s2[i] + DP_E4 * s3[i]
                                          + DP_E5 * s4[i] + DP_E6 * s5[i] + DP_E7 * s6[i])
                else:
                    # W = I - h d J
                    hd = h * RB_D
                    for i in range(n):
                        for j in range(n):
                            W[i, j] = -hd * J[i, j]
                        W[i, i] += 1.0
                    ok = lu_factor(W, piv)
                    if not ok:
                        finite = False
                    else:
                        # k1 = W \ (f0 + h d T)
                        for i in range(n):
                            s0[i] = f[i] + hd * dfdt[i]
                        lu_solve(W, piv, s0)
                        for i in range(n):
                            yt[i] = y[i] + 0.5 * h * s0[i]
                        tc = t + 0.5 * h
                        if N_INPUTS > 0:
                            interp_u(tc, ut, uv, hint, u)
                        st = rhs(tc, yt, u, p, f1)
                        nfev += 1
                        if st == 0:
                            # k2 = W \ (f1 - k1) + k1
                            for i in range(n):
                                s1[i] = f1[i] - s0[i]
                            lu_solve(W, piv, s1)
                            for i in range(n):
                                s1[i] += s0[i]
                                y_new[i] = y[i] + h * s1[i]
                            tc = t + h
                            if N_INPUTS > 0:
                                interp_u(tc, ut, uv, hint, u)
                            st = rhs(tc, y_new, u, p, f_new)
                            nfev += 1
                        if st == 0:
                            # k3 = W \ (f2 - e32 (k2 - f1) - 2 (k1 - f0) + h d T)
                            for i in range(n):
                                k3[i] = (f_new[i] - RB_E32 * (s1[i] - f1[i])
                                         - 2.0 * (s0[i] - f[i]) + hd * dfdt[i])
                            lu_solve(W, piv, k3)
                            for i in range(n):
                                err[i] = h / 6.0 * (s0[i] - 2.0 * s1[i] + k3[i])
                if st != 0:
                    status = ST_SINGULAR
                    detail = st - 1
                    break
                if finite:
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
            nstep += 1
            # ---------------------------------------------------- events
            t_stop = t_new
            terminal = False
            if any_event:
                interp_u(t_new, ut, uv, hint, u)
                st = events(t_new, y_new, u, p, g_new)
                if st != 0:
                    status = ST_SINGULAR
                    detail = st - 1
                    break
                n_found = 0
                for k in range(N_EVENTS):
                    if ev_act[k] == 0:
                        continue
                    up = g_old[k] <= 0.0 and g_new[k] >= 0.0
                    down = g_old[k] >= 0.0 and g_new[k] <= 0.0
                    if (up and ev_dir[k] > 0) or (down and ev_dir[k] < 0) or \
                            ((up or down) and ev_dir[k] == 0):
                        # skip the trivial zero at the start of a step that ended on it
                        if g_old[k] == 0.0 and g_new[k] == 0.0:
                            continue
                        ev_root[k] = locate_root(method, t, h, y, s0, s1, s2, s3, s4, s5, s6, k, t, t_new, g_old[k],
                                                 g_new[k], p, ut, uv, hint, u, yq, g_tmp)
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
                for k in range(N_EVENTS):
                    g_old[k] = g_new[k]
            # ------------------------------------------- dense output on t_eval
            while n_out < n_t and t_eval[n_out] <= t_stop:
                te = t_eval[n_out]
                if te == t_new:
                    for i in range(n):
                        out_x[n_out, i] = y_new[i]
                    st = 0
                    if want_y:
                        st = write_outputs(te, y_new, n_out, p, ut, uv, hint, u, out_y)
                else:
                    dense_eval_inline(method, t, h, y, s0, s1, s2, s3, s4, s5, s6, (te - t) / h, yq)
                    for i in range(n):
                        out_x[n_out, i] = yq[i]
                    st = 0
                    if want_y:
                        st = write_outputs(te, yq, n_out, p, ut, uv, hint, u, out_y)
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


@parallel_kernel
def integrate_batch(X0, P, t_eval, ut, uv, rtol, atol, h_max, h_first, max_steps, method,
                    ev_term, ev_dir, ev_act, want_y, out_x, out_y, ev_t, ev_k, ev_x, info, finfo):
    """integrate() for every row b of X0 and P, in parallel; one bad run stops only itself."""
    B = X0.shape[0]
    for b in prange(B):
        integrate(X0[b], P[b], t_eval, ut, uv, rtol, atol, h_max, h_first, max_steps, method,
                  ev_term, ev_dir, ev_act, want_y, out_x[b], out_y[b], ev_t[b], ev_k[b],
                  ev_x[b], info[b], finfo[b])


@kernel
def rhs_many(t, X, ut, uv, p, XD, status):
    """xdot at every row of X (times t), u interpolated; status per row."""
    u = np.zeros(max(N_INPUTS, 1))
    hint = np.zeros(1, dtype=np.int64)
    for r in range(X.shape[0]):
        interp_u(t[r], ut, uv, hint, u)
        status[r] = rhs(t[r], X[r], u, p, XD[r])


@kernel
def outputs_many(t, X, ut, uv, p, Y, status):
    """Outputs at every row of X (times t), u interpolated; status per row."""
    u = np.zeros(max(N_INPUTS, 1))
    hint = np.zeros(1, dtype=np.int64)
    for r in range(X.shape[0]):
        interp_u(t[r], ut, uv, hint, u)
        status[r] = outputs(t[r], X[r], u, p, Y[r])


@kernel
def rhs_loop(n_calls, t, x, u, p, xdot):
    """Benchmark helper: n_calls RHS evaluations, perturbing t so none is hoisted."""
    acc = 0.0
    for k in range(n_calls):
        rhs(t + k * 1e-9, x, u, p, xdot)
        acc += xdot[0]
    return acc


def make_c_rhs():
    """C callback ``void rhs(double t, const double *x, const double *p, double *xdot)``.

    Inputs are held at zero; a singular mass matrix leaves NaN in ``xdot``.
    """

    @c_rhs_callback
    def c_rhs(t, x_ptr, p_ptr, xd_ptr):
        x = carray(x_ptr, (N_STATES,))
        p = carray(p_ptr, (max(N_PARAMS, 1),))
        xd = carray(xd_ptr, (N_STATES,))
        st = rhs(t, x, ZERO_U, p, xd)
        if st != 0:
            for i in range(N_STATES):
                xd[i] = np.nan

    return c_rhs


def make_c_rhs_u():
    """C callback ``int rhs_u(double t, const double *x, const double *u, const double *p,
    double *xdot)`` returning the kernel status."""

    @c_rhs_u_callback
    def c_rhs_u(t, x_ptr, u_ptr, p_ptr, xd_ptr):
        x = carray(x_ptr, (N_STATES,))
        u = carray(u_ptr, (max(N_INPUTS, 1),))
        p = carray(p_ptr, (max(N_PARAMS, 1),))
        xd = carray(xd_ptr, (N_STATES,))
        return rhs(t, x, u, p, xd)

    return c_rhs_u
'''
