/* bondleg: FMI 2.0 Model Exchange and Co-Simulation for a generated model (see bl_fmi2.h).
 * This file: instantiation, set-up, get/set and directional derivatives; bl_fmi2_run.c: the
 * Model Exchange and Co-Simulation functions; bl_fmi2_inst.h: the instance they share.
 *
 * Model Exchange: the importer integrates xdot = M^-1 F (fmi2GetDerivatives); the event
 * indicators are the model's event functions (1.0 for an inactive event). At an event the
 * FMU compares each indicator with its value after the previous event: a crossing in the
 * event's direction of a terminal event sets terminateSimulation.
 *
 * Co-Simulation: fmi2DoStep integrates with bondleg's Dormand-Prince 5(4) (bl_dopri5.c),
 * keeping its step size across communication points. Inputs are held over a step. The
 * relative tolerance is solver.rtol if set, else fmi2SetupExperiment's tolerance, else
 * 1e-6; a terminal event ends the step at the event: fmi2DoStep returns fmi2Discard,
 * fmi2GetBooleanStatus(fmi2Terminated) is true and fmi2LastSuccessfulTime the event time.
 *
 * A singular mass matrix (e.g. a zeroed mass with nothing else on that row) gives fmi2Error
 * with a message naming the state. This file is part of bondleg (MIT licence).
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "bl_fmi2_inst.h"

int blfmi_n_real_vrs(const bl_model *m)
{
    return 2 * m->n_states + m->n_params + m->n_inputs + m->n_outputs + 4;
}

void blfmi_logmsg(Inst *c, fmi2Status st, const char *category, const char *fmt, ...)
{
    char buf[1024];
    va_list ap;
    if (!c->cb.logger) return;
    if (st == fmi2OK && !c->log_on) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    /* the text goes in as an argument, never as a format */
    c->cb.logger(c->cb.componentEnvironment, c->name, st, category, "%s", buf);
}

fmi2Status blfmi_fail(Inst *c, const char *fn, const char *fmt, ...)
{
    char buf[900];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    blfmi_logmsg(c, fmi2Error, "logStatusError", "%s: %s", fn, buf);
    return fmi2Error;
}

const char *blfmi_state_name(const bl_model *m, int i)
{
    return (i >= 0 && i < m->n_states) ? m->state_names[i] : "?";
}

fmi2Status blfmi_singular(Inst *c, const char *fn, int st)
{
    if (st - 1 >= c->m->n_states)  /* a closed chain's guard: 1 + n_states + loop */
        return blfmi_fail(c, fn, "singular configuration: closed loop %d lost rank at t = %.9g (its "
                    "determinant reached zero), such as a four-bar folding flat",
                    st - 1 - c->m->n_states, c->t);
    return blfmi_fail(c, fn, "singular mass matrix: the pivot of the row of state `%s` is below 1e-12 "
                "times the largest diagonal entry at t = %.9g; a parameter that zeroes that row's "
                "inertia (mass, inductance, ...) makes M singular, and so do inertias more than 12 "
                "orders of magnitude apart (an extreme value)", blfmi_state_name(c->m, st - 1), c->t);
}

void blfmi_invalidate(Inst *c)
{
    c->xdot_ok = 0;
    c->y_ok = 0;
}

void blfmi_defaults(Inst *c)
{
    const bl_model *m = c->m;
    for (int i = 0; i < m->n_states; ++i) c->x[i] = c->info->state_start[i];
    for (int i = 0; i < m->n_params; ++i) {
        c->p[i] = m->param_defaults[i];
        c->given[i] = 0;
    }
    for (int i = 0; i < m->n_inputs; ++i) c->u[i] = c->info->input_start[i];
    for (int k = 0; k < m->n_events; ++k) {
        c->ev_active[k] = 1;
        c->ev_terminal[k] = m->event_terminal[k];
        c->ev_dir[k] = m->event_direction[k];
    }
    c->t = 0.0;
    c->t_stop = 0.0;
    c->tolerance = 0.0;
    c->stop_defined = c->tol_defined = 0;
    c->rtol = 1e-6;
    c->atol = 1e-9;
    c->h_max = 0.0;
    c->rtol_given = 0;
    c->terminated = c->started = 0;
    c->last_ok = 0.0;
    c->mode = M_INSTANTIATED;
    blfmi_invalidate(c);
}

