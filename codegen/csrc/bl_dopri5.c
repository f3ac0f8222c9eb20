/* bondleg: Dormand-Prince 5(4) with events (see bl_dopri5.h). Part of bondleg (MIT licence). */
#include "bl_dopri5.h"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <float.h>
#include <math.h>
#include <string.h>

/* Dormand-Prince 5(4) tableau */
#define DP_C2 (1.0 / 5.0)
#define DP_C3 (3.0 / 10.0)
#define DP_C4 (4.0 / 5.0)
#define DP_C5 (8.0 / 9.0)
#define DP_A21 (1.0 / 5.0)
#define DP_A31 (3.0 / 40.0)
#define DP_A32 (9.0 / 40.0)
#define DP_A41 (44.0 / 45.0)
#define DP_A42 (-56.0 / 15.0)
#define DP_A43 (32.0 / 9.0)
#define DP_A51 (19372.0 / 6561.0)
#define DP_A52 (-25360.0 / 2187.0)
#define DP_A53 (64448.0 / 6561.0)
#define DP_A54 (-212.0 / 729.0)
#define DP_A61 (9017.0 / 3168.0)
#define DP_A62 (-355.0 / 33.0)
#define DP_A63 (46732.0 / 5247.0)
#define DP_A64 (49.0 / 176.0)
#define DP_A65 (-5103.0 / 18656.0)
#define DP_B1 (35.0 / 384.0)
#define DP_B3 (500.0 / 1113.0)
#define DP_B4 (125.0 / 192.0)
#define DP_B5 (-2187.0 / 6784.0)
#define DP_B6 (11.0 / 84.0)
/* error weights E = b5 - b4 (7 stages, FSAL) */
#define DP_E1 (-71.0 / 57600.0)
#define DP_E3 (71.0 / 16695.0)
#define DP_E4 (-71.0 / 1920.0)
#define DP_E5 (17253.0 / 339200.0)
#define DP_E6 (-22.0 / 525.0)
#define DP_E7 (1.0 / 40.0)

/* dense output, the quartic of scipy's RK45 in Hairer's nested form (DOPRI5's CONTD5):
 * y(t + s h) = y + s (r1 + (1 - s) (r2 + s (r3 + (1 - s) r4))), r1 = y_new - y,
 * r2 = h K1 - r1, r3 = r1 - h K7 - r2, r4 = h sum_i D_i K_i (D_i: the s^4 column of P) */
#define DP_D1 (-12715105075.0 / 11282082432.0)
#define DP_D3 (87487479700.0 / 32700410799.0)
#define DP_D4 (-10690763975.0 / 1880347072.0)
#define DP_D5 (701980252875.0 / 199316789632.0)
#define DP_D6 (-1453857185.0 / 822651844.0)
#define DP_D7 (69997945.0 / 29380423.0)

#define SAFETY 0.9
#define MIN_FACTOR 0.2
#define MAX_FACTOR 10.0
#define EPS 2.220446049250313e-16

static int imax(int a, int b) { return a > b ? a : b; }
static double dmax(double a, double b) { return a > b ? a : (b > a ? b : a); }
static double dmin(double a, double b) { return a < b ? a : (b < a ? b : a); }

const char *bl_status_message(int status)
{
    switch (status) {
    case BL_SUCCESS: return "The run reached its end time.";
    case BL_EVENT: return "A termination event occurred.";
    case BL_SINGULAR: return "Singular mass matrix";
    case BL_STEP_COLLAPSE: return "Step size collapsed: the required step is below 10 ulp of t.";
    case BL_MAX_STEPS: return "Too many steps: `max_steps` reached.";
    case BL_NONFINITE: return "Non-finite state or derivative";
    default: return "unknown status";
    }
}

size_t bl_dp_work_size(const bl_model *m)
{
    size_t n = (size_t)m->n_states;
    size_t ne = (size_t)imax(m->n_events, 1);
    size_t nu = (size_t)imax(m->n_inputs, 1);
    return sizeof(double) * (20 * n + nu + 4 * ne) + sizeof(int) * (4 * ne);
}

