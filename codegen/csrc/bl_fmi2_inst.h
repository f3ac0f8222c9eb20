/* bondleg: the FMU instance shared by bl_fmi2.c (set-up, get/set, directional derivatives)
 * and bl_fmi2_run.c (Model Exchange and Co-Simulation), and the helpers both use.
 * Internal to the FMU: only the fmi2* functions are its interface.
 * This file is part of bondleg (MIT licence).
 */
#ifndef BL_FMI2_INST_H
#define BL_FMI2_INST_H

#include "fmi2Functions.h"

#include "bl_dopri5.h"
#include "bl_fmi2.h"

#if defined(__GNUC__) || defined(__clang__)
#define BLFMI_INTERNAL __attribute__((visibility("hidden")))
#else
#define BLFMI_INTERNAL
#endif

enum { M_INSTANTIATED, M_INIT, M_EVENT, M_CONT, M_STEP, M_TERMINATED, M_ERROR };

typedef struct {
    const bl_fmu_info *info;
    const bl_model *m;
    fmi2CallbackFunctions cb;
    char *name;
    fmi2Type type;
    int log_on;
    int mode;
    double t, t_stop, tolerance;
    int stop_defined, tol_defined;
    double *x, *xdot, *p, *u, *y, *z, *z_pre;
    int *given;
    int xdot_ok, y_ok;
    double rtol, atol, h_max;
    int rtol_given;
    int *ev_active, *ev_terminal, *ev_dir;
    int terminated, started;
    double last_ok;
    bl_dopri5 solver;
    void *work;
    double *jwork;  /* fmi2GetDirectionalDerivative's buffers, allocated on first use */
} Inst;

BLFMI_INTERNAL int blfmi_n_real_vrs(const bl_model *m);
BLFMI_INTERNAL void blfmi_logmsg(Inst *c, fmi2Status st, const char *category, const char *fmt, ...);
BLFMI_INTERNAL fmi2Status blfmi_fail(Inst *c, const char *fn, const char *fmt, ...);
BLFMI_INTERNAL const char *blfmi_state_name(const bl_model *m, int i);
BLFMI_INTERNAL fmi2Status blfmi_singular(Inst *c, const char *fn, int st);
BLFMI_INTERNAL void blfmi_invalidate(Inst *c);
BLFMI_INTERNAL void blfmi_defaults(Inst *c);
BLFMI_INTERNAL fmi2Status blfmi_need_xdot(Inst *c, const char *fn);
BLFMI_INTERNAL fmi2Status blfmi_need_y(Inst *c, const char *fn);
BLFMI_INTERNAL fmi2Status blfmi_eval_z(Inst *c, const char *fn, double *z);
BLFMI_INTERNAL fmi2Status blfmi_unsupported(fmi2Component comp, const char *fn, const char *flag);

#endif /* BL_FMI2_INST_H */
