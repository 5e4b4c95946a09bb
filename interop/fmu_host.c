/*
 * A minimal FMI 2.0 co-simulation host in C, the way a non-Python tool loads our FMUs.
 *
 *   fmu_host BINARY RESOURCES_URI GUID VALUE_REFERENCE START STOP STEP
 *
 * loads the FMU's shared library (binaries/linux64/<model>.so of the extracted FMU), instantiates
 * it, runs START..STOP with fixed communication steps STEP and prints the Real output
 * VALUE_REFERENCE at STOP. The FMUs are pythonfmu FMUs: their binary does not link libpython,
 * so run this with the interpreter preloaded, for example
 *
 *   LD_PRELOAD=/path/to/libpython3.11.so.1.0 PATH=/path/to/python/bin:$PATH ./fmu_host ...
 *
 * Build: gcc -O2 -I <fmpy>/c-code -o fmu_host fmu_host.c -ldl -lm  (the FMI 2.0 headers come
 * with fmpy, in its c-code folder).
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>

#include "fmi2FunctionTypes.h"

static void logger(fmi2ComponentEnvironment environment, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list arguments;
    (void)environment;
    va_start(arguments, message);
    fprintf(stderr, "[status %d] %s (%s): ", (int)status, instance, category);
    vfprintf(stderr, message, arguments);
    fprintf(stderr, "\n");
    va_end(arguments);
}

#define LOAD(name)                                                                   \
    fmi2##name##TYPE *name = (fmi2##name##TYPE *)dlsym(library, "fmi2" #name);      \
    if (name == NULL) {                                                              \
        fprintf(stderr, "the FMU exports no fmi2%s\n", #name);                      \
        return 2;                                                                    \
    }

int main(int argc, char **argv) {
    if (argc != 8) {
        fprintf(stderr, "usage: %s BINARY RESOURCES_URI GUID VALUE_REFERENCE START STOP STEP\n", argv[0]);
        return 1;
    }
    void *library = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (library == NULL) {
        fprintf(stderr, "cannot load %s: %s\n", argv[1], dlerror());
        return 2;
    }
    LOAD(Instantiate)
    LOAD(SetupExperiment)
    LOAD(EnterInitializationMode)
    LOAD(ExitInitializationMode)
    LOAD(DoStep)
    LOAD(GetReal)
    LOAD(Terminate)
    LOAD(FreeInstance)

    const fmi2ValueReference reference = (fmi2ValueReference)strtoul(argv[4], NULL, 10);
    const double start = atof(argv[5]), stop = atof(argv[6]), step = atof(argv[7]);
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component instance = Instantiate("c_host", fmi2CoSimulation, argv[3], argv[2], &callbacks,
                                         fmi2False, fmi2True);
    if (instance == NULL) {
        fprintf(stderr, "fmi2Instantiate failed\n");
        return 3;
    }
    if (SetupExperiment(instance, fmi2False, 0.0, start, fmi2True, stop) > fmi2Warning ||
        EnterInitializationMode(instance) > fmi2Warning || ExitInitializationMode(instance) > fmi2Warning) {
        fprintf(stderr, "initialization failed\n");
        return 3;
    }
    const long steps = lround((stop - start) / step);
    for (long k = 0; k < steps; k++) { /* time from the step count, not a running sum */
        fmi2Status status = DoStep(instance, start + k * step, step, fmi2True);
        if (status > fmi2Warning) {
            fprintf(stderr, "fmi2DoStep at t = %g returned status %d\n", start + k * step, (int)status);
            return 4;
        }
    }
    fmi2Real value;
    if (GetReal(instance, &reference, 1, &value) > fmi2Warning) {
        fprintf(stderr, "fmi2GetReal failed\n");
        return 4;
    }
    printf("%.17g\n", value);
    Terminate(instance);
    FreeInstance(instance);
    return 0;
}
