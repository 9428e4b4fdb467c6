/* What every native controller shares (controller.h); a mirror of
 * fmus/runtime/fmi/controller_slave.py and fmus/runtime/control/ (delay.py, stop.py,
 * linearisation.py), operation for operation. The parameter checks' messages (CONTROLLER_MESSAGE_*)
 * are those modules' and design_data.py's, and the tolerances of the sample period's check, of
 * delay_samples and of the hold (SAMPLE_PERIOD_TOLERANCE, DELAY_SAMPLES_TOLERANCE, STOP_HOLD_TOLERANCE)
 * sampling.py's, delay.py's and stop.py's, in runtime_data.h (through model.h): the builder writes it
 * from the Python (fmus/builder/native_data.py). */
#include "controller.h"

#include <limits.h>
#include <math.h>
#include <stdio.h>

#include "robot_plant.h"
#include "wall_clock.h"

_Static_assert(VR_ay_ref_3 == VR_x_ref_0 + 6 * PREVIEW_POINTS - 1,
               "the preview inputs are consecutive, quantity by quantity");

/* ---- build ----------------------------------------------------------------------------- */

/* identified_model: the model_* parameters (finite, lengths positive, inertias non-negative). */
static fmi2Status identified_model(ModelInstance *m, RobotParameters *model)
{
    static const fmi2ValueReference vrs[ROBOT_PARAMETER_COUNT] = {
        VR_model_a1x, VR_model_a1y, VR_model_a2x, VR_model_a2y, VR_model_L1, VR_model_L2, VR_model_l1,
        VR_model_l2, VR_model_m_c, VR_model_m_L1, VR_model_m_L2, VR_model_m_l1, VR_model_m_l2, VR_model_I_L1,
        VR_model_I_L2, VR_model_I_l1, VR_model_I_l2, VR_model_I_c, VR_model_g,
    };
    double values[ROBOT_PARAMETER_COUNT];
    if (model_require_finite(m, vrs, ROBOT_PARAMETER_COUNT, "parameter", fmi2Error)) return fmi2Error;
    for (int k = 0; k < ROBOT_PARAMETER_COUNT; k++) values[k] = m->r[vrs[k]];
    robot_parameters_from_array(model, values);
    char problem[256];
    if (robot_parameters_problem(model, problem, sizeof problem)) return model_fail(m, fmi2Error, "%s", problem);
    return fmi2OK;
}

/* delay_samples: how many past torques act within the delay (a double: it may exceed an int). */
static double delay_samples(double delay, double period)
{
    if (delay <= 0.0) return 0.0;
    double n = ceil(delay / period - DELAY_SAMPLES_TOLERANCE);
    return n > 1.0 ? n : 1.0;
}

int controller_count(int count, int more) { return count > INT_MAX - more ? INT_MAX : count + more; }

