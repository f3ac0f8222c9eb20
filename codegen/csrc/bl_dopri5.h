/* bondleg: Dormand-Prince 5(4) with events, in C99 (a port of codegen's compiled integrator).
 *
 * Step control as scipy's RK45: FSAL, error h * E . K, norm
 * rms(err / (atol + rtol * max(|y|, |y_new|))), step factor min(10, 0.9 norm^(-1/5)) on
 * acceptance (at most 1 after a rejection), max(0.2, 0.9 norm^(-1/5)) on rejection, the
 * initial step of scipy's select_initial_step, and scipy's 4th-order dense output
 * (Shampine's quartic) evaluated in Hairer's nested form,
 * y(t + s h) = y + s (r1 + (1 - s) (r2 + s (r3 + (1 - s) r4))), its rows r1..r4 formed
 * once per step on the first bl_dp_dense. Events g_k = 0 are checked after every
 * accepted step with scipy's sign-change rule and located on the interpolant by Brent's
 * method. The arithmetic follows codegen/_integrator_src.py operation by operation, so
 * the two agree to rounding.
 *
 * Use (see bl_integrate for the whole loop):
 *
 *   bl_dp_setup(&s, &model, work);          work: bl_dp_work_size(&model) bytes, aligned
 *   s.p = params; s.rtol = ...; s.atol[i] = ...;
 *   bl_dp_begin(&s, t0, x0);                the state, checked finite
 *   bl_dp_start(&s, span);                  f, g and the initial step (span = t_end - t0)
 *   while (s.t < t_end) {
 *       bl_dp_step(&s, t_end);              one accepted step [s.t, s.t_new], events
 *       ... bl_dp_dense(&s, tq, yq) for tq in (s.t, s.t_stop] ...
 *       if (s.terminal) { bl_dp_stop_at_event(&s); break; }
 *       bl_dp_commit(&s);
 *   }
 *
 * This file is part of bondleg (MIT licence).
 */
#ifndef BL_DOPRI5_H
#define BL_DOPRI5_H

#include <stddef.h>

#include "bl_model.h"

#ifdef __cplusplus
extern "C" {
#endif

/* status codes, as codegen.MESSAGES */
enum {
    BL_SUCCESS = 0,        /* reached the end */
    BL_EVENT = 1,          /* a terminal event occurred */
    BL_SINGULAR = -1,      /* singular mass matrix (detail = state index) */
    BL_STEP_COLLAPSE = -2, /* step size below 10 ulp of t */
    BL_MAX_STEPS = -3,     /* max_steps reached */
    BL_NONFINITE = -4      /* non-finite state or derivative (detail = state index) */
};

/* u(t) into u[n_inputs]; NULL in bl_dopri5.input holds u at zero */
typedef void (*bl_input_fn)(void *ctx, double t, double *u);

typedef struct bl_dopri5 {
    const bl_model *m;
    const double *p;          /* parameters, n_params (caller-owned) */
    bl_input_fn input;
    void *input_ctx;
    /* options (bl_dp_setup sets bondleg's defaults) */
    double rtol;              /* default 1e-6 */
    double *atol;             /* n_states, default 1e-9 */
    double h_max;             /* default inf */
    double h_first;           /* 0: scipy's initial step */
    long max_steps;           /* default 1000000 */
    /* knots of a piecewise-linear input table: steps end at each (optional, caller-owned) */
    const double *knots;
    long n_knots;
    long knot;                /* the next knot, advanced by the stepper */
    int *ev_term, *ev_dir, *ev_act;   /* per event; defaults from the model, all active */
    /* event records (optional, caller-provided) */
    double *ev_t;             /* max_ev */
    int *ev_k;                /* max_ev */
    double *ev_x;             /* max_ev * n_states */
    /* or, when not NULL, one row per event instead of ev_t, ev_k, ev_x:
     * [t, event index, x...] (max_ev rows of 2 + n_states) */
    double *ev_rows;
    long max_ev;
    /* the solution */
    double t, h_abs;
    double *y, *f;
    /* the last accepted step [t, t_new] of length h, after bl_dp_step */
    double t_new, h, t_stop;
    int terminal;             /* a terminal event at t_stop */
    int last_event;           /* the event that stopped the step, -1 if none */
    double *y_new, *f_new, *k[7];
    double *dc[4];            /* the dense-output rows r1..r4 of the step */
    int dense_ok;             /* dc holds the rows of the current step */
    double *yt, *yq, *err, *scale, *u;
    double *g_old, *g_new, *g_tmp, *ev_root;
    int *ev_order;
    int any_event;
    long nfev, nstep, nrej, n_events;
    int status, detail;
} bl_dopri5;

size_t bl_dp_work_size(const bl_model *m);
void bl_dp_setup(bl_dopri5 *s, const bl_model *m, void *work);
int bl_dp_begin(bl_dopri5 *s, double t0, const double *x0);
int bl_dp_start(bl_dopri5 *s, double span);
int bl_dp_restart(bl_dopri5 *s);
int bl_dp_step(bl_dopri5 *s, double t_end);
void bl_dp_dense(bl_dopri5 *s, double tq, double *yq);
/* the rows j, j + 1, ... of t_eval (n_t times) up to s.t_stop into out_x (n_states a row),
 * as bl_dp_dense (y_new itself at t_new); returns the next row */
long bl_dp_dense_rows(bl_dopri5 *s, const double *t_eval, long j, long n_t, double *out_x);
void bl_dp_commit(bl_dopri5 *s);
void bl_dp_stop_at_event(bl_dopri5 *s);
void bl_dp_inputs(bl_dopri5 *s, double t);

/* one output row: t, x[n_states], y[n_outputs] (NULL unless want_y); return 0 to go on */
typedef int (*bl_row_fn)(void *ctx, double t, const double *x, const double *y);

/* Integrate from t_eval[0] to t_eval[n_t - 1], calling row() at every t_eval point
 * reached, as codegen's `integrate` (method 0). y_row: n_outputs doubles if want_y.
 * Returns the status; *n_out gets the rows written. */
int bl_integrate(bl_dopri5 *s, const double *x0, const double *t_eval, long n_t, int want_y,
                 double *y_row, bl_row_fn row, void *row_ctx, long *n_out);

/* piecewise-linear input table as codegen's interp_u: n rows of (time, n_inputs values) */
typedef struct bl_table {
    const double *times;      /* n */
    const double *values;     /* n * n_inputs, row-major */
    long n;
    int n_inputs;
    long hint;
} bl_table;
void bl_table_input(void *table, double t, double *u);

const char *bl_status_message(int status);

#ifdef __cplusplus
}
#endif

#endif /* BL_DOPRI5_H */
