/* The FMI 2.0 functions of every native FMU, over one model file (see model.h).
 *
 * The glue checks the calls' order (the calling-sequence table of fmi2_sequence.c) and
 * arguments, keeps every variable's value by value reference, refuses non-finite outputs and
 * times beyond MODEL_TIME_BOUND, and turns the model's errors into FMI statuses with a log
 * line; it knows nothing of robots. Co-Simulation here; the FMU state in fmi2_state.c; Model
 * Exchange, where the model has continuous states (MODEL_EXCHANGE_STATES > 0), in
 * fmi2_model_exchange.c. It is over 400 lines because it is the whole FMI 2.0 API but the FMU
 * state and Model Exchange, one definition per function, shared by every model file.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"

static const char *status_category(fmi2Status status)
{
    switch (status) {
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    case fmi2Fatal: return "logStatusFatal";
    default: return "logAll";
    }
}

static void vlog(ModelInstance *m, fmi2Status status, const char *format, va_list args)
{
    if (!m || !m->callbacks.logger) return;
    if (status == fmi2OK && !m->logging_on) return;
    char message[1024];
    vsnprintf(message, sizeof message, format, args);
    for (char *c = message; *c; c++)
        if (*c == '%') *c = '?';   /* the host may format the message */
    m->callbacks.logger(m->callbacks.componentEnvironment, m->instance_name, status,
                        status_category(status), message);
}

void model_log(ModelInstance *m, fmi2Status status, const char *format, ...)
{
    va_list args;
    va_start(args, format);
    vlog(m, status, format, args);
    va_end(args);
}

fmi2Status model_fail(ModelInstance *m, fmi2Status status, const char *format, ...)
{
    char text[sizeof m->status->failure];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    memcpy(m->status->failure, text, sizeof text);
    if (m->status->failed != FAILED_ERROR)   /* an error stays an error: a later failed step does not lift it */
        m->status->failed = status == fmi2Discard ? FAILED_STEP : FAILED_ERROR;
    model_log(m, fmi2Error, "%s '%s': %s", MODEL_NAME, m->instance_name, text);
    return status;
}

int model_require_finite(ModelInstance *m, const fmi2ValueReference *vrs, size_t n, const char *what,
                         fmi2Status status)
{
    for (size_t k = 0; k < n; k++) {
        double value = m->r[vrs[k]];
        if (!isfinite(value)) {
            model_fail(m, status, "t = %.6g s: %s %s = %g is not finite; the %s instance '%s' refuses to step",
                       m->status->time, what, VARIABLE_NAMES[vrs[k]], value, MODEL_NAME, m->instance_name);
            return 1;
        }
    }
    return 0;
}

int model_require_finite_outputs(ModelInstance *m, fmi2Status status)
{
    for (fmi2ValueReference vr = 0; vr < N_VARIABLES; vr++)
        if (VARIABLE_CAUSALITY[vr] == 'o' && VARIABLE_KIND[vr] == 'r' && !isfinite(m->r[vr]))
            return model_require_finite(m, &vr, 1, "output", status);
    return 0;
}

/* After a failed call the outputs are those before it: a non-finite value is never read with fmi2OK. */
static void restore_outputs(ModelInstance *m, const double *before)
{
    for (fmi2ValueReference vr = 0; vr < N_VARIABLES; vr++)
        if (VARIABLE_CAUSALITY[vr] == 'o' && VARIABLE_KIND[vr] == 'r') m->r[vr] = before[vr];
}

int model_time_beyond_bound(const char *name, double value, char *error, size_t size)
{
    if (!(fabs(value) > MODEL_TIME_BOUND)) return 0;
    snprintf(error, size, SAMPLE_MESSAGE_TIME_BOUND, name, value, MODEL_TIME_BOUND);
    return 1;
}

/* ---- instance ------------------------------------------------------------------------ */

