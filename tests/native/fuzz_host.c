/* A fuzzer of the native FMUs through the FMI 2.0 C interface: seeded random call sequences with odd values.
 *
 *   fuzz_host BINARY GUID RESOURCE_URI SPEC SEED FIRST COUNT LENGTH [--budget SECONDS] [--trace]
 *
 * SPEC describes the FMU: a first line "me 0|1" (whether it declares Model Exchange), then one line per variable,
 * "vr kind causality variability initial start" (kind r or i; causality p, i, o or l; variability f, t, d or c;
 * initial e, a or c). Sequence s (FIRST <= s < FIRST + COUNT) draws from a generator seeded by SEED and s alone,
 * so one sequence replays by itself (FIRST = s, COUNT = 1; --trace prints every call and its status).
 *
 * A sequence instantiates the FMU (now and then with a wrong GUID, fmuType, name or resource URI), makes LENGTH
 * calls, mostly one the calling sequence allows next and otherwise any FMI function, with odd arguments
 * (non-finite and extreme reals, extreme integers, unknown and wrongly typed value references, odd times and step
 * sizes, FMU states serialised and restored with fields overwritten), then frees its states and the instance.
 * The host keeps its own copy of the FMI 2.0 calling-sequence tables (sections 3.2.3 and 4.2.4 of the standard)
 * and of the rules on which variables may be set in which state, written from the standard, not from the glue.
 * A FINDING line is printed for: a call accepted (fmi2OK or fmi2Warning) in a state or on a variable where the
 * standard does not allow it; a non-finite output, derivative or state read with fmi2OK; fmi2Fatal; an instance
 * for a wrong GUID or fmuType. A sequence that runs over its time budget (default 60 s) prints HANG and the host
 * exits at once. The last line sums up sequences, calls, statuses, states reached and findings.
 * Exit status: 0 without findings, 5 with findings, 4 on a hang, 1 for a usage or loading error.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <float.h>
#include <limits.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fmi2Functions.h"

#define MAX_VARS 256
#define MAX_SAVED 4
#define MAX_REFS 6

/* The states of the standard's tables: one bit each. */
enum { INST = 1, INIT = 2, STEP_COMPLETE = 4, STEP_FAILED = 8, TERMINATED = 16, ERROR = 32, EVENT = 64,
       CONTINUOUS = 128 };
#define ALL (INST | INIT | STEP_COMPLETE | STEP_FAILED | TERMINATED | ERROR | EVENT | CONTINUOUS)
static const char *const STATE_NAMES[] = {"instantiated", "initialization", "step complete", "step failed",
                                          "terminated", "error", "event", "continuous time"};

enum Fn { SET_DEBUG_LOGGING, SETUP_EXPERIMENT, ENTER_INIT, EXIT_INIT, TERMINATE, RESET, GET_REAL, GET_INTEGER,
          GET_BOOLEAN, GET_STRING, SET_REAL, SET_INTEGER, SET_BOOLEAN, SET_STRING, GET_STATE, SET_STATE, FREE_STATE,
          SERIALIZE, DESERIALIZE, DIRECTIONAL, SET_INPUT_DERIVATIVES, GET_OUTPUT_DERIVATIVES, DO_STEP, CANCEL_STEP,
          GET_STATUS, ENTER_EVENT, NEW_DISCRETE, ENTER_CONTINUOUS, COMPLETED_STEP, SET_TIME, SET_STATES,
          GET_INDICATORS, GET_STATES, GET_DERIVATIVES, GET_NOMINALS, N_FN };
static const char *const FN_NAMES[N_FN] = {
    "SetDebugLogging", "SetupExperiment", "EnterInitializationMode", "ExitInitializationMode", "Terminate", "Reset",
    "GetReal", "GetInteger", "GetBoolean", "GetString", "SetReal", "SetInteger", "SetBoolean", "SetString",
    "GetFMUstate", "SetFMUstate", "FreeFMUstate", "SerializeFMUstate", "DeSerializeFMUstate",
    "GetDirectionalDerivative", "SetRealInputDerivatives", "GetRealOutputDerivatives", "DoStep", "CancelStep",
    "GetStatus", "EnterEventMode", "NewDiscreteStates", "EnterContinuousTimeMode", "CompletedIntegratorStep",
    "SetTime", "SetContinuousStates", "GetEventIndicators", "GetContinuousStates", "GetDerivatives",
    "GetNominalsOfContinuousStates"};
