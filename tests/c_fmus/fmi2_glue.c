/* FMI 2.0 co-simulation glue for the test models (model.h): one Model per instance. */
#define _POSIX_C_SOURCE 200809L /* strdup */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "glue.h"
#include "model.h"

typedef struct {
    Model model;
    fmi2CallbackFunctions callbacks;
    char *name;
    fmi2Boolean terminated; /* the model asked to end the simulation */
} Instance;

static Instance *instance_of(fmi2Component c) { return (Instance *)c; }

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                               const fmi2String categories[]) {
    (void)c, (void)on, (void)n, (void)categories;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *callbacks,
                              fmi2Boolean visible, fmi2Boolean logging) {
    (void)guid, (void)visible, (void)logging;
    if (type != fmi2CoSimulation) return NULL;
    Instance *instance = calloc(1, sizeof(Instance));
    if (instance == NULL) return NULL;
    instance->name = strdup(name ? name : "");
    instance->callbacks = *callbacks;
    set_resources(&instance->model, resources);
    model_defaults(&instance->model);
    return instance;
}

void fmi2FreeInstance(fmi2Component c) {
    if (c == NULL) return;
    free(instance_of(c)->name);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolerance_defined,
                               fmi2Real tolerance, fmi2Real start, fmi2Boolean stop_defined,
                               fmi2Real stop) {
    (void)tolerance_defined, (void)tolerance, (void)stop_defined, (void)stop;
    instance_of(c)->model.time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    (void)c;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    model_initialize(&instance_of(c)->model);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    (void)c;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    reset_model(&instance_of(c)->model);
    instance_of(c)->terminated = fmi2False;
    return fmi2OK;
}

static fmi2Status out_of_range(fmi2Component c, fmi2ValueReference vr, int limit) {
    Instance *instance = instance_of(c);
    if ((int)vr < limit) return fmi2OK;
    instance->callbacks.logger(instance->callbacks.componentEnvironment, instance->name,
                               fmi2Error, "logStatusError", "no variable with value reference %u",
                               vr);
    return fmi2Error;
}

/* A get of a variable the model marked unreadable fails with fmi2Error, logged. */
static fmi2Status readable(fmi2Component c, fmi2ValueReference vr) {
    Instance *instance = instance_of(c);
    if (!instance->model.unreadable[vr]) return fmi2OK;
    instance->callbacks.logger(instance->callbacks.componentEnvironment, instance->name,
                               fmi2Error, "logStatusError",
                               "value reference %u cannot be read at t = %g s", vr,
                               instance->model.time);
    return fmi2Error;
}

#define ACCESSORS(Type, ctype, field, limit)                                                 \
    fmi2Status fmi2Get##Type(fmi2Component c, const fmi2ValueReference vr[], size_t n,      \
                             ctype value[]) {                                               \
        Model *m = &instance_of(c)->model;                                                  \
        model_outputs(m);                                                                   \
        for (size_t i = 0; i < n; i++) {                                                    \
            if (out_of_range(c, vr[i], limit) != fmi2OK) return fmi2Error;                  \
            if (readable(c, vr[i]) != fmi2OK) return fmi2Error;                             \
            value[i] = m->field[vr[i]];                                                     \
        }                                                                                   \
        return fmi2OK;                                                                      \
    }                                                                                       \
    fmi2Status fmi2Set##Type(fmi2Component c, const fmi2ValueReference vr[], size_t n,      \
                             const ctype value[]) {                                         \
        Model *m = &instance_of(c)->model;                                                  \
        for (size_t i = 0; i < n; i++) {                                                    \
            if (out_of_range(c, vr[i], limit) != fmi2OK) return fmi2Error;                  \
            m->field[vr[i]] = value[i];                                                     \
        }                                                                                   \
        return fmi2OK;                                                                      \
    }

ACCESSORS(Real, fmi2Real, real, N_VARIABLES)
ACCESSORS(Integer, fmi2Integer, integer, N_VARIABLES)
ACCESSORS(Boolean, fmi2Boolean, boolean, N_VARIABLES)

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String value[]) {
    Model *m = &instance_of(c)->model;
    model_outputs(m);
    for (size_t i = 0; i < n; i++) {
        if (out_of_range(c, vr[i], N_VARIABLES) != fmi2OK) return fmi2Error;
        if (readable(c, vr[i]) != fmi2OK) return fmi2Error;
        value[i] = m->string[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String value[]) {
    Model *m = &instance_of(c)->model;
    for (size_t i = 0; i < n; i++) {
        if (out_of_range(c, vr[i], N_VARIABLES) != fmi2OK) return fmi2Error;
        copy_string(m->string[vr[i]], value[i]);
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior_state) {
    (void)no_prior_state;
    Instance *instance = instance_of(c);
    Model *m = &instance->model;
    m->time = t;
    int done = model_step(m, h);
    if (done == STEP_DISCARD) {
        instance->callbacks.logger(instance->callbacks.componentEnvironment, instance->name,
                                   fmi2Discard, "logStatusDiscard",
                                   "step from t = %g s discarded", t);
        return fmi2Discard;
    }
    m->time = t + h;
    if (done == STEP_DONE_TERMINATE) { /* FMI 2.0: fmi2Discard, then fmi2Terminated true */
        instance->terminated = fmi2True;
        return fmi2Discard;
    }
    return fmi2OK;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    if (s != fmi2Terminated) return fmi2Discard;
    *value = instance_of(c)->terminated;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    (void)c;
    return fmi2Error;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = instance_of(c)->model.time;
    return fmi2OK;
}
