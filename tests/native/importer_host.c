/* An FMI 2.0 Co-Simulation importer's life cycle, as FMPy's simulate_fmu and fmusim follow it.
 *
 *   importer_host BINARY GUID RESOURCE_URI START STOP STEP [--real VR=V]...
 *
 * Loads BINARY with dlopen, instantiates it, sets up the experiment, sets the given Reals
 * (before initialisation, as importers set start values), initialises and steps from START
 * to STOP by STEP. A step that returns fmi2Discard is followed by the fmi2Terminated status
 * query: true ends the run at fmi2LastSuccessfulTime; false makes the importer retry the step
 * (FMPy and fmusim do), up to MAX_RETRIES times. fmi2Error or fmi2Fatal ends the run. Then
 * fmi2Terminate (unless the FMU failed with Error/Fatal) and fmi2FreeInstance.
 *
 * Prints one line: `end=T steps=N reason=R logs=L` (R: stop_time, terminated, error or
 * retried; L the log messages the FMU sent). Exit status: 0 after STOP, 4 on terminated, 5 on
 * error, 6 if the FMU kept discarding a step it does not declare terminated; 1 for a usage
 * or loading error.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MAX_REALS 64
#define MAX_RETRIES 100

static long log_count;

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    (void)env;
    log_count++;
    fprintf(stderr, "[%s] %s (status %d): ", category, instance, (int)status);
    va_list args;
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

#define LOAD(name)                                                                          \
    fmi2##name##TYPE *name = (fmi2##name##TYPE *)dlsym(library, "fmi2" #name);              \
    if (!name) {                                                                            \
        fprintf(stderr, "importer_host: %s exports no fmi2" #name "\n", argv[1]);           \
        return 1;                                                                           \
    }

int main(int argc, char **argv)
{
    if (argc < 7) {
        fprintf(stderr, "usage: importer_host BINARY GUID RESOURCE_URI START STOP STEP [--real VR=V]...\n");
        return 1;
    }
    void *library = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!library) {
        fprintf(stderr, "importer_host: cannot load %s: %s\n", argv[1], dlerror());
        return 1;
    }
    LOAD(Instantiate) LOAD(FreeInstance) LOAD(SetupExperiment) LOAD(EnterInitializationMode)
    LOAD(ExitInitializationMode) LOAD(SetReal) LOAD(DoStep) LOAD(Terminate) LOAD(GetBooleanStatus)
    LOAD(GetRealStatus)

    const double start = strtod(argv[4], NULL), stop = strtod(argv[5], NULL), h = strtod(argv[6], NULL);
    fmi2ValueReference vrs[MAX_REALS];
    fmi2Real values[MAX_REALS];
    size_t n = 0;
    for (int a = 7; a < argc; a++) {
        if (strcmp(argv[a], "--real") != 0 || a + 1 >= argc || n == MAX_REALS) {
            fprintf(stderr, "importer_host: bad argument %s\n", argv[a]);
            return 1;
        }
        char *end;
        vrs[n] = (fmi2ValueReference)strtoul(argv[++a], &end, 10);
        values[n++] = strtod(end + 1, NULL);
    }

    const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = Instantiate("instance", fmi2CoSimulation, argv[2], argv[3], &callbacks, fmi2False, fmi2False);
    if (!c) {
        fprintf(stderr, "importer_host: fmi2Instantiate failed\n");
        return 1;
    }
    const char *reason = "stop_time";
    double t = start;
    long steps = 0, retries = 0;
    fmi2Status status = SetupExperiment(c, fmi2False, 0.0, start, fmi2True, stop);
    if (status <= fmi2Warning && n) status = SetReal(c, vrs, n, values);
    if (status <= fmi2Warning) status = EnterInitializationMode(c);
    if (status <= fmi2Warning) status = ExitInitializationMode(c);
    if (status > fmi2Warning) reason = "error";
    while (status <= fmi2Warning && t < stop - 0.5 * h) {
        status = DoStep(c, t, h, fmi2True);
        if (status <= fmi2Warning) {
            t = start + (double)++steps * h;
            retries = 0;
        } else if (status == fmi2Discard) {
            fmi2Boolean terminated = fmi2False;
            if (GetBooleanStatus(c, fmi2Terminated, &terminated) == fmi2OK && terminated) {
                fmi2Real last = t;
                GetRealStatus(c, fmi2LastSuccessfulTime, &last);
                t = last;
                reason = "terminated";
                break;
            }
            if (++retries > MAX_RETRIES) {
                reason = "retried";
                break;
            }
            status = fmi2OK;  /* retry the step, as FMPy and fmusim do */
        } else {
            reason = "error";
        }
    }
    if (status != fmi2Error && status != fmi2Fatal) Terminate(c);
    FreeInstance(c);
    printf("end=%.17g steps=%ld reason=%s logs=%ld\n", t, steps, reason, log_count);
    if (strcmp(reason, "stop_time") == 0) return 0;
    return strcmp(reason, "terminated") == 0 ? 4 : strcmp(reason, "error") == 0 ? 5 : 6;
}
