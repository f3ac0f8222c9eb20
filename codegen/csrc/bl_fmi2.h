/* bondleg: the FMI 2.0 wrapper (Model Exchange and Co-Simulation) of a generated model.
 *
 * Value references (Real), the order codegen.fmu and the JSON contract document:
 *
 *   [0, n)                 states x
 *   [n, 2n)                their derivatives der(x)
 *   [2n, 2n + np)          parameters p
 *   then n_inputs          inputs u
 *   then n_outputs         outputs y (every bond's effort, flow and power)
 *   then 4                 time, solver.rtol, solver.atol, solver.max_step
 *
 * Integer: event k's direction (vr k). Boolean: event k's active (vr 2k) and terminal
 * (vr 2k + 1) flags. The generated <model>_fmu.c defines `bl_fmu`.
 * This file is part of bondleg (MIT licence).
 */
#ifndef BL_FMI2_H
#define BL_FMI2_H

#include "bl_model.h"

typedef struct bl_fmu_info {
    const bl_model *model;
    const char *guid;
    const int *param_tunable;     /* n_params: may change after initialisation */
    const double *state_start;    /* n_states */
    const double *input_start;    /* n_inputs */
} bl_fmu_info;

extern const bl_fmu_info bl_fmu;

#endif /* BL_FMI2_H */
