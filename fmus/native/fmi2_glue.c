/* The FMI 2.0 functions of every native FMU, over one model file (see model.h).
 *
 * The glue checks the calls' order and arguments, keeps every variable's value by value
 * reference, copies and serialises the FMU state, and turns the model's errors into FMI
 * statuses with a log line; it knows nothing of robots. Co-Simulation here; Model Exchange,
 * where the model has continuous states (MODEL_EXCHANGE_STATES > 0), in
 * fmi2_model_exchange.c. It is over 400 lines because it is the whole FMI 2.0 API but Model
 * Exchange, one definition per function, shared by every model file.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"

#define STATE_MAGIC "rmpct-5r.native-fmu-state/1"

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
    m->status->failed = 1;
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
    set_start_values(m);
    return m;
}

void fmi2FreeInstance(fmi2Component c)
{
    ModelInstance *m = c;
    if (!m) return;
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
    if (!c) return fmi2Error;
    ((ModelInstance *)c)->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined, (void)tolerance, (void)stopTimeDefined, (void)stopTime;
    ModelInstance *m = c;
    if (!m) return fmi2Error;
    if (m->status->phase != PHASE_INSTANTIATED)
        return model_fail(m, fmi2Error, "fmi2SetupExperiment is allowed only after fmi2Instantiate");
    m->status->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    ModelInstance *m = c;
    if (!m) return fmi2Error;
    if (m->status->failed) return fmi2Error;
    if (m->status->phase != PHASE_INSTANTIATED)
        return model_fail(m, fmi2Error, "fmi2EnterInitializationMode is allowed only after fmi2Instantiate");
    m->status->phase = PHASE_INITIALIZATION;
    return model_enter_initialization(m);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    ModelInstance *m = c;
    if (!m) return fmi2Error;
    if (m->status->failed) return fmi2Error;
    if (m->status->phase != PHASE_INITIALIZATION)
        return model_fail(m, fmi2Error, "fmi2ExitInitializationMode is allowed only in initialization mode");
    fmi2Status status = model_exit_initialization(m);
    if (status <= fmi2Warning) m->status->phase = PHASE_RUNNING;
    return status;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    ModelInstance *m = c;
    if (!m) return fmi2Error;
    m->status->phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    ModelInstance *m = c;
    if (!m) return fmi2Error;
    set_start_values(m);
    return fmi2OK;
}

/* ---- values ------------------------------------------------------------------------------ */

static fmi2Status check_references(ModelInstance *m, const fmi2ValueReference vr[], size_t nvr, char kind,
                                   const char *function)
{
    if (!m) return fmi2Error;
    if (nvr > 0 && !vr) return model_fail(m, fmi2Error, "%s: no value references", function);
    for (size_t k = 0; k < nvr; k++) {
        if (vr[k] >= N_VARIABLES || VARIABLE_KIND[vr[k]] != kind)
            return model_fail(m, fmi2Error, "%s: value reference %u is not a variable of that type",
                              function, (unsigned)vr[k]);
    }
    return fmi2OK;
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
        m->status->outputs_stale = 0;
        return model_update_outputs(m);
    }
#else
    (void)m;