#define GETTERS (INIT | STEP_COMPLETE | STEP_FAILED | TERMINATED | ERROR)
/* FMI 2.0, section 4.2.4: the states a Co-Simulation call is allowed in (the Model Exchange calls in none). */
static const unsigned CS_TABLE[N_FN] = {
    [SET_DEBUG_LOGGING] = ALL, [SETUP_EXPERIMENT] = INST, [ENTER_INIT] = INST, [EXIT_INIT] = INIT,
    [TERMINATE] = STEP_COMPLETE | STEP_FAILED, [RESET] = ALL, [GET_REAL] = GETTERS, [GET_INTEGER] = GETTERS,
    [GET_BOOLEAN] = GETTERS, [GET_STRING] = GETTERS, [SET_REAL] = INST | INIT | STEP_COMPLETE,
    [SET_INTEGER] = INST | INIT | STEP_COMPLETE, [SET_BOOLEAN] = INST | INIT | STEP_COMPLETE,
    [SET_STRING] = INST | INIT | STEP_COMPLETE, [GET_STATE] = ALL, [SET_STATE] = ALL, [FREE_STATE] = ALL,
    [SERIALIZE] = ALL, [DESERIALIZE] = ALL, [DIRECTIONAL] = GETTERS,
    [SET_INPUT_DERIVATIVES] = INST | INIT | STEP_COMPLETE,
    [GET_OUTPUT_DERIVATIVES] = STEP_COMPLETE | STEP_FAILED | TERMINATED | ERROR,
#ifdef FUZZ_DROP_DO_STEP   /* the tests' check that a call accepted against the table is found */
    [DO_STEP] = 0,
#else
    [DO_STEP] = STEP_COMPLETE,
#endif
    [CANCEL_STEP] = 0, [GET_STATUS] = STEP_COMPLETE | STEP_FAILED | TERMINATED};
#define ME_GETTERS (INIT | EVENT | CONTINUOUS | TERMINATED | ERROR)
/* FMI 2.0, section 3.2.3: the same for Model Exchange (the Co-Simulation calls in none). */
static const unsigned ME_TABLE[N_FN] = {
    [SET_DEBUG_LOGGING] = ALL, [SETUP_EXPERIMENT] = INST, [ENTER_INIT] = INST, [EXIT_INIT] = INIT,
    [TERMINATE] = EVENT | CONTINUOUS, [RESET] = ALL, [GET_REAL] = ME_GETTERS, [GET_INTEGER] = ME_GETTERS,
    [GET_BOOLEAN] = ME_GETTERS, [GET_STRING] = ME_GETTERS, [SET_REAL] = INST | INIT | EVENT | CONTINUOUS,
    [SET_INTEGER] = INST | INIT | EVENT, [SET_BOOLEAN] = INST | INIT | EVENT, [SET_STRING] = INST | INIT | EVENT,
    [GET_STATE] = ALL, [SET_STATE] = ALL, [FREE_STATE] = ALL, [SERIALIZE] = ALL, [DESERIALIZE] = ALL,
    [DIRECTIONAL] = ME_GETTERS, [ENTER_EVENT] = EVENT | CONTINUOUS, [NEW_DISCRETE] = EVENT,
    [ENTER_CONTINUOUS] = EVENT, [COMPLETED_STEP] = CONTINUOUS, [SET_TIME] = EVENT | CONTINUOUS,
    [SET_STATES] = CONTINUOUS, [GET_INDICATORS] = ME_GETTERS, [GET_STATES] = ME_GETTERS,
    [GET_DERIVATIVES] = EVENT | CONTINUOUS | TERMINATED | ERROR, [GET_NOMINALS] = INST | EVENT | CONTINUOUS | TERMINATED | ERROR};

typedef struct { unsigned vr; char kind, causality, variability, initial; double start; } Variable;
static Variable vars[MAX_VARS];
static int n_vars, has_me;

/* The FMU's functions, found by name. */
static struct {
    fmi2InstantiateTYPE *Instantiate; fmi2FreeInstanceTYPE *FreeInstance; fmi2SetDebugLoggingTYPE *SetDebugLogging;
    fmi2SetupExperimentTYPE *SetupExperiment; fmi2EnterInitializationModeTYPE *EnterInit;
    fmi2ExitInitializationModeTYPE *ExitInit; fmi2TerminateTYPE *Terminate; fmi2ResetTYPE *Reset;
    fmi2GetRealTYPE *GetReal; fmi2GetIntegerTYPE *GetInteger; fmi2GetBooleanTYPE *GetBoolean;
    fmi2GetStringTYPE *GetString; fmi2SetRealTYPE *SetReal; fmi2SetIntegerTYPE *SetInteger;
    fmi2SetBooleanTYPE *SetBoolean; fmi2SetStringTYPE *SetString; fmi2GetFMUstateTYPE *GetState;
    fmi2SetFMUstateTYPE *SetState; fmi2FreeFMUstateTYPE *FreeState; fmi2SerializedFMUstateSizeTYPE *StateSize;
    fmi2SerializeFMUstateTYPE *Serialize; fmi2DeSerializeFMUstateTYPE *DeSerialize;
    fmi2GetDirectionalDerivativeTYPE *Directional; fmi2SetRealInputDerivativesTYPE *SetInputDerivatives;
    fmi2GetRealOutputDerivativesTYPE *GetOutputDerivatives; fmi2DoStepTYPE *DoStep; fmi2CancelStepTYPE *CancelStep;
    fmi2GetStatusTYPE *GetStatus; fmi2GetRealStatusTYPE *GetRealStatus; fmi2GetIntegerStatusTYPE *GetIntegerStatus;
    fmi2GetBooleanStatusTYPE *GetBooleanStatus; fmi2GetStringStatusTYPE *GetStringStatus;
    fmi2EnterEventModeTYPE *EnterEvent; fmi2NewDiscreteStatesTYPE *NewDiscrete;
    fmi2EnterContinuousTimeModeTYPE *EnterContinuous; fmi2CompletedIntegratorStepTYPE *CompletedStep;
    fmi2SetTimeTYPE *SetTime; fmi2SetContinuousStatesTYPE *SetStates; fmi2GetEventIndicatorsTYPE *GetIndicators;
    fmi2GetContinuousStatesTYPE *GetStates; fmi2GetDerivativesTYPE *GetDerivatives;
    fmi2GetNominalsOfContinuousStatesTYPE *GetNominals;
} F;