static void set_start_values(ModelInstance *m)
{
    memset(m->block, 0, m->block_size);
    m->refusal_logged = 0;
    for (size_t vr = 0; vr < N_VARIABLES; vr++) {
        if (VARIABLE_KIND[vr] == 'r') m->r[vr] = VARIABLE_START[vr];
        else m->i[vr] = (int)VARIABLE_START[vr];
    }
    m->status->phase = PHASE_INSTANTIATED;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)visible;
    ModelInstance probe = {0};
    probe.instance_name = (char *)(instanceName ? instanceName : "");
    if (functions) probe.callbacks = *functions;
    if (!fmuGUID || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0) {
        model_log(&probe, fmi2Error, "%s: GUID %s does not match this FMU's %s", MODEL_NAME,
                  fmuGUID ? fmuGUID : "(none)", INSTANTIATION_TOKEN);
        return NULL;
    }
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) {
        model_log(&probe, fmi2Error, "%s: fmuType %d is neither fmi2ModelExchange (0) nor fmi2CoSimulation (1)",
                  MODEL_NAME, (int)fmuType);
        return NULL;
    }
    if (fmuType == fmi2ModelExchange && MODEL_EXCHANGE_STATES == 0) {
        model_log(&probe, fmi2Error, "%s is a Co-Simulation FMU only (no Model Exchange)", MODEL_NAME);
        return NULL;
    }
    ModelInstance *m = calloc(1, sizeof *m);
    size_t values = N_VARIABLES * sizeof(double) + N_VARIABLES * sizeof(int);
    size_t head = (sizeof(InstanceStatus) + 15) / 16 * 16;
    size_t tail = (values + 15) / 16 * 16;
    if (!m) return NULL;
    m->type = fmuType;
    m->callbacks = probe.callbacks;
    m->logging_on = loggingOn;
    m->instance_name = strdup(probe.instance_name);
    m->resource_location = fmuResourceLocation ? strdup(fmuResourceLocation) : NULL;
    m->block_size = head + tail + MODEL_STATE_SIZE;
    m->block = calloc(1, m->block_size);
    if (!m->instance_name || !m->block || (fmuResourceLocation && !m->resource_location)) {
        free(m->instance_name);
        free(m->resource_location);
        free(m->block);
        free(m);
        return NULL;
    }
    m->status = (InstanceStatus *)m->block;
    m->r = (double *)(m->block + head);
    m->i = (int *)(m->block + head + N_VARIABLES * sizeof(double));
    m->state = m->block + head + tail;
    model_mark_live(m, 1);
    set_start_values(m);
    return m;
}

void fmi2FreeInstance(fmi2Component c)
{
    ModelInstance *m = model_instance(c);   /* a freed instance (or another FMU's) is left alone */
    if (!m) return;
    model_mark_live(m, 0);
    if (m->runtime && m->free_runtime) m->free_runtime(m->runtime);
    free(m->block);
    free(m->instance_name);
    free(m->resource_location);
    free(m);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    (void)nCategories, (void)categories;
    ModelInstance *m = model_enter(c, CALL_SetDebugLogging, "fmi2SetDebugLogging");
    if (!m) return fmi2Error;
    m->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined, (void)tolerance, (void)stopTimeDefined, (void)stopTime;
    ModelInstance *m = model_enter(c, CALL_SetupExperiment, "fmi2SetupExperiment");
    char error[128];
    if (!m) return fmi2Error;
    if (!isfinite(startTime)) return model_fail(m, fmi2Error, "fmi2SetupExperiment: startTime = %g s is not finite",
                                                startTime);
    if (model_time_beyond_bound("startTime", startTime, error, sizeof error))
        return model_fail(m, fmi2Error, "fmi2SetupExperiment: %s", error);
    m->status->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    ModelInstance *m = model_enter(c, CALL_EnterInitializationMode, "fmi2EnterInitializationMode");
    if (!m) return fmi2Error;
    m->status->phase = PHASE_INITIALIZATION;
    return model_enter_initialization(m);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    ModelInstance *m = model_enter(c, CALL_ExitInitializationMode, "fmi2ExitInitializationMode");
    if (!m) return fmi2Error;
    double before[N_VARIABLES];
    memcpy(before, m->r, sizeof before);
    fmi2Status status = model_exit_initialization(m);
    if (status <= fmi2Warning && model_require_finite_outputs(m, fmi2Error)) status = fmi2Error;
    if (status > fmi2Warning) restore_outputs(m, before);
    if (status <= fmi2Warning) m->status->phase = PHASE_RUNNING, m->status->continuous_time = 0;   /* ME: event mode */
    return status;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    ModelInstance *m = model_enter(c, CALL_Terminate, "fmi2Terminate");
    if (!m) return fmi2Error;
    m->status->phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    ModelInstance *m = model_enter(c, CALL_Reset, "fmi2Reset");
    if (!m) return fmi2Error;
    set_start_values(m);
    return fmi2OK;
}

