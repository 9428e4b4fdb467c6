/* A minimal FMI 2.0 Co-Simulation host with no Python: the way a C tool loads a native FMU.
 *
 *   fmi2_host BINARY GUID RESOURCE_URI STEP_SIZE [--real VR=V]... [--integer VR=V]...
 *             [--inputs VR,VR,... | --steps N] --outputs VR,VR,...
 *
 * Loads BINARY with dlopen (LoadLibrary on Windows: the same file compiles with MinGW-w64 and
 * runs an FMU's win64 DLL, under Wine in tests/native/test_win64.py), instantiates it, sets the
 * parameters and initialises. Then, per step, it reads one line of input values from stdin (as
 * many as --inputs names; "nan" and "inf" are read as such) until stdin ends, or it steps N
 * times if the FMU takes no inputs; it sets them, steps by STEP_SIZE and prints the outputs
 * (%.17g), also after initialisation.
 * The FMU's log messages go to stderr. Exit status: 0 after the last step; 2 if a call
 * returned a status other than fmi2OK (the message names the call, the step and the status);
 * 3 if a Python interpreter is in the process (the native FMUs must not need one); 1 for a
 * usage or loading error.
 */
#ifdef _WIN32
#define __USE_MINGW_ANSI_STDIO 1  /* MinGW: C99 scanf/printf ("nan", "inf", exact %.17g), as Microsoft's UCRT */
#define WIN32_LEAN_AND_MEAN
#include <windows.h>
#include <tlhelp32.h>
#else
#define _GNU_SOURCE  /* RTLD_DEFAULT */
#include <dlfcn.h>
#endif
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifdef _WIN32
typedef HMODULE Library;

static Library load_library(const char *path) { return LoadLibraryA(path); }

static void *library_symbol(Library library, const char *name) { return (void *)GetProcAddress(library, name); }

static const char *load_error(void)
{
    static char message[64];
    snprintf(message, sizeof message, "Windows error %lu", (unsigned long)GetLastError());
    return message;
}

/* Windows has no global symbol scope: whether a module of the process exports Py_IsInitialized. */
static int python_in_process(Library library)
{
    (void)library;
    int found = 0;
    HANDLE snapshot = CreateToolhelp32Snapshot(TH32CS_SNAPMODULE, GetCurrentProcessId());
    if (snapshot == INVALID_HANDLE_VALUE) return 0;
    MODULEENTRY32 module = {.dwSize = sizeof module};
    for (BOOL more = Module32First(snapshot, &module); more && !found; more = Module32Next(snapshot, &module))
        found = GetProcAddress(module.hModule, "Py_IsInitialized") != NULL;
    CloseHandle(snapshot);
    return found;
}
#else
typedef void *Library;

static Library load_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }

static void *library_symbol(Library library, const char *name) { return dlsym(library, name); }

static const char *load_error(void) { return dlerror(); }

static int python_in_process(Library library)
{
    return dlsym(RTLD_DEFAULT, "Py_IsInitialized") || dlsym(library, "Py_IsInitialized");
}
#endif

#define MAX_REFS 64

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    (void)env;
    fprintf(stderr, "[%s] %s (status %d): ", category, instance, (int)status);
    va_list args;
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

/* The value references of a comma-separated list (empty fields skipped); exits if there are
 * more than MAX_REFS. */
static size_t parse_refs(const char *text, fmi2ValueReference refs[MAX_REFS])
{
    size_t n = 0;
    for (const char *field = text; *field;) {
        if (*field == ',') {
            field++;
            continue;
        }
        if (n == MAX_REFS) {
            fprintf(stderr, "fmi2_host: more than %d value references in %s\n", MAX_REFS, text);
            exit(1);
        }
        char *end;
        refs[n++] = (fmi2ValueReference)strtoul(field, &end, 10);
        field = end + strcspn(end, ",");
    }
    return n;
}