static uint64_t rng;
static uint64_t next_random(void) { rng ^= rng >> 12; rng ^= rng << 25; rng ^= rng >> 27; return rng * 2685821657736338717ULL; }
static int below(int n) { return (int)(next_random() % (uint64_t)n); }
static int chance(double p) { return (double)(next_random() >> 11) / 9007199254740992.0 < p; }
static double uniform(double a, double b) { return a + (b - a) * (double)(next_random() >> 11) / 9007199254740992.0; }

static volatile sig_atomic_t current_sequence, current_call;
/* A sequence's share of odd choices (random calls, odd values and references): drawn per sequence. */
static double chaos;
static int trace, findings, statuses[5], reached, calls, steps, crafted, crafted_accepted;
static long long sequences;

static void on_alarm(int signal)
{
    (void)signal;
    char line[96];
    int n = snprintf(line, sizeof line, "HANG sequence %d call %d\n", (int)current_sequence, (int)current_call);
    if (write(1, line, (size_t)n) < 0) _exit(4);
    _exit(4);
}

static void finding(const char *format, ...)
{
    va_list args;
    va_start(args, format);
    printf("FINDING sequence %d call %d: ", (int)current_sequence, (int)current_call);
    vprintf(format, args);
    printf("\n");
    va_end(args);
    findings++;
}

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    (void)env; (void)instance; (void)category;
    char text[512];
    va_list args;
    va_start(args, message);
    vsnprintf(text, sizeof text, message ? message : "(null)", args);
    va_end(args);
    if (trace) printf("    log %d: %s\n", (int)status, text);
}

static double odd_real(void)
{
    static const double ODD[] = {0.0, -0.0, 1.0, -1.0, 0.01, 1e-300, 5e-324, 1e20, 1e300, -1e308, DBL_MAX, -DBL_MAX,
                                 1e9, -1e9, 2147483648.0, 0.5};
    switch (below(5)) {
    case 0: return NAN;
    case 1: return chance(0.5) ? INFINITY : -INFINITY;
    case 2: return uniform(-10.0, 10.0);
    case 3: return (chance(0.5) ? 1 : -1) * pow(10.0, uniform(-20.0, 20.0));
    default: return ODD[below((int)(sizeof ODD / sizeof ODD[0]))];
    }
}

static double plausible_real(const Variable *v)
{
    return v->start * (1.0 + 0.01 * uniform(-1.0, 1.0)) + 0.001 * uniform(-1.0, 1.0);
}

static int odd_integer(const Variable *v)
{
    static const int ODD[] = {0, 1, -1, 2, 3, 64, 1000, 1001, 16384, INT_MAX, INT_MIN, -1000000};
    if (v && chance(0.5)) return (int)v->start + below(3) - 1;
    return ODD[below((int)(sizeof ODD / sizeof ODD[0]))];
}

/* A random variable of `kind` and (if `want` is set and there is one) causality `want`; -1 if none of the kind. */
static int pick_variable(char kind, char want)
{
    int found[MAX_VARS], n = 0, any[MAX_VARS], n_any = 0;
    for (int j = 0; j < n_vars; j++) {
        if (vars[j].kind != kind) continue;
        any[n_any++] = j;
        if (vars[j].causality == want) found[n++] = j;
    }
    return n ? found[below(n)] : n_any && !want ? any[below(n_any)] : -1;
}

