/* The FMI 2.0 Model Exchange functions of every native FMU (the rest of the glue: fmi2_glue.c).
 *
 * Offered by a model with continuous states (MODEL_EXCHANGE_STATES > 0 in variables.h: the
 * plant); for the others every call fails with a log line naming it. The calls follow the
 * calling-sequence table (fmi2_sequence.c): event mode after the initialisation, continuous-time
 * mode after fmi2EnterContinuousTimeMode.
 */
#include <math.h>

#include "model.h"

/* ---- Model Exchange ------------------------------------------------------------------- */

/* `c` as a Model Exchange instance in which `call` is allowed, or NULL (failed, logged). */
static ModelInstance *check_model_exchange(fmi2Component c, Fmi2Call call, const char *function)
{
    ModelInstance *m = model_instance(c);
    if (!m) return NULL;
    if (m->type != fmi2ModelExchange || MODEL_EXCHANGE_STATES == 0) {
        model_fail(m, fmi2Error, "%s is allowed only for a Model Exchange instance", function);
        return NULL;
    }
    return model_enter(c, call, function);
}

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    ModelInstance *m = check_model_exchange(c, CALL_EnterEventMode, "fmi2EnterEventMode");
    if (!m) return fmi2Error;
    m->status->continuous_time = 0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    ModelInstance *m = check_model_exchange(c, CALL_EnterContinuousTimeMode, "fmi2EnterContinuousTimeMode");
    if (!m) return fmi2Error;
    m->status->continuous_time = 1;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    ModelInstance *m = check_model_exchange(c, CALL_NewDiscreteStates, "fmi2NewDiscreteStates");
    if (!m) return fmi2Error;
    if (!info) return model_fail(m, fmi2Error, "fmi2NewDiscreteStates: no event info");
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!check_model_exchange(c, CALL_CompletedIntegratorStep, "fmi2CompletedIntegratorStep")) return fmi2Error;
    if (enterEventMode) *enterEventMode = fmi2False;
    if (terminateSimulation) *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    ModelInstance *m = check_model_exchange(c, CALL_SetTime, "fmi2SetTime");
    char error[128];
    if (!m) return fmi2Error;
    if (!isfinite(time)) return model_fail(m, fmi2Error, "fmi2SetTime: time = %g s is not finite", time);
    if (model_time_beyond_bound("time", time, error, sizeof error))
        return model_fail(m, fmi2Error, "fmi2SetTime: %s", error);
    m->status->time = time;
    return fmi2OK;
}

static ModelInstance *check_state_count(fmi2Component c, Fmi2Call call, const void *x, size_t n, const char *function)
{
    ModelInstance *m = check_model_exchange(c, call, function);
    if (!m) return NULL;
    if (n != MODEL_EXCHANGE_STATES || (n && !x)) {
        model_fail(m, fmi2Error, "%s: %zu states given, the model has %d", function, n, MODEL_EXCHANGE_STATES);
        return NULL;
    }
    return m;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    ModelInstance *m = check_state_count(c, CALL_SetContinuousStates, x, nx, "fmi2SetContinuousStates");
    if (!m) return fmi2Error;
    for (size_t k = 0; k < nx; k++)   /* the state stays finite, as the Co-Simulation step keeps it */
        if (!isfinite(x[k]))
            return model_fail(m, fmi2Error, "fmi2SetContinuousStates: state %zu = %g is not finite", k, x[k]);
#if MODEL_EXCHANGE_STATES > 0
    model_set_continuous_states(m, x);
    m->status->outputs_stale = 1;
#endif
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    ModelInstance *m = check_state_count(c, CALL_GetContinuousStates, x, nx, "fmi2GetContinuousStates");
    if (!m) return fmi2Error;
#if MODEL_EXCHANGE_STATES > 0
    model_get_continuous_states(m, x);
#endif
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    ModelInstance *m = check_state_count(c, CALL_GetDerivatives, derivatives, nx, "fmi2GetDerivatives");
    if (!m) return fmi2Error;
#if MODEL_EXCHANGE_STATES > 0
    return model_get_derivatives(m, derivatives);
#else
    return fmi2Error;
#endif
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    (void)eventIndicators;   /* allowed where the continuous states may be read (the same row of the table) */
    ModelInstance *m = check_model_exchange(c, CALL_GetContinuousStates, "fmi2GetEventIndicators");
    if (!m) return fmi2Error;
    return ni == 0 ? fmi2OK : model_fail(m, fmi2Error, "fmi2GetEventIndicators: the model has no event indicators");
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    ModelInstance *m = check_state_count(c, CALL_GetNominalsOfContinuousStates, x_nominal, nx,
                                         "fmi2GetNominalsOfContinuousStates");
    if (!m) return fmi2Error;
    for (size_t k = 0; k < nx; k++) x_nominal[k] = 1.0;
    return fmi2OK;
}
