/* Native Plant5R: the real 5R robot, a mirror of fmus/runtime/plant.py and its slave.
 *
 * Co-Simulation: the TCP state (x, y, vx, vy) integrated over each communication step by the
 * classical RK4 on `substeps` sub-intervals with the torques held, written operation for
 * operation as RobotPlant.step. Model Exchange: the same state as continuous states, the
 * derivatives (vx, vy, ax, ay) for the importing tool's integrator.
 */
#include <math.h>
#include <string.h>

#include "model.h"
#include "robot5r.h"

/* Smallest |sin| singularity margin accepted for an initial pose (plant.py). */
#define MIN_SINGULARITY_MARGIN 1e-3

typedef struct {
    RobotParameters params;
    double x, y, vx, vy;
    int substeps;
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

/* RobotPlant(params, x0, y0, substeps) with check_pose: the plant at rest at (x0, y0). */
static fmi2Status build(ModelInstance *m)
{
    static const fmi2ValueReference start[2] = {VR_x0, VR_y0};
    Plant *p = plant_of(m);
    double values[ROBOT_PARAMETER_COUNT];
    if (model_require_finite(m, start, 2, "parameter", fmi2Error)) return fmi2Error;
    for (int k = 0; k < ROBOT_PARAMETER_COUNT; k++) values[k] = m->r[PARAMETER_VRS[k]];
    robot_parameters_from_array(&p->params, values);
    int bad = robot_check_parameters(&p->params);
    if (bad >= 0)
        return model_fail(m, fmi2Error, "robot parameter %s must be %s, got %g", ROBOT_PARAMETER_NAMES[bad],
                          !isfinite(values[bad]) ? "a finite number" : bad < 8 ? "positive" : "non-negative",
                          values[bad]);
    if (m->i[VR_substeps] < 1)
        return model_fail(m, fmi2Error, "substeps must be at least 1, got %d", m->i[VR_substeps]);
    double x0 = m->r[VR_x0], y0 = m->r[VR_y0], q1, q2, serial, parallel;
    int rc = robot_inverse_kinematics(&p->params, x0, y0, ROBOT_ELBOWS_OUT, &q1, &q2);
    if (rc) return model_fail(m, fmi2Error, "TCP (%.6g, %.6g) m: %s", x0, y0, robot_error_text(rc));
    robot_singularity_margins(&p->params, x0, y0, q1, q2, &serial, &parallel);
    if (serial < MIN_SINGULARITY_MARGIN)
        return model_fail(m, fmi2Error, "TCP (%.6g, %.6g) m is at a serial singularity (margin %.3g < %g)", x0, y0,
                          serial, MIN_SINGULARITY_MARGIN);
    if (parallel < MIN_SINGULARITY_MARGIN)
        return model_fail(m, fmi2Error, "TCP (%.6g, %.6g) m is at a parallel singularity (margin %.3g < %g)", x0,
                          y0, parallel, MIN_SINGULARITY_MARGIN);
    p->substeps = m->i[VR_substeps];
    p->x = x0;
    p->y = y0;
    p->vx = 0.0;
    p->vy = 0.0;
    fmi2Status status = publish(m);
    return status == fmi2OK ? fmi2OK : fmi2Error;
}

fmi2Status model_enter_initialization(ModelInstance *m) { return build(m); }
fmi2Status model_exit_initialization(ModelInstance *m) { return build(m); }

/* The TCP acceleration at (x, y, vx, vy) under the held torques (RobotPlant.derivative). */
static int acceleration(const Plant *p, double x, double y, double vx, double vy, double tau1, double tau2,
                        double *ax, double *ay)
{
    double q1, q2;
    int rc = robot_inverse_kinematics(&p->params, x, y, ROBOT_ELBOWS_OUT, &q1, &q2);
    if (rc) return rc;
    return robot_forward_dynamics(&p->params, x, y, vx, vy, tau1, tau2, q1, q2, ax, ay);
}

fmi2Status model_do_step(ModelInstance *m, double t, double dt)
{
    static const fmi2ValueReference torques[2] = {VR_tau1, VR_tau2};
    Plant *p = plant_of(m);
    if (model_require_finite(m, torques, 2, "input", fmi2Discard)) return fmi2Discard;
    double tau1 = m->r[VR_tau1], tau2 = m->r[VR_tau2];
    double h = dt / (double)p->substeps;
    double x = p->x, y = p->y, vx = p->vx, vy = p->vy;
    double ax1, ay1, ax2, ay2, ax3, ay3, ax4, ay4;
    for (int k = 0; k < p->substeps; k++) {   /* classical RK4, as RobotPlant.step */
        int rc = acceleration(p, x, y, vx, vy, tau1, tau2, &ax1, &ay1);
        double vx2 = vx + 0.5 * h * ax1, vy2 = vy + 0.5 * h * ay1;
        if (!rc) rc = acceleration(p, x + 0.5 * h * vx, y + 0.5 * h * vy, vx2, vy2, tau1, tau2, &ax2, &ay2);
        double vx3 = vx + 0.5 * h * ax2, vy3 = vy + 0.5 * h * ay2;
        if (!rc) rc = acceleration(p, x + 0.5 * h * vx2, y + 0.5 * h * vy2, vx3, vy3, tau1, tau2, &ax3, &ay3);
        double vx4 = vx + h * ax3, vy4 = vy + h * ay3;
        if (!rc) rc = acceleration(p, x + h * vx3, y + h * vy3, vx4, vy4, tau1, tau2, &ax4, &ay4);
        if (rc)
            return model_fail(m, fmi2Discard, "t = %.6g s: an intermediate state is out of reach (%s)", t,
                              robot_error_text(rc));
        x += h / 6.0 * (vx + 2.0 * vx2 + 2.0 * vx3 + vx4);
        y += h / 6.0 * (vy + 2.0 * vy2 + 2.0 * vy3 + vy4);
        vx += h / 6.0 * (ax1 + 2.0 * ax2 + 2.0 * ax3 + ax4);
        vy += h / 6.0 * (ay1 + 2.0 * ay2 + 2.0 * ay3 + ay4);
    }
    if (!(isfinite(x) && isfinite(y) && isfinite(vx) && isfinite(vy)))
        return model_fail(m, fmi2Discard, "t = %.6g s: the plant state became non-finite", t);
    p->x = x;
    p->y = y;
    p->vx = vx;
    p->vy = vy;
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
    int rc = acceleration(p, p->x, p->y, p->vx, p->vy, m->r[VR_tau1], m->r[VR_tau2], &ax, &ay);
    if (rc)
        return model_fail(m, fmi2Error, "t = %.6g s: TCP (%.6g, %.6g) m: %s", m->status->time, p->x, p->y,
                          robot_error_text(rc));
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
