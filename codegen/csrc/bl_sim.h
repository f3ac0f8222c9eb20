/* bondleg: the command line of a standalone C simulator (see bl_sim.c for its options).
 * This file is part of bondleg (MIT licence). */
#ifndef BL_SIM_H
#define BL_SIM_H

#include "bl_model.h"

/* the default tolerances of `bondleg simulate` for models that declare none */
#define BL_SIM_DEFAULT_RTOL 1e-6
#define BL_SIM_DEFAULT_ATOL 1e-9

int bl_sim_main(const bl_model *m, int argc, char **argv);
/* the same with the model's own default tolerances (what `bondleg simulate` uses) */
int bl_sim_main_tol(const bl_model *m, double rtol, double atol, int argc, char **argv);

#endif /* BL_SIM_H */
