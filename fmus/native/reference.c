/* Native Reference: the TCP reference with preview, a mirror of fmus/runtime/reference.py,
 * fmus/runtime/reference_table.py and their slave (the same operations in the same order:
 * the differential test requires it to agree exactly).
 *
 * At the start t of each step it publishes r(t + L + j * preview_step), j = 0..3, per
 * quantity (x, y, vx, vy, ax, ay), and preview_time = t + L (L = preview_lead). r is the
 * sinusoid of the parameters, or the table of the resource reference_table.csv when the FMU
 * has one (reference_table.c; read once per instance, at the first initialisation, kept
 * outside the FMU state); table_rows tells which (0: the sinusoid). The parameters are bounded
 * (REFERENCE_MAX_*) so that every preview value up to MODEL_TIME_BOUND is finite; a preview
 * value that is not finite fails the step all the same (the glue's check of the outputs).
 * The bounds (REFERENCE_MAX_*, REFERENCE_MIN_RAMP) are reference.py's and the checks' messages
 * (REFERENCE_MESSAGE_*) reference.py's and fmu_reference.py's, in runtime_data.h (through model.h):
 * the builder writes it from the Python (fmus/builder/native_data.py).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"
#include "reference_table.h"
#include "resource_path.h"

#define PREVIEW_POINTS 4
#define QUANTITIES 6

_Static_assert(VR_ay_ref_3 == VR_x_ref_0 + QUANTITIES * PREVIEW_POINTS - 1,
               "the preview outputs are consecutive, quantity by quantity");

const size_t MODEL_STATE_SIZE = 1;   /* stateless between steps: the preview is a function of time */

static const double TWO_PI = 2.0 * 3.141592653589793;

/* The quintic 0 -> 1 envelope and its first two time derivatives (_smoothstep). */
static void smoothstep(double t, double duration, double out[3])
{
    if (duration <= 0.0 || t >= duration) {
        out[0] = 1.0, out[1] = 0.0, out[2] = 0.0;
        return;
    }
    if (t <= 0.0) {
        out[0] = 0.0, out[1] = 0.0, out[2] = 0.0;
        return;
    }
    double s = t / duration;
    out[0] = pow(s, 3.0) * (10.0 - 15.0 * s + 6.0 * s * s);
    out[1] = 30.0 * s * s * pow(1.0 - s, 2.0) / duration;
    out[2] = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / pow(duration, 2.0);
}

/* SinusoidalReference.sample: (x, y, vx, vy, ax, ay) at t. */
static void sample(const double *r, double t, double out[QUANTITIES])
{
    double env[3];
    smoothstep(t, r[VR_ramp_time], env);
    double s = env[0], ds = env[1], dds = env[2];
    double wx = TWO_PI * r[VR_frequency_x], wy = TWO_PI * r[VR_frequency_y];
    double ax_ = r[VR_amplitude_x], ay_ = r[VR_amplitude_y];
    double sx = sin(wx * t + r[VR_phase_x]), cx = cos(wx * t + r[VR_phase_x]);
    double sy = sin(wy * t + r[VR_phase_y]), cy = cos(wy * t + r[VR_phase_y]);
    double px = ax_ * sx, vx = ax_ * wx * cx, acx = -ax_ * wx * wx * sx;
    double py = ay_ * sy, vy = ay_ * wy * cy, acy = -ay_ * wy * wy * sy;
    out[0] = r[VR_center_x] + s * px;
    out[1] = r[VR_center_y] + s * py;
    out[2] = s * vx + ds * px;
    out[3] = s * vy + ds * py;
    out[4] = s * acx + 2.0 * ds * vx + dds * px;
    out[5] = s * acy + 2.0 * ds * vy + dds * py;
}

/* The table (rows 0: none, the sinusoid), once read; NULL before. */
static const ReferenceTable *table_of(const ModelInstance *m) { return m->runtime; }

static void free_table(void *runtime)
{
    reference_table_free(runtime);
    free(runtime);
}

