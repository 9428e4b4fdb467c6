/* Native Plant5R: the real 5R robot, a mirror of fmus/runtime/plant.py and its slave.
 *
 * Co-Simulation: the TCP state (x, y, vx, vy) integrated over each communication step by the
 * classical RK4 on `substeps` sub-intervals with the torques held (robot_plant.c, a mirror
 * of RobotPlant.step). Model Exchange: the same state as continuous states, the
 * derivatives (vx, vy, ax, ay) for the importing tool's integrator. The substeps' and the
 * singularity's messages (PLANT_MESSAGE_*) are plant.py's, in runtime_data.h (through model.h).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model.h"
#include "robot5r.h"
#include "robot_plant.h"

typedef struct {
    RobotParameters params;
    double x, y, vx, vy;
    int substeps;
    int built;   /* 1 once build() succeeded: params and substeps are the parameters' */
} Plant;

const size_t MODEL_STATE_SIZE = sizeof(Plant);

static Plant *plant_of(ModelInstance *m) { return (Plant *)m->state; }

/* The FMU parameters a1x .. g, in RobotParameters' field order. */
static const fmi2ValueReference PARAMETER_VRS[ROBOT_PARAMETER_COUNT] = {
    VR_a1x, VR_a1y, VR_a2x, VR_a2y, VR_L1, VR_L2, VR_l1, VR_l2, VR_m_c, VR_m_L1, VR_m_L2, VR_m_l1, VR_m_l2,
    VR_I_L1, VR_I_L2, VR_I_l1, VR_I_l2, VR_I_c, VR_g,
};

static fmi2Status publish(ModelInstance *m)
{
    Plant *p = plant_of(m);
    double q1, q2, dq1, dq2;
    int rc = robot_inverse_kinematics(&p->params, p->x, p->y, ROBOT_ELBOWS_OUT, &q1, &q2);
    if (!rc) rc = robot_joint_rates(&p->params, p->x, p->y, p->vx, p->vy, q1, q2, &dq1, &dq2);
    if (rc)
        return model_fail(m, fmi2Discard, "t = %.6g s: TCP (%.6g, %.6g) m: %s", m->status->time, p->x, p->y,
                          robot_error_text(rc));
    m->r[VR_x] = p->x;
    m->r[VR_y] = p->y;
    m->r[VR_vx] = p->vx;
    m->r[VR_vy] = p->vy;
    m->r[VR_q1] = q1;
    m->r[VR_q2] = q2;
    m->r[VR_dq1] = dq1;
    m->r[VR_dq2] = dq2;
    return fmi2OK;
}

/* RobotPlant(params, x0, y0, substeps) with check_pose into `fresh`: the plant at rest at (x0, y0). */
static fmi2Status plant_from_parameters(ModelInstance *m, Plant *fresh)
{
    static const fmi2ValueReference start[2] = {VR_x0, VR_y0};
    Plant p = {.built = 1};
    double values[ROBOT_PARAMETER_COUNT];
    if (model_require_finite(m, start, 2, "parameter", fmi2Error)) return fmi2Error;
    for (int k = 0; k < ROBOT_PARAMETER_COUNT; k++) values[k] = m->r[PARAMETER_VRS[k]];
    robot_parameters_from_array(&p.params, values);
    char problem[256];
    if (robot_parameters_problem(&p.params, problem, sizeof problem)) return model_fail(m, fmi2Error, "%s", problem);
    if (m->i[VR_substeps] < 1)
        return model_fail(m, fmi2Error, PLANT_MESSAGE_SUBSTEPS_LOW, m->i[VR_substeps]);
    if (m->i[VR_substeps] > ROBOT_PLANT_MAX_SUBSTEPS)
        return model_fail(m, fmi2Error, PLANT_MESSAGE_SUBSTEPS_HIGH, m->i[VR_substeps], ROBOT_PLANT_MAX_SUBSTEPS);
    double x0 = m->r[VR_x0], y0 = m->r[VR_y0], serial, parallel;
    int rc = robot_check_pose(&p.params, x0, y0, &serial, &parallel);
    if (rc == ROBOT_NEAR_SERIAL_SINGULARITY || rc == ROBOT_NEAR_PARALLEL_SINGULARITY)
        return model_fail(m, fmi2Error, PLANT_MESSAGE_SINGULARITY, x0, y0,
                          rc == ROBOT_NEAR_SERIAL_SINGULARITY ? "serial" : "parallel",
                          rc == ROBOT_NEAR_SERIAL_SINGULARITY ? serial : parallel, ROBOT_MIN_SINGULARITY_MARGIN);
    if (rc) return model_fail(m, fmi2Error, "TCP (%.6g, %.6g) m: %s", x0, y0, robot_error_text(rc));
    p.substeps = m->i[VR_substeps];
    p.x = x0;
    p.y = y0;
    p.vx = 0.0;
    p.vy = 0.0;
    *fresh = p;
    return fmi2OK;
}

