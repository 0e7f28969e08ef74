/* Table source: reads resources/table.txt (one number per line) when initialised; y is
 * the k-th number after k steps (the last one from then on), n how many were read
 * (-1 and y NaN when the file cannot be read). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model.h"

enum { Y = 0, N = 1, FIRST = 32, MAX_VALUES = N_REAL - FIRST };

void model_defaults(Model *m) { (void)m; }

static void sample(Model *m) {
    int n = m->integer[N];
    m->real[Y] = n > 0 ? m->real[FIRST + (m->steps < n ? m->steps : n - 1)] : NAN;
}

void model_initialize(Model *m) {
    char path[RESOURCES_SIZE + 16];
    snprintf(path, sizeof path, "%stable.txt", m->resources);
    FILE *file = fopen(path, "r");
    int n = -1;
    if (file != NULL) {
        n = 0;
        while (n < MAX_VALUES && fscanf(file, "%lf", &m->real[FIRST + n]) == 1) n++;
        fclose(file);
    }
    m->integer[N] = n;
    sample(m);
}

void model_outputs(Model *m) { (void)m; }

int model_step(Model *m, double h) {
    (void)h;
    m->steps += 1;
    sample(m);
    return STEP_DONE;
}
