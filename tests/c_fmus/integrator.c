/* Integrator: y' = u with u held over each step (exact: y += h u); y(t0) = y0. */
#include "model.h"

enum { U = 0, Y = 1, Y0 = 2 };

void model_defaults(Model *m) {
    m->real[U] = 0.0;
    m->real[Y0] = 0.0;
}

void model_initialize(Model *m) { m->real[Y] = m->real[Y0]; }

void model_outputs(Model *m) { (void)m; }

int model_step(Model *m, double h) {
    m->real[Y] += h * m->real[U];
    return 0;
}
