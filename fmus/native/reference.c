/* Native Reference: the sinusoidal TCP reference with preview, a mirror of
 * fmus/runtime/reference.py and its slave (the same operations in the same order: the
 * differential test requires it to agree exactly).
 *
 * At the start t of each step it publishes r(t + L + j * preview_step), j = 0..3, per
 * quantity (x, y, vx, vy, ax, ay), and preview_time = t + L (L = preview_lead).
 */
#include <math.h>

#include "model.h"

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

static void publish(ModelInstance *m, double t)
{
    double *r = m->r, values[QUANTITIES];
    t = r[VR_preview_time] = t + r[VR_preview_lead];
    for (int j = 0; j < PREVIEW_POINTS; j++) {
        sample(r, t + (double)j * r[VR_preview_step], values);
        for (int q = 0; q < QUANTITIES; q++) r[VR_x_ref_0 + q * PREVIEW_POINTS + j] = values[q];
    }
}

fmi2Status model_enter_initialization(ModelInstance *m)
{
    (void)m;
    return fmi2OK;
}

fmi2Status model_exit_initialization(ModelInstance *m)
{
    static const fmi2ValueReference shape[] = {
        VR_center_x, VR_center_y, VR_amplitude_x, VR_amplitude_y, VR_frequency_x, VR_frequency_y,
        VR_phase_x, VR_phase_y, VR_ramp_time,
    };
    const double *r = m->r;
    for (size_t k = 0; k < sizeof shape / sizeof shape[0]; k++)
        if (!isfinite(r[shape[k]]))
            return model_fail(m, fmi2Error, "reference parameter %s = %g is not finite", VARIABLE_NAMES[shape[k]],
                              r[shape[k]]);
    if (r[VR_ramp_time] < 0.0) return model_fail(m, fmi2Error, "ramp_time must be >= 0, got %g", r[VR_ramp_time]);
    if (!(r[VR_preview_step] > 0.0))
        return model_fail(m, fmi2Error, "preview_step must be positive, got %g", r[VR_preview_step]);
    if (!(isfinite(r[VR_preview_lead]) && r[VR_preview_lead] >= 0.0))
        return model_fail(m, fmi2Error, "preview_lead = %g must be a non-negative time [s]", r[VR_preview_lead]);
    publish(m, 0.0);
    return fmi2OK;
}

fmi2Status model_do_step(ModelInstance *m, double t, double h)
{
    (void)h;   /* the preview's spacing is the parameter preview_step */
    publish(m, t);
    return fmi2OK;
}

fmi2Status model_state_restored(ModelInstance *m)   /* the state is the whole instance */
{
    (void)m;
    return fmi2OK;
}