fmi2Status blfmi_need_xdot(Inst *c, const char *fn)
{
    if (c->xdot_ok) return fmi2OK;
    int st = c->m->rhs(c->t, c->x, c->u, c->p, c->xdot);
    if (st != 0) return blfmi_singular(c, fn, st);
    c->xdot_ok = 1;
    return fmi2OK;
}

fmi2Status blfmi_need_y(Inst *c, const char *fn)
{
    if (c->y_ok) return fmi2OK;
    int st = c->m->outputs(c->t, c->x, c->u, c->p, c->y);
    if (st != 0) return blfmi_singular(c, fn, st);
    c->y_ok = 1;
    return fmi2OK;
}

fmi2Status blfmi_eval_z(Inst *c, const char *fn, double *z)
{
    const bl_model *m = c->m;
    if (m->n_events == 0) return fmi2OK;
    int st = m->events(c->t, c->x, c->u, c->p, z);
    if (st != 0) return blfmi_singular(c, fn, st);
    for (int k = 0; k < m->n_events; ++k)
        if (!c->ev_active[k]) z[k] = 1.0;
    return fmi2OK;
}

/* ------------------------------------------------------------------------- common */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    Inst *c = (Inst *)comp;
    (void)nCategories;
    (void)categories;
    if (!c) return fmi2Error;
    c->log_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    const bl_fmu_info *info = &bl_fmu;
    const bl_model *m = info->model;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->allocateMemory || !functions->freeMemory) return NULL;
    const char *nm = instanceName ? instanceName : "";
    if (!fmuGUID || strcmp(fmuGUID, info->guid) != 0) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, nm, fmi2Error, "logStatusError",
                              "fmi2Instantiate: the GUID %s does not match this FMU's %s; "
                              "the modelDescription.xml belongs to another build",
                              fmuGUID ? fmuGUID : "(null)", info->guid);
        return NULL;
    }
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) return NULL;
    Inst *c = (Inst *)functions->allocateMemory(1, sizeof(Inst));
    if (!c) return NULL;
    c->info = info;
    c->m = m;
    c->cb = *functions;
    c->type = fmuType;
    c->log_on = loggingOn ? 1 : 0;
    size_t len = strlen(nm) + 1;
    c->name = (char *)functions->allocateMemory(len, 1);
    int n = m->n_states, ne = m->n_events > 0 ? m->n_events : 1;
    size_t nd = (size_t)(2 * n + m->n_params + (m->n_inputs > 0 ? m->n_inputs : 1)
                         + (m->n_outputs > 0 ? m->n_outputs : 1) + 2 * ne);
    double *d = (double *)functions->allocateMemory(nd, sizeof(double));
    int *iw = (int *)functions->allocateMemory((size_t)(m->n_params + 3 * ne + 1), sizeof(int));
    c->work = functions->allocateMemory(1, bl_dp_work_size(m));
    c->jwork = NULL;
    if (!c->name || !d || !iw || !c->work) {
        if (c->name) functions->freeMemory(c->name);
        if (d) functions->freeMemory(d);
        if (iw) functions->freeMemory(iw);
        if (c->work) functions->freeMemory(c->work);
        functions->freeMemory(c);
        return NULL;
    }
    memcpy(c->name, nm, len);
    c->x = d; d += n;
    c->xdot = d; d += n;
    c->p = d; d += m->n_params;
    c->u = d; d += (m->n_inputs > 0 ? m->n_inputs : 1);
    c->y = d; d += (m->n_outputs > 0 ? m->n_outputs : 1);
    c->z = d; d += ne;
    c->z_pre = d;
    c->given = iw; iw += m->n_params;
    c->ev_active = iw; iw += ne;
    c->ev_terminal = iw; iw += ne;
    c->ev_dir = iw;
    blfmi_defaults(c);
    return (fmi2Component)c;
}