static fmi2Status build_timing(ModelInstance *m, Controller *c)
{
    static const fmi2ValueReference timing[] = {VR_sample_period, VR_sample_offset, VR_measurement_delay,
                                                VR_actuation_delay};
    const double *r = m->r;
    if (model_require_finite(m, timing, 4, "parameter", fmi2Error)) return fmi2Error;
    double period = r[VR_sample_period], d_m = r[VR_measurement_delay], d_a = r[VR_actuation_delay];
    if (fabs(period - DESIGN_TS) > SAMPLE_PERIOD_TOLERANCE * DESIGN_TS)
        return model_fail(m, fmi2Error, CONTROLLER_MESSAGE_SAMPLE_PERIOD, period, DESIGN_TS);
    if (identified_model(m, &c->model) != fmi2OK) return fmi2Error;
    char error[SAMPLE_ERROR_SIZE];
    if (!(d_m >= 0.0)) return model_fail(m, fmi2Error, CONTROLLER_MESSAGE_NEGATIVE_DELAY, "measurement_delay", d_m);
    if (model_time_beyond_bound("measurement_delay", d_m, error, sizeof error))
        return model_fail(m, fmi2Error, "%s", error);
    if (!(d_a >= 0.0)) return model_fail(m, fmi2Error, CONTROLLER_MESSAGE_NEGATIVE_DELAY, "actuation_delay", d_a);
    if (model_time_beyond_bound("actuation_delay", d_a, error, sizeof error))
        return model_fail(m, fmi2Error, "%s", error);
    double delay = d_m + d_a, samples = delay_samples(delay, period);
    if (sample_offset_problem(r[VR_sample_offset], period, error)) return model_fail(m, fmi2Error, "%s", error);
    c->clock = sample_clock(period, r[VR_sample_offset] + d_m);
    static const double designed[DESIGNED_LOOP_DELAY_COUNT] = DESIGNED_LOOP_DELAYS;
    int found = 0;
    for (int k = 0; k < DESIGNED_LOOP_DELAY_COUNT; k++) found |= fabs(delay - designed[k]) <= DESIGN_DELAY_TOLERANCE;
    if (!found) {
        char made[256] = "";
        for (int k = 0, used = 0; k < DESIGNED_LOOP_DELAY_COUNT && used < (int)sizeof made; k++)
            used += snprintf(made + used, sizeof made - (size_t)used, "%s" CONTROLLER_MESSAGE_DESIGNED_DELAY,
                             k ? ", " : "", designed[k] * 1000.0);
        return model_fail(m, fmi2Error, CONTROLLER_MESSAGE_NO_DESIGN, delay * 1000.0, made, delay);
    }
    if (samples > MAX_DELAY_SAMPLES)   /* a design for it exists, yet it spans more samples than this build has */
        return model_fail(m, fmi2Error, "a loop delay of %g s spans %.0f samples; at most %d are provided", delay,
                          samples, MAX_DELAY_SAMPLES);
    int n = (int)samples;
    c->segments = n, c->pose_checked = 0;
    for (int i = n, s = 0; i > 0; i--, s++) {   /* oldest torque first */
        double rest = delay - (double)i * period;
        c->segment_duration[s] = delay - (double)(i - 1) * period - (rest > 0.0 ? rest : 0.0);
        c->segment_index[s] = n - i;
        c->history[s][0] = c->history[s][1] = 0.0;
    }
    m->r[VR_loop_delay] = delay;
    return fmi2OK;
}

static fmi2Status build_stop(ModelInstance *m, Controller *c)
{
    static const fmi2ValueReference vrs[] = {VR_stop_deceleration, VR_hold_kp, VR_hold_kd, VR_hold_after};
    static const int open_below[] = {1, 0, 1, 0};   /* > 0, or >= 0 */
    for (int k = 0; k < 4; k++) {
        double value = m->r[vrs[k]];
        if (!(isfinite(value) && (open_below[k] ? value > 0.0 : value >= 0.0)))
            return model_fail(m, fmi2Error, open_below[k] ? CONTROLLER_MESSAGE_STOP_POSITIVE :
                              CONTROLLER_MESSAGE_STOP_NON_NEGATIVE, VARIABLE_NAMES[vrs[k]], value);
    }
    c->deceleration = m->r[VR_stop_deceleration], c->hold_kp = m->r[VR_hold_kp];
    c->hold_kd = m->r[VR_hold_kd], c->hold_after = m->r[VR_hold_after];
    c->stop_active = c->has_hold_point = 0;
    return fmi2OK;
}

fmi2Status controller_build(ModelInstance *m, Controller *c)
{
    static const fmi2ValueReference tau_max[] = {VR_tau_max};
    if (build_timing(m, c) != fmi2OK) return fmi2Error;
    if (model_require_finite(m, tau_max, 1, "parameter", fmi2Error)) return fmi2Error;
    if (!(m->r[VR_tau_max] > 0.0)) return model_fail(m, fmi2Error, CONTROLLER_MESSAGE_TAU_MAX, m->r[VR_tau_max]);
    c->tau_max = m->r[VR_tau_max];
    if (build_stop(m, c) != fmi2OK) return fmi2Error;
    c->built = 1;
    return fmi2OK;
}

