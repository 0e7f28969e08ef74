/*
 * A minimal FMI 2.0 co-simulation host in C, to prove that our FMUs load in a process
 * that is not Python, live side by side and let the process end normally.  It dlopen()s
 * each FMU binary (RTLD_NOW | RTLD_GLOBAL with MODE "global", RTLD_NOW | RTLD_LOCAL with
 * "local"), calls fmi2Instantiate, fmi2SetReal (parameters), fmi2SetupExperiment,
 * fmi2Enter- and fmi2ExitInitializationMode of each, then fmi2DoStep of each in turn N
 * times, fmi2GetReal, fmi2Terminate and fmi2FreeInstance of each, dlclose()s them (not
 * with FMU_HOST_KEEP_LOADED set in the environment) and returns from main.  With
 * FMU_HOST_SKIP_EXIT set it ends with _exit() instead, the libraries still loaded: for
 * pythonfmu's binary (the build's fallback), which reads freed memory when it is unloaded.
 *
 * Usage:
 *   fmu_host MODE STEP N FMU [FMU]...
 *   FMU = BINARY GUID RESOURCE_URI [set VR VALUE]... [get VR]... ;
 * (each FMU's arguments end with a ";" argument).  Prints one line "I VR VALUE" per `get`
 * of the I-th FMU after the last step (%.17g), and "ok" at the end.  Exit code 0 on
 * success, 1 on any failed call (with a message on stderr), 2 on bad use.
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

#define MAX_FMUS 4

typedef struct {
    void *library;
    fmi2Component component;
    char **arguments; /* [set VR VALUE]... [get VR]... */
    int n_arguments;
    SetupExperiment setup;
    ComponentCall enter, exit_init, terminate;
    RealAccess set_real, get_real;
    DoStep do_step;
    FreeInstance free_instance;
} Fmu;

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

static void open_fmu(Fmu *fmu, int scope, const char *binary, const char *guid,
                     const char *resources, const char *name)
{
    fmu->library = dlopen(binary, RTLD_NOW | scope);
    if (fmu->library == NULL) {
        fprintf(stderr, "fmu_host: dlopen failed: %s\n", dlerror());
        exit(1);
    }
    Instantiate instantiate = (Instantiate)symbol(fmu->library, "fmi2Instantiate");
    fmu->setup = (SetupExperiment)symbol(fmu->library, "fmi2SetupExperiment");
    fmu->enter = (ComponentCall)symbol(fmu->library, "fmi2EnterInitializationMode");
    fmu->exit_init = (ComponentCall)symbol(fmu->library, "fmi2ExitInitializationMode");
    fmu->terminate = (ComponentCall)symbol(fmu->library, "fmi2Terminate");
    fmu->set_real = (RealAccess)symbol(fmu->library, "fmi2SetReal");
    fmu->get_real = (RealAccess)symbol(fmu->library, "fmi2GetReal");
    fmu->do_step = (DoStep)symbol(fmu->library, "fmi2DoStep");
    fmu->free_instance = (FreeInstance)symbol(fmu->library, "fmi2FreeInstance");
    static fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmu->component = instantiate(name, 1 /* fmi2CoSimulation */, guid, resources, &callbacks, 0, 1);
    if (fmu->component == NULL) {
        fprintf(stderr, "fmu_host: fmi2Instantiate returned NULL\n");
        exit(1);
    }
}

int main(int argc, char **argv)
{
    if (argc < 8 || (strcmp(argv[1], "global") != 0 && strcmp(argv[1], "local") != 0)) {
        fprintf(stderr, "usage: %s global|local STEP N BINARY GUID RESOURCE_URI [set VR VALUE]... "
                        "[get VR]... ; [BINARY ...]\n",
                argv[0]);
        return 2;
    }
    int scope = strcmp(argv[1], "global") == 0 ? RTLD_GLOBAL : RTLD_LOCAL;
    double step = atof(argv[2]);
    long n = atol(argv[3]);
    Fmu fmus[MAX_FMUS];
    int n_fmus = 0;
    for (int i = 4; i < argc;) {
        if (n_fmus == MAX_FMUS || i + 2 >= argc) {
            fprintf(stderr, "fmu_host: too many FMUs or an incomplete one\n");
            return 2;
        }
        Fmu *fmu = &fmus[n_fmus];
        char name[32];
        snprintf(name, sizeof name, "c_host_%d", n_fmus);
        open_fmu(fmu, scope, argv[i], argv[i + 1], argv[i + 2], name);
        fmu->arguments = argv + i + 3;
        fmu->n_arguments = 0;
        for (i += 3; i < argc && strcmp(argv[i], ";") != 0; i++) {
            fmu->n_arguments++;
        }
        i++; /* the ";" */
        n_fmus++;
    }
    for (int f = 0; f < n_fmus; f++) {
        Fmu *fmu = &fmus[f];
        for (int i = 0; i + 2 < fmu->n_arguments; i++) {
            if (strcmp(fmu->arguments[i], "set") == 0) {
                fmi2ValueReference vr = (fmi2ValueReference)atol(fmu->arguments[i + 1]);
                fmi2Real value = atof(fmu->arguments[i + 2]);
                check(fmu->set_real(fmu->component, &vr, 1, &value), "fmi2SetReal");
                i += 2;
            }
        }
        check(fmu->setup(fmu->component, 0, 0.0, 0.0, 1, step * n), "fmi2SetupExperiment");
        check(fmu->enter(fmu->component), "fmi2EnterInitializationMode");
        check(fmu->exit_init(fmu->component), "fmi2ExitInitializationMode");
    }
    for (long k = 0; k < n; k++) {
        for (int f = 0; f < n_fmus; f++) {
            check(fmus[f].do_step(fmus[f].component, k * step, step, 1), "fmi2DoStep");
        }
    }
    for (int f = 0; f < n_fmus; f++) {
        Fmu *fmu = &fmus[f];
        for (int i = 0; i < fmu->n_arguments; i++) {
            if (strcmp(fmu->arguments[i], "set") == 0) {
                i += 2;
            } else if (strcmp(fmu->arguments[i], "get") == 0 && i + 1 < fmu->n_arguments) {
                fmi2ValueReference vr = (fmi2ValueReference)atol(fmu->arguments[i + 1]);
                fmi2Real value;
                check(fmu->get_real(fmu->component, &vr, 1, &value), "fmi2GetReal");
                printf("%d %u %.17g\n", f, vr, value);
                i += 1;
            }
        }
    }
    for (int f = 0; f < n_fmus; f++) {
        check(fmus[f].terminate(fmus[f].component), "fmi2Terminate");
        fmus[f].free_instance(fmus[f].component);
    }
    int skip_exit = getenv("FMU_HOST_SKIP_EXIT") != NULL;
    if (getenv("FMU_HOST_KEEP_LOADED") == NULL && !skip_exit) {
        for (int f = 0; f < n_fmus; f++) {
            dlclose(fmus[f].library);
        }
    } /* else the libraries end with the process */
    printf("ok\n");
    if (skip_exit) {
        fflush(stdout);
        fflush(stderr);
        _exit(0);
    }
    return 0;
}