void bl_dp_setup(bl_dopri5 *s, const bl_model *m, void *work)
{
    int n = m->n_states;
    int ne = imax(m->n_events, 1);
    int nu = imax(m->n_inputs, 1);
    double *d = (double *)work;
    memset(s, 0, sizeof(*s));
    memset(work, 0, bl_dp_work_size(m));
    s->m = m;
    s->atol = d; d += n;
    s->y = d; d += n;
    s->f = d; d += n;
    s->y_new = d; d += n;
    s->f_new = d; d += n;
    for (int j = 0; j < 7; ++j) { s->k[j] = d; d += n; }
    for (int j = 0; j < 4; ++j) { s->dc[j] = d; d += n; }
    s->yt = d; d += n;
    s->yq = d; d += n;
    s->err = d; d += n;
    s->scale = d; d += n;
    s->u = d; d += nu;
    s->g_old = d; d += ne;
    s->g_new = d; d += ne;
    s->g_tmp = d; d += ne;
    s->ev_root = d; d += ne;
    int *iw = (int *)d;
    s->ev_term = iw; iw += ne;
    s->ev_dir = iw; iw += ne;
    s->ev_act = iw; iw += ne;
    s->ev_order = iw;
    s->rtol = 1e-6;
    for (int i = 0; i < n; ++i) s->atol[i] = 1e-9;
    s->h_max = INFINITY;
    s->h_first = 0.0;
    s->max_steps = 1000000;
    for (int k = 0; k < m->n_events; ++k) {
        s->ev_term[k] = m->event_terminal[k];
        s->ev_dir[k] = m->event_direction[k];
        s->ev_act[k] = 1;
    }
    s->last_event = -1;
}

void bl_dp_inputs(bl_dopri5 *s, double t)
{
    if (s->m->n_inputs > 0 && s->input) s->input(s->input_ctx, t, s->u);
}

void bl_table_input(void *ctx, double t, double *u)
{
    bl_table *tb = (bl_table *)ctx;
    long m = tb->n;
    int nu = tb->n_inputs;
    const double *ut = tb->times, *uv = tb->values;
    if (nu == 0) return;
    if (m == 1 || t <= ut[0]) {
        for (int j = 0; j < nu; ++j) u[j] = uv[j];
        return;
    }
    if (t >= ut[m - 1]) {
        for (int j = 0; j < nu; ++j) u[j] = uv[(m - 1) * nu + j];
        return;
    }
    long k = tb->hint;
    if (k < 0 || k > m - 2) k = 0;
    while (k > 0 && ut[k] > t) k -= 1;
    while (k < m - 2 && ut[k + 1] < t) k += 1;
    tb->hint = k;
    double dt = ut[k + 1] - ut[k];
    double sf = dt > 0.0 ? (t - ut[k]) / dt : 1.0;
    for (int j = 0; j < nu; ++j)
        u[j] = uv[k * nu + j] + sf * (uv[(k + 1) * nu + j] - uv[k * nu + j]);
}

/* rms(v / scale) over the entries whose scale is finite (an infinite absolute tolerance
 * takes an entry out of every norm); 0 if none is */
static double rms_norm(const double *v, const double *scale, int n)
{
    double acc = 0.0;
    int m = 0;
    for (int i = 0; i < n; ++i) {
        if (scale[i] == INFINITY) continue;
        double r = v[i] / scale[i];
        acc += r * r;
        m += 1;
    }
    return m > 0 ? sqrt(acc / m) : 0.0;
}

static int first_nonfinite(const double *v, int n)
{
    for (int i = 0; i < n; ++i)
        if (!isfinite(v[i])) return i;
    return -1;
}