static int finite_values(const double *v, int n)
{
    for (int k = 0; k < n; k++)
        if (!isfinite(v[k])) return 0;
    return 1;
}

int controller_state_problem(ModelInstance *candidate, const Controller *saved, Controller *fresh, char *error,
                             size_t size)
{
    const Controller *c = saved;
    const int *i = candidate->i;
    *fresh = (Controller){0};
    if (c->built != 1) {
        snprintf(error, size, "the controller is not built (flag %d) in a state after the initialisation", c->built);
        return 1;
    }
    if (controller_build(candidate, fresh) != fmi2OK) {
        snprintf(error, size, "%s", candidate->status->failure);
        return 1;
    }
    if (c->segments != fresh->segments) {   /* the torques the prediction reads */
        snprintf(error, size, "the delay prediction has %d torque segments; its loop delay gives %d", c->segments,
                 fresh->segments);
        return 1;
    }
    const char *field = NULL;
    if (memcmp(c->segment_duration, fresh->segment_duration, (size_t)c->segments * sizeof(double)) ||
        memcmp(c->segment_index, fresh->segment_index, (size_t)c->segments * sizeof(int)))
        field = "delay prediction's segments differ from its loop delay's";
    else if (!MODEL_SAME(c, fresh, model) || !MODEL_SAME(c, fresh, clock) || !MODEL_SAME(c, fresh, tau_max) ||
             !MODEL_SAME(c, fresh, deceleration) || !MODEL_SAME(c, fresh, hold_kp) ||
             !MODEL_SAME(c, fresh, hold_kd) || !MODEL_SAME(c, fresh, hold_after))
        field = "identified model, sample clock, torque limit or stop differ from its parameters'";
    else if (!finite_values(&c->history[0][0], 2 * c->segments))
        field = "torque history is not finite";
    else if ((c->pose_checked != 0 && c->pose_checked != 1) || (c->stop_active != 0 && c->stop_active != 1) ||
             (c->has_hold_point != 0 && c->has_hold_point != 1))
        field = "flags are not 0 or 1";
    else if (c->stop_active && !(finite_values(c->stop_start_state, 4) && isfinite(c->stop_start_time) &&
                                 fabs(c->stop_start_time) <= 2.0 * MODEL_TIME_BOUND))
        field = "controlled stop's start is not finite";
    else if (c->has_hold_point && !finite_values(c->hold_point, 2))
        field = "standstill hold point is not finite";
    else if (i[VR_sample_count] < 0 || i[VR_saturation_count] < 0 || i[VR_stopping] < STOP_NONE ||
             i[VR_stopping] > STOP_HOLDING)
        field = "counters (sample_count, saturation_count) or stop (stopping) are out of range";
    if (!field) return 0;
    snprintf(error, size, "the controller's %s", field);
    return 1;
}

/* ---- the controlled stop (ControlledStop) ----------------------------------------------- */

static double braking_time(const Controller *c)
{
    return robot_hypot(c->stop_start_state[2], c->stop_start_state[3]) / c->deceleration;
}

static void stop_point(const Controller *c, double *px, double *py)
{
    double t_b = braking_time(c);
    *px = c->stop_start_state[0] + 0.5 * c->stop_start_state[2] * t_b;
    *py = c->stop_start_state[1] + 0.5 * c->stop_start_state[3] * t_b;
}

