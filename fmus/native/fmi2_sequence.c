/* The FMI 2.0 calling-sequence table of the native FMUs (model.h, 'shared by the glue's files').
 *
 * Every FMI function of the glue first finds its instance here: a component that does not carry
 * the tag of a live instance of this library (NULL, freed, another FMU's) is refused with fmi2Error
 * and touched no further; a live instance whose state the function is not allowed in (the tables of FMI 2.0,
 * sections 3.2.3 for Model Exchange and 4.2.4 for Co-Simulation) fails with fmi2Error and a log
 * line naming the function and the state. One exception is the glue's: fmi2DoStep on an
 * instance that failed earlier is refused with fmi2Discard (logged once), as the pythonfmu twin
 * does. States: instantiated, initialization mode, step complete, step failed (after a
 * Discarded step), event mode and continuous-time mode (Model Exchange), terminated, error
 * (after an fmi2Error); a step is never in progress or cancelled (synchronous steps).
 */
#include "model.h"

enum {
    IN_INSTANTIATED = 1 << 0, IN_INITIALIZATION = 1 << 1, IN_STEP_COMPLETE = 1 << 2, IN_STEP_FAILED = 1 << 3,
    IN_EVENT = 1 << 4, IN_CONTINUOUS = 1 << 5, IN_TERMINATED = 1 << 6, IN_ERROR = 1 << 7
};

#define IN_ANY (IN_INSTANTIATED | IN_INITIALIZATION | IN_STEP_COMPLETE | IN_STEP_FAILED | IN_EVENT | IN_CONTINUOUS \
                | IN_TERMINATED | IN_ERROR)
#define IN_READABLE (IN_INITIALIZATION | IN_STEP_COMPLETE | IN_STEP_FAILED | IN_EVENT | IN_CONTINUOUS | IN_TERMINATED \
                     | IN_ERROR)

/* The states each call is allowed in, by Fmi2Call. */
static const unsigned ALLOWED[] = {
    [CALL_SetDebugLogging] = IN_ANY,
    [CALL_SetupExperiment] = IN_INSTANTIATED,
    [CALL_EnterInitializationMode] = IN_INSTANTIATED,
    [CALL_ExitInitializationMode] = IN_INITIALIZATION,
    [CALL_Terminate] = IN_STEP_COMPLETE | IN_STEP_FAILED | IN_EVENT | IN_CONTINUOUS,
    [CALL_Reset] = IN_ANY,
    [CALL_GetValue] = IN_READABLE,
    [CALL_SetReal] = IN_INSTANTIATED | IN_INITIALIZATION | IN_STEP_COMPLETE | IN_EVENT | IN_CONTINUOUS,
    [CALL_SetOther] = IN_INSTANTIATED | IN_INITIALIZATION | IN_STEP_COMPLETE | IN_EVENT,
    [CALL_FMUstate] = IN_ANY,
    [CALL_GetDirectionalDerivative] = IN_READABLE,
    [CALL_SetRealInputDerivatives] = IN_INSTANTIATED | IN_INITIALIZATION | IN_STEP_COMPLETE,
    [CALL_GetRealOutputDerivatives] = IN_STEP_COMPLETE | IN_STEP_FAILED | IN_TERMINATED | IN_ERROR,
    [CALL_DoStep] = IN_STEP_COMPLETE,
    [CALL_CancelStep] = 0,   /* only while a step is in progress: never here */
    [CALL_GetStatus] = IN_STEP_COMPLETE | IN_STEP_FAILED | IN_TERMINATED,
    [CALL_EnterEventMode] = IN_EVENT | IN_CONTINUOUS,
    [CALL_NewDiscreteStates] = IN_EVENT,
    [CALL_EnterContinuousTimeMode] = IN_EVENT,
    [CALL_CompletedIntegratorStep] = IN_CONTINUOUS,
    [CALL_SetTime] = IN_EVENT | IN_CONTINUOUS,
    [CALL_SetContinuousStates] = IN_CONTINUOUS,
    [CALL_GetContinuousStates] = IN_INITIALIZATION | IN_EVENT | IN_CONTINUOUS | IN_TERMINATED | IN_ERROR,
    [CALL_GetDerivatives] = IN_EVENT | IN_CONTINUOUS | IN_TERMINATED | IN_ERROR,
    [CALL_GetNominalsOfContinuousStates] = IN_INSTANTIATED | IN_EVENT | IN_CONTINUOUS | IN_TERMINATED | IN_ERROR,
};

_Static_assert(sizeof ALLOWED / sizeof ALLOWED[0] == CALL_GetNominalsOfContinuousStates + 1,
               "a state mask for every call");

static unsigned state_of(const ModelInstance *m)
{
    const InstanceStatus *s = m->status;
    if (s->failed == FAILED_ERROR) return IN_ERROR;
    switch (s->phase) {
    case PHASE_INSTANTIATED: return IN_INSTANTIATED;
    case PHASE_INITIALIZATION: return IN_INITIALIZATION;
    case PHASE_RUNNING:
        if (m->type == fmi2ModelExchange) return s->continuous_time ? IN_CONTINUOUS : IN_EVENT;
        return s->failed ? IN_STEP_FAILED : IN_STEP_COMPLETE;
    default: return IN_TERMINATED;
    }
}

const char *model_state_name(const ModelInstance *m)
{
    switch (state_of(m)) {
    case IN_INSTANTIATED: return "instantiated";
    case IN_INITIALIZATION: return "initialization mode";
    case IN_STEP_COMPLETE: return "step complete";
    case IN_STEP_FAILED: return "step failed";
    case IN_EVENT: return "event mode";
    case IN_CONTINUOUS: return "continuous-time mode";
    case IN_TERMINATED: return "terminated";
    default: return "error";
    }
}

static const char LIVE = 1;   /* its address tags the live instances of this library */

void model_mark_live(ModelInstance *m, int live) { m->tag = live ? &LIVE : NULL; }

ModelInstance *model_instance(fmi2Component c)
{
    ModelInstance *m = c;
    return m && m->tag == &LIVE ? m : NULL;
}

ModelInstance *model_enter(fmi2Component c, Fmi2Call call, const char *function)
{
    ModelInstance *m = model_instance(c);
    if (!m) return NULL;
    if (ALLOWED[call] & state_of(m)) return m;
    model_fail(m, fmi2Error, "%s is not allowed in state %s (the FMI 2.0 calling sequence)", function,
               model_state_name(m));
    return NULL;
}
