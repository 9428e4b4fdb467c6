/* The FMI 2.0 Model Exchange functions of every native FMU (the rest of the glue: fmi2_glue.c).
 *
 * Offered by a model with continuous states (MODEL_EXCHANGE_STATES > 0 in variables.h: the
 * plant); for the others every call fails with a log line naming it.
 */
#include "model.h"

/* ---- Model Exchange ------------------------------------------------------------------- */

static fmi2Status check_model_exchange(ModelInstance *m, const char *function)
{
    if (!m) return fmi2Error;
    if (m->type != fmi2ModelExchange || MODEL_EXCHANGE_STATES == 0)
        return model_fail(m, fmi2Error, "%s is allowed only for a Model Exchange instance", function);
    return fmi2OK;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) { return check_model_exchange(c, "fmi2EnterEventMode"); }
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    return check_model_exchange(c, "fmi2EnterContinuousTimeMode");
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    fmi2Status status = check_model_exchange(c, "fmi2NewDiscreteStates");
    if (status != fmi2OK || !info) return status != fmi2OK ? status : fmi2Error;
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
    fmi2Status status = check_model_exchange(c, "fmi2CompletedIntegratorStep");
    if (status != fmi2OK) return status;
    if (enterEventMode) *enterEventMode = fmi2False;
    if (terminateSimulation) *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    ModelInstance *m = c;
    fmi2Status status = check_model_exchange(m, "fmi2SetTime");
    if (status != fmi2OK) return status;
    m->status->time = time;
    return fmi2OK;
}

static fmi2Status check_state_count(ModelInstance *m, size_t n, const char *function)
{
    fmi2Status status = check_model_exchange(m, function);
    if (status != fmi2OK) return status;
    if (n != MODEL_EXCHANGE_STATES)
        return model_fail(m, fmi2Error, "%s: %zu states given, the model has %d", function, n,
                          MODEL_EXCHANGE_STATES);
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    ModelInstance *m = c;
    fmi2Status status = check_state_count(m, nx, "fmi2SetContinuousStates");
    if (status != fmi2OK) return status;
#if MODEL_EXCHANGE_STATES > 0
    model_set_continuous_states(m, x);
    m->status->outputs_stale = 1;
#else
    (void)x;
#endif
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    ModelInstance *m = c;
    fmi2Status status = check_state_count(m, nx, "fmi2GetContinuousStates");
    if (status != fmi2OK) return status;
#if MODEL_EXCHANGE_STATES > 0
    model_get_continuous_states(m, x);
#else
    (void)x;
#endif
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    ModelInstance *m = c;
    fmi2Status status = check_state_count(m, nx, "fmi2GetDerivatives");
    if (status != fmi2OK) return status;
#if MODEL_EXCHANGE_STATES > 0
    return model_get_derivatives(m, derivatives);
#else
    (void)derivatives;
    return fmi2Error;
#endif
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    (void)eventIndicators;
    fmi2Status status = check_model_exchange(c, "fmi2GetEventIndicators");
    if (status != fmi2OK) return status;
    return ni == 0 ? fmi2OK : model_fail(c, fmi2Error, "fmi2GetEventIndicators: the model has no event indicators");
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    fmi2Status status = check_state_count(c, nx, "fmi2GetNominalsOfContinuousStates");
    if (status != fmi2OK) return status;
    for (size_t k = 0; k < nx; k++) x_nominal[k] = 1.0;
    return fmi2OK;
}