void fmi2FreeInstance(fmi2Component comp)
{
    Inst *c = (Inst *)comp;
    if (!c) return;
    fmi2CallbackFreeMemory fr = c->cb.freeMemory;
    fr(c->x);
    fr(c->given);
    fr(c->work);
    if (c->jwork) fr(c->jwork);
    fr(c->name);
    fr(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    if (c->mode != M_INSTANTIATED)
        return blfmi_fail(c, "fmi2SetupExperiment", "only allowed after fmi2Instantiate");
    if (!isfinite(startTime)) return blfmi_fail(c, "fmi2SetupExperiment", "startTime is not finite");
    if (toleranceDefined && !(tolerance > 0.0 && isfinite(tolerance)))
        return blfmi_fail(c, "fmi2SetupExperiment", "tolerance must be positive; got %g", tolerance);
    if (stopTimeDefined && !(stopTime >= startTime))
        return blfmi_fail(c, "fmi2SetupExperiment", "stopTime %g is before startTime %g", stopTime,
                    startTime);
    c->t = startTime;
    c->tol_defined = toleranceDefined ? 1 : 0;
    c->tolerance = tolerance;
    c->stop_defined = stopTimeDefined ? 1 : 0;
    c->t_stop = stopTime;
    c->last_ok = startTime;
    blfmi_invalidate(c);
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp)
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    if (c->mode != M_INSTANTIATED)
        return blfmi_fail(c, "fmi2EnterInitializationMode", "only allowed after fmi2Instantiate");
    c->mode = M_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp)
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    if (c->mode != M_INIT)
        return blfmi_fail(c, "fmi2ExitInitializationMode", "not in initialization mode");
    const bl_model *m = c->m;
    for (int i = 0; i < m->n_params; ++i)
        if (!isfinite(c->p[i]))
            return blfmi_fail(c, "fmi2ExitInitializationMode", "parameter `%s` is not finite (%g)",
                        m->param_names[i], c->p[i]);
    blfmi_invalidate(c);
    if (c->type == fmi2ModelExchange) {
        if (blfmi_eval_z(c, "fmi2ExitInitializationMode", c->z_pre) != fmi2OK) return fmi2Error;
        c->mode = M_EVENT;
    } else {
        c->mode = M_STEP;
        c->started = 0;
    }
    c->last_ok = c->t;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp)
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    c->mode = M_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp)
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    blfmi_defaults(c);
    return fmi2OK;
}

