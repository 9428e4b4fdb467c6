/* What one native FMU's model file gives the shared FMI glue (fmi2_glue.c), and what the glue
 * gives it back.
 *
 * One FMU = fmi2_glue.c + its model file (plant5r.c, reference.c, ...) + the shared robot
 * model (robot5r.c) + `variables.h`, which the builder writes from the Python slave's
 * interface (names, value references, kinds, causalities, start values), so both kinds of
 * FMU have one interface. The glue owns the instance: every variable's value by value
 * reference (r[] for Real, i[] for Integer), the model's own state (MODEL_STATE_SIZE bytes
 * at `state`), the life-cycle phase and the failure flag, all in one block that an FMU state
 * copies and serialises bit for bit. The glue is three files: fmi2_glue.c (instance, values,
 * Co-Simulation), fmi2_sequence.c (the FMI 2.0 calling-sequence table) and fmi2_state.c (FMU
 * states, checked before they are restored), with fmi2_model_exchange.c for Model Exchange.
 */
#ifndef MODEL_H
#define MODEL_H

#include <stddef.h>
#include <string.h>

#include "fmi2Functions.h"
#include "runtime_data.h"
#include "variables.h"

typedef struct {
    double time;
    int phase;            /* Phase below */
    int failed;           /* Failed below: after a failure every later step is refused */
    int outputs_stale;    /* Model Exchange: continuous states set since the outputs were computed */
    int continuous_time;  /* Model Exchange: 1 in continuous-time mode, 0 in event mode */
    char failure[256];    /* the error that failed the instance */
} InstanceStatus;

typedef struct ModelInstance {
    const void *tag;          /* this library's tag while the instance lives (model_mark_live) */
    fmi2Type type;
    char *instance_name;
    fmi2CallbackFunctions callbacks;
    fmi2Boolean logging_on;
    size_t block_size;        /* bytes of the snapshot block below */
    unsigned char *block;     /* InstanceStatus | r[N_VARIABLES] | i[N_VARIABLES] | model state */
    InstanceStatus *status;
    double *r;
    int *i;
    void *state;
    char *resource_location;  /* fmuResourceLocation as the host gave it (NULL if none) */
    int refusal_logged;       /* a step after a failure was refused and logged (logged once) */
    /* What a model keeps outside the snapshot block (read-only data, a solver's workspace):
     * set by the model file, released with free_runtime at fmi2FreeInstance. */
    void *runtime;
    void (*free_runtime)(void *runtime);
} ModelInstance;

enum { PHASE_INSTANTIATED, PHASE_INITIALIZATION, PHASE_RUNNING, PHASE_TERMINATED };
/* A failed step (fmi2Discard: FMI's stepFailed state) or an error (fmi2Error: its error state). */
enum { FAILED_NONE, FAILED_STEP, FAILED_ERROR };

/* MODEL_TIME_BOUND, the longest time [s] the FMUs accept as a communication point, a delay or a
 * period (about 32 years; sampling.py's TIME_BOUND, in runtime_data.h: the builder writes it from
 * the Python, fmus/builder/native_data.py): beyond it a step is refused, so no time reaches a
 * conversion to an integer it overflows. */

/* 1 if field `f` of the structs *a and *b holds the same bytes (a restored state against a fresh build). */
#define MODEL_SAME(a, b, f) (memcmp(&(a)->f, &(b)->f, sizeof (a)->f) == 0)

/* ---- provided by the model file ---------------------------------------------------- */

/* Bytes of the model's own state (zeroed at instantiation and reset). */
extern const size_t MODEL_STATE_SIZE;
/* fmi2EnterInitializationMode / fmi2ExitInitializationMode: check the parameters, build the
 * state, publish the outputs; an error is reported through model_fail(). */
fmi2Status model_enter_initialization(ModelInstance *m);
fmi2Status model_exit_initialization(ModelInstance *m);
/* fmi2DoStep from t over h. */
fmi2Status model_do_step(ModelInstance *m, double t, double h);
/* After fmi2SetFMUstate: what the Python slave rebuilds on a restore is rebuilt here too
 * (an error is reported through model_fail()). */