/* ---- values ------------------------------------------------------------------------------ */

/* `c` as an instance if `call` is allowed and every value reference names a variable of `kind`. */
static ModelInstance *check_references(fmi2Component c, Fmi2Call call, const fmi2ValueReference vr[], size_t nvr,
                                       const void *values, char kind, const char *function)
{
    ModelInstance *m = model_enter(c, call, function);
    if (!m) return NULL;
    if (nvr > 0 && (!vr || !values)) {
        model_fail(m, fmi2Error, "%s: no value references or values", function);
        return NULL;
    }
    for (size_t k = 0; k < nvr; k++) {
        if (vr[k] >= N_VARIABLES || VARIABLE_KIND[vr[k]] != kind) {
            model_fail(m, fmi2Error, "%s: value reference %u is not a variable of that type", function,
                       (unsigned)vr[k]);
            return NULL;
        }
    }
    return m;
}

static fmi2Status check_settable(ModelInstance *m, fmi2ValueReference vr, const char *function)
{
    char causality = VARIABLE_CAUSALITY[vr];
    if (causality == 'i') return fmi2OK;
    if (causality == 'p' && (m->status->phase == PHASE_INSTANTIATED || m->status->phase == PHASE_INITIALIZATION))
        return fmi2OK;
    return model_fail(m, fmi2Error, "%s: %s cannot be set %s", function, VARIABLE_NAMES[vr],
                      causality == 'p' ? "after initialisation (a fixed parameter)" : "(not an input or parameter)");
}