/* ------------------------------------------------------------------ get and set */

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    const bl_model *m = c->m;
    int n = m->n_states;
    int v_par = 2 * n, v_in = v_par + m->n_params, v_out = v_in + m->n_inputs;
    int v_time = v_out + m->n_outputs;
    for (size_t j = 0; j < nvr; ++j) {
        int r = (int)vr[j];
        if (r < 0 || r >= blfmi_n_real_vrs(m))
            return blfmi_fail(c, "fmi2GetReal", "no Real variable has value reference %u", vr[j]);
        if (r < n) {
            value[j] = c->x[r];
        } else if (r < v_par) {
            if (blfmi_need_xdot(c, "fmi2GetReal") != fmi2OK) return fmi2Error;
            value[j] = c->xdot[r - n];
        } else if (r < v_in) {
            value[j] = c->p[r - v_par];
        } else if (r < v_out) {
            value[j] = c->u[r - v_in];
        } else if (r < v_time) {
            if (blfmi_need_y(c, "fmi2GetReal") != fmi2OK) return fmi2Error;
            value[j] = c->y[r - v_out];
        } else if (r == v_time) {
            value[j] = c->t;
        } else if (r == v_time + 1) {
            value[j] = c->rtol_given ? c->rtol : (c->tol_defined ? c->tolerance : c->rtol);
        } else if (r == v_time + 2) {
            value[j] = c->atol;
        } else {
            value[j] = c->h_max;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    const bl_model *m = c->m;
    int n = m->n_states;
    int v_par = 2 * n, v_in = v_par + m->n_params, v_out = v_in + m->n_inputs;
    int v_time = v_out + m->n_outputs;
    int before = c->mode == M_INSTANTIATED || c->mode == M_INIT;
    int running = c->mode == M_EVENT || c->mode == M_CONT || c->mode == M_STEP;
    int derived = 0;
    for (size_t j = 0; j < nvr; ++j) {
        int r = (int)vr[j];
        double v = value[j];
        if (r < 0 || r >= blfmi_n_real_vrs(m))
            return blfmi_fail(c, "fmi2SetReal", "no Real variable has value reference %u", vr[j]);
        if (r < n) {
            if (!before)
                return blfmi_fail(c, "fmi2SetReal", "state `%s` can be set only before the end of "
                            "initialization (use fmi2SetContinuousStates)", m->state_names[r]);
            c->x[r] = v;
        } else if (r < v_par) {
            return blfmi_fail(c, "fmi2SetReal", "der(%s) is computed, not settable",
                        m->state_names[r - n]);
        } else if (r < v_in) {
            int i = r - v_par;
            if (!isfinite(v))
                return blfmi_fail(c, "fmi2SetReal", "parameter `%s` must be finite; got %g",
                            m->param_names[i], v);
            if (before) {
                c->p[i] = v;
                c->given[i] = 1;
                derived = 1;
            } else if (c->info->param_tunable[i] && (c->mode == M_EVENT || c->mode == M_STEP)) {
                c->p[i] = v;
            } else {
                return blfmi_fail(c, "fmi2SetReal", "parameter `%s` is %s; set it before "
                            "fmi2ExitInitializationMode", m->param_names[i],
                            c->info->param_tunable[i] ? "tunable only in event mode or between "
                            "co-simulation steps" : "fixed (other defaults derive from it)");
            }
        } else if (r < v_out) {
            if (!(before || running))
                return blfmi_fail(c, "fmi2SetReal", "input `%s` cannot be set now",
                            m->input_names[r - v_in]);
            c->u[r - v_in] = v;
        } else if (r <= v_time) {
            return blfmi_fail(c, "fmi2SetReal", "%s is computed, not settable",
                        r == v_time ? "time" : m->output_names[r - v_out]);
        } else {
            if (!before)
                return blfmi_fail(c, "fmi2SetReal", "solver settings are fixed after initialization");
            if (r == v_time + 1) {
                if (!(v > 0.0 && isfinite(v)))
                    return blfmi_fail(c, "fmi2SetReal", "solver.rtol must be positive; got %g", v);
                c->rtol = v;
                c->rtol_given = 1;
            } else if (r == v_time + 2) {
                if (!(v >= 0.0 && isfinite(v)))
                    return blfmi_fail(c, "fmi2SetReal", "solver.atol must be >= 0; got %g", v);
                c->atol = v;
            } else {
                if (!(v >= 0.0))
                    return blfmi_fail(c, "fmi2SetReal", "solver.max_step must be >= 0 (0: no limit); "
                                "got %g", v);
                c->h_max = v;
            }
        }
    }
    if (derived && m->derived_defaults) m->derived_defaults(c->p, c->given);
    blfmi_invalidate(c);
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    for (size_t j = 0; j < nvr; ++j) {
        if ((int)vr[j] >= c->m->n_events)
            return blfmi_fail(c, "fmi2GetInteger", "no Integer variable has value reference %u", vr[j]);
        value[j] = c->ev_dir[vr[j]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    if (c->mode != M_INSTANTIATED && c->mode != M_INIT)
        return blfmi_fail(c, "fmi2SetInteger", "event settings are fixed after initialization");
    for (size_t j = 0; j < nvr; ++j) {
        if ((int)vr[j] >= c->m->n_events)
            return blfmi_fail(c, "fmi2SetInteger", "no Integer variable has value reference %u", vr[j]);
        if (value[j] < -1 || value[j] > 1)
            return blfmi_fail(c, "fmi2SetInteger", "event `%s`: direction must be -1, 0 or +1; got %d",
                        c->m->event_names[vr[j]], (int)value[j]);
        c->ev_dir[vr[j]] = value[j];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    for (size_t j = 0; j < nvr; ++j) {
        int k = (int)(vr[j] / 2);
        if (k >= c->m->n_events)
            return blfmi_fail(c, "fmi2GetBoolean", "no Boolean variable has value reference %u", vr[j]);
        value[j] = (vr[j] % 2 == 0 ? c->ev_active[k] : c->ev_terminal[k]) ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    if (c->mode != M_INSTANTIATED && c->mode != M_INIT)
        return blfmi_fail(c, "fmi2SetBoolean", "event settings are fixed after initialization");
    for (size_t j = 0; j < nvr; ++j) {
        int k = (int)(vr[j] / 2);
        if (k >= c->m->n_events)
            return blfmi_fail(c, "fmi2SetBoolean", "no Boolean variable has value reference %u", vr[j]);
        if (vr[j] % 2 == 0)
            c->ev_active[k] = value[j] ? 1 : 0;
        else
            c->ev_terminal[k] = value[j] ? 1 : 0;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    Inst *c = (Inst *)comp;
    (void)vr;
    (void)value;
    if (!c) return fmi2Error;
    return nvr == 0 ? fmi2OK : blfmi_fail(c, "fmi2GetString", "this FMU has no String variables");
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    Inst *c = (Inst *)comp;
    (void)vr;
    (void)value;
    if (!c) return fmi2Error;
    return nvr == 0 ? fmi2OK : blfmi_fail(c, "fmi2SetString", "this FMU has no String variables");
}

/* ------------------------------------------------------------- not supported */

fmi2Status blfmi_unsupported(fmi2Component comp, const char *fn, const char *flag)
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    return blfmi_fail(c, fn, "not supported (%s is false in modelDescription.xml)", flag);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    (void)s;
    return blfmi_unsupported(c, "fmi2GetFMUstate", "canGetAndSetFMUstate");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{
    (void)s;
    return blfmi_unsupported(c, "fmi2SetFMUstate", "canGetAndSetFMUstate");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    (void)s;
    return blfmi_unsupported(c, "fmi2FreeFMUstate", "canGetAndSetFMUstate");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size)
{
    (void)s;
    (void)size;
    return blfmi_unsupported(c, "fmi2SerializedFMUstateSize", "canSerializeFMUstate");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t size)
{
    (void)s;
    (void)b;
    (void)size;
    return blfmi_unsupported(c, "fmi2SerializeFMUstate", "canSerializeFMUstate");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t size,
                                   fmi2FMUstate *s)
{
    (void)s;
    (void)b;
    (void)size;
    return blfmi_unsupported(c, "fmi2DeSerializeFMUstate", "canSerializeFMUstate");
}

/* Directional derivatives dv_unknown = (d unknown / d known) dv_known.
 *
 * Knowns: states and inputs. Unknowns: der(x), exact from the model's compiled Jacobian
 * [dxdot/dx | dxdot/du] (the same factorisation as the right-hand side), and outputs, by
 * one central difference of the outputs along the direction (two output evaluations at
 * z +- h dz, h = 6.06e-6 max(1, |z|) / |dz|, max norms; relative error about 1e-10 for
 * smooth outputs). */
fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vu[],
                                        size_t nu, const fmi2ValueReference vk[], size_t nk,
                                        const fmi2Real dvk[], fmi2Real dvu[])
{
    static const char *fn = "fmi2GetDirectionalDerivative";
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    const bl_model *m = c->m;
    if (!m->jacobian) return blfmi_unsupported(comp, fn, "providesDirectionalDerivative");
    if (c->mode == M_INSTANTIATED || c->mode == M_ERROR || c->mode == M_TERMINATED)
        return blfmi_fail(c, fn, "call it after fmi2EnterInitializationMode and before "
                    "fmi2Terminate");
    if ((nu && (!vu || !dvu)) || (nk && (!vk || !dvk)))
        return blfmi_fail(c, fn, "a value-reference or value array is NULL");
    const int n = m->n_states, ni = m->n_inputs, ny = m->n_outputs, w = n + ni;
    const unsigned der0 = (unsigned)n, par0 = (unsigned)(2 * n);
    const unsigned in0 = par0 + (unsigned)m->n_params, out0 = in0 + (unsigned)ni;
    if (!c->jwork) {
        size_t sz = (size_t)n * (size_t)w + 3 * (size_t)w + 2 * (size_t)(ny > 0 ? ny : 1);
        c->jwork = (double *)c->cb.allocateMemory(sz, sizeof(double));
        if (!c->jwork) return blfmi_fail(c, fn, "out of memory");
    }
    double *J = c->jwork, *dz = J + (size_t)n * w, *zp = dz + w, *zm = zp + w;
    double *yp = zm + w, *ym = yp + (ny > 0 ? ny : 1);
    for (int j = 0; j < w; ++j) dz[j] = 0.0;
    for (size_t k = 0; k < nk; ++k) {
        unsigned r = vk[k];
        if (r < (unsigned)n) dz[r] += dvk[k];
        else if (r >= in0 && r < out0) dz[n + (r - in0)] += dvk[k];
        else
            return blfmi_fail(c, fn, "known %u is not a state or an input (the knowns of a "
                        "directional derivative are states and inputs)", r);
        if (!isfinite(dvk[k])) return blfmi_fail(c, fn, "the seed of known %u is not finite", r);
    }
    int need_j = 0, need_y = 0;
    for (size_t k = 0; k < nu; ++k) {
        unsigned r = vu[k];
        if (r >= der0 && r < par0) need_j = 1;
        else if (r >= out0 && r < out0 + (unsigned)ny) need_y = 1;
        else
            return blfmi_fail(c, fn, "unknown %u is not a state derivative or an output", r);
    }
    if (need_j) {
        int st = m->jacobian(c->t, c->x, c->u, c->p, J);
        if (st != 0) return blfmi_singular(c, fn, st);
    }
    if (need_y) {
        double zmax = 1.0, dmax = 0.0;
        for (int j = 0; j < w; ++j) {
            double z = j < n ? c->x[j] : c->u[j - n];
            if (fabs(z) > zmax) zmax = fabs(z);
            if (fabs(dz[j]) > dmax) dmax = fabs(dz[j]);
        }
        if (dmax > 0.0) {
            double h = 6.06e-6 * zmax / dmax;
            for (int j = 0; j < w; ++j) {
                double z = j < n ? c->x[j] : c->u[j - n];
                zp[j] = z + h * dz[j];
                zm[j] = z - h * dz[j];
            }
            int st = m->outputs(c->t, zp, zp + n, c->p, yp);
            if (st == 0) st = m->outputs(c->t, zm, zm + n, c->p, ym);
            if (st != 0) return blfmi_singular(c, fn, st);
            for (int i = 0; i < ny; ++i) yp[i] = (yp[i] - ym[i]) / (2.0 * h);
        } else {
            for (int i = 0; i < ny; ++i) yp[i] = 0.0;
        }
    }
    for (size_t k = 0; k < nu; ++k) {
        unsigned r = vu[k];
        if (r < par0) {
            const double *row = J + (size_t)(r - der0) * w;
            double acc = 0.0;
            for (int j = 0; j < w; ++j) acc += row[j] * dz[j];
            dvu[k] = acc;
        } else {
            dvu[k] = yp[r - out0];
        }
    }
    return fmi2OK;
}
