/* Sine source: y = amplitude sin(omega t + phase) + offset at its current time;
 * count = steps taken, odd = count is odd. */
#include <math.h>

#include "model.h"

enum { Y = 0, AMPLITUDE = 1, OMEGA = 2, PHASE = 3, OFFSET = 4, COUNT = 5, ODD = 6 };

void model_defaults(Model *m) {
    m->real[AMPLITUDE] = 1.0;
    m->real[OMEGA] = 1.0;
    m->real[PHASE] = 0.0;
    m->real[OFFSET] = 0.0;
}

static void sample(Model *m) {
    m->real[Y] = m->real[AMPLITUDE] * sin(m->real[OMEGA] * m->time + m->real[PHASE])
                 + m->real[OFFSET];
    m->integer[COUNT] = m->steps;
    m->boolean[ODD] = m->steps % 2;
}

void model_initialize(Model *m) { sample(m); }

void model_outputs(Model *m) { (void)m; }

int model_step(Model *m, double h) {
    m->time += h; /* the value at the end of the step, as the glue's clock will read */
    m->steps += 1;
    sample(m);
    return 0;
}
