/* bondleg: FMI 2.0 Model Exchange (events, states, derivatives) and Co-Simulation
 * (fmi2DoStep with bl_dopri5.c) and the status queries, on the instance of bl_fmi2_inst.h.
 * The behaviour is described at the top of bl_fmi2.c. This file is part of bondleg (MIT licence).
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "bl_fmi2_inst.h"

/* ------------------------------------------------------------- model exchange */

fmi2Status fmi2EnterEventMode(fmi2Component comp)
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    if (c->type != fmi2ModelExchange || (c->mode != M_CONT && c->mode != M_EVENT))
        return blfmi_fail(c, "fmi2EnterEventMode", "not in continuous-time mode");
    c->mode = M_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *ev)
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    const bl_model *m = c->m;
    if (c->mode != M_EVENT) return blfmi_fail(c, "fmi2NewDiscreteStates", "not in event mode");
    ev->newDiscreteStatesNeeded = fmi2False;
    ev->terminateSimulation = fmi2False;
    ev->nominalsOfContinuousStatesChanged = fmi2False;
    ev->valuesOfContinuousStatesChanged = fmi2False;
    ev->nextEventTimeDefined = fmi2False;
    ev->nextEventTime = 0.0;
    if (m->n_events == 0) return fmi2OK;
    if (blfmi_eval_z(c, "fmi2NewDiscreteStates", c->z) != fmi2OK) return fmi2Error;
    for (int k = 0; k < m->n_events; ++k) {
        if (!c->ev_active[k]) continue;
        double go = c->z_pre[k], gn = c->z[k];
        int up = go <= 0.0 && gn >= 0.0;
        int down = go >= 0.0 && gn <= 0.0;
        if (go == 0.0 && gn == 0.0) continue;
        if ((up && c->ev_dir[k] > 0) || (down && c->ev_dir[k] < 0)
            || ((up || down) && c->ev_dir[k] == 0)) {
            blfmi_logmsg(c, fmi2OK, "logEvents", "event `%s` at t = %.17g%s", m->event_names[k], c->t,
                   c->ev_terminal[k] ? " (terminal)" : "");
            if (c->ev_terminal[k]) {
                ev->terminateSimulation = fmi2True;
                c->terminated = 1;
            }
        }
    }
    for (int k = 0; k < m->n_events; ++k) c->z_pre[k] = c->z[k];
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp)
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    if (c->mode != M_EVENT) return blfmi_fail(c, "fmi2EnterContinuousTimeMode", "not in event mode");
    c->mode = M_CONT;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation)
{
    Inst *c = (Inst *)comp;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c) return fmi2Error;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time)
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    c->t = time;
    blfmi_invalidate(c);
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx)
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    if ((int)nx != c->m->n_states)
        return blfmi_fail(c, "fmi2SetContinuousStates", "nx = %d; the model has %d states", (int)nx,
                    c->m->n_states);
    for (size_t i = 0; i < nx; ++i) c->x[i] = x[i];
    blfmi_invalidate(c);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real dx[], size_t nx)
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    if ((int)nx != c->m->n_states)
        return blfmi_fail(c, "fmi2GetDerivatives", "nx = %d; the model has %d states", (int)nx,
                    c->m->n_states);
    if (blfmi_need_xdot(c, "fmi2GetDerivatives") != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nx; ++i) dx[i] = c->xdot[i];
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real z[], size_t ni)
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    if ((int)ni != c->m->n_events)
        return blfmi_fail(c, "fmi2GetEventIndicators", "ni = %d; the model has %d event indicators",
                    (int)ni, c->m->n_events);
    return blfmi_eval_z(c, "fmi2GetEventIndicators", z);
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx)
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    if ((int)nx != c->m->n_states)
        return blfmi_fail(c, "fmi2GetContinuousStates", "nx = %d; the model has %d states", (int)nx,
                    c->m->n_states);
    for (size_t i = 0; i < nx; ++i) x[i] = c->x[i];
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x_nominal[], size_t nx)
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    for (size_t i = 0; i < nx; ++i) x_nominal[i] = 1.0;
    return fmi2OK;
}

/* ------------------------------------------------------------- co-simulation */

static void held_inputs(void *ctx, double t, double *u)
{
    const Inst *c = (const Inst *)ctx;
    (void)t;
    for (int j = 0; j < c->m->n_inputs; ++j) u[j] = c->u[j];
}

