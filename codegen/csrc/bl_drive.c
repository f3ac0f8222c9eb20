/* bondleg: one plain Dormand-Prince run on the arrays of codegen's `integrate` (C99).
 *
 * codegen's compiled integrators (numba) load in about 0.7 s per process: numba's own
 * start-up, not the run. A first result does not need them. bl_drive runs the subset of
 * `integrate` that a single plain run uses (one mode, no transitions, no section,
 * Dormand-Prince 5(4)) on the model's C kernels, with the arithmetic of bl_dopri5.c (which
 * follows the compiled integrator operation by operation), and writes what `integrate`
 * writes: the states (and outputs) on t_eval, the mode of every row, the event log, the
 * final state and the counters. codegen._cdrive calls it through ctypes and checks that
 * the run is one it serves; tests/codegen/test_cdrive.py compares the two bit for bit.
 *
 * The caller passes the addresses and sizes in two arrays (no slot numbers of codegen._abi
 * are known here: the caller reads its options and writes its counters):
 *
 *   ptr[0..17]  kern (rhs, outputs, events addresses), x0, p, t_eval, ut, uv, atol,
 *               ev_term, ev_dir, ev_act (int64, n_e each), mode_p (n_p, NaN: not set),
 *               out_x (n_t * n), out_y (n_t * n_y), out_m (int64, n_t), elog (n_elog *
 *               (2 + n)), xf (n), info (int64, n_info), finfo (2 entries or more)
 *   dim[0..22]  n, n_p, n_t, m_u (table rows), n_u, n_e, n_y, n_elog, max_steps,
 *               want_y, dense, mode (the mode number written to out_m), n_info, then
 *               the slots of info for: status, detail, rhs evaluations, steps, rows
 *               written, events, rejected steps, the mode; and of finfo for: the time
 *               reached, the last step size
 *   opt[0..2]   rtol, h_max, h_first
 *
 * info is zeroed, then its slots written.
 * Returns 0, or -100 when it cannot allocate its work space (nothing is written then).
 * This file is part of bondleg (MIT licence).
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "bl_dopri5.h"

#if defined(_WIN32)
#define BL_EXPORT __declspec(dllexport)
#else
#define BL_EXPORT __attribute__((visibility("default")))
#endif

enum { P_KERN, P_X0, P_P, P_TE, P_UT, P_UV, P_ATOL, P_TERM, P_DIR, P_ACT, P_MODE_P, P_OUT_X,
       P_OUT_Y, P_OUT_M, P_ELOG, P_XF, P_INFO, P_FINFO };
enum { D_N, D_NP, D_NT, D_MU, D_NU, D_NE, D_NY, D_NELOG, D_MAX_STEPS, D_WANT_Y, D_DENSE,
       D_MODE, D_NINFO, S_STATUS, S_DETAIL, S_NRHS, S_NSTEPS, S_NOUT, S_NEVENTS, S_NREJECT,
       S_MODE, S_FI_T, S_FI_H };

BL_EXPORT int bl_drive(void *const *ptr, const int64_t *dim, const double *opt);

static int write_row(bl_dopri5 *s, long row, double te, const double *xr, double *out_x,
                     double *out_y, int64_t *out_m, int want_y, int64_t mode)
{
    const bl_model *m = s->m;
    int n = m->n_states;
    out_m[row] = mode;
    double *xo = out_x + row * n;
    if (xr != xo)  /* the interpolant writes the row itself */
        for (int i = 0; i < n; ++i) xo[i] = xr[i];
    if (want_y) {
        bl_dp_inputs(s, te);
        int st = m->outputs(te, xr, s->u, s->p, out_y + row * m->n_outputs);
        if (st != 0) {
            s->status = BL_SINGULAR;
            s->detail = st - 1;
            return s->status;
        }
    }
    return BL_SUCCESS;
}

