/* Native TcpEstimator: the TCP state from the encoders, with the plausibility monitor and the
 * fault injection; a mirror of fmus/runtime/estimator.py, monitor.py, sensor_faults.py,
 * sampling.py and their slave, operation for operation, so that the differential test holds
 * both kinds equal bit for bit (the reasoning behind each rule is in those modules' docstrings).
 *
 * At each sample instant: the injected faults act on the readings, the encoder quantises
 * them, the monitor checks each joint's reading against its rate (a set-membership
 * observer) and carries a faulty joint on by its rate, and the identified geometry's forward
 * kinematics gives (x, y, vx, vy). Between instants the monitor takes the rates. The
 * monitor is monitor.c, the fault injection sensor_faults.c, the sample clock sampling.c;
 * this file is the estimator and the FMU. Its parameter checks' messages (ESTIMATOR_MESSAGE_*) are
 * estimator.py's and fmu_tcp_estimator.py's, in runtime_data.h (through model.h).
 */
#include <math.h>
#include <stdio.h>

#include "model.h"
#include "monitor.h"
#include "robot5r.h"
#include "sampling.h"
#include "sensor_faults.h"

#define PI 3.141592653589793

typedef struct {
    RobotParameters geometry;   /* the identified geometry the estimate believes in */
    SampleClock clock;
    PlausibilityMonitor monitor;
    MeasurementFaults faults;
    int built;   /* 1 once build() succeeded */
} Estimator;

const size_t MODEL_STATE_SIZE = sizeof(Estimator);

static Estimator *estimator_of(ModelInstance *m) { return (Estimator *)m->state; }

/* ---- the estimator (estimator.py) ------------------------------------------------------- */

/* The encoder's resolution 2 pi / counts [rad] (0 if ideal). */
static double resolution(const ModelInstance *m)
{
    int counts = m->i[VR_counts_per_revolution];
    return counts == 0 ? 0.0 : 2.0 * PI / (double)counts;
}

/* The encoder's reading of an angle (unchanged if ideal, or non-finite: left to the monitor). */
static double quantise(const ModelInstance *m, double angle)
{
    if (m->i[VR_counts_per_revolution] == 0 || !isfinite(angle)) return angle;
    double delta = resolution(m);
    return delta * nearbyint(angle / delta);   /* round half to even, as Python's round */
}

static int state_from_joints(const Estimator *e, const double joints[4], double out[4])
{
    int rc = robot_forward_kinematics(&e->geometry, joints[0], joints[1], ROBOT_TCP_UP, &out[0], &out[1]);
    if (rc) return rc;
    return robot_tcp_velocity(&e->geometry, out[0], out[1], joints[0], joints[1], joints[2], joints[3], &out[2],
                              &out[3]);
}

/* ---- the slave (fmu_tcp_estimator.py) --------------------------------------------------- */

/* _build: the estimator, the fault injection and the monitor from the parameters, into `out`. */
static fmi2Status estimator_from_parameters(ModelInstance *m, Estimator *out)
{
    static const fmi2ValueReference finite[] = {VR_a1x, VR_a1y, VR_a2x, VR_a2y, VR_L1, VR_L2, VR_l1, VR_l2,
                                                VR_sample_period, VR_sample_offset};
    const double *r = m->r;
    const int *i = m->i;
    if (model_require_finite(m, finite, sizeof finite / sizeof finite[0], "parameter", fmi2Error)) return fmi2Error;
    if (!(r[VR_sample_period] > 0.0))
        return model_fail(m, fmi2Error, SAMPLE_MESSAGE_PERIOD_POSITIVE, r[VR_sample_period]);
    char error[FAULTS_ERROR_SIZE > MONITOR_ERROR_SIZE ? FAULTS_ERROR_SIZE : MONITOR_ERROR_SIZE];
    if (sample_period_problem(r[VR_sample_period], error)) return model_fail(m, fmi2Error, "%s", error);
    if (sample_offset_problem(r[VR_sample_offset], r[VR_sample_period], error))
        return model_fail(m, fmi2Error, "%s", error);
    RobotParameters geometry = ROBOT_IDENTIFIED;   /* its geometry replaced by the parameters */
    geometry.a1x = r[VR_a1x], geometry.a1y = r[VR_a1y], geometry.a2x = r[VR_a2x], geometry.a2y = r[VR_a2y];
    geometry.L1 = r[VR_L1], geometry.L2 = r[VR_L2], geometry.l1 = r[VR_l1], geometry.l2 = r[VR_l2];
    if (robot_parameters_problem(&geometry, error, sizeof error)) return model_fail(m, fmi2Error, "%s", error);
    if (i[VR_counts_per_revolution] < 0)
        return model_fail(m, fmi2Error, ESTIMATOR_MESSAGE_COUNTS, i[VR_counts_per_revolution]);
    Estimator fresh = {.geometry = geometry, .clock = sample_clock(r[VR_sample_period], r[VR_sample_offset]),
                       .built = 1};
    if (faults_init(&fresh.faults, r[VR_fault_stuck_after], i[VR_fault_drop_every], i[VR_fault_joint],
                    r[VR_fault_jump_at], r[VR_fault_jump_size], r[VR_fault_noise_after], r[VR_fault_noise_std],
                    i[VR_fault_noise_seed], error))
        return model_fail(m, fmi2Error, "%s", error);
    if (i[VR_monitor] != 0 && i[VR_monitor] != 1)
        return model_fail(m, fmi2Error, ESTIMATOR_MESSAGE_MONITOR_SWITCH, i[VR_monitor]);
    if (monitor_init(&fresh.monitor, resolution(m), r[VR_monitor_jerk_bound], i[VR_monitor], error))
        return model_fail(m, fmi2Error, "%s", error);
    *out = fresh;
    return fmi2OK;
}