/* the rows r1..r4 of the accepted step, from its stages */
static void dense_coeffs(bl_dopri5 *s)
{
    int n = s->m->n_states;
    double h = s->h;
    double *const *k = s->k;
    double *r1 = s->dc[0], *r2 = s->dc[1], *r3 = s->dc[2], *r4 = s->dc[3];
    const double *y_old = s->y, *y_new = s->y_new;
    for (int i = 0; i < n; ++i) {
        double a0 = k[0][i], a6 = k[6][i];
        double d1 = y_new[i] - y_old[i];
        double d2 = h * a0 - d1;
        r1[i] = d1;
        r2[i] = d2;
        r3[i] = d1 - h * a6 - d2;
        r4[i] = h * (DP_D1 * a0 + DP_D3 * k[2][i] + DP_D4 * k[3][i] + DP_D5 * k[4][i]
                     + DP_D6 * k[5][i] + DP_D7 * a6);
    }
    s->dense_ok = 1;
}

void bl_dp_dense(bl_dopri5 *s, double tq, double *y)
{
    int n = s->m->n_states;
    double h = s->h;
    const double *r1 = s->dc[0], *r2 = s->dc[1], *r3 = s->dc[2], *r4 = s->dc[3];
    const double *y_old = s->y;
    if (!s->dense_ok) dense_coeffs(s);
    double sf = (tq - s->t) / h;
    double s1 = 1.0 - sf;
    int i = 0;
#if defined(__SSE2__)
    /* two states at a time: the same multiplications and additions in the same order (so
     * the same bits as the scalar loop and codegen's compiled integrator) */
    const __m128d vs = _mm_set1_pd(sf), vs1 = _mm_set1_pd(s1);
    for (; i + 2 <= n; i += 2) {
        __m128d a = _mm_add_pd(_mm_loadu_pd(r3 + i), _mm_mul_pd(vs1, _mm_loadu_pd(r4 + i)));
        a = _mm_add_pd(_mm_loadu_pd(r2 + i), _mm_mul_pd(vs, a));
        a = _mm_add_pd(_mm_loadu_pd(r1 + i), _mm_mul_pd(vs1, a));
        _mm_storeu_pd(y + i, _mm_add_pd(_mm_loadu_pd(y_old + i), _mm_mul_pd(vs, a)));
    }
#endif
    for (; i < n; ++i)
        y[i] = y_old[i] + sf * (r1[i] + s1 * (r2[i] + sf * (r3[i] + s1 * r4[i])));
}

/* one state of four rows: the same operations as bl_dp_dense */
#define BL_ROW4(I, A0, A1, A2, A3, YI)                                                    \
    do {                                                                                 \
        xa[I] = YI + sa * (A0 + ua * (A1 + sa * (A2 + ua * A3)));                         \
        xb[I] = YI + sb * (A0 + ub * (A1 + sb * (A2 + ub * A3)));                         \
        xc[I] = YI + sc * (A0 + uc * (A1 + sc * (A2 + uc * A3)));                         \
        xd[I] = YI + sd * (A0 + ud * (A1 + sd * (A2 + ud * A3)));                         \
    } while (0)