/* Value references: mostly ones of the kind and (when `want` is set) causality asked for, else any or unknown. */
static size_t pick_refs(char kind, char want, fmi2ValueReference refs[MAX_REFS], int index[MAX_REFS])
{
    size_t n = chance(0.05) ? 0 : (size_t)(1 + below(chance(0.7) ? 2 : MAX_REFS));
    if (pick_variable(kind, want) < 0 && !chance(chaos)) n = 0;   /* none of the kind asked: mostly no refs */
    for (size_t k = 0; k < n; k++) {
        int j = pick_variable(kind, want);
        if (j < 0) j = below(n_vars);
        if (chance(chaos * 0.2)) { index[k] = -1; refs[k] = chance(0.5) ? (fmi2ValueReference)(MAX_VARS + below(9))
                                                                 : 0xFFFFFFFFu; }
        else if (chance(chaos * 0.2)) { index[k] = below(n_vars); refs[k] = vars[index[k]].vr; }
        else { index[k] = j; refs[k] = vars[j].vr; }
    }
    return n;
}

/* Whether the standard lets variable `v` be set by a Set call of `kind` in `state` (FMI 2.0, the tables'
 * footnotes: before initialisation a variable with initial exact or approx, or an input; in initialisation mode
 * one with initial exact, or an input; afterwards inputs and tunable parameters; continuous-time mode: continuous
 * real inputs). */
static int settable(const Variable *v, char kind, unsigned state)
{
    if (!v || v->kind != kind || v->variability == 'k') return 0;
    switch (state) {
    case INST: return v->causality == 'i' || v->initial == 'e' || v->initial == 'a';
    case INIT: return v->causality == 'i' || v->initial == 'e';
    case STEP_COMPLETE: case EVENT: return v->causality == 'i' || (v->causality == 'p' && v->variability == 't');
    case CONTINUOUS: return v->causality == 'i' && v->variability == 'c' && kind == 'r';
    default: return 0;
    }
}

typedef struct { fmi2FMUstate state; unsigned fsm; int known; } Saved;

typedef struct {
    fmi2Component c;
    fmi2Type type;
    unsigned fsm;          /* the state the standard's tables put the instance in */
    int known;             /* 0 after an overwritten FMU state was accepted: its state is the FMU's to say */
    double time;
    Saved saved[MAX_SAVED];
    unsigned char *bytes;  /* the last serialised state */
    size_t n_bytes;
    unsigned bytes_fsm;
    size_t n_states;       /* Model Exchange: continuous states, event indicators */
} Instance;

static void check_finite(const char *what, const double *values, size_t n)
{
    for (size_t k = 0; k < n; k++)
        if (!isfinite(values[k])) { finding("%s %zu is %g with fmi2OK", what, k, values[k]); return; }
}

/* Reads every output after a successful step: a non-finite one with fmi2OK is a finding. */
static void read_outputs(Instance *in)
{
    fmi2ValueReference refs[MAX_VARS];
    double values[MAX_VARS];
    size_t n = 0;
    for (int j = 0; j < n_vars; j++)
        if (vars[j].kind == 'r' && vars[j].causality == 'o') refs[n++] = vars[j].vr;
    if (n && F.GetReal(in->c, refs, n, values) == fmi2OK) check_finite("output", values, n);
}

static enum Fn plausible_call(const Instance *in)
{
    switch (in->fsm) {
    case INST: return chance(0.4) ? (chance(0.5) ? SET_REAL : SET_INTEGER) : chance(0.3) ? SETUP_EXPERIMENT
                                                                                          : ENTER_INIT;
    case INIT: return chance(0.3) ? SET_REAL : chance(0.2) ? GET_REAL : EXIT_INIT;
    case STEP_COMPLETE: {
        static const enum Fn NEXT[] = {DO_STEP, DO_STEP, DO_STEP, DO_STEP, DO_STEP, DO_STEP, SET_REAL, SET_REAL, GET_REAL,
                                       GET_INTEGER, GET_STATE, SET_STATE, SERIALIZE, DESERIALIZE, GET_STATUS};
        return chance(0.01) ? TERMINATE : NEXT[below((int)(sizeof NEXT / sizeof NEXT[0]))];
    }
    case EVENT: return chance(0.3) ? SET_REAL : chance(0.3) ? NEW_DISCRETE : ENTER_CONTINUOUS;
    case CONTINUOUS: {
        static const enum Fn NEXT[] = {SET_TIME, SET_STATES, GET_DERIVATIVES, GET_INDICATORS, COMPLETED_STEP,
                                       SET_REAL, GET_REAL, ENTER_EVENT, GET_STATES};
        return NEXT[below((int)(sizeof NEXT / sizeof NEXT[0]))];
    }
    default: return chance(0.5) ? RESET : chance(0.5) ? SET_STATE : GET_REAL;
    }
}

static void overwrite(unsigned char *bytes, size_t n)
{
    if (n < 16) return;
    size_t at = (size_t)below((int)(n / 4)) * 4;
    if (chance(0.4) && at + 8 <= n) { double d = odd_real(); memcpy(bytes + (at & ~(size_t)7), &d, 8); }
    else if (chance(0.6)) { int i = odd_integer(NULL); memcpy(bytes + at, &i, 4); }
    else bytes[below((int)n)] ^= (unsigned char)(1u << below(8));
}

