/* The numerical model of the robot (robot_plant.h); a mirror of fmus/runtime/plant.py,
 * operation for operation. */
#include "robot_plant.h"

#include <math.h>

int robot_check_pose(const RobotParameters *p, double x, double y, double *serial, double *parallel)
{
    double q1, q2;
    *serial = *parallel = 0.0;
    int rc = robot_inverse_kinematics(p, x, y, ROBOT_ELBOWS_OUT, &q1, &q2);
    if (rc) return rc;
    robot_singularity_margins(p, x, y, q1, q2, serial, parallel);
    if (*serial < ROBOT_MIN_SINGULARITY_MARGIN) return ROBOT_NEAR_SERIAL_SINGULARITY;
    if (*parallel < ROBOT_MIN_SINGULARITY_MARGIN) return ROBOT_NEAR_PARALLEL_SINGULARITY;
    return ROBOT_OK;
}

int robot_plant_acceleration(const RobotParameters *p, double x, double y, double vx, double vy, double tau1,
                        double tau2, double *ax, double *ay)
{
    double q1, q2;
    int rc = robot_inverse_kinematics(p, x, y, ROBOT_ELBOWS_OUT, &q1, &q2);
    if (rc) return rc;
    return robot_forward_dynamics(p, x, y, vx, vy, tau1, tau2, q1, q2, ax, ay);
}

int robot_plant_step(const RobotParameters *p, double state[4], double tau1, double tau2, double dt, int substeps)
{
    double h = dt / (double)substeps;
    double x = state[0], y = state[1], vx = state[2], vy = state[3];
    double ax1, ay1, ax2, ay2, ax3, ay3, ax4, ay4;
    int (*const f)(const RobotParameters *, double, double, double, double, double, double, double *, double *) =
        robot_plant_acceleration;
    for (int k = 0; k < substeps; k++) {   /* classical RK4, written out as RobotPlant.step */
        int rc = f(p, x, y, vx, vy, tau1, tau2, &ax1, &ay1);
        if (rc) return rc;
        double vx2 = vx + 0.5 * h * ax1, vy2 = vy + 0.5 * h * ay1;
        if ((rc = f(p, x + 0.5 * h * vx, y + 0.5 * h * vy, vx2, vy2, tau1, tau2, &ax2, &ay2))) return rc;
        double vx3 = vx + 0.5 * h * ax2, vy3 = vy + 0.5 * h * ay2;
        if ((rc = f(p, x + 0.5 * h * vx2, y + 0.5 * h * vy2, vx3, vy3, tau1, tau2, &ax3, &ay3))) return rc;
        double vx4 = vx + h * ax3, vy4 = vy + h * ay3;
        if ((rc = f(p, x + h * vx3, y + h * vy3, vx4, vy4, tau1, tau2, &ax4, &ay4))) return rc;
        x += h / 6.0 * (vx + 2.0 * vx2 + 2.0 * vx3 + vx4);
        y += h / 6.0 * (vy + 2.0 * vy2 + 2.0 * vy3 + vy4);
        vx += h / 6.0 * (ax1 + 2.0 * ax2 + 2.0 * ax3 + ax4);
        vy += h / 6.0 * (ay1 + 2.0 * ay2 + 2.0 * ay3 + ay4);
    }
    if (!(isfinite(x) && isfinite(y) && isfinite(vx) && isfinite(vy))) return ROBOT_STATE_NOT_FINITE;
    state[0] = x, state[1] = y, state[2] = vx, state[3] = vy;
    return ROBOT_OK;
}
