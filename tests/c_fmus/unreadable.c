/* A clock with an output that stops being readable: y = t, ticks = the steps taken, label
 * = "tick <ticks>"; from the model time `from` on, a get of the output whose value
 * reference is `refused` fails with Error (-1: none), as an FMU's get does when it cannot
 * give a valid value. */
#include <stdio.h>

#include "model.h"

enum { Y = 0, TICKS = 1, REFUSED = 2, FROM = 3, LABEL = 4 };

void model_defaults(Model *m) { m->integer[REFUSED] = -1; }

void model_initialize(Model *m) { model_outputs(m); }

void model_outputs(Model *m) {
    m->real[Y] = m->time;
    snprintf(m->string[LABEL], STRING_SIZE, "tick %d", m->integer[TICKS]);
    int refused = m->integer[REFUSED];
    if (refused >= 0 && refused < N_VARIABLES) m->unreadable[refused] = m->time >= m->real[FROM];
}

int model_step(Model *m, double h) {
    (void)h;
    m->integer[TICKS] += 1;
    return STEP_DONE;
}
