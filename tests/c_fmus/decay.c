/* Linear decay x' = -k x, exact over each step: x(t + h) = x(t) exp(-k h); x(t0) = x0.
 * clock is the model's own time at its outputs: the start time it was given, then the
 * end of each step (a start time the importer dropped shows there). */
#include <math.h>

#include "model.h"

enum { X = 0, K = 1, X0 = 2, CLOCK = 3 };

void model_defaults(Model *m) {
    m->real[K] = 1.0;
    m->real[X0] = 1.0;
}

void model_initialize(Model *m) {
    m->real[X] = m->real[X0];
    m->real[CLOCK] = m->time;
}

void model_outputs(Model *m) { (void)m; }

int model_step(Model *m, double h) {
    m->real[X] *= exp(-m->real[K] * h);
    m->real[CLOCK] = m->time + h;
    return STEP_DONE;
}