/* Like model_fail, but the whole message is logged (a path may not fit the failure's 256 bytes). */
static fmi2Status fail_with(ModelInstance *m, const char *message)
{
    size_t n = strlen(message);
    if (n >= sizeof m->status->failure) n = sizeof m->status->failure - 1;
    memcpy(m->status->failure, message, n);
    m->status->failure[n] = '\0';
    m->status->failed = FAILED_ERROR;
    model_log(m, fmi2Error, "%s '%s': %s", MODEL_NAME, m->instance_name, message);
    return fmi2Error;
}

/* Read the resource reference_table.csv if the FMU has one (once per instance). */
static fmi2Status load_table(ModelInstance *m)
{
    if (m->runtime) return fmi2OK;
    ReferenceTable *table = calloc(1, sizeof *table);
    if (!table) return model_fail(m, fmi2Error, "out of memory for the reference table");
    const char *location = m->resource_location;
    if (location && ascii_strncasecmp(location, "file:", 5) == 0) {  /* no resources (or not local): the sinusoid */
        char path[4096], error[1024];
        if (model_resource_path(m, REFERENCE_TABLE_RESOURCE, path, sizeof path)) {
            free(table);
            return model_fail(m, fmi2Error, "no path to the resource %s", REFERENCE_TABLE_RESOURCE);
        }
        if (reference_table_read(path, table, error, sizeof error) == REFERENCE_TABLE_INVALID) {
            free(table);
            return fail_with(m, error);
        }
    }
    m->runtime = table, m->free_runtime = free_table;
    return fmi2OK;
}

static void publish(ModelInstance *m, double t)
{
    double *r = m->r, values[QUANTITIES];
    const ReferenceTable *table = table_of(m);
    t = r[VR_preview_time] = t + r[VR_preview_lead];
    for (int j = 0; j < PREVIEW_POINTS; j++) {
        if (table->rows) reference_table_sample(table, t + (double)j * r[VR_preview_step], values);
        else sample(r, t + (double)j * r[VR_preview_step], values);
        for (int q = 0; q < QUANTITIES; q++) r[VR_x_ref_0 + q * PREVIEW_POINTS + j] = values[q];
    }
}

fmi2Status model_enter_initialization(ModelInstance *m)
{
    fmi2Status status = load_table(m);
    if (status != fmi2OK) return status;
    m->i[VR_table_rows] = table_of(m)->rows;
    return fmi2OK;
}

