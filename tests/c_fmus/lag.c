/* First-order lag T y' + y = u with u held over each step, discretised exactly:
 * y += (1 - exp(-h / T)) (u - y); y(t0) = y0. */
#include <math.h>

#include "model.h"

enum { U = 0, Y = 1, T = 2, Y0 = 3 };

void model_defaults(Model *m) {
    m->real[U] = 0.0;
    m->real[T] = 1.0;
    m->real[Y0] = 0.0;
}

void model_initialize(Model *m) { m->real[Y] = m->real[Y0]; }

void model_outputs(Model *m) { (void)m; }

int model_step(Model *m, double h) {
    if (!(m->real[T] > 0.0)) return 1;
    m->real[Y] += (1.0 - exp(-h / m->real[T])) * (m->real[U] - m->real[Y]);
    return 0;
}
