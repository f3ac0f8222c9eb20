/* bondleg: the interface between a generated model and the C solver (C99).
 *
 * A generated model (codegen.export_c with an integrator, or codegen.export_fmu)
 * fills one `bl_model` with its kernels and tables:
 *
 *   M(x, p) xdot = F(x, u, p, t)     rhs(t, x, u, p, xdot)    -> 0 or 1 + state index
 *   y = g(x, xdot, u, p, t)          outputs(t, x, u, p, y)   -> 0 or 1 + state index
 *   g_k(x, xdot, u, p, t)            events(t, x, u, p, g)    -> 0 or 1 + state index
 *   [dxdot/dx | dxdot/du]            jacobian(t, x, u, p, J)  -> 0 or 1 + state index
 *
 * A non-zero status means the mass-matrix pivot of that state's row is singular.
 * This file is part of bondleg (MIT licence); it holds no model data.
 */
#ifndef BL_MODEL_H
#define BL_MODEL_H

#ifdef __cplusplus
extern "C" {
#endif

typedef int (*bl_kernel)(double t, const double *x, const double *u, const double *p,
                         double *out);

typedef struct bl_model {
    const char *name;            /* the system's name, as an escaped literal */
    int n_states, n_inputs, n_params, n_outputs, n_events;
    int autonomous;              /* F and M do not depend on t or u */
    bl_kernel rhs, outputs, events;
    /* p[i] = default expression of the other parameters, for every derived i with !given[i] */
    void (*derived_defaults)(double *p, const int *given);
    const char *const *state_names;
    const char *const *input_names;
    const char *const *param_names;
    const char *const *output_names;
    const char *const *event_names;
    const char *const *param_units;   /* "" where unknown */
    const double *param_defaults;
    const int *param_is_base;         /* another parameter's default is computed from it */
    const int *param_is_derived;      /* its default is an expression of others */
    const int *event_terminal;        /* compile-time defaults */
    const int *event_direction;       /* -1 falling, +1 rising, 0 both */
    const double *state_defaults;     /* the model's default initial state */
    int n_named_outputs;              /* the first outputs, written by default (named ones) */
    /* dxdot/d[x, u]: n_states x (n_states + n_inputs), row major ([A | B]), the same
     * factorisation as rhs; 0 where the model was exported without it */
    bl_kernel jacobian;
} bl_model;

#ifdef __cplusplus
}
#endif

#endif /* BL_MODEL_H */