#define LOAD(name)                                                                          \
    fmi2##name##TYPE *name = (fmi2##name##TYPE *)library_symbol(library, "fmi2" #name);     \
    if (!name) {                                                                            \
        fprintf(stderr, "fmi2_host: %s exports no fmi2" #name "\n", argv[1]);               \
        return 1;                                                                           \
    }

#define CHECK(call, what)                                                                   \
    do {                                                                                    \
        fmi2Status status_ = (call);                                                        \
        if (status_ != fmi2OK) {                                                            \
            fprintf(stderr, "fmi2_host: %s returned status %d at step %ld\n", what,       \
                    (int)status_, step);                                            \
            FreeInstance(c);                                                                \
            return 2;                                                                       \
        }                                                                                   \
    } while (0)

int main(int argc, char **argv)
{
    if (argc < 5) {
        fprintf(stderr, "usage: fmi2_host BINARY GUID RESOURCE_URI STEP_SIZE [options] --outputs VR,...\n");
        return 1;
    }
    Library library = load_library(argv[1]);
    if (!library) {
        fprintf(stderr, "fmi2_host: cannot load %s: %s\n", argv[1], load_error());
        return 1;
    }
    if (python_in_process(library)) {
        fprintf(stderr, "fmi2_host: a Python interpreter is in the process\n");
        return 3;
    }
    LOAD(Instantiate) LOAD(FreeInstance) LOAD(SetupExperiment) LOAD(EnterInitializationMode)
    LOAD(ExitInitializationMode) LOAD(SetReal) LOAD(SetInteger) LOAD(GetReal) LOAD(DoStep) LOAD(Terminate)

    double h = strtod(argv[4], NULL);
    fmi2ValueReference inputs[MAX_REFS], outputs[MAX_REFS];
    size_t n_inputs = 0, n_outputs = 0;
    long step = -1, steps = 0;
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = Instantiate("host", fmi2CoSimulation, argv[2], argv[3], &callbacks, fmi2False, fmi2False);
    if (!c) {
        fprintf(stderr, "fmi2_host: fmi2Instantiate failed\n");
        return 1;
    }
    CHECK(SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment");
    for (int a = 5; a + 1 < argc; a += 2) {
        if (!strcmp(argv[a], "--inputs")) {
            n_inputs = parse_refs(argv[a + 1], inputs);
        } else if (!strcmp(argv[a], "--outputs")) {
            n_outputs = parse_refs(argv[a + 1], outputs);
        } else if (!strcmp(argv[a], "--steps")) {
            steps = strtol(argv[a + 1], NULL, 10);
        } else {
            fmi2ValueReference vr = (fmi2ValueReference)strtoul(argv[a + 1], NULL, 10);
            const char *value = strchr(argv[a + 1], '=');
            if (!value) {
                fprintf(stderr, "fmi2_host: %s %s: expected VR=VALUE\n", argv[a], argv[a + 1]);
                FreeInstance(c);
                return 1;
            }
            if (!strcmp(argv[a], "--integer")) {
                fmi2Integer v = (fmi2Integer)strtol(value + 1, NULL, 10);
                CHECK(SetInteger(c, &vr, 1, &v), "fmi2SetInteger");
            } else {
                fmi2Real v = strtod(value + 1, NULL);
                CHECK(SetReal(c, &vr, 1, &v), "fmi2SetReal");
            }
        }
    }
    CHECK(EnterInitializationMode(c), "fmi2EnterInitializationMode");
    CHECK(ExitInitializationMode(c), "fmi2ExitInitializationMode");
    fmi2Real values[MAX_REFS];
    for (step = 0;; step++) {
        CHECK(GetReal(c, outputs, n_outputs, values), "fmi2GetReal");
        for (size_t k = 0; k < n_outputs; k++) printf(k ? " %.17g" : "%.17g", values[k]);
        putchar('\n');
        if (n_inputs == 0) {
            if (step >= steps) break;
        } else {
            size_t got = 0;
            while (got < n_inputs && scanf("%lf", &values[got]) == 1) got++;
            if (got < n_inputs) break;
            CHECK(SetReal(c, inputs, n_inputs, values), "fmi2SetReal");
        }
        CHECK(DoStep(c, (double)step * h, h, fmi2True), "fmi2DoStep");
    }
    Terminate(c);
    FreeInstance(c);
    return 0;
}