long bl_dp_dense_rows(bl_dopri5 *s, const double *t_eval, long j, long n_t, double *out_x)
{
    const int n = s->m->n_states;
    const double t = s->t, h = s->h, t_new = s->t_new, t_stop = s->t_stop;
    if (j < n_t && t_eval[j] < t_new && t_eval[j] <= t_stop && !s->dense_ok) dense_coeffs(s);
    const double *r1 = s->dc[0], *r2 = s->dc[1], *r3 = s->dc[2], *r4 = s->dc[3];
    const double *y = s->y;
    /* four rows at a time (their chains overlap), for 8 states or more */
    while (n >= 8 && j + 3 < n_t && t_eval[j + 3] < t_new && t_eval[j + 3] <= t_stop) {
        const double sa = (t_eval[j] - t) / h, sb = (t_eval[j + 1] - t) / h;
        const double sc = (t_eval[j + 2] - t) / h, sd = (t_eval[j + 3] - t) / h;
        const double ua = 1.0 - sa, ub = 1.0 - sb, uc = 1.0 - sc, ud = 1.0 - sd;
        double *xa = out_x + j * n, *xb = xa + n, *xc = xb + n, *xd = xc + n;
        int i = 0;
#if defined(__SSE2__)
        const __m128d vsa = _mm_set1_pd(sa), vsb = _mm_set1_pd(sb), vsc = _mm_set1_pd(sc),
                      vsd = _mm_set1_pd(sd), vua = _mm_set1_pd(ua), vub = _mm_set1_pd(ub),
                      vuc = _mm_set1_pd(uc), vud = _mm_set1_pd(ud);
        for (; i + 2 <= n; i += 2) {
            const __m128d a0 = _mm_loadu_pd(r1 + i), a1 = _mm_loadu_pd(r2 + i),
                          a2 = _mm_loadu_pd(r3 + i), a3 = _mm_loadu_pd(r4 + i),
                          yi = _mm_loadu_pd(y + i);
#define BL_ROW2(X, VS, VU)                                                                 \
    _mm_storeu_pd((X) + i, _mm_add_pd(yi, _mm_mul_pd(VS, _mm_add_pd(a0, _mm_mul_pd(VU,      \
        _mm_add_pd(a1, _mm_mul_pd(VS, _mm_add_pd(a2, _mm_mul_pd(VU, a3)))))))))
            BL_ROW2(xa, vsa, vua);
            BL_ROW2(xb, vsb, vub);
            BL_ROW2(xc, vsc, vuc);
            BL_ROW2(xd, vsd, vud);
#undef BL_ROW2
        }
#endif
        for (; i < n; ++i) BL_ROW4(i, r1[i], r2[i], r3[i], r4[i], y[i]);
        j += 4;
    }
    while (j < n_t && t_eval[j] <= t_stop) {
        double *xr = out_x + j * n;
        if (t_eval[j] == t_new) {
            for (int i = 0; i < n; ++i) xr[i] = s->y_new[i];
        } else {
            bl_dp_dense(s, t_eval[j], xr);
        }
        j += 1;
    }
    return j;
}
#undef BL_ROW4

/* g(tau) on the interpolant of the current step; the status of the events kernel */
static int event_at(bl_dopri5 *s, double tau)
{
    bl_dp_dense(s, tau, s->yq);
    bl_dp_inputs(s, tau);
    return s->m->events(tau, s->yq, s->u, s->p, s->g_tmp);
}

/* Brent's method for g_k = 0 on [ta, tb]; the bracket is narrowed to 4 eps |t| + 1e-13 */
static double locate_root(bl_dopri5 *s, int k, double ta, double tb, double ga, double gb)
{
    double a = ta, b = tb, fa = ga, fb = gb;
    if (fa == 0.0) return a;
    if (fb == 0.0) return b;
    double c = a, fc = fa, d = b - a, e = d;
    for (int it = 0; it < 200; ++it) {
        if ((fb > 0.0) == (fc > 0.0)) {
            c = a;
            fc = fa;
            d = b - a;
            e = d;
        }
        if (fabs(fc) < fabs(fb)) {
            a = b;
            b = c;
            c = a;
            fa = fb;
            fb = fc;
            fc = fa;
        }
        double tol = 4.0 * EPS * fabs(b) + 0.5e-13;
        double mm = 0.5 * (c - b);
        if (fabs(mm) <= tol || fb == 0.0) return b;
        if (fabs(e) >= tol && fabs(fa) > fabs(fb)) {
            double sr = fb / fa, pp, q;
            if (a == c) {
                pp = 2.0 * mm * sr;
                q = 1.0 - sr;
            } else {
                q = fa / fc;
                double r = fb / fc;
                pp = sr * (2.0 * mm * q * (q - r) - (b - a) * (r - 1.0));
                q = (q - 1.0) * (r - 1.0) * (sr - 1.0);
            }
            if (pp > 0.0)
                q = -q;
            else
                pp = -pp;
            if (2.0 * pp < dmin(3.0 * mm * q - fabs(tol * q), fabs(e * q))) {
                e = d;
                d = pp / q;
            } else {
                d = mm;
                e = mm;
            }
        } else {
            d = mm;
            e = mm;
        }
        a = b;
        fa = fb;
        if (fabs(d) > tol)
            b += d;
        else if (mm > 0.0)
            b += tol;
        else
            b -= tol;
        event_at(s, b);
        fb = s->g_tmp[k];
    }
    return b;
}