/* The sinusoid's checks (without a table: `rows` 0), then the preview's (the slave's _configure). */
static fmi2Status check_parameters(ModelInstance *m, int rows)
{
    static const fmi2ValueReference shape[] = {
        VR_center_x, VR_center_y, VR_amplitude_x, VR_amplitude_y, VR_frequency_x, VR_frequency_y,
        VR_phase_x, VR_phase_y, VR_ramp_time,
    };
    const double *r = m->r;
    for (size_t k = 0; k < sizeof shape / sizeof shape[0] && !rows; k++)
        if (!isfinite(r[shape[k]]))
            return model_fail(m, fmi2Error, REFERENCE_MESSAGE_NOT_FINITE, VARIABLE_NAMES[shape[k]], r[shape[k]]);
    if (!rows && r[VR_ramp_time] < 0.0)
        return model_fail(m, fmi2Error, REFERENCE_MESSAGE_RAMP_TIME, r[VR_ramp_time]);
    if (!(r[VR_preview_step] > 0.0))
        return model_fail(m, fmi2Error, REFERENCE_MESSAGE_PREVIEW_STEP, r[VR_preview_step]);
    if (!(isfinite(r[VR_preview_lead]) && r[VR_preview_lead] >= 0.0))
        return model_fail(m, fmi2Error, REFERENCE_MESSAGE_PREVIEW_LEAD, r[VR_preview_lead]);
    /* the sinusoid's bounds (_BOUNDS of the slave): they keep r, r' and r'' finite at any time */
    static const struct {
        fmi2ValueReference vr;
        double bound;
        const char *unit;
    } bounded[] = {{VR_center_x, REFERENCE_MAX_LENGTH, "m"}, {VR_center_y, REFERENCE_MAX_LENGTH, "m"},
                   {VR_amplitude_x, REFERENCE_MAX_LENGTH, "m"}, {VR_amplitude_y, REFERENCE_MAX_LENGTH, "m"},
                   {VR_frequency_x, REFERENCE_MAX_FREQUENCY, "Hz"}, {VR_frequency_y, REFERENCE_MAX_FREQUENCY, "Hz"}};
    for (size_t k = 0; k < sizeof bounded / sizeof bounded[0] && !rows; k++)
        if (fabs(r[bounded[k].vr]) > bounded[k].bound)
            return model_fail(m, fmi2Error, REFERENCE_MESSAGE_OUT_OF_RANGE, VARIABLE_NAMES[bounded[k].vr],
                              r[bounded[k].vr], bounded[k].unit, VARIABLE_NAMES[bounded[k].vr], bounded[k].bound,
                              bounded[k].unit);
    if (!rows && r[VR_ramp_time] > 0.0 && r[VR_ramp_time] < REFERENCE_MIN_RAMP)
        return model_fail(m, fmi2Error, REFERENCE_MESSAGE_RAMP_RANGE, r[VR_ramp_time], REFERENCE_MIN_RAMP);
    char error[128];
    if (model_time_beyond_bound("ramp_time", rows ? 0.0 : r[VR_ramp_time], error, sizeof error) ||
        model_time_beyond_bound("preview_step", r[VR_preview_step], error, sizeof error) ||
        model_time_beyond_bound("preview_lead", r[VR_preview_lead], error, sizeof error))
        return model_fail(m, fmi2Error, "%s", error);
    return fmi2OK;
}

/* The restored table_rows against this FMU's trajectory (the table's rows; 0: the sinusoid). */
static fmi2Status check_table_rows(ModelInstance *m, int rows)
{
    if (m->i[VR_table_rows] != rows)
        return model_fail(m, fmi2Error, REFERENCE_MESSAGE_TABLE_ROWS, m->i[VR_table_rows], rows);
    return fmi2OK;
}

/* The slave's _configure: the table's checks, or the sinusoid's, then the preview's. */
static fmi2Status configure(ModelInstance *m)
{
    fmi2Status status = load_table(m);
    if (status != fmi2OK) return status;
    int rows = table_of(m)->rows;
    if (check_table_rows(m, rows) != fmi2OK) return fmi2Error;
    return check_parameters(m, rows);
}

fmi2Status model_exit_initialization(ModelInstance *m)
{
    fmi2Status status = configure(m);
    if (status != fmi2OK) return status;
    publish(m, 0.0);
    return fmi2OK;
}

fmi2Status model_do_step(ModelInstance *m, double t, double h)
{
    (void)h;   /* the preview's spacing is the parameter preview_step */
    publish(m, t);
    return fmi2OK;
}

/* The state is the whole instance but the table, which is the FMU's: checked against the
 * restored table_rows once the instance had been initialised (the slave's set_internal_state). */
fmi2Status model_state_restored(ModelInstance *m)
{
    if (m->status->phase != PHASE_RUNNING && m->status->phase != PHASE_TERMINATED) return fmi2OK;
    return configure(m);
}

/* After the initialisation: the parameters' rules, and the table's rows if the table is read. */
int model_state_problem(ModelInstance *candidate, const void *saved, char *error, size_t size)
{
    (void)saved;   /* no model state */
    if (candidate->status->phase < PHASE_RUNNING) return 0;
    const ReferenceTable *table = table_of(candidate);   /* the instance's, if it has read it */
    int rows = table ? table->rows : candidate->i[VR_table_rows];
    if ((table && check_table_rows(candidate, rows) != fmi2OK) || check_parameters(candidate, rows) != fmi2OK) {
        snprintf(error, size, "%s", candidate->status->failure);
        return 1;
    }
    return 0;
}