fmi2Status model_state_restored(ModelInstance *m);
/* Before fmi2SetFMUstate restores a state: 0 if it may be restored, else 1 with the first field
 * that breaks a rule of the parameters or an invariant of the model's state named in `error`.
 * `candidate` is a scratch instance over a copy of the state's block (its model state may be
 * overwritten, e.g. by a fresh build from its parameters, and model_fail() on it logs nothing;
 * its runtime is the instance's, read only); `saved` is the state's model state as saved. */
int model_state_problem(ModelInstance *candidate, const void *saved, char *error, size_t size);

/* Model Exchange (MODEL_EXCHANGE_STATES > 0 in variables.h): the continuous states, their
 * derivatives at the current states, inputs and time, and the outputs of those states. */
#if MODEL_EXCHANGE_STATES > 0
void model_get_continuous_states(ModelInstance *m, double *x);
void model_set_continuous_states(ModelInstance *m, const double *x);
fmi2Status model_get_derivatives(ModelInstance *m, double *dx);
fmi2Status model_update_outputs(ModelInstance *m);
#endif

/* ---- provided by the glue ------------------------------------------------------------ */

/* Log a message through the host's logger (errors and warnings always, the rest when the
 * host turned logging on); printf-style. */
void model_log(ModelInstance *m, fmi2Status status, const char *format, ...)
    __attribute__((format(printf, 3, 4)));
/* Log `<model> '<instance>': <message>` with status error, mark the instance failed and
 * return `status` (fmi2Discard from a step, fmi2Error from initialisation). A failed
 * instance reports fmi2Terminated = true, so an importer stops at the Discard; a later
 * fmi2DoStep is refused with fmi2Discard again (logged once). */
fmi2Status model_fail(ModelInstance *m, fmi2Status status, const char *format, ...)
    __attribute__((format(printf, 3, 4)));
/* 0 if every Real named by `vrs` is finite; otherwise fails the instance naming the first
 * that is not, as the Python slaves do ("input tau1 = nan is not finite; ..."). */
int model_require_finite(ModelInstance *m, const fmi2ValueReference *vrs, size_t n, const char *what,
                         fmi2Status status);
/* 0 if every Real output is finite; otherwise fails the instance naming the first that is not
 * (after a step, the initialisation, a Model Exchange update: no non-finite output with fmi2OK). */
int model_require_finite_outputs(ModelInstance *m, fmi2Status status);
/* 1 (with `what` and the bound named in `error`) if the time `value` [s] is beyond MODEL_TIME_BOUND. */
int model_time_beyond_bound(const char *name, double value, char *error, size_t size);

/* ---- shared by the glue's files (fmi2_glue.c, fmi2_sequence.c, fmi2_state.c, ...) ------ */

/* The FMI functions the calling-sequence table knows (fmi2_sequence.c). */
typedef enum {
    CALL_SetDebugLogging, CALL_SetupExperiment, CALL_EnterInitializationMode, CALL_ExitInitializationMode,
    CALL_Terminate, CALL_Reset, CALL_GetValue, CALL_SetReal, CALL_SetOther, CALL_FMUstate,
    CALL_GetDirectionalDerivative, CALL_SetRealInputDerivatives, CALL_GetRealOutputDerivatives, CALL_DoStep,
    CALL_CancelStep, CALL_GetStatus, CALL_EnterEventMode, CALL_NewDiscreteStates, CALL_EnterContinuousTimeMode,
    CALL_CompletedIntegratorStep, CALL_SetTime, CALL_SetContinuousStates, CALL_GetContinuousStates,
    CALL_GetDerivatives, CALL_GetNominalsOfContinuousStates
} Fmi2Call;

/* Tag `m` as a live instance of this library (`live` 1, at fmi2Instantiate) or clear the tag (0, at
 * fmi2FreeInstance). The tag is the address of an object of this library: an instance of another
 * FMU, or of another copy of this one, never carries it. */
void model_mark_live(ModelInstance *m, int live);
/* `c` as a live instance of this library, or NULL (no log: it may be no instance at all). */
ModelInstance *model_instance(fmi2Component c);
/* `c` as an instance if `call` (named `function`) is allowed in its state by the FMI 2.0
 * calling-sequence table; else NULL, after failing a live instance with fmi2Error and a log
 * line naming the function and the state. */
ModelInstance *model_enter(fmi2Component c, Fmi2Call call, const char *function);
/* The instance's state in the table's words ("step complete", "event mode", ...). */
const char *model_state_name(const ModelInstance *m);

#endif