int bl_dp_begin(bl_dopri5 *s, double t0, const double *x0)
{
    int n = s->m->n_states;
    s->t = t0;
    s->t_new = t0;
    s->t_stop = t0;
    s->h = 0.0;
    s->h_abs = 0.0;
    s->terminal = 0;
    s->last_event = -1;
    s->status = BL_SUCCESS;
    s->detail = 0;
    s->nfev = s->nstep = s->nrej = s->n_events = 0;
    s->any_event = 0;
    for (int k = 0; k < s->m->n_events; ++k)
        if (s->ev_act[k] != 0) s->any_event = 1;
    for (int j = 0; j < imax(s->m->n_inputs, 1); ++j) s->u[j] = 0.0;
    for (int i = 0; i < n; ++i) s->y[i] = x0[i];
    int bad = first_nonfinite(s->y, n);
    if (bad >= 0) {
        s->status = BL_NONFINITE;
        s->detail = bad;
    }
    return s->status;
}

/* f = rhs(t, y) and g_old = g(t, y); the status */
static int eval_f_g(bl_dopri5 *s)
{
    const bl_model *m = s->m;
    int n = m->n_states;
    bl_dp_inputs(s, s->t);
    int st = m->rhs(s->t, s->y, s->u, s->p, s->f);
    s->nfev += 1;
    if (st != 0) {
        s->status = BL_SINGULAR;
        s->detail = st - 1;
        return s->status;
    }
    int bad = first_nonfinite(s->f, n);
    if (bad >= 0) {
        s->status = BL_NONFINITE;
        s->detail = bad;
        return s->status;
    }
    if (s->any_event) {
        bl_dp_inputs(s, s->t);
        st = m->events(s->t, s->y, s->u, s->p, s->g_old);
        if (st != 0) {
            s->status = BL_SINGULAR;
            s->detail = st - 1;
            return s->status;
        }
    }
    return BL_SUCCESS;
}

int bl_dp_start(bl_dopri5 *s, double span)
{
    const bl_model *m = s->m;
    int n = m->n_states;
    if (eval_f_g(s) != BL_SUCCESS) return s->status;
    /* initial step (scipy select_initial_step), error order 4 */
    double order = 4.0;
    double t = s->t;
    if (s->h_first > 0.0) {
        s->h_abs = dmin(s->h_first, span);
    } else {
        for (int i = 0; i < n; ++i) s->scale[i] = s->atol[i] + fabs(s->y[i]) * s->rtol;
        double d0 = rms_norm(s->y, s->scale, n);
        double d1 = rms_norm(s->f, s->scale, n);
        double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
        h0 = dmin(h0, span);
        for (int i = 0; i < n; ++i) s->yt[i] = s->y[i] + h0 * s->f[i];
        double tc = t + h0;
        bl_dp_inputs(s, tc);
        int st = m->rhs(tc, s->yt, s->u, s->p, s->f_new);
        s->nfev += 1;
        if (st != 0) {
            s->status = BL_SINGULAR;
            s->detail = st - 1;
            return s->status;
        }
        for (int i = 0; i < n; ++i) s->err[i] = s->f_new[i] - s->f[i];
        double d2 = rms_norm(s->err, s->scale, n) / h0;
        if (!isfinite(d2)) d2 = 1e300;
        double h1;
        if (d1 <= 1e-15 && d2 <= 1e-15)
            h1 = dmax(1e-6, h0 * 1e-3);
        else
            h1 = pow(0.01 / dmax(d1, d2), 1.0 / (order + 1.0));
        s->h_abs = dmin(dmin(dmin(100.0 * h0, h1), span), s->h_max);
    }
    return BL_SUCCESS;
}