/* ControlledStop.sample: the braking reference (x, y, vx, vy, ax, ay) at t. */
static void stop_sample(const Controller *c, double t, double ref[6])
{
    const double *s = c->stop_start_state;
    double x = s[0], y = s[1], vx = s[2], vy = s[3];
    double speed = robot_hypot(vx, vy), since = t - c->stop_start_time;
    double tau = since > 0.0 ? since : 0.0, t_b = speed / c->deceleration;
    if (tau >= t_b || speed == 0.0) {
        stop_point(c, &ref[0], &ref[1]);
        ref[2] = ref[3] = ref[4] = ref[5] = 0.0;
        return;
    }
    double ax = -c->deceleration * vx / speed, ay = -c->deceleration * vy / speed;
    ref[0] = x + vx * tau + 0.5 * ax * tau * tau, ref[1] = y + vy * tau + 0.5 * ay * tau * tau;
    ref[2] = vx + ax * tau, ref[3] = vy + ay * tau, ref[4] = ax, ref[5] = ay;
}

fmi2Status controller_preview(ModelInstance *m, Controller *c, double t, const double x[4],
                              double preview[6][PREVIEW_POINTS])
{
    if (!c->stop_active) {
        if (m->r[VR_fault_time] < 0.0) {   /* a NaN fault time (a broken fault signal) stops the robot too */
            fmi2ValueReference vrs[6 * PREVIEW_POINTS];
            for (int k = 0; k < 6 * PREVIEW_POINTS; k++) vrs[k] = (fmi2ValueReference)(VR_x_ref_0 + k);
            if (model_require_finite(m, vrs, 6 * PREVIEW_POINTS, "input", fmi2Discard)) return fmi2Discard;
            for (int q = 0; q < 6; q++)
                for (int j = 0; j < PREVIEW_POINTS; j++) preview[q][j] = m->r[VR_x_ref_0 + q * PREVIEW_POINTS + j];
            return fmi2OK;
        }
        c->stop_active = 1, c->stop_start_time = t;
        for (int k = 0; k < 4; k++) c->stop_start_state[k] = x[k];
        m->i[VR_stopping] = STOP_BRAKING, m->r[VR_stop_time] = t;
        double px, py;
        stop_point(c, &px, &py);
        model_log(m, fmi2OK, "t = %.6g s: sensor fault (detected at t = %.6g s); controlled stop at (%.4f, %.4f) m "
                  "in %.3f s", t, m->r[VR_fault_time], px, py, braking_time(c));
    }
    for (int j = 0; j < PREVIEW_POINTS; j++) {   /* ControlledStop.preview(t, Ts, PREVIEW_STEPS) */
        double sample[6];
        stop_sample(c, t + (double)j * DESIGN_TS, sample);
        for (int q = 0; q < 6; q++) preview[q][j] = sample[q];
    }
    return fmi2OK;
}

/* ---- the step (ControllerSlave.step) ---------------------------------------------------- */

fmi2Status controller_apply_torque(ModelInstance *m, Controller *c, const double x[4], double ux, double uy)
{
    double tau1, tau2;
    int rc = robot_inverse_dynamics(&c->model, x[0], x[1], x[2], x[3], ux, uy, ROBOT_ELBOWS_OUT, &tau1, &tau2);
    if (rc)
        return model_fail(m, fmi2Discard, "t = %.6g s: TCP (%.6g, %.6g) m: %s", m->status->time, x[0], x[1],
                          robot_error_text(rc));
    double limit = c->tau_max;
    int clipped = fabs(tau1) > limit || fabs(tau2) > limit;
    if (clipped) {
        tau1 = tau1 < limit ? tau1 : limit, tau1 = tau1 > -limit ? tau1 : -limit;
        tau2 = tau2 < limit ? tau2 : limit, tau2 = tau2 > -limit ? tau2 : -limit;
    }
    if (!(isfinite(tau1) && isfinite(tau2)))
        return model_fail(m, fmi2Discard, "t = %.6g s: torque command (%g, %g) is not finite", m->status->time, tau1,
                          tau2);
    m->r[VR_tau1] = tau1, m->r[VR_tau2] = tau2, m->r[VR_u_x] = ux, m->r[VR_u_y] = uy;
    m->i[VR_saturation_count] = controller_count(m->i[VR_saturation_count], clipped);
    m->r[VR_compute_time] = wall_clock_seconds() - c->started;
    return fmi2OK;
}