/* Makes one call; returns its status (or -1 if nothing was called). */
static int call(Instance *in, enum Fn fn, int plausible)
{
    fmi2ValueReference refs[MAX_REFS];
    int index[MAX_REFS];
    double reals[MAX_VARS > 64 ? MAX_VARS : 64] = {0};
    int ints[MAX_REFS] = {0};
    fmi2String strings[MAX_REFS] = {0};
    size_t n = 0;
    int status = -1, mutated = 0, slot = below(MAX_SAVED);
    unsigned fsm_after = in->fsm;
    char kind = (fn == SET_REAL || fn == GET_REAL) ? 'r' : (fn == SET_BOOLEAN || fn == GET_BOOLEAN) ? 'b'
              : (fn == SET_STRING || fn == GET_STRING) ? 's' : 'i';
    int setter = fn == SET_REAL || fn == SET_INTEGER || fn == SET_BOOLEAN || fn == SET_STRING;
    if (setter || fn == GET_REAL || fn == GET_INTEGER || fn == GET_BOOLEAN || fn == GET_STRING)
        n = pick_refs(kind, setter && plausible ? (in->fsm == INST ? 'p' : 'i') : 0, refs, index);
    switch (fn) {
    case SET_DEBUG_LOGGING: status = F.SetDebugLogging(in->c, chance(0.5), 0, NULL); break;
    case SETUP_EXPERIMENT: {
        double start = chance(0.8) ? 0.0 : odd_real();
        status = F.SetupExperiment(in->c, chance(0.5), odd_real(), start, chance(0.5), chance(0.5) ? 5.0 : odd_real());
        if (status <= fmi2Warning && in->known && in->fsm == INST) in->time = start;
        break;
    }
    case ENTER_INIT: status = F.EnterInit(in->c); fsm_after = INIT; break;
    case EXIT_INIT: status = F.ExitInit(in->c); fsm_after = in->type == fmi2CoSimulation ? STEP_COMPLETE : EVENT;
        break;
    case TERMINATE: status = F.Terminate(in->c); fsm_after = TERMINATED; break;
    case RESET: status = F.Reset(in->c); fsm_after = INST; in->time = 0.0; break;
    case GET_REAL: status = F.GetReal(in->c, refs, n, reals);
        if (status == fmi2OK)
            for (size_t k = 0; k < n; k++)
                if (index[k] >= 0 && vars[index[k]].causality == 'o' && !isfinite(reals[k]))
                    finding("output vr %u is %g with fmi2OK", refs[k], reals[k]);
        break;
    case GET_INTEGER: status = F.GetInteger(in->c, refs, n, ints); break;
    case GET_BOOLEAN: status = F.GetBoolean(in->c, refs, n, ints); break;
    case GET_STRING: status = F.GetString(in->c, refs, n, strings); break;
    case SET_REAL: case SET_INTEGER: case SET_BOOLEAN: case SET_STRING:
        for (size_t k = 0; k < n; k++) {
            const Variable *v = index[k] >= 0 ? &vars[index[k]] : NULL;
            reals[k] = v && (plausible ? !chance(chaos) : chance(0.4)) ? plausible_real(v) : odd_real();
            ints[k] = odd_integer(v);
            strings[k] = chance(0.5) ? "" : "fuzz";
        }
        status = fn == SET_REAL ? F.SetReal(in->c, refs, n, reals) : fn == SET_INTEGER ? F.SetInteger(in->c, refs, n, ints)
               : fn == SET_BOOLEAN ? F.SetBoolean(in->c, refs, n, ints) : F.SetString(in->c, refs, n, strings);
        if (status <= fmi2Warning && in->known && ((in->type == fmi2CoSimulation ? CS_TABLE : ME_TABLE)[fn] & in->fsm))
            for (size_t k = 0; k < n; k++)
                if (!settable(index[k] >= 0 ? &vars[index[k]] : NULL, kind, in->fsm))
                    finding("%s of vr %u accepted in state %s", FN_NAMES[fn], refs[k],
                            STATE_NAMES[__builtin_ctz(in->fsm)]);
        break;
    case GET_STATE:
        status = F.GetState(in->c, &in->saved[slot].state);
        if (status <= fmi2Warning) { in->saved[slot].fsm = in->fsm; in->saved[slot].known = in->known; }
        break;
    case SET_STATE:
        if (!in->saved[slot].state) return -1;
        status = F.SetState(in->c, in->saved[slot].state);
        if (status <= fmi2Warning) { fsm_after = in->saved[slot].fsm; in->known = in->saved[slot].known; }
        break;
    case FREE_STATE:
        if (!in->saved[slot].state) return -1;
        status = F.FreeState(in->c, &in->saved[slot].state);
        in->saved[slot].state = NULL;   /* freed whatever the status: the host must not use it again */
        break;
    case SERIALIZE: {
        size_t size = 0;
        if (!in->saved[slot].state) return -1;
        status = F.StateSize(in->c, in->saved[slot].state, &size);
        if (status > fmi2Warning || size == 0 || size > (1u << 24)) break;
        free(in->bytes);
        in->bytes = malloc(size + 16);
        in->n_bytes = size;
        in->bytes_fsm = in->saved[slot].fsm;
        status = F.Serialize(in->c, in->saved[slot].state, (fmi2Byte *)in->bytes, size);
        if (status > fmi2Warning) { free(in->bytes); in->bytes = NULL; }
        break;
    }
    case DESERIALIZE: {
        if (!in->bytes) return -1;
        if (in->saved[slot].state) F.FreeState(in->c, &in->saved[slot].state);   /* a new state replaces it */
        in->saved[slot].state = NULL;
        size_t size = in->n_bytes;
        unsigned char *copy = calloc(1, size + 16);
        memcpy(copy, in->bytes, size);
        if (chance(0.7)) { mutated = 1; for (int k = 1 + below(3); k > 0; k--) overwrite(copy, size); }
        if (chance(0.05)) { mutated = 1; size = chance(0.5) ? size / 2 : size + 8; }
        status = F.DeSerialize(in->c, (const fmi2Byte *)copy, size, &in->saved[slot].state);
        crafted += mutated;
        crafted_accepted += mutated && status <= fmi2Warning;
        if (status <= fmi2Warning) { in->saved[slot].fsm = in->bytes_fsm; in->saved[slot].known = !mutated; }
        free(copy);
        break;
    }
    case DIRECTIONAL: {
        fmi2ValueReference unknown = vars[below(n_vars)].vr, known = vars[below(n_vars)].vr;
        double seed = 1.0, sensitivity = 0.0;
        status = F.Directional(in->c, &unknown, 1, &known, 1, &seed, &sensitivity);
        break;
    }
    case SET_INPUT_DERIVATIVES: case GET_OUTPUT_DERIVATIVES: {
        fmi2ValueReference vr = vars[below(n_vars)].vr;
        fmi2Integer order = 1 + below(2);
        double value = odd_real();
        status = fn == SET_INPUT_DERIVATIVES ? F.SetInputDerivatives(in->c, &vr, 1, &order, &value)
                                             : F.GetOutputDerivatives(in->c, &vr, 1, &order, &value);
        break;
    }
    case DO_STEP: {
        static const double H[] = {0.01, 0.01, 0.01, 0.01, 0.001, 0.002, 0.02, 0.5, 0.0, -0.01, 1e-9, 1e3, 1e20};
        double h = !chance(chaos) ? 0.01 : chance(0.8) ? H[below((int)(sizeof H / sizeof H[0]))] : odd_real();
        double t = !chance(chaos) ? in->time : chance(0.5) ? in->time + 0.5 : odd_real();
        status = F.DoStep(in->c, t, h, chance(0.5));
        if (status <= fmi2Warning) { in->time = t + h; read_outputs(in); steps++; }
        fsm_after = STEP_COMPLETE;
        break;
    }
    case CANCEL_STEP: status = F.CancelStep(in->c); break;
    case GET_STATUS: {
        fmi2Status s = fmi2OK; fmi2Real r = 0; fmi2Integer i = 0; fmi2Boolean b = 0; fmi2String text = NULL;
        fmi2StatusKind which = (fmi2StatusKind)below(5);
        switch (below(4)) {
        case 0: status = F.GetStatus(in->c, which, &s); break;
        case 1: status = F.GetRealStatus(in->c, which, &r); break;
        case 2: status = F.GetIntegerStatus(in->c, which, &i); break;
        default: status = chance(0.5) ? F.GetBooleanStatus(in->c, which, &b) : F.GetStringStatus(in->c, which, &text);
        }
        break;
    }
    default: {   /* the Model Exchange calls */
        if (!has_me) return -1;
        fmi2EventInfo info;
        fmi2Boolean enter = 0, terminate = 0;
        size_t k = in->n_states;
        switch (fn) {
        case ENTER_EVENT: status = F.EnterEvent(in->c); fsm_after = EVENT; break;
        case NEW_DISCRETE: status = F.NewDiscrete(in->c, &info); break;
        case ENTER_CONTINUOUS: status = F.EnterContinuous(in->c); fsm_after = CONTINUOUS; break;
        case COMPLETED_STEP: status = F.CompletedStep(in->c, chance(0.5), &enter, &terminate); break;
        case SET_TIME: {
            double t = chance(0.9) ? in->time + 0.001 : odd_real();
            status = F.SetTime(in->c, t);
            if (status <= fmi2Warning) in->time = t;
            break;
        }
        case SET_STATES:
            if (F.GetStates && in->fsm == CONTINUOUS) F.GetStates(in->c, reals, k);
            for (size_t j = 0; j < k; j++) if (chance(0.2)) reals[j] = chance(0.5) ? odd_real() : reals[j] + 1e-3;
            status = F.SetStates(in->c, reals, chance(0.1) ? k + 1 : k);
            break;
        case GET_INDICATORS: status = F.GetIndicators(in->c, reals, chance(0.1) ? 3 : 0); break;
        case GET_STATES: case GET_DERIVATIVES: case GET_NOMINALS:
            if (chance(0.1)) k += 1;
            status = fn == GET_STATES ? F.GetStates(in->c, reals, k) : fn == GET_DERIVATIVES
                   ? F.GetDerivatives(in->c, reals, k) : F.GetNominals(in->c, reals, k);
            if (status == fmi2OK) check_finite(FN_NAMES[fn], reals, k);
            break;
        default: return -1;
        }
    }
    }
    if (status < 0) return status;
    if (status <= fmi2Warning && (fn == GET_REAL || fn == GET_INTEGER || fn == GET_BOOLEAN || fn == GET_STRING))
        for (size_t k = 0; k < n; k++)
            if (index[k] < 0 || vars[index[k]].kind != kind)
                finding("%s of vr %u (%s) accepted", FN_NAMES[fn], refs[k], index[k] < 0 ? "no variable" : "another type");
    calls++;
    statuses[status <= fmi2Fatal && status >= 0 ? status : fmi2Fatal]++;
    if (trace) printf("  %d %s -> %d\n", (int)current_call, FN_NAMES[fn], status);
    if (status == fmi2Fatal) { finding("%s returned fmi2Fatal", FN_NAMES[fn]); return status; }
    unsigned allowed = (in->type == fmi2CoSimulation ? CS_TABLE : ME_TABLE)[fn];
    if (status <= fmi2Warning && in->known && !(allowed & in->fsm))
        finding("%s accepted in state %s", FN_NAMES[fn], STATE_NAMES[__builtin_ctz(in->fsm)]);
    if (status == fmi2Error) { in->fsm = ERROR; in->known = 1; }   /* any fmi2Error: the error state */
    else if (status == fmi2Discard && fn == DO_STEP && in->fsm == STEP_COMPLETE) in->fsm = STEP_FAILED;
    else if (status <= fmi2Warning) {
        if (fn == RESET) in->known = 1;
        in->fsm = fsm_after;
    }
    reached |= (int)in->fsm;
    return status;
}

