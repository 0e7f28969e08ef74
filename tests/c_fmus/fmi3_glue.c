/* FMI 3.0 co-simulation glue for the test models (model.h): one Model per instance.
 * Every scalar type but Binary and Clock; fixed steps; no events, clocks or arrays. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "glue.h"
#include "model.h"

typedef struct {
    Model model;
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log;
} Instance;

static Instance *instance_of(fmi3Instance c) { return (Instance *)c; }

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n,
                               const fmi3String categories[]) {
    (void)c, (void)on, (void)n, (void)categories;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
    fmi3Boolean logging, fmi3Boolean event_mode_used, fmi3Boolean early_return_allowed,
    const fmi3ValueReference required[], size_t n_required,
    fmi3InstanceEnvironment environment, fmi3LogMessageCallback log,
    fmi3IntermediateUpdateCallback intermediate_update) {
    (void)name, (void)token, (void)visible, (void)logging;
    (void)early_return_allowed, (void)required, (void)n_required, (void)intermediate_update;
    if (event_mode_used) return NULL;
    Instance *instance = calloc(1, sizeof(Instance));
    if (instance == NULL) return NULL;
    instance->environment = environment;
    instance->log = log;
    set_resources(&instance->model, resources);
    model_defaults(&instance->model);
    return instance;
}

void fmi3FreeInstance(fmi3Instance c) { free(c); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolerance_defined,
                                       fmi3Float64 tolerance, fmi3Float64 start,
                                       fmi3Boolean stop_defined, fmi3Float64 stop) {
    (void)tolerance_defined, (void)tolerance, (void)stop_defined, (void)stop;
    instance_of(c)->model.time = start;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    model_initialize(&instance_of(c)->model);
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance c) {
    (void)c;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance c) {
    (void)c;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c) {
    reset_model(&instance_of(c)->model);
    return fmi3OK;
}

static fmi3Status check(fmi3Instance c, fmi3ValueReference vr) {
    Instance *instance = instance_of(c);
    if (vr < N_VARIABLES) return fmi3OK;
    if (instance->log != NULL)
        instance->log(instance->environment, fmi3Error, "logStatusError",
                      "no variable with this value reference");
    return fmi3Error;
}

/* A get of a variable the model marked unreadable fails with fmi3Error, logged. */
static fmi3Status readable(fmi3Instance c, fmi3ValueReference vr) {
    Instance *instance = instance_of(c);
    if (!instance->model.unreadable[vr]) return fmi3OK;
    if (instance->log != NULL) {
        char message[96];
        snprintf(message, sizeof message, "value reference %u cannot be read at t = %g s", vr,
                 instance->model.time);
        instance->log(instance->environment, fmi3Error, "logStatusError", message);
    }
    return fmi3Error;
}

#define ACCESSORS(Type, ctype, field)                                                       \
    fmi3Status fmi3Get##Type(fmi3Instance c, const fmi3ValueReference vr[], size_t n,       \
                             ctype value[], size_t n_values) {                              \
        Model *m = &instance_of(c)->model;                                                  \
        if (n_values != n) return fmi3Error; /* scalars only */                            \
        model_outputs(m);                                                                   \
        for (size_t i = 0; i < n; i++) {                                                    \
            if (check(c, vr[i]) != fmi3OK) return fmi3Error;                                \
            if (readable(c, vr[i]) != fmi3OK) return fmi3Error;                             \
            value[i] = (ctype)m->field[vr[i]];                                              \
        }                                                                                   \
        return fmi3OK;                                                                      \
    }                                                                                       \
    fmi3Status fmi3Set##Type(fmi3Instance c, const fmi3ValueReference vr[], size_t n,       \
                             const ctype value[], size_t n_values) {                        \
        Model *m = &instance_of(c)->model;                                                  \
        if (n_values != n) return fmi3Error;                                                \
        for (size_t i = 0; i < n; i++) {                                                    \
            if (check(c, vr[i]) != fmi3OK) return fmi3Error;                                \
            m->field[vr[i]] = value[i];                                                     \
        }                                                                                   \
        return fmi3OK;                                                                      \
    }

ACCESSORS(Float64, fmi3Float64, real)
ACCESSORS(Float32, fmi3Float32, real)
ACCESSORS(Int8, fmi3Int8, integer)
ACCESSORS(UInt8, fmi3UInt8, integer)
ACCESSORS(Int16, fmi3Int16, integer)
ACCESSORS(UInt16, fmi3UInt16, integer)
ACCESSORS(Int32, fmi3Int32, integer)
ACCESSORS(UInt32, fmi3UInt32, wide)
ACCESSORS(Int64, fmi3Int64, wide)
ACCESSORS(UInt64, fmi3UInt64, uwide)
ACCESSORS(Boolean, fmi3Boolean, boolean)

fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                         fmi3String value[], size_t n_values) {
    Model *m = &instance_of(c)->model;
    if (n_values != n) return fmi3Error;
    model_outputs(m);
    for (size_t i = 0; i < n; i++) {
        if (check(c, vr[i]) != fmi3OK) return fmi3Error;
        if (readable(c, vr[i]) != fmi3OK) return fmi3Error;
        value[i] = m->string[vr[i]];
    }
    return fmi3OK;
}

fmi3Status fmi3SetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                         const fmi3String value[], size_t n_values) {
    Model *m = &instance_of(c)->model;
    if (n_values != n) return fmi3Error;
    for (size_t i = 0; i < n; i++) {
        if (check(c, vr[i]) != fmi3OK) return fmi3Error;
        copy_string(m->string[vr[i]], value[i]);
    }
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean no_prior,
                      fmi3Boolean *event_handling_needed, fmi3Boolean *terminate,
                      fmi3Boolean *early_return, fmi3Float64 *last_successful_time) {
    (void)no_prior;
    Instance *instance = instance_of(c);
    Model *m = &instance->model;
    *event_handling_needed = fmi3False;
    *terminate = fmi3False;
    *early_return = fmi3False;
    m->time = t;
    int done = model_step(m, h);
    if (done == STEP_DISCARD) {
        *last_successful_time = t;
        if (instance->log != NULL)
            instance->log(instance->environment, fmi3Discard, "logStatusDiscard",
                          "step discarded");
        return fmi3Discard;
    }
    m->time = t + h;
    *last_successful_time = m->time;
    *terminate = done == STEP_DONE_TERMINATE; /* FMI 3.0: terminateSimulation */
    return fmi3OK;
}
