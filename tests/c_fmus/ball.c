/* Bouncing ball: free fall h'' = -g, and at each impact (h = 0 falling) v := -e v, found
 * exactly inside the step (the event times are roots of the parabola); once an impact
 * leaves less than v_min the ball rests on the floor.  bounces counts the impacts. */
#include <math.h>

#include "model.h"

enum { H = 0, V = 1, G = 2, E = 3, H0 = 4, V_MIN = 5, BOUNCES = 6 };

void model_defaults(Model *m) {
    m->real[G] = 9.81;
    m->real[E] = 0.7;
    m->real[H0] = 1.0;
    m->real[V_MIN] = 0.1;
}

void model_initialize(Model *m) {
    m->real[H] = m->real[H0];
    m->real[V] = 0.0;
    m->integer[BOUNCES] = 0;
}

void model_outputs(Model *m) { (void)m; }

/* Time until h + v t - g t^2 / 2 = 0 with t > 0 (the ball above or on the floor). */
static double impact_in(double h, double v, double g) {
    return (v + sqrt(v * v + 2.0 * g * h)) / g;
}

int model_step(Model *m, double step) {
    double h = m->real[H], v = m->real[V], g = m->real[G], left = step;
    while (left > 0.0) {
        if (h <= 0.0 && v == 0.0) break; /* at rest */
        double t = impact_in(h, v, g);
        if (t > left) {
            h += v * left - 0.5 * g * left * left;
            v -= g * left;
            break;
        }
        v = -m->real[E] * (v - g * t); /* the event inside the step */
        h = 0.0;
        left -= t;
        m->integer[BOUNCES] += 1;
        if (v < m->real[V_MIN]) v = 0.0;
    }
    m->real[H] = h;
    m->real[V] = v;
    return STEP_DONE;
}
