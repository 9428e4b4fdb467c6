/* What one native FMU's model file gives the shared FMI glue (fmi2_glue.c), and what the glue
 * gives it back.
 *
 * One FMU = fmi2_glue.c + its model file (plant5r.c, reference.c, ...) + the shared robot
 * model (robot5r.c) + `variables.h`, which the builder writes from the Python slave's
 * interface (names, value references, kinds, causalities, start values), so both kinds of
 * FMU have one interface. The glue owns the instance: every variable's value by value
 * reference (r[] for Real, i[] for Integer), the model's own state (MODEL_STATE_SIZE bytes
 * at `state`), the life-cycle phase and the failure flag, all in one block that an FMU state
 * copies and serialises bit for bit.
 */
#ifndef MODEL_H
#define MODEL_H

#include <stddef.h>

#include "fmi2Functions.h"
#include "variables.h"

typedef struct {
    double time;
    int phase;          /* Phase below */
    int failed;         /* after an error every later step is refused */
    int outputs_stale;  /* Model Exchange: continuous states set since the outputs were computed */
    char failure[256];  /* the error that failed the instance */
} InstanceStatus;

typedef struct ModelInstance {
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

#endif
