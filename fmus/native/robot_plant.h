/* The numerical model of the robot: a mirror of fmus/runtime/plant.py (RobotPlant.step and
 * check_pose), shared by the Plant5R FMU and the controllers' delay prediction.
 */
#ifndef ROBOT_PLANT_H
#define ROBOT_PLANT_H

#include "robot5r.h"

/* ROBOT_MIN_SINGULARITY_MARGIN, the smallest |sin| singularity margin accepted for a pose
 * (MIN_SINGULARITY_MARGIN), ROBOT_PLANT_MAX_SUBSTEPS, the most RK4 sub-steps per step (MAX_SUBSTEPS:
 * the work of a step grows with them), and the substeps messages (PLANT_MESSAGE_*) are plant.py's,
 * in runtime_data.h: the builder writes it from the Python (fmus/builder/native_data.py). */
#include "runtime_data.h"

/* Codes of robot_check_pose and robot_plant_step beyond robot5r.h's. */
enum {
    ROBOT_NEAR_SERIAL_SINGULARITY = 100,   /* serial margin below the minimum */
    ROBOT_NEAR_PARALLEL_SINGULARITY,       /* parallel margin below the minimum */
    ROBOT_STATE_NOT_FINITE                 /* the integrated state became NaN or infinite */
};

/* check_pose: 0 if (x, y) is reachable in the working mode "elbows out" and both singularity
 * margins are at least the minimum, else the code; the margins in serial and parallel. */
int robot_check_pose(const RobotParameters *p, double x, double y, double *serial, double *parallel);

/* RobotPlant.derivative: the TCP acceleration at (x, y, vx, vy) under the held torques. */
int robot_plant_acceleration(const RobotParameters *p, double x, double y, double vx, double vy, double tau1,
                             double tau2, double *ax, double *ay);

/* RobotPlant.step: state (x, y, vx, vy) advanced by dt with the torques held, by `substeps`
 * classical RK4 steps; 0, or the code of an intermediate state out of reach (the state is
 * then unchanged) or ROBOT_STATE_NOT_FINITE. */
int robot_plant_step(const RobotParameters *p, double state[4], double tau1, double tau2, double dt, int substeps);

#endif