static void run_sequence(const char *binary_guid, const char *resources, unsigned long long seed, int length)
{
    static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    Instance in = {0};
    static const double CHAOS[] = {0.01, 0.05, 0.2, 0.5};
    rng = seed * 0x9E3779B97F4A7C15ULL + 0x632BE59BD9B4E019ULL;
    if (!rng) rng = 1;
    chaos = CHAOS[below(4)];
    if (trace) printf("  chaos %g\n", chaos);
    char long_name[301];
    memset(long_name, 'n', 300);
    long_name[300] = 0;
    const char *names[] = {"fuzz", "fuzz", "fuzz", "", long_name, "Fr\xc3\xa4s", NULL};
    const char *name = names[chance(0.8) ? 0 : below(7)];
    const char *guid = chance(0.95) ? binary_guid : chance(0.5) ? "{00000000-0000-0000-0000-000000000000}" : "";
    const char *odd_resources[] = {"", NULL, "http://example.com/resources", "file:///nonexistent/resources/",
                                   "file:///%zz/", "file:"};
    char escaping[4096];
    snprintf(escaping, sizeof escaping, "%s/../../", resources);
    const char *resource = chance(0.9) ? resources : chance(0.2) ? escaping : odd_resources[below(6)];
    int roll = below(100);
    in.type = roll < 85 ? fmi2CoSimulation : roll < 95 ? fmi2ModelExchange : (fmi2Type)(chance(0.5) ? 7 : -1);
    in.c = F.Instantiate(name, in.type, guid, resource, &callbacks, fmi2False, chance(0.5));
    int bad_type = in.type != fmi2CoSimulation && (in.type != fmi2ModelExchange || !has_me);
    if (in.c && (guid != binary_guid || bad_type))
        finding("an instance for %s", guid != binary_guid ? "a wrong GUID" : "an fmuType it does not support");
    if (in.c && bad_type) F.FreeInstance(in.c);
    if (!in.c || bad_type) return;
    in.fsm = INST;
    in.known = 1;
    in.n_states = 4;   /* Plant5R's continuous states */
    for (current_call = 0; current_call < length; current_call++) {
        int plausible = !chance(chaos) && in.known;
        enum Fn fn = plausible ? plausible_call(&in) : (enum Fn)below(N_FN);
        if (call(&in, fn, plausible) == fmi2Fatal) return;
    }
    for (int k = 0; k < MAX_SAVED; k++)
        if (in.saved[k].state) F.FreeState(in.c, &in.saved[k].state);
    free(in.bytes);
    F.FreeInstance(in.c);
}

