/* Stair counter: count goes up by one every step, y = step_height count, label says
 * "count <count>"; once count reaches limit (> 0) the model asks to end the simulation,
 * at the end of that step. */
#include <stdio.h>

#include "model.h"

enum { COUNT = 0, Y = 1, LIMIT = 2, STEP_HEIGHT = 3, LABEL = 4 };

static void label(Model *m) { snprintf(m->string[LABEL], STRING_SIZE, "count %d", m->integer[COUNT]); }

void model_defaults(Model *m) {
    m->integer[LIMIT] = 5;
    m->real[STEP_HEIGHT] = 0.5;
}

void model_initialize(Model *m) {
    m->integer[COUNT] = 0;
    m->real[Y] = 0.0;
    label(m);
}

void model_outputs(Model *m) { (void)m; }

int model_step(Model *m, double h) {
    (void)h;
    m->integer[COUNT] += 1;
    m->real[Y] = m->real[STEP_HEIGHT] * m->integer[COUNT];
    label(m);
    int limit = m->integer[LIMIT];
    return limit > 0 && m->integer[COUNT] >= limit ? STEP_DONE_TERMINATE : STEP_DONE;
}
