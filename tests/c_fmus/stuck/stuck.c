/* A controller FMU (FMI 2.0 co-simulation, native code) whose fmi2DoStep never returns
 * from t = stuck_at on: a busy loop in C, for the master's watchdog tests
 * (tests/test_stuck_fmus.py).  Interface of the loop's controller: inputs psi, vartheta,
 * x, y, r_x, r_y; outputs V_x, V_y (always 0 V); parameter stuck_at [s]. */
#include <stdio.h>
#include <stdlib.h>

#include "fmi2Functions.h"

enum { N_INPUTS = 6, VR_V_X = 6, VR_V_Y = 7, VR_STUCK_AT = 8, N_REALS = 9 };

typedef struct {
    fmi2Real reals[N_REALS];
} Instance;

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean logging) {
    Instance *instance = calloc(1, sizeof(Instance));
    if (instance) instance->reals[VR_STUCK_AT] = 0.5;
    return instance;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real value[]) {
    Instance *instance = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_REALS) return fmi2Error;
        instance->reals[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       fmi2Real value[]) {
    Instance *instance = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_REALS) return fmi2Error;
        value[i] = instance->reals[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_set_state) {
    Instance *instance = c;
    volatile unsigned long spins = 0;
    if (t >= instance->reals[VR_STUCK_AT] - 1e-9) {
        fprintf(stderr, "stuck at t = %.3f s\n", t);
        fflush(stderr);
        for (;;) spins++; /* never returns, holding no lock */
    }
    return fmi2OK;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

#define OK_STUB(name, ...) \
    fmi2Status name(__VA_ARGS__) { return fmi2OK; }
#define ERROR_STUB(name, ...) \
    fmi2Status name(__VA_ARGS__) { return fmi2Error; }

OK_STUB(fmi2SetDebugLogging, fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
OK_STUB(fmi2SetupExperiment, fmi2Component c, fmi2Boolean tol_defined, fmi2Real tol,
        fmi2Real start, fmi2Boolean stop_defined, fmi2Real stop)
OK_STUB(fmi2EnterInitializationMode, fmi2Component c)
OK_STUB(fmi2ExitInitializationMode, fmi2Component c)
OK_STUB(fmi2Terminate, fmi2Component c)
OK_STUB(fmi2Reset, fmi2Component c)
ERROR_STUB(fmi2GetInteger, fmi2Component c, const fmi2ValueReference vr[], size_t n,
           fmi2Integer v[])
ERROR_STUB(fmi2GetBoolean, fmi2Component c, const fmi2ValueReference vr[], size_t n,
           fmi2Boolean v[])
ERROR_STUB(fmi2GetString, fmi2Component c, const fmi2ValueReference vr[], size_t n,
           fmi2String v[])
ERROR_STUB(fmi2SetInteger, fmi2Component c, const fmi2ValueReference vr[], size_t n,
           const fmi2Integer v[])
ERROR_STUB(fmi2SetBoolean, fmi2Component c, const fmi2ValueReference vr[], size_t n,
           const fmi2Boolean v[])
ERROR_STUB(fmi2SetString, fmi2Component c, const fmi2ValueReference vr[], size_t n,
           const fmi2String v[])
ERROR_STUB(fmi2GetFMUstate, fmi2Component c, fmi2FMUstate *s)
ERROR_STUB(fmi2SetFMUstate, fmi2Component c, fmi2FMUstate s)
ERROR_STUB(fmi2FreeFMUstate, fmi2Component c, fmi2FMUstate *s)
ERROR_STUB(fmi2SerializedFMUstateSize, fmi2Component c, fmi2FMUstate s, size_t *n)
ERROR_STUB(fmi2SerializeFMUstate, fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
ERROR_STUB(fmi2DeSerializeFMUstate, fmi2Component c, const fmi2Byte b[], size_t n,
           fmi2FMUstate *s)
ERROR_STUB(fmi2GetDirectionalDerivative, fmi2Component c, const fmi2ValueReference u[],
           size_t nu, const fmi2ValueReference z[], size_t nz, const fmi2Real dv[],
           fmi2Real df[])
ERROR_STUB(fmi2SetRealInputDerivatives, fmi2Component c, const fmi2ValueReference vr[],
           size_t n, const fmi2Integer order[], const fmi2Real v[])
ERROR_STUB(fmi2GetRealOutputDerivatives, fmi2Component c, const fmi2ValueReference vr[],
           size_t n, const fmi2Integer order[], fmi2Real v[])
ERROR_STUB(fmi2CancelStep, fmi2Component c)
ERROR_STUB(fmi2GetStatus, fmi2Component c, const fmi2StatusKind s, fmi2Status *v)
ERROR_STUB(fmi2GetRealStatus, fmi2Component c, const fmi2StatusKind s, fmi2Real *v)
ERROR_STUB(fmi2GetIntegerStatus, fmi2Component c, const fmi2StatusKind s, fmi2Integer *v)
ERROR_STUB(fmi2GetBooleanStatus, fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v)
ERROR_STUB(fmi2GetStringStatus, fmi2Component c, const fmi2StatusKind s, fmi2String *v)