/* DelayPrediction.predict: the estimate carried over the loop delay (itself without delay). */
static fmi2Status predict(ModelInstance *m, Controller *c, double x[4])
{
    if (c->segments == 0) return fmi2OK;
    if (!c->pose_checked) {   /* RobotPlant's constructor */
        double serial, parallel;
        int rc = robot_check_pose(&c->model, x[0], x[1], &serial, &parallel);
        if (rc)
            return model_fail(m, fmi2Discard, "t = %.6g s: the prediction's start (%.6g, %.6g) m: %s",
                              m->status->time, x[0], x[1], rc >= ROBOT_NEAR_SERIAL_SINGULARITY ?
                              "at a singularity" : robot_error_text(rc));
        c->pose_checked = 1;
    }
    for (int s = 0; s < c->segments; s++) {
        const double *tau = c->history[c->segment_index[s]];
        int rc = robot_plant_step(&c->model, x, tau[0], tau[1], c->segment_duration[s], 1);
        if (rc)
            return model_fail(m, fmi2Discard, "t = %.6g s: the prediction over the loop delay: %s", m->status->time,
                              rc == ROBOT_STATE_NOT_FINITE ? "the state became non-finite" : robot_error_text(rc));
    }
    return fmi2OK;
}

static void record(Controller *c, double tau1, double tau2)
{
    if (c->segments == 0) return;
    for (int s = 0; s + 1 < c->segments; s++) c->history[s][0] = c->history[s + 1][0], c->history[s][1] =
        c->history[s + 1][1];
    c->history[c->segments - 1][0] = tau1, c->history[c->segments - 1][1] = tau2;
}

fmi2Status controller_step(ModelInstance *m, Controller *c, double t, double h, ControlStep law)
{
    static const fmi2ValueReference state[4] = {VR_x_hat, VR_y_hat, VR_vx_hat, VR_vy_hat};
    char error[SAMPLE_ERROR_SIZE];
    int on_instant = sample_clock_is_instant(&c->clock, t, h, error);
    if (on_instant < 0) return model_fail(m, fmi2Discard, "t = %.6g s: %s", t, error);
    if (!on_instant) return fmi2OK;
    c->started = wall_clock_seconds();
    if (model_require_finite(m, state, 4, "input", fmi2Discard)) return fmi2Discard;
    double x[4] = {m->r[VR_x_hat], m->r[VR_y_hat], m->r[VR_vx_hat], m->r[VR_vy_hat]};
    if (predict(m, c, x) != fmi2OK) return fmi2Discard;
    m->r[VR_x_pred] = x[0], m->r[VR_y_pred] = x[1], m->r[VR_vx_pred] = x[2], m->r[VR_vy_pred] = x[3];
    m->i[VR_sample_count] = controller_count(m->i[VR_sample_count], 1);
    double apply_time = m->r[VR_application_time] = t + m->r[VR_actuation_delay];
    fmi2Status status;
    /* hold_still: the standstill hold once the stop has reached it */
    if (c->stop_active && apply_time - c->stop_start_time >= braking_time(c) + c->hold_after - STOP_HOLD_TOLERANCE) {
        if (!c->has_hold_point) c->has_hold_point = 1, c->hold_point[0] = x[0], c->hold_point[1] = x[1];
        double ux = c->hold_kp * (c->hold_point[0] - x[0]) - c->hold_kd * x[2];
        double uy = c->hold_kp * (c->hold_point[1] - x[1]) - c->hold_kd * x[3];
        m->i[VR_stopping] = STOP_HOLDING;
        status = controller_apply_torque(m, c, x, ux, uy);
    } else {
        status = law(m, c, apply_time, x);
    }
    if (status != fmi2OK) return status;
    record(c, m->r[VR_tau1], m->r[VR_tau2]);
    return fmi2OK;
}
