/* Between the generic mechanics model (mechanics_model.c) and what fmu_build.mechanics
 * generates for one multibody model file (mechanics_arrays.c, mechanics_data.h). */
#ifndef HYDROCOSIM_MECHANICS_MODEL_H
#define HYDROCOSIM_MECHANICS_MODEL_H

#include "model.h"
#include "kernel.h"

/* The model file's constant data (Model.arrays) and the settings of Simulator(model). */
extern const mbs_model mechanics_kernel_model;
extern const mbs_settings mechanics_kernel_settings;
/* The Simulator's texts of the kernel's return codes 1 ... mechanics_kernel_n_errors. */
extern const char *const mechanics_kernel_errors[];
extern const int mechanics_kernel_n_errors;

/* Point the kernel's workspace d at the buffers in m (and load its ints), and store its
 * ints back: d lives on the stack of one call, m is all that persists. */
void mechanics_bind(ModelData *m, mbs_data *d);
void mechanics_unbind(ModelData *m, const mbs_data *d);

#endif
