/* bondleg: the command line of a standalone C simulator (see bl_sim.c for its options).
 * This file is part of bondleg (MIT licence). */
#ifndef BL_SIM_H
#define BL_SIM_H

#include "bl_model.h"

int bl_sim_main(const bl_model *m, int argc, char **argv);

#endif /* BL_SIM_H */