static int read_spec(const char *path)
{
    FILE *f = fopen(path, "r");
    if (!f || fscanf(f, "me %d", &has_me) != 1) return 0;
    Variable v;
    while (n_vars < MAX_VARS && fscanf(f, " %u %c %c %c %c %lf", &v.vr, &v.kind, &v.causality, &v.variability,
                                       &v.initial, &v.start) == 6)
        vars[n_vars++] = v;
    fclose(f);
    return n_vars > 0;
}

#define FIND(field, name, required) do { \
        *(void **)&F.field = dlsym(library, "fmi2" name); \
        if (!F.field && (required)) { fprintf(stderr, "fuzz_host: no fmi2%s in the binary\n", name); return 1; } \
    } while (0)

int main(int argc, char **argv)
{
    if (argc < 9 || !read_spec(argv[4])) {
        fprintf(stderr, "usage: fuzz_host BINARY GUID RESOURCE_URI SPEC SEED FIRST COUNT LENGTH [--budget S] [--trace]\n");
        return 1;
    }
    unsigned budget = 60;
    for (int k = 9; k < argc; k++) {
        if (!strcmp(argv[k], "--trace")) trace = 1;
        else if (!strcmp(argv[k], "--budget") && k + 1 < argc) budget = (unsigned)atoi(argv[++k]);
    }
    void *library = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!library) { fprintf(stderr, "fuzz_host: %s\n", dlerror()); return 1; }
    FIND(Instantiate, "Instantiate", 1); FIND(FreeInstance, "FreeInstance", 1);
    FIND(SetDebugLogging, "SetDebugLogging", 1); FIND(SetupExperiment, "SetupExperiment", 1);
    FIND(EnterInit, "EnterInitializationMode", 1); FIND(ExitInit, "ExitInitializationMode", 1);
    FIND(Terminate, "Terminate", 1); FIND(Reset, "Reset", 1); FIND(GetReal, "GetReal", 1);
    FIND(GetInteger, "GetInteger", 1); FIND(GetBoolean, "GetBoolean", 1); FIND(GetString, "GetString", 1);
    FIND(SetReal, "SetReal", 1); FIND(SetInteger, "SetInteger", 1); FIND(SetBoolean, "SetBoolean", 1);
    FIND(SetString, "SetString", 1); FIND(GetState, "GetFMUstate", 1); FIND(SetState, "SetFMUstate", 1);
    FIND(FreeState, "FreeFMUstate", 1); FIND(StateSize, "SerializedFMUstateSize", 1);
    FIND(Serialize, "SerializeFMUstate", 1); FIND(DeSerialize, "DeSerializeFMUstate", 1);
    FIND(Directional, "GetDirectionalDerivative", 1); FIND(SetInputDerivatives, "SetRealInputDerivatives", 1);
    FIND(GetOutputDerivatives, "GetRealOutputDerivatives", 1); FIND(DoStep, "DoStep", 1);
    FIND(CancelStep, "CancelStep", 1); FIND(GetStatus, "GetStatus", 1); FIND(GetRealStatus, "GetRealStatus", 1);
    FIND(GetIntegerStatus, "GetIntegerStatus", 1); FIND(GetBooleanStatus, "GetBooleanStatus", 1);
    FIND(GetStringStatus, "GetStringStatus", 1);
    FIND(EnterEvent, "EnterEventMode", has_me); FIND(NewDiscrete, "NewDiscreteStates", has_me);
    FIND(EnterContinuous, "EnterContinuousTimeMode", has_me); FIND(CompletedStep, "CompletedIntegratorStep", has_me);
    FIND(SetTime, "SetTime", has_me); FIND(SetStates, "SetContinuousStates", has_me);
    FIND(GetIndicators, "GetEventIndicators", has_me); FIND(GetStates, "GetContinuousStates", has_me);
    FIND(GetDerivatives, "GetDerivatives", has_me); FIND(GetNominals, "GetNominalsOfContinuousStates", has_me);
    signal(SIGALRM, on_alarm);
    unsigned long long seed = strtoull(argv[5], NULL, 10);
    long first = atol(argv[6]), count = atol(argv[7]);
    int length = atoi(argv[8]);
    for (long s = first; s < first + count; s++) {
        current_sequence = (sig_atomic_t)s;
        alarm(budget);
        if (trace) printf("sequence %ld\n", s);
        run_sequence(argv[2], argv[3], seed * 1000003ULL + (unsigned long long)s, length);
        sequences++;
    }
    alarm(0);
    printf("sequences %lld calls %d ok %d warning %d discard %d error %d fatal %d steps %d crafted %d accepted %d "
           "reached", sequences, calls, statuses[0], statuses[1], statuses[2], statuses[3], statuses[4], steps, crafted,
           crafted_accepted);
    for (int b = 0; b < 8; b++) if (reached & (1 << b)) printf(" [%s]", STATE_NAMES[b]);
    printf(" findings %d\n", findings);
    return findings ? 5 : 0;
}
