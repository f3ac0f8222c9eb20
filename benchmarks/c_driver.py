"""A Dormand-Prince 5(4) driver in C, generated as text around an exported model.

The C loop does what the compiled numba integrator does for ``method="dopri5"``
without events or inputs: scipy's RK45 step-size control (safety 0.9, factor
limits 0.2 and 10, RMS error norm ``atol + rtol max(|y|, |y_new|)``), scipy's
initial step, FSAL, and the 4th-order dense output on ``t_eval``. It exists
only to measure how far the numba loop is from compiled C.
"""

from __future__ import annotations

DRIVER = r"""
#include <math.h>
#include <string.h>
#include "@PRE@.h"

#define N @PRE_UP@_N_STATES

static const double P_[7][4] = {
    {1.0, -8048581381.0 / 2820520608.0, 8663915743.0 / 2820520608.0, -12715105075.0 / 11282082432.0},
    {0.0, 0.0, 0.0, 0.0},
    {0.0, 131558114200.0 / 32700410799.0, -68118460800.0 / 10900136933.0, 87487479700.0 / 32700410799.0},
    {0.0, -1754552775.0 / 470086768.0, 14199869525.0 / 1410260304.0, -10690763975.0 / 1880347072.0},
    {0.0, 127303824393.0 / 49829197408.0, -318862633887.0 / 49829197408.0, 701980252875.0 / 199316789632.0},
    {0.0, -282668133.0 / 205662961.0, 2019193451.0 / 616988883.0, -1453857185.0 / 822651844.0},
    {0.0, 40617522.0 / 29380423.0, -110615467.0 / 29380423.0, 69997945.0 / 29380423.0},
};

static double rms(const double *v, const double *s)
{
    double a = 0.0;
    for (int i = 0; i < N; ++i) { double r = v[i] / s[i]; a += r * r; }
    return sqrt(a / N);
}

/* fun: xdot = f(t, x) with the inputs at zero; counts evaluations */
static int fun(double t, const double *x, const double *p, double *xd, long *nfev)
{
    static const double u[@NU@] = {0.0};
    ++*nfev;
    return @PRE@_rhs(t, x, u, p, xd);
}

/* returns 0 on success, 1 + state on a singular M, -2 on step collapse, -3 on max steps */
int bl_dopri(const double *x0, const double *p, const double *t_eval, int n_t, double rtol,
             double atol, long max_steps, double *out, long *nfev_out, long *nstep_out)
{
    double y[N], yn[N], f[N], K[7][N], yt[N], err[N], sc[N];
    long nfev = 0, nstep = 0;
    int st, n_out = 1;
    double t = t_eval[0], tf = t_eval[n_t - 1];
    memcpy(y, x0, sizeof y);
    memcpy(out, y, sizeof y);
    if ((st = fun(t, y, p, f, &nfev))) return st;
    /* initial step: Hairer, Norsett & Wanner II.4, as scipy */
    for (int i = 0; i < N; ++i) sc[i] = atol + fabs(y[i]) * rtol;
    double d0 = rms(y, sc), d1 = rms(f, sc), h0;
    h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    if (h0 > tf - t) h0 = tf - t;
    for (int i = 0; i < N; ++i) yt[i] = y[i] + h0 * f[i];
    if ((st = fun(t + h0, yt, p, K[1], &nfev))) return st;
    for (int i = 0; i < N; ++i) err[i] = K[1][i] - f[i];
    double d2 = rms(err, sc) / h0, h1;
    if (d1 <= 1e-15 && d2 <= 1e-15) h1 = fmax(1e-6, h0 * 1e-3);
    else h1 = pow(0.01 / fmax(d1, d2), 1.0 / 5.0);
    double h_abs = fmin(fmin(100.0 * h0, h1), tf - t);
    while (t < tf) {
        if (nstep >= max_steps) return -3;
        double min_step = 10.0 * fabs(nextafter(t, INFINITY) - t);
        if (h_abs < min_step) h_abs = min_step;
        int rejected = 0;
        double h, tn;
        for (;;) {
            if (h_abs < min_step) return -2;
            tn = t + h_abs;
            if (tn > tf) tn = tf;
            h = tn - t;
            h_abs = fabs(h);
            memcpy(K[0], f, sizeof f);
            for (int i = 0; i < N; ++i) yt[i] = y[i] + h * (1.0 / 5.0) * K[0][i];
            if ((st = fun(t + h / 5.0, yt, p, K[1], &nfev))) return st;
            for (int i = 0; i < N; ++i) yt[i] = y[i] + h * (3.0 / 40.0 * K[0][i] + 9.0 / 40.0 * K[1][i]);
            if ((st = fun(t + 3.0 * h / 10.0, yt, p, K[2], &nfev))) return st;
            for (int i = 0; i < N; ++i)
                yt[i] = y[i] + h * (44.0 / 45.0 * K[0][i] - 56.0 / 15.0 * K[1][i] + 32.0 / 9.0 * K[2][i]);
            if ((st = fun(t + 4.0 * h / 5.0, yt, p, K[3], &nfev))) return st;
            for (int i = 0; i < N; ++i)
                yt[i] = y[i] + h * (19372.0 / 6561.0 * K[0][i] - 25360.0 / 2187.0 * K[1][i]
                                    + 64448.0 / 6561.0 * K[2][i] - 212.0 / 729.0 * K[3][i]);
            if ((st = fun(t + 8.0 * h / 9.0, yt, p, K[4], &nfev))) return st;
            for (int i = 0; i < N; ++i)
                yt[i] = y[i] + h * (9017.0 / 3168.0 * K[0][i] - 355.0 / 33.0 * K[1][i]
                                    + 46732.0 / 5247.0 * K[2][i] + 49.0 / 176.0 * K[3][i]
                                    - 5103.0 / 18656.0 * K[4][i]);
            if ((st = fun(t + h, yt, p, K[5], &nfev))) return st;
            for (int i = 0; i < N; ++i)
                yn[i] = y[i] + h * (35.0 / 384.0 * K[0][i] + 500.0 / 1113.0 * K[2][i]
                                    + 125.0 / 192.0 * K[3][i] - 2187.0 / 6784.0 * K[4][i]
                                    + 11.0 / 84.0 * K[5][i]);
            if ((st = fun(t + h, yn, p, K[6], &nfev))) return st;
            for (int i = 0; i < N; ++i) {
                err[i] = h * (-71.0 / 57600.0 * K[0][i] + 71.0 / 16695.0 * K[2][i]
                              - 71.0 / 1920.0 * K[3][i] + 17253.0 / 339200.0 * K[4][i]
                              - 22.0 / 525.0 * K[5][i] + 1.0 / 40.0 * K[6][i]);
                sc[i] = atol + fmax(fabs(y[i]), fabs(yn[i])) * rtol;
            }
            double en = rms(err, sc);
            if (!isfinite(en)) { h_abs *= 0.2; rejected = 1; continue; }
            if (en < 1.0) {
                double fac = en == 0.0 ? 10.0 : fmin(10.0, 0.9 * pow(en, -0.2));
                if (rejected && fac > 1.0) fac = 1.0;
                h_abs *= fac;
                break;
            }
            h_abs *= fmax(0.2, 0.9 * pow(en, -0.2));
            rejected = 1;
        }
        ++nstep;
        /* dense output y(t + s h) = y + h sum_k K_k sum_j P[k][j] s^(j+1) */
        while (n_out < n_t && t_eval[n_out] <= tn) {
            double *o = out + (long)n_out * N;
            if (t_eval[n_out] == tn) {
                memcpy(o, yn, sizeof yn);
            } else {
                double s = (t_eval[n_out] - t) / h, s2 = s * s, s3 = s2 * s, s4 = s3 * s;
                for (int i = 0; i < N; ++i) {
                    double acc = 0.0;
                    for (int k = 0; k < 7; ++k)
                        acc += K[k][i] * (P_[k][0] * s + P_[k][1] * s2 + P_[k][2] * s3 + P_[k][3] * s4);
                    o[i] = y[i] + h * acc;
                }
            }
            ++n_out;
        }
        t = tn;
        memcpy(y, yn, sizeof y);
        memcpy(f, K[6], sizeof f);
    }
    *nfev_out = nfev;
    *nstep_out = nstep;
    return 0;
}

/* n RHS evaluations in a loop (t perturbed so nothing is hoisted); returns a checksum */
double bl_rhs_loop(long n, double t, const double *x, const double *p, double *xd)
{
    static const double u[@NU@] = {0.0};
    double acc = 0.0;
    for (long k = 0; k < n; ++k) {
        @PRE@_rhs(t + (double)k * 1e-9, x, u, p, xd);
        acc += xd[0];
    }
    return acc;
}
"""


def driver_source(prefix: str, n_inputs: int) -> str:
    """C source of ``bl_dopri`` and ``bl_rhs_loop`` around the exported ``<prefix>_rhs``."""
    return (DRIVER.replace("@PRE_UP@", prefix.upper()).replace("@PRE@", prefix)
            .replace("@NU@", str(max(n_inputs, 1))))