static fmi2Status solver_failed(Inst *c, const char *fn)
{
    bl_dopri5 *s = &c->solver;
    c->t = s->t;
    c->last_ok = s->t;
    for (int i = 0; i < c->m->n_states; ++i) c->x[i] = s->y[i];
    blfmi_invalidate(c);
    c->mode = M_ERROR;
    if (s->status == BL_SINGULAR) return blfmi_singular(c, fn, s->detail + 1);
    if (s->status == BL_NONFINITE)
        return blfmi_fail(c, fn, "%s (state `%s`) near t = %.9g", bl_status_message(s->status),
                    blfmi_state_name(c->m, s->detail), s->t);
    return blfmi_fail(c, fn, "%s at t = %.9g", bl_status_message(s->status), s->t);
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real tc, fmi2Real H,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Inst *c = (Inst *)comp;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c) return fmi2Error;
    const bl_model *m = c->m;
    bl_dopri5 *s = &c->solver;
    if (c->type != fmi2CoSimulation || c->mode != M_STEP)
        return blfmi_fail(c, "fmi2DoStep", "not in step mode (call fmi2ExitInitializationMode first)");
    if (c->terminated)
        return blfmi_fail(c, "fmi2DoStep", "the simulation was terminated by an event at t = %.17g",
                    c->last_ok);
    if (!(H >= 0.0) || !isfinite(H))
        return blfmi_fail(c, "fmi2DoStep", "communicationStepSize must be >= 0; got %g", H);
    if (fabs(tc - c->t) > 1e-9 * (1.0 + fabs(c->t)))
        return blfmi_fail(c, "fmi2DoStep", "currentCommunicationPoint %.17g is not the FMU's time "
                    "%.17g", tc, c->t);
    if (H == 0.0) return fmi2OK;
    double target = tc + H;
    if (!c->started) {
        bl_dp_setup(s, m, c->work);
        s->p = c->p;
        s->input = held_inputs;
        s->input_ctx = c;
        s->rtol = c->rtol_given ? c->rtol : (c->tol_defined ? c->tolerance : c->rtol);
        if (s->rtol < 100 * 2.220446049250313e-16) s->rtol = 100 * 2.220446049250313e-16;
        for (int i = 0; i < m->n_states; ++i) s->atol[i] = c->atol;
        s->h_max = c->h_max > 0.0 ? c->h_max : INFINITY;
        for (int k = 0; k < m->n_events; ++k) {
            s->ev_act[k] = c->ev_active[k];
            s->ev_term[k] = c->ev_terminal[k];
            s->ev_dir[k] = c->ev_dir[k];
        }
        if (bl_dp_begin(s, c->t, c->x) != BL_SUCCESS) return solver_failed(c, "fmi2DoStep");
        double span = (c->stop_defined && c->t_stop > c->t) ? c->t_stop - c->t : H;
        if (bl_dp_start(s, span) != BL_SUCCESS) return solver_failed(c, "fmi2DoStep");
        c->started = 1;
    } else if (bl_dp_restart(s) != BL_SUCCESS) {
        return solver_failed(c, "fmi2DoStep");
    }
    while (s->t < target) {
        long n_before = s->n_events;
        if (bl_dp_step(s, target) != BL_SUCCESS) return solver_failed(c, "fmi2DoStep");
        if (s->n_events > n_before && !s->terminal)
            blfmi_logmsg(c, fmi2OK, "logEvents", "event `%s` between t = %.17g and %.17g",
                   m->event_names[s->last_event], s->t, s->t_new);
        if (s->terminal) {
            bl_dp_stop_at_event(s);
            c->t = s->t;
            c->last_ok = s->t;
            for (int i = 0; i < m->n_states; ++i) c->x[i] = s->y[i];
            blfmi_invalidate(c);
            c->terminated = 1;
            blfmi_logmsg(c, fmi2OK, "logEvents", "terminal event `%s` at t = %.17g",
                   m->event_names[s->last_event], s->t);
            return fmi2Discard;
        }
        bl_dp_commit(s);
    }
    c->t = s->t;
    c->last_ok = s->t;
    for (int i = 0; i < m->n_states; ++i) c->x[i] = s->y[i];
    blfmi_invalidate(c);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    return blfmi_unsupported(c, "fmi2CancelStep", "canRunAsynchronuously");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return blfmi_unsupported(c, "fmi2SetRealInputDerivatives", "canInterpolateInputs");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return blfmi_unsupported(c, "fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder > 0");
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value)
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    if (s != fmi2DoStepStatus) return fmi2Discard;
    *value = fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value)
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = c->last_ok;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    (void)value;
    return comp ? fmi2Discard : fmi2Error;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value)
{
    Inst *c = (Inst *)comp;
    if (!c) return fmi2Error;
    if (s != fmi2Terminated) return fmi2Discard;
    *value = c->terminated ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    (void)value;
    return comp ? fmi2Discard : fmi2Error;
}