static fmi2Status build(ModelInstance *m)
{
    Plant fresh;
    if (plant_from_parameters(m, &fresh) != fmi2OK) return fmi2Error;
    *plant_of(m) = fresh;
    fmi2Status status = publish(m);
    return status == fmi2OK ? fmi2OK : fmi2Error;
}

fmi2Status model_enter_initialization(ModelInstance *m) { return build(m); }
fmi2Status model_exit_initialization(ModelInstance *m) { return build(m); }

fmi2Status model_do_step(ModelInstance *m, double t, double dt)
{
    static const fmi2ValueReference torques[2] = {VR_tau1, VR_tau2};
    Plant *p = plant_of(m);
    if (model_require_finite(m, torques, 2, "input", fmi2Discard)) return fmi2Discard;
    double state[4] = {p->x, p->y, p->vx, p->vy};
    int rc = robot_plant_step(&p->params, state, m->r[VR_tau1], m->r[VR_tau2], dt, p->substeps);
    if (rc == ROBOT_STATE_NOT_FINITE)
        return model_fail(m, fmi2Discard, "t = %.6g s: the plant state became non-finite", t);
    if (rc)
        return model_fail(m, fmi2Discard, "t = %.6g s: an intermediate state is out of reach (%s)", t,
                          robot_error_text(rc));
    p->x = state[0], p->y = state[1], p->vx = state[2], p->vy = state[3];
    return publish(m);
}

/* ---- Model Exchange: states (x, y, vx, vy), derivatives (vx, vy, ax, ay) ------------------ */

void model_get_continuous_states(ModelInstance *m, double *xs)
{
    Plant *p = plant_of(m);
    xs[0] = p->x;
    xs[1] = p->y;
    xs[2] = p->vx;
    xs[3] = p->vy;
}

void model_set_continuous_states(ModelInstance *m, const double *xs)
{
    Plant *p = plant_of(m);
    p->x = xs[0];
    p->y = xs[1];
    p->vx = xs[2];
    p->vy = xs[3];
}

fmi2Status model_get_derivatives(ModelInstance *m, double *dx)
{
    Plant *p = plant_of(m);
    double ax, ay;
    if (!(isfinite(m->r[VR_tau1]) && isfinite(m->r[VR_tau2])))
        return model_fail(m, fmi2Error, "t = %.6g s: input torques (%g, %g) N.m are not finite", m->status->time,
                          m->r[VR_tau1], m->r[VR_tau2]);
    int rc = robot_plant_acceleration(&p->params, p->x, p->y, p->vx, p->vy, m->r[VR_tau1], m->r[VR_tau2], &ax,
                                      &ay);
    if (rc)
        return model_fail(m, fmi2Error, "t = %.6g s: TCP (%.6g, %.6g) m: %s", m->status->time, p->x, p->y,
                          robot_error_text(rc));
    if (!(isfinite(ax) && isfinite(ay)))   /* a finite state far out of range (set, or restored) */
        return model_fail(m, fmi2Error, "t = %.6g s: the TCP acceleration (%g, %g) m/s2 is not finite at the state "
                          "(%g, %g, %g, %g)", m->status->time, ax, ay, p->x, p->y, p->vx, p->vy);
    dx[0] = m->r[VR_der_x] = p->vx;
    dx[1] = m->r[VR_der_y] = p->vy;
    dx[2] = m->r[VR_der_vx] = ax;
    dx[3] = m->r[VR_der_vy] = ay;
    return fmi2OK;
}

fmi2Status model_update_outputs(ModelInstance *m)
{
    double dx[4];
    fmi2Status status = publish(m);
    if (status != fmi2OK) return fmi2Error;
    return model_get_derivatives(m, dx);
}

fmi2Status model_state_restored(ModelInstance *m)   /* the state is the whole instance */
{
    (void)m;
    return fmi2OK;
}

/* After the initialisation the plant is built: its parameters' model and a finite state. */
int model_state_problem(ModelInstance *candidate, const void *saved, char *error, size_t size)
{
    const Plant *p = saved;
    Plant fresh;
    if (candidate->status->phase < PHASE_RUNNING) return 0;   /* built afresh by the initialisation */
    if (p->built != 1) {
        snprintf(error, size, "the plant is not built (flag %d) in a state after the initialisation", p->built);
        return 1;
    }
    if (plant_from_parameters(candidate, &fresh) != fmi2OK) {
        snprintf(error, size, "%s", candidate->status->failure);
        return 1;
    }
    if (!MODEL_SAME(p, &fresh, params) || !MODEL_SAME(p, &fresh, substeps))
        snprintf(error, size, "the plant's robot model or its substeps (%d) differ from its parameters'", p->substeps);
    else if (!(isfinite(p->x) && isfinite(p->y) && isfinite(p->vx) && isfinite(p->vy)))
        snprintf(error, size, "the plant's state (%g, %g, %g, %g) is not finite", p->x, p->y, p->vx, p->vy);
    else
        return 0;
    return 1;
}
