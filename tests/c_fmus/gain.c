/* Gain: y = k u, n_out = n_gain n_in, b_out = not b_in; every output feeds through. */
#include "model.h"

enum { U = 0, Y = 1, K = 2, N_IN = 3, N_OUT = 4, N_GAIN = 5, B_IN = 6, B_OUT = 7 };

void model_defaults(Model *m) {
    m->real[U] = 0.0;
    m->real[K] = 1.0;
    m->integer[N_IN] = 0;
    m->integer[N_GAIN] = 1;
    m->boolean[B_IN] = 0;
}

void model_initialize(Model *m) { model_outputs(m); }

void model_outputs(Model *m) {
    m->real[Y] = m->real[K] * m->real[U];
    m->integer[N_OUT] = m->integer[N_GAIN] * m->integer[N_IN];
    m->boolean[B_OUT] = !m->boolean[B_IN];
}

int model_step(Model *m, double h) {
    (void)h;
    model_outputs(m);
    return 0;
}