static fmi2Status build(ModelInstance *m)
{
    Estimator fresh;
    if (estimator_from_parameters(m, &fresh) != fmi2OK) return fmi2Error;
    *estimator_of(m) = fresh;
    return fmi2OK;
}

/* 0 if the estimate's four values are finite; else fails the step naming them (x_hat .. vy_hat). */
static int require_finite_estimate(ModelInstance *m, double t, const char *what, const double v[4])
{
    if (isfinite(v[0]) && isfinite(v[1]) && isfinite(v[2]) && isfinite(v[3])) return 0;
    model_fail(m, fmi2Discard, "t = %.6g s: the %s (%g, %g, %g, %g) is not finite", t, what, v[0], v[1], v[2], v[3]);
    return 1;
}

fmi2Status model_enter_initialization(ModelInstance *m)
{
    (void)m;
    return fmi2OK;
}

/* The estimate from the inputs set in initialization mode, if they give a pose (_initial_estimate). */
fmi2Status model_exit_initialization(ModelInstance *m)
{
    if (build(m) != fmi2OK) return fmi2Error;
    double *r = m->r, joints[4] = {r[VR_q1], r[VR_q2], r[VR_dq1], r[VR_dq2]}, out[4];
    for (int k = 0; k < 4; k++)
        if (!isfinite(joints[k])) return fmi2OK;
    joints[0] = quantise(m, joints[0]), joints[1] = quantise(m, joints[1]);
    if (state_from_joints(estimator_of(m), joints, out) == 0 && isfinite(out[0]) && isfinite(out[1]) &&
        isfinite(out[2]) && isfinite(out[3]))   /* a finite pose, or the outputs stay at 0 */
        r[VR_x_hat] = out[0], r[VR_y_hat] = out[1], r[VR_vx_hat] = out[2], r[VR_vy_hat] = out[3];
    return fmi2OK;
}

fmi2Status model_do_step(ModelInstance *m, double t, double h)
{
    Estimator *e = estimator_of(m);
    PlausibilityMonitor *mon = &e->monitor;
    double *r = m->r;
    const double rates[2] = {r[VR_dq1], r[VR_dq2]};
    char error[SAMPLE_ERROR_SIZE > MONITOR_ERROR_SIZE ? SAMPLE_ERROR_SIZE : MONITOR_ERROR_SIZE];
    int on_instant = sample_clock_is_instant(&e->clock, t, h, error);
    if (on_instant < 0) return model_fail(m, fmi2Discard, "t = %.6g s: %s", t, error);
    if (!on_instant) {
        monitor_rate_sample(mon, t, rates);   /* the rates between readings */
        return fmi2OK;
    }
    double readings[2] = {r[VR_q1], r[VR_q2]}, joints[4], estimate[4];
    int measured = faults_measure(&e->faults, t, readings);
    if (measured) readings[0] = quantise(m, readings[0]), readings[1] = quantise(m, readings[1]);
    int got = monitor_update(mon, t, measured ? readings : NULL, rates, joints, error);
    if (got < 0) return model_fail(m, fmi2Discard, "t = %.6g s: %s", t, error);
    if (got) {
        if (require_finite_estimate(m, t, "joint state to estimate from", joints)) return fmi2Discard;
        int rc = state_from_joints(e, joints, estimate);
        if (rc)
            return model_fail(m, fmi2Discard, "t = %.6g s: joint angles (%.6g, %.6g) rad: %s", t, joints[0],
                              joints[1], robot_error_text(rc));
        if (require_finite_estimate(m, t, "estimate", estimate)) return fmi2Discard;
        r[VR_x_hat] = estimate[0], r[VR_y_hat] = estimate[1], r[VR_vx_hat] = estimate[2], r[VR_vy_hat] = estimate[3];
    }
    if (mon->code && !m->i[VR_fault_code])
        model_log(m, fmi2OK, "t = %.6g s: sensor fault detected (code %d, joint %d)", t, mon->code, mon->joint);
    m->i[VR_fault_code] = mon->code, m->i[VR_fault_joint_detected] = mon->joint, r[VR_fault_time] = mon->fault_time;
    r[VR_fault_angle_bound] = monitor_angle_bound(mon);
    r[VR_fault_injected_time] = e->faults.has_first ? e->faults.first_fault_time : -1.0;
    return fmi2OK;
}

fmi2Status model_state_restored(ModelInstance *m)   /* the state is the whole instance */
{
    (void)m;
    return fmi2OK;
}

/* After the initialisation: the parameters' rules, the geometry and clock they give, the fault
 * injection's and the monitor's settings and a state each can be in. */
int model_state_problem(ModelInstance *candidate, const void *saved, char *error, size_t size)
{
    const Estimator *e = saved;
    Estimator fresh;
    char problem[FAULTS_ERROR_SIZE > MONITOR_ERROR_SIZE ? FAULTS_ERROR_SIZE : MONITOR_ERROR_SIZE];
    if (candidate->status->phase < PHASE_RUNNING) return 0;   /* built by the initialisation */
    if (e->built != 1)
        snprintf(error, size, "the estimator is not built (flag %d) in a state after the initialisation", e->built);
    else if (estimator_from_parameters(candidate, &fresh) != fmi2OK)
        snprintf(error, size, "%s", candidate->status->failure);
    else if (!MODEL_SAME(e, &fresh, geometry) || !MODEL_SAME(e, &fresh, clock))
        snprintf(error, size, "the estimator's geometry or sample clock differ from its parameters'");
    else if (faults_state_problem(&e->faults, &fresh.faults, problem) ||
             monitor_state_problem(&e->monitor, &fresh.monitor, problem))
        snprintf(error, size, "%s", problem);
    else
        return 0;
    return 1;
}
