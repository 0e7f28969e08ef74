/* Sleep: every doStep starting at from <= t < until sleeps `work` seconds of wall time (a
 * model too slow for a paced run); y counts the steps taken. */
#define _POSIX_C_SOURCE 199309L
#include <time.h>

#include "model.h"

enum { Y = 0, WORK = 1, FROM = 2, UNTIL = 3 };

void model_defaults(Model *m) {
    m->real[WORK] = 0.0;
    m->real[FROM] = 0.0;
    m->real[UNTIL] = 1e300;
}

void model_initialize(Model *m) { m->real[Y] = 0.0; }

void model_outputs(Model *m) { (void)m; }

int model_step(Model *m, double h) {
    (void)h;
    if (m->real[WORK] > 0.0 && m->time >= m->real[FROM] && m->time < m->real[UNTIL]) {
        struct timespec pause;
        pause.tv_sec = (time_t)m->real[WORK];
        pause.tv_nsec = (long)((m->real[WORK] - (double)pause.tv_sec) * 1e9);
        while (nanosleep(&pause, &pause) != 0) {
        }
    }
    m->real[Y] += 1.0;
    return 0;
}
