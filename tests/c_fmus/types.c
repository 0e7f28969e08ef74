/* Feedthrough of every type: the output with value reference r + OUT_OFFSET is the input
 * r, whichever type the model description gives r (every storage of the Model copied). */
#include <string.h>

#include "model.h"

enum { OUT_OFFSET = 20 };

void model_defaults(Model *m) {
    /* the inputs' start values, as build.py declares them (value references 0 ... 12) */
    m->real[0] = 1.25;              /* Real / Float64 */
    m->integer[1] = -7;             /* Integer / Int32 */
    m->boolean[2] = 1;              /* Boolean */
    m->integer[3] = 2;              /* Enumeration (FMI 2.0) */
    m->wide[3] = 2;                 /* Enumeration (FMI 3.0) */
    strcpy(m->string[4], "start");  /* String */
    m->real[5] = 0.5;               /* Float32 */
    m->integer[6] = -100;           /* Int8 */
    m->integer[7] = 200;            /* UInt8 */
    m->integer[8] = -30000;         /* Int16 */
    m->integer[9] = 60000;          /* UInt16 */
    m->wide[10] = 4000000000LL;     /* UInt32 */
    m->wide[11] = -9000000000LL;    /* Int64 */
    m->uwide[12] = 18000000000ULL;  /* UInt64 */
}

void model_initialize(Model *m) { model_outputs(m); }

void model_outputs(Model *m) {
    for (int r = 0; r < OUT_OFFSET; r++) {
        m->real[r + OUT_OFFSET] = m->real[r];
        m->integer[r + OUT_OFFSET] = m->integer[r];
        m->boolean[r + OUT_OFFSET] = m->boolean[r];
        m->wide[r + OUT_OFFSET] = m->wide[r];
        m->uwide[r + OUT_OFFSET] = m->uwide[r];
        memcpy(m->string[r + OUT_OFFSET], m->string[r], STRING_SIZE);
    }
}

int model_step(Model *m, double h) {
    (void)h;
    model_outputs(m);
    return STEP_DONE;
}