static fmi2Status refresh_outputs(ModelInstance *m)
{
#if MODEL_EXCHANGE_STATES > 0
    if (m->status->outputs_stale) {
        double before[N_VARIABLES];
        memcpy(before, m->r, sizeof before);
        m->status->outputs_stale = 0;
        fmi2Status status = model_update_outputs(m);
        if (status <= fmi2Warning && model_require_finite_outputs(m, fmi2Error)) status = fmi2Error;
        if (status > fmi2Warning) {   /* an fmi2Error: the error state, the outputs as they were */
            m->status->failed = FAILED_ERROR;
            restore_outputs(m, before);
        }
        return status;
    }
#else
    (void)m;
#endif
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    ModelInstance *m = check_references(c, CALL_GetValue, vr, nvr, value, 'r', "fmi2GetReal");
    fmi2Status status;
    if (!m) return fmi2Error;
    if ((status = refresh_outputs(m)) > fmi2Warning) return status;
    for (size_t k = 0; k < nvr; k++) value[k] = m->r[vr[k]];
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    ModelInstance *m = check_references(c, CALL_GetValue, vr, nvr, value, 'i', "fmi2GetInteger");
    if (!m) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) value[k] = m->i[vr[k]];
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    return check_references(c, CALL_GetValue, vr, nvr, value, 'b', "fmi2GetBoolean") ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    return check_references(c, CALL_GetValue, vr, nvr, value, 's', "fmi2GetString") ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    ModelInstance *m = check_references(c, CALL_SetReal, vr, nvr, value, 'r', "fmi2SetReal");
    fmi2Status status;
    if (!m) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) {
        if ((status = check_settable(m, vr[k], "fmi2SetReal")) != fmi2OK) return status;
        m->r[vr[k]] = value[k];
        if (m->type == fmi2ModelExchange) m->status->outputs_stale = 1;  /* derivatives depend on the inputs */
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    ModelInstance *m = check_references(c, CALL_SetOther, vr, nvr, value, 'i', "fmi2SetInteger");
    fmi2Status status;
    if (!m) return fmi2Error;
    for (size_t k = 0; k < nvr; k++) {
        if ((status = check_settable(m, vr[k], "fmi2SetInteger")) != fmi2OK) return status;
        m->i[vr[k]] = value[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    return check_references(c, CALL_SetOther, vr, nvr, value, 'b', "fmi2SetBoolean") ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    return check_references(c, CALL_SetOther, vr, nvr, value, 's', "fmi2SetString") ? fmi2OK : fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    ModelInstance *m = model_enter(c, CALL_GetDirectionalDerivative, "fmi2GetDirectionalDerivative");
    if (!m) return fmi2Error;
    return model_fail(m, fmi2Error, "fmi2GetDirectionalDerivative is not provided (providesDirectionalDerivative "
                      "is false)");
}

/* ---- Co-Simulation --------------------------------------------------------------------- */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    ModelInstance *m = model_instance(c);
    char error[128];
    if (!m) return fmi2Error;
    if (m->status->failed) {  /* still Discard with fmi2Terminated, as the pythonfmu twin; logged once */
        if (!m->refusal_logged++)
            model_log(m, fmi2Error, "%s '%s': refusing to step after an earlier error (%s)", MODEL_NAME,
                      m->instance_name, m->status->failure);
        return fmi2Discard;
    }
    if (!model_enter(c, CALL_DoStep, "fmi2DoStep")) return fmi2Error;
    if (!isfinite(currentCommunicationPoint) || !(communicationStepSize > 0.0) || !isfinite(communicationStepSize))
        return model_fail(m, fmi2Error, "fmi2DoStep: t = %g s, step %g s: a step must be positive and finite",
                          currentCommunicationPoint, communicationStepSize);
    if (model_time_beyond_bound("t", currentCommunicationPoint, error, sizeof error) ||
        model_time_beyond_bound("t + step", currentCommunicationPoint + communicationStepSize, error, sizeof error))
        return model_fail(m, fmi2Error, "fmi2DoStep: %s", error);
    m->status->time = currentCommunicationPoint;
    double before[N_VARIABLES];
    memcpy(before, m->r, sizeof before);
    fmi2Status status = model_do_step(m, currentCommunicationPoint, communicationStepSize);
    if (status <= fmi2Warning && model_require_finite_outputs(m, fmi2Discard)) status = fmi2Discard;
    if (status > fmi2Warning) restore_outputs(m, before);   /* the outputs of the last completed step */
    if (status <= fmi2Warning) m->status->time = currentCommunicationPoint + communicationStepSize;
    return status;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    ModelInstance *m = model_enter(c, CALL_SetRealInputDerivatives, "fmi2SetRealInputDerivatives");
    if (!m) return fmi2Error;
    return model_fail(m, fmi2Error, "fmi2SetRealInputDerivatives: inputs are held (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    ModelInstance *m = model_enter(c, CALL_GetRealOutputDerivatives, "fmi2GetRealOutputDerivatives");
    if (!m) return fmi2Error;
    return model_fail(m, fmi2Error, "fmi2GetRealOutputDerivatives is not provided (maxOutputDerivativeOrder 0)");
}

/* Steps are synchronous (canRunAsynchronuously is false): never in progress, so never cancelled. */
fmi2Status fmi2CancelStep(fmi2Component c)
{
    return model_enter(c, CALL_CancelStep, "fmi2CancelStep") ? fmi2OK : fmi2Error;
}

/* No asynchronous steps: nothing pending to report. */
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    return (void)s, (void)value, model_enter(c, CALL_GetStatus, "fmi2GetStatus") ? fmi2Discard : fmi2Error;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    ModelInstance *m = model_enter(c, CALL_GetStatus, "fmi2GetRealStatus");
    if (!m || !value) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = m->status->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    return (void)s, (void)value, model_enter(c, CALL_GetStatus, "fmi2GetIntegerStatus") ? fmi2Discard : fmi2Error;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    ModelInstance *m = model_enter(c, CALL_GetStatus, "fmi2GetBooleanStatus");
    if (!m || !value) return fmi2Error;
    if (s != fmi2Terminated) return fmi2Discard;
    *value = m->status->failed ? fmi2True : fmi2False;  /* a failed step ends the simulation (FMI 2.0 4.2.3) */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    return (void)s, (void)value, model_enter(c, CALL_GetStatus, "fmi2GetStringStatus") ? fmi2Discard : fmi2Error;
}