int bl_dp_restart(bl_dopri5 *s)
{
    s->status = BL_SUCCESS;
    s->terminal = 0;
    s->last_event = -1;
    s->any_event = 0;
    for (int k = 0; k < s->m->n_events; ++k)
        if (s->ev_act[k] != 0) s->any_event = 1;
    return eval_f_g(s);
}

int bl_dp_step(bl_dopri5 *s, double tf)
{
    const bl_model *m = s->m;
    const int n = m->n_states;
    const double *p = s->p;
    double *y = s->y, *y_new = s->y_new, *f = s->f, *f_new = s->f_new, *yt = s->yt;
    double *s0 = s->k[0], *s1 = s->k[1], *s2 = s->k[2], *s3 = s->k[3], *s4 = s->k[4],
           *s5 = s->k[5], *s6 = s->k[6], *err = s->err, *u = s->u;
    const double rtol = s->rtol, err_exp = -1.0 / (4.0 + 1.0);
    double t = s->t;
    s->terminal = 0;
    s->last_event = -1;
    if (s->nstep >= s->max_steps) {
        s->status = BL_MAX_STEPS;
        return s->status;
    }
    double min_step = 10.0 * fabs(nextafter(t, INFINITY) - t);
    if (s->h_abs > s->h_max)
        s->h_abs = s->h_max;
    else if (s->h_abs < min_step)
        s->h_abs = min_step;
    int accepted = 0, rejected = 0, n_bad = 0;
    double h = 0.0, t_new = t, error_norm = 0.0;
    while (!accepted) {
        if (s->h_abs < min_step) {
            s->status = BL_STEP_COLLAPSE;
            return s->status;
        }
        t_new = t + s->h_abs;
        if (t_new > tf) t_new = tf;
        /* a step ends at the next knot of an input table (u has a kink there) */
        if (s->n_knots > 1) {
            double tiny = 4.0 * DBL_EPSILON * (fabs(t) > 1.0 ? fabs(t) : 1.0);
            while (s->knot < s->n_knots && s->knots[s->knot] <= t + tiny) s->knot += 1;
            if (s->knot < s->n_knots && t_new > s->knots[s->knot]) t_new = s->knots[s->knot];
        }
        h = t_new - t;
        s->h_abs = fabs(h);
        int st = 0, finite = 1;
        double tc;
        for (int i = 0; i < n; ++i) s0[i] = f[i];
        for (int i = 0; i < n; ++i) yt[i] = y[i] + h * DP_A21 * s0[i];
        tc = t + DP_C2 * h;
        bl_dp_inputs(s, tc);
        st = m->rhs(tc, yt, u, p, s1);
        if (st == 0) {
            for (int i = 0; i < n; ++i) yt[i] = y[i] + h * (DP_A31 * s0[i] + DP_A32 * s1[i]);
            tc = t + DP_C3 * h;
            bl_dp_inputs(s, tc);
            st = m->rhs(tc, yt, u, p, s2);
        }
        if (st == 0) {
            for (int i = 0; i < n; ++i)
                yt[i] = y[i] + h * (DP_A41 * s0[i] + DP_A42 * s1[i] + DP_A43 * s2[i]);
            tc = t + DP_C4 * h;
            bl_dp_inputs(s, tc);
            st = m->rhs(tc, yt, u, p, s3);
        }
        if (st == 0) {
            for (int i = 0; i < n; ++i)
                yt[i] = y[i] + h * (DP_A51 * s0[i] + DP_A52 * s1[i] + DP_A53 * s2[i]
                                    + DP_A54 * s3[i]);
            tc = t + DP_C5 * h;
            bl_dp_inputs(s, tc);
            st = m->rhs(tc, yt, u, p, s4);
        }
        if (st == 0) {
            for (int i = 0; i < n; ++i)
                yt[i] = y[i] + h * (DP_A61 * s0[i] + DP_A62 * s1[i] + DP_A63 * s2[i]
                                    + DP_A64 * s3[i] + DP_A65 * s4[i]);
            tc = t + h;
            bl_dp_inputs(s, tc);
            st = m->rhs(tc, yt, u, p, s5);
        }
        if (st == 0) {
            for (int i = 0; i < n; ++i)
                y_new[i] = y[i] + h * (DP_B1 * s0[i] + DP_B3 * s2[i] + DP_B4 * s3[i]
                                       + DP_B5 * s4[i] + DP_B6 * s5[i]);
            tc = t + h;
            bl_dp_inputs(s, tc);
            st = m->rhs(tc, y_new, u, p, s6);
        }
        s->nfev += 6;
        if (st == 0) {
            for (int i = 0; i < n; ++i) {
                f_new[i] = s6[i];
                err[i] = h * (DP_E1 * s0[i] + DP_E3 * s2[i] + DP_E4 * s3[i] + DP_E5 * s4[i]
                              + DP_E6 * s5[i] + DP_E7 * s6[i]);
            }
        }
        if (st != 0) {
            s->status = BL_SINGULAR;
            s->detail = st - 1;
            return s->status;
        }
        {
            /* rms(err / (atol + rtol max(|y|, |y_new|))) and the finiteness of y_new, f_new */
            double acc = 0.0;
            int all_finite = 1, m_ctl = 0;
            for (int i = 0; i < n; ++i) {
                if (!(isfinite(y_new[i]) && isfinite(f_new[i]))) all_finite = 0;
                if (s->atol[i] == INFINITY) continue;  /* not error-controlled */
                double sc = s->atol[i] + dmax(fabs(y[i]), fabs(y_new[i])) * rtol;
                double r = err[i] / sc;
                acc += r * r;
                m_ctl += 1;
            }
            error_norm = m_ctl > 0 ? sqrt(acc / m_ctl) : 0.0;
            finite = isfinite(error_norm) && all_finite;
        }
        if (!finite) {
            /* a non-finite trial step: shrink and retry, give up after 60 tries */
            n_bad += 1;
            s->nrej += 1;
            if (n_bad > 60) {
                int bad = first_nonfinite(f_new, n);
                if (bad < 0) bad = first_nonfinite(y_new, n);
                s->status = BL_NONFINITE;
                s->detail = bad > 0 ? bad : 0;
                return s->status;
            }
            s->h_abs *= MIN_FACTOR;
            rejected = 1;
            continue;
        }
        if (error_norm < 1.0) {
            double factor;
            if (error_norm == 0.0)
                factor = MAX_FACTOR;
            else
                factor = dmin(MAX_FACTOR, SAFETY * pow(error_norm, err_exp));
            if (rejected) factor = dmin(1.0, factor);
            s->h_abs *= factor;
            accepted = 1;
        } else {
            s->h_abs *= dmax(MIN_FACTOR, SAFETY * pow(error_norm, err_exp));
            rejected = 1;
            s->nrej += 1;
        }
    }
    s->nstep += 1;
    s->dense_ok = 0;  /* r1..r4 of this step are formed on the first bl_dp_dense */
    s->h = h;
    s->t_new = t_new;
    s->t_stop = t_new;
    /* events */
    if (s->any_event) {
        bl_dp_inputs(s, t_new);
        int st = m->events(t_new, y_new, u, p, s->g_new);
        if (st != 0) {
            s->status = BL_SINGULAR;
            s->detail = st - 1;
            return s->status;
        }
        int n_found = 0;
        for (int k = 0; k < m->n_events; ++k) {
            if (s->ev_act[k] == 0) continue;
            double go = s->g_old[k], gn = s->g_new[k];
            int up = go <= 0.0 && gn >= 0.0;
            int down = go >= 0.0 && gn <= 0.0;
            if ((up && s->ev_dir[k] > 0) || (down && s->ev_dir[k] < 0)
                || ((up || down) && s->ev_dir[k] == 0)) {
                /* skip the trivial zero at the start of a step that ended on it */
                if (go == 0.0 && gn == 0.0) continue;
                s->ev_root[k] = locate_root(s, k, t, t_new, go, gn);
                int j = n_found;
                while (j > 0 && s->ev_root[s->ev_order[j - 1]] > s->ev_root[k]) {
                    s->ev_order[j] = s->ev_order[j - 1];
                    j -= 1;
                }
                s->ev_order[j] = k;
                n_found += 1;
            }
        }
        for (int j = 0; j < n_found; ++j) {
            int k = s->ev_order[j];
            double te = s->ev_root[k];
            if (s->n_events < s->max_ev) {
                bl_dp_dense(s, te, s->yq);
                if (s->ev_rows) {
                    double *row = s->ev_rows + s->n_events * (2 + n);
                    row[0] = te;
                    row[1] = (double)k;
                    for (int i = 0; i < n; ++i) row[2 + i] = s->yq[i];
                } else {
                    s->ev_t[s->n_events] = te;
                    s->ev_k[s->n_events] = k;
                    for (int i = 0; i < n; ++i) s->ev_x[s->n_events * n + i] = s->yq[i];
                }
            }
            s->n_events += 1;
            s->last_event = k;
            if (s->ev_term[k] != 0) {
                s->terminal = 1;
                s->t_stop = te;
                break;
            }
        }
        for (int k = 0; k < m->n_events; ++k) s->g_old[k] = s->g_new[k];
    }
    return BL_SUCCESS;
}