#endif
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    ModelInstance *m = c;
    fmi2Status status = check_references(m, vr, nvr, 'r', "fmi2GetReal");
    if (status != fmi2OK) return status;
    if ((status = refresh_outputs(m)) > fmi2Warning) return status;
    for (size_t k = 0; k < nvr; k++) value[k] = m->r[vr[k]];
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    ModelInstance *m = c;
    fmi2Status status = check_references(m, vr, nvr, 'i', "fmi2GetInteger");
    if (status != fmi2OK) return status;
    for (size_t k = 0; k < nvr; k++) value[k] = m->i[vr[k]];
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    (void)value;
    return check_references(c, vr, nvr, 'b', "fmi2GetBoolean");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    (void)value;
    return check_references(c, vr, nvr, 's', "fmi2GetString");
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    ModelInstance *m = c;
    fmi2Status status = check_references(m, vr, nvr, 'r', "fmi2SetReal");
    if (status != fmi2OK) return status;
    for (size_t k = 0; k < nvr; k++) {
        if ((status = check_settable(m, vr[k], "fmi2SetReal")) != fmi2OK) return status;
        m->r[vr[k]] = value[k];
        if (m->type == fmi2ModelExchange) m->status->outputs_stale = 1;  /* derivatives depend on the inputs */
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    ModelInstance *m = c;
    fmi2Status status = check_references(m, vr, nvr, 'i', "fmi2SetInteger");
    if (status != fmi2OK) return status;
    for (size_t k = 0; k < nvr; k++) {
        if ((status = check_settable(m, vr[k], "fmi2SetInteger")) != fmi2OK) return status;
        m->i[vr[k]] = value[k];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    (void)value;
    return check_references(c, vr, nvr, 'b', "fmi2SetBoolean");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    (void)value;
    return check_references(c, vr, nvr, 's', "fmi2SetString");
}

/* ---- FMU state: a copy of the instance's block; serialised behind a header --------------- */

typedef struct {
    char magic[32];
    char token[64];
    unsigned long long size;
} StateHeader;

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    ModelInstance *m = c;
    if (!m || !FMUstate) return fmi2Error;
    unsigned char *copy = *FMUstate ? *FMUstate : malloc(m->block_size);
    if (!copy) return model_fail(m, fmi2Error, "fmi2GetFMUstate: out of memory");
    memcpy(copy, m->block, m->block_size);
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    ModelInstance *m = c;
    if (!m) return fmi2Error;
    if (!FMUstate) return model_fail(m, fmi2Error, "fmi2SetFMUstate: no FMU state");
    memcpy(m->block, FMUstate, m->block_size);
    m->refusal_logged = 0;
    return model_state_restored(m);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    if (!c || !FMUstate) return fmi2Error;
    free(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    ModelInstance *m = c;
    (void)FMUstate;
    if (!m || !size) return fmi2Error;
    *size = sizeof(StateHeader) + m->block_size;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    ModelInstance *m = c;
    if (!m || !FMUstate || !serializedState) return fmi2Error;
    if (size < sizeof(StateHeader) + m->block_size)
        return model_fail(m, fmi2Error, "fmi2SerializeFMUstate: buffer of %zu bytes, %zu needed", size,
                          sizeof(StateHeader) + m->block_size);
    StateHeader header;
    memset(&header, 0, sizeof header);
    strncpy(header.magic, STATE_MAGIC, sizeof header.magic - 1);
    strncpy(header.token, INSTANTIATION_TOKEN, sizeof header.token - 1);
    header.size = m->block_size;
    memcpy(serializedState, &header, sizeof header);
    memcpy(serializedState + sizeof header, FMUstate, m->block_size);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    ModelInstance *m = c;
    StateHeader header;
    if (!m || !serializedState || !FMUstate) return fmi2Error;
    if (size != sizeof header + m->block_size)
        return model_fail(m, fmi2Error, "fmi2DeSerializeFMUstate: %zu bytes, a state of this FMU has %zu", size,
                          sizeof header + m->block_size);
    memcpy(&header, serializedState, sizeof header);
    if (strncmp(header.magic, STATE_MAGIC, sizeof header.magic) != 0 ||
        strncmp(header.token, INSTANTIATION_TOKEN, sizeof header.token) != 0 || header.size != m->block_size)
        return model_fail(m, fmi2Error, "fmi2DeSerializeFMUstate: not a state of this FMU (%s %s)",
                          STATE_MAGIC, INSTANTIATION_TOKEN);
    unsigned char *copy = malloc(m->block_size);
    if (!copy) return model_fail(m, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(copy, serializedState + sizeof header, m->block_size);
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    if (!c) return fmi2Error;
    return model_fail(c, fmi2Error, "fmi2GetDirectionalDerivative is not provided (providesDirectionalDerivative "
                      "is false)");
}

/* ---- Co-Simulation --------------------------------------------------------------------- */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    ModelInstance *m = c;
    if (!m) return fmi2Error;
    if (m->status->failed) {  /* still Discard with fmi2Terminated, as the pythonfmu twin; logged once */
        if (!m->refusal_logged++)
            model_log(m, fmi2Error, "%s '%s': refusing to step after an earlier error (%s)", MODEL_NAME,
                      m->instance_name, m->status->failure);
        return fmi2Discard;
    }
    if (m->type != fmi2CoSimulation || m->status->phase != PHASE_RUNNING)
        return model_fail(m, fmi2Error, "fmi2DoStep is allowed only in step mode of a Co-Simulation instance");
    if (!isfinite(currentCommunicationPoint) || !(communicationStepSize > 0.0) || !isfinite(communicationStepSize))
        return model_fail(m, fmi2Error, "fmi2DoStep: t = %g s, step %g s: a step must be positive and finite",
                          currentCommunicationPoint, communicationStepSize);
    m->status->time = currentCommunicationPoint;
    fmi2Status status = model_do_step(m, currentCommunicationPoint, communicationStepSize);
    if (status <= fmi2Warning) m->status->time = currentCommunicationPoint + communicationStepSize;
    return status;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    if (!c) return fmi2Error;
    return model_fail(c, fmi2Error, "fmi2SetRealInputDerivatives: inputs are held (canInterpolateInputs is false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr, (void)nvr, (void)order, (void)value;
    if (!c) return fmi2Error;
    return model_fail(c, fmi2Error, "fmi2GetRealOutputDerivatives is not provided (maxOutputDerivativeOrder 0)");
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    if (!c) return fmi2Error;
    return model_fail(c, fmi2Error, "fmi2CancelStep: steps are synchronous (canRunAsynchronuously is false)");
}

/* No asynchronous steps: nothing pending to report. */
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    return (void)s, (void)value, c ? fmi2Discard : fmi2Error;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    ModelInstance *m = c;
    if (!m || !value) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = m->status->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    return (void)s, (void)value, c ? fmi2Discard : fmi2Error;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    ModelInstance *m = c;
    if (!m || !value) return fmi2Error;
    if (s != fmi2Terminated) return fmi2Discard;
    *value = m->status->failed ? fmi2True : fmi2False;  /* a failed step ends the simulation (FMI 2.0 4.2.3) */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    return (void)s, (void)value, c ? fmi2Discard : fmi2Error;
}