BL_EXPORT int bl_drive(void *const *ptr, const int64_t *dim, const double *opt)
{
    const int64_t *kern = (const int64_t *)ptr[P_KERN];
    const int n = (int)dim[D_N], n_p = (int)dim[D_NP], n_e = (int)dim[D_NE];
    const long n_t = (long)dim[D_NT], n_elog = (long)dim[D_NELOG];
    const int want_y = dim[D_WANT_Y] != 0, dense = dim[D_DENSE] != 0;
    const int64_t mode = dim[D_MODE];
    const double *t_eval = (const double *)ptr[P_TE];
    double *out_x = (double *)ptr[P_OUT_X], *out_y = (double *)ptr[P_OUT_Y];
    int64_t *out_m = (int64_t *)ptr[P_OUT_M];
    double *elog = (double *)ptr[P_ELOG], *xf = (double *)ptr[P_XF];
    const int64_t *term = (const int64_t *)ptr[P_TERM], *dir = (const int64_t *)ptr[P_DIR],
                  *act = (const int64_t *)ptr[P_ACT];
    const double *mode_p = (const double *)ptr[P_MODE_P], *p_in = (const double *)ptr[P_P];

    bl_model model;
    memset(&model, 0, sizeof(model));
    model.n_states = n;
    model.n_inputs = (int)dim[D_NU];
    model.n_params = n_p;
    model.n_outputs = (int)dim[D_NY];
    model.n_events = n_e;
    model.rhs = (bl_kernel)(intptr_t)kern[0];
    model.outputs = (bl_kernel)(intptr_t)kern[1];
    model.events = (bl_kernel)(intptr_t)kern[2];

    bl_dopri5 s;
    /* one block: the solver's work space, the run's parameters, the event settings */
    size_t n_work = bl_dp_work_size(&model);
    n_work = (n_work + 15) / 16 * 16;
    size_t n_pw = sizeof(double) * (size_t)(n_p > 0 ? n_p : 1);
    char *block = malloc(n_work + n_pw + sizeof(int) * (size_t)(2 * (n_e > 0 ? n_e : 1)));
    if (!block) return -100;
    void *work = block;
    double *pw = (double *)(block + n_work);
    int *evi = (int *)(block + n_work + n_pw);
    for (int k = 0; k < n_e; ++k) {
        evi[k] = (int)term[k];
        evi[n_e + k] = (int)dir[k];
    }
    /* the caller's event settings, as the defaults bl_dp_setup reads, then the active flags */
    model.event_terminal = evi;
    model.event_direction = evi + n_e;
    bl_dp_setup(&s, &model, work);
    for (int k = 0; k < n_e; ++k) s.ev_act[k] = (int)act[k];
    /* the run's parameters: p, with the mode's settings (not NaN) over it */
    for (int i = 0; i < n_p; ++i) pw[i] = isnan(mode_p[i]) ? p_in[i] : mode_p[i];
    s.p = pw;
    s.rtol = opt[0];
    s.h_max = opt[1];
    s.h_first = opt[2];
    s.max_steps = (long)dim[D_MAX_STEPS];
    const double *atol = (const double *)ptr[P_ATOL];
    for (int i = 0; i < n; ++i) s.atol[i] = atol[i];
    bl_table table;
    table.times = (const double *)ptr[P_UT];
    table.values = (const double *)ptr[P_UV];
    table.n = (long)dim[D_MU];
    table.n_inputs = model.n_inputs;
    table.hint = 0;
    if (model.n_inputs > 0) {
        s.input = bl_table_input;
        s.input_ctx = &table;
        s.knots = table.times;
        s.n_knots = table.n;
    }
    s.ev_rows = elog;  /* the event log as `integrate` keeps it: [t, event, x...] */
    s.max_ev = n_elog;

    const double t0 = t_eval[0], tf = t_eval[n_t - 1];
    long n_out = 0;
    if (bl_dp_begin(&s, t0, (const double *)ptr[P_X0]) == BL_SUCCESS) {
        int ok = 1;
        if (dense || want_y) {
            double *ox = dense ? out_x : s.yq;  /* without dense rows, outputs only */
            if (dense) {
                ok = write_row(&s, 0, t0, s.y, ox, out_y, out_m, want_y, mode) == BL_SUCCESS;
            } else if (want_y) {
                bl_dp_inputs(&s, t0);
                int st = model.outputs(t0, s.y, s.u, s.p, out_y);
                if (st != 0) {
                    s.status = BL_SINGULAR;
                    s.detail = st - 1;
                    ok = 0;
                }
            }
        }
        if (ok) {
            n_out = 1;
            if (!(n_t == 1 || tf <= t0) && bl_dp_start(&s, tf - t0) == BL_SUCCESS) {
                while (s.t < tf) {
                    if (bl_dp_step(&s, tf) != BL_SUCCESS) break;
                    if (dense) {
                        /* the step's rows at once (four at a time), then their modes and
                         * outputs */
                        long j = bl_dp_dense_rows(&s, t_eval, n_out, n_t, out_x);
                        while (n_out < j && write_row(&s, n_out, t_eval[n_out],
                                                      out_x + n_out * n, out_x, out_y, out_m,
                                                      want_y, mode) == BL_SUCCESS)
                            n_out += 1;
                    } else {
                        while (n_out < n_t && t_eval[n_out] <= s.t_stop) n_out += 1;
                    }
                    if (s.status != BL_SUCCESS) break;
                    if (s.terminal) {
                        bl_dp_stop_at_event(&s);
                        break;
                    }
                    bl_dp_commit(&s);
                }
            }
        }
    }
    for (int i = 0; i < n; ++i) xf[i] = s.y[i];
    int64_t *info = (int64_t *)ptr[P_INFO];
    double *finfo = (double *)ptr[P_FINFO];
    for (int64_t i = 0; i < dim[D_NINFO]; ++i) info[i] = 0;
    info[dim[S_STATUS]] = s.status;
    info[dim[S_DETAIL]] = s.detail;
    info[dim[S_NRHS]] = s.nfev;
    info[dim[S_NSTEPS]] = s.nstep;
    info[dim[S_NOUT]] = n_out;
    info[dim[S_NEVENTS]] = s.n_events;
    info[dim[S_NREJECT]] = s.nrej;
    info[dim[S_MODE]] = mode;
    finfo[dim[S_FI_T]] = s.t;
    finfo[dim[S_FI_H]] = s.h_abs;
    free(block);
    return 0;
}
