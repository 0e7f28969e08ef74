/*
 * A minimal FMI 2.0 co-simulation host in C, to prove that our FMUs load in a process
 * that is not Python.  It dlopen()s the FMU binary (RTLD_NOW | RTLD_GLOBAL with MODE
 * "global", RTLD_NOW | RTLD_LOCAL with "local"), then calls fmi2Instantiate, fmi2SetReal
 * (parameters), fmi2SetupExperiment, fmi2Enter- and fmi2ExitInitializationMode,
 * fmi2DoStep N times, fmi2GetReal, fmi2Terminate and fmi2FreeInstance.
 *
 * Usage:
 *   fmu_host MODE BINARY GUID RESOURCE_URI STEP N [set VR VALUE]... [get VR]...
 * Prints one line "VR VALUE" per `get` after the last step (%.17g), and "ok" at the end.
 * Exit code 0 on success, 1 on any failed call (with a message on stderr), 2 on bad use.
 *
 * It ends with _exit(), skipping the exit handlers: pythonfmu 0.7's binary reads freed
 * memory at process exit (its finalizePythonInterpreter destructor uses the PyState that
 * a static destructor has already deleted; valgrind shows it), which can abort the process
 * after everything above has been done (docs/interop.md).
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef int fmi2Status; /* fmi2OK = 0, fmi2Warning = 1, fmi2Discard, fmi2Error, fmi2Fatal */

typedef struct {
    void (*logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef fmi2Component (*Instantiate)(fmi2String, int, fmi2String, fmi2String,
                                     const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean,
                                      fmi2Real);
typedef fmi2Status (*ComponentCall)(fmi2Component);
typedef fmi2Status (*RealAccess)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
typedef fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);
typedef void (*FreeInstance)(fmi2Component);

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list args;
    (void)env;
    fprintf(stderr, "[%s] status %d %s: ", instance ? instance : "?", status,
            category ? category : "");
    va_start(args, message);
    vfprintf(stderr, message ? message : "", args);
    va_end(args);
    fputc('\n', stderr);
}

static void *symbol(void *library, const char *name)
{
    void *function = dlsym(library, name);
    if (function == NULL) {
        fprintf(stderr, "fmu_host: %s not exported: %s\n", name, dlerror());
        exit(1);
    }
    return function;
}

static void check(fmi2Status status, const char *call)
{
    if (status > 1) {
        fprintf(stderr, "fmu_host: %s returned status %d\n", call, status);
        exit(1);
    }
}

int main(int argc, char **argv)
{
    if (argc < 7 || (strcmp(argv[1], "global") != 0 && strcmp(argv[1], "local") != 0)) {
        fprintf(stderr,
                "usage: %s global|local BINARY GUID RESOURCE_URI STEP N [set VR VALUE]... "
                "[get VR]...\n",
                argv[0]);
        return 2;
    }
    int scope = strcmp(argv[1], "global") == 0 ? RTLD_GLOBAL : RTLD_LOCAL;
    const char *binary = argv[2], *guid = argv[3], *resources = argv[4];
    double step = atof(argv[5]);
    long n = atol(argv[6]);
    argv++; /* the value arguments below start at argv[6] */
    argc--;

    void *library = dlopen(binary, RTLD_NOW | scope);
    if (library == NULL) {
        fprintf(stderr, "fmu_host: dlopen failed: %s\n", dlerror());
        return 1;
    }
    Instantiate instantiate = (Instantiate)symbol(library, "fmi2Instantiate");
    SetupExperiment setup = (SetupExperiment)symbol(library, "fmi2SetupExperiment");
    ComponentCall enter = (ComponentCall)symbol(library, "fmi2EnterInitializationMode");
    ComponentCall exit_init = (ComponentCall)symbol(library, "fmi2ExitInitializationMode");
    ComponentCall terminate = (ComponentCall)symbol(library, "fmi2Terminate");
    RealAccess set_real = (RealAccess)symbol(library, "fmi2SetReal");
    RealAccess get_real = (RealAccess)symbol(library, "fmi2GetReal");
    DoStep do_step = (DoStep)symbol(library, "fmi2DoStep");
    FreeInstance free_instance = (FreeInstance)symbol(library, "fmi2FreeInstance");

    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("c_host", 1 /* fmi2CoSimulation */, guid, resources, &callbacks,
                                  0, 1);
    if (c == NULL) {
        fprintf(stderr, "fmu_host: fmi2Instantiate returned NULL\n");
        return 1;
    }
    for (int i = 6; i + 2 < argc; i++) {
        if (strcmp(argv[i], "set") == 0) {
            fmi2ValueReference vr = (fmi2ValueReference)atol(argv[i + 1]);
            fmi2Real value = atof(argv[i + 2]);
            check(set_real(c, &vr, 1, &value), "fmi2SetReal");
            i += 2;
        }
    }
    check(setup(c, 0, 0.0, 0.0, 1, step * n), "fmi2SetupExperiment");
    check(enter(c), "fmi2EnterInitializationMode");
    check(exit_init(c), "fmi2ExitInitializationMode");
    for (long k = 0; k < n; k++) {
        check(do_step(c, k * step, step, 1), "fmi2DoStep");
    }
    for (int i = 6; i < argc; i++) {
        if (strcmp(argv[i], "set") == 0) {
            i += 2;
        } else if (strcmp(argv[i], "get") == 0 && i + 1 < argc) {
            fmi2ValueReference vr = (fmi2ValueReference)atol(argv[i + 1]);
            fmi2Real value;
            check(get_real(c, &vr, 1, &value), "fmi2GetReal");
            printf("%u %.17g\n", vr, value);
            i += 1;
        }
    }
    check(terminate(c), "fmi2Terminate");
    free_instance(c);
    printf("ok\n");
    fflush(stdout);
    fflush(stderr);
    _exit(0);
}