void bl_dp_commit(bl_dopri5 *s)
{
    int n = s->m->n_states;
    s->t = s->t_new;
    s->dense_ok = 0;
    for (int i = 0; i < n; ++i) {
        s->y[i] = s->y_new[i];
        s->f[i] = s->f_new[i];
    }
}

void bl_dp_stop_at_event(bl_dopri5 *s)
{
    int n = s->m->n_states;
    bl_dp_dense(s, s->t_stop, s->yq);
    for (int i = 0; i < n; ++i) s->y[i] = s->yq[i];
    s->dense_ok = 0;
    s->t = s->t_stop;
    s->status = BL_EVENT;
}

int bl_integrate(bl_dopri5 *s, const double *x0, const double *t_eval, long n_t, int want_y,
                 double *y_row, bl_row_fn row, void *row_ctx, long *n_out_p)
{
    const bl_model *m = s->m;
    long n_out = 0;
    double t0 = t_eval[0], tf = t_eval[n_t - 1];
    *n_out_p = 0;
    if (bl_dp_begin(s, t0, x0) != BL_SUCCESS) return s->status;
    if (want_y) {
        bl_dp_inputs(s, t0);
        int st = m->outputs(t0, s->y, s->u, s->p, y_row);
        if (st != 0) {
            s->status = BL_SINGULAR;
            s->detail = st - 1;
            return s->status;
        }
    }
    if (row(row_ctx, t0, s->y, want_y ? y_row : NULL) != 0) return s->status;
    n_out = 1;
    *n_out_p = n_out;
    if (n_t == 1 || tf <= t0) return s->status;
    if (bl_dp_start(s, tf - t0) != BL_SUCCESS) return s->status;
    while (s->status == BL_SUCCESS) {
        if (s->t >= tf) break;
        if (bl_dp_step(s, tf) != BL_SUCCESS) break;
        /* dense output on t_eval */
        while (n_out < n_t && t_eval[n_out] <= s->t_stop) {
            double te = t_eval[n_out];
            const double *xr;
            if (te == s->t_new) {
                xr = s->y_new;
            } else {
                bl_dp_dense(s, te, s->yq);
                xr = s->yq;
            }
            if (want_y) {
                bl_dp_inputs(s, te);
                int st = m->outputs(te, xr, s->u, s->p, y_row);
                if (st != 0) {
                    s->status = BL_SINGULAR;
                    s->detail = st - 1;
                    break;
                }
            }
            if (row(row_ctx, te, xr, want_y ? y_row : NULL) != 0) {
                *n_out_p = n_out;
                return s->status;
            }
            n_out += 1;
        }
        *n_out_p = n_out;
        if (s->status != BL_SUCCESS) break;
        if (s->terminal) {
            s->status = BL_EVENT;
            s->t = s->t_stop;
            break;
        }
        bl_dp_commit(s);
    }
    *n_out_p = n_out;
    return s->status;
}
