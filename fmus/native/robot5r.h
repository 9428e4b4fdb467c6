/* The 5R parallel robot's model in C: parameters, kinematics and task-space dynamics.
 *
 * A mirror of fmus/runtime/robot/ (kinematics.py, dynamics.py, parameters.py), written
 * operation for operation in the same order, so the native FMUs agree with the Python ones
 * bit for bit: the elementary functions are the C library's in both, and robot_hypot is
 * Python's math.hypot (the C library's hypot rounds differently in about 1 case in 400).
 * The differential tests (tests/native/) hold them equal. Conventions:
 * docs/architecture.md, 'Conventions'. Every function returns 0 on success and a non-zero
 * code (ROBOT_*) on a pose the mechanism cannot take; robot_error_text() names it.
 */
#ifndef ROBOT5R_H
#define ROBOT5R_H

#include <stddef.h>

/* Geometry and inertia, in the order of RobotParameters' fields. */
typedef struct {
    double a1x, a1y, a2x, a2y;
    double L1, L2, l1, l2;
    double m_c, m_L1, m_L2, m_l1, m_l2;
    double I_L1, I_L2, I_l1, I_l2, I_c;
    double g;
} RobotParameters;

#define ROBOT_PARAMETER_COUNT 19

enum {
    ROBOT_OK = 0,
    ROBOT_AT_BASE_JOINT,       /* the TCP coincides with a base joint */
    ROBOT_OUT_OF_REACH,        /* a chain cannot reach the TCP */
    ROBOT_SERIAL_SINGULARITY,  /* det A_q = 0 */
    ROBOT_PARALLEL_SINGULARITY,/* det A_x = 0 */
    ROBOT_LOOP_NOT_CLOSED      /* forward kinematics: the distal links cannot meet */
};

/* Working mode "elbows out" (the sign of beta per chain) and assembly mode "TCP up". */
extern const int ROBOT_ELBOWS_OUT[2];
#define ROBOT_TCP_UP 1

/* The real robot and the identified model (Table 1 of the parameter set's docs). */
extern const RobotParameters ROBOT_REAL;
extern const RobotParameters ROBOT_IDENTIFIED;

/* Names of the parameters, in field order (the FMU parameter names). */
extern const char *const ROBOT_PARAMETER_NAMES[ROBOT_PARAMETER_COUNT];

/* The parameters from an array in field order. */
void robot_parameters_from_array(RobotParameters *p, const double values[ROBOT_PARAMETER_COUNT]);
/* RobotParameters' validation: 0 if every value is valid, else 1 and, in `text`, the first
 * invalid one as Python names it ("robot parameter L1 must be positive, got -1"). */
int robot_parameters_problem(const RobotParameters *p, char *text, size_t size);

const char *robot_error_text(int code);

/* sqrt(a^2 + b^2) as Python's math.hypot computes it (scaled, exact squares summed in doubled
 * precision, the square root corrected once): the same double for the same arguments. */
double robot_hypot(double a, double b);

int robot_inverse_kinematics(const RobotParameters *p, double x, double y, const int working_mode[2],
                             double *q1, double *q2);
int robot_forward_kinematics(const RobotParameters *p, double q1, double q2, int assembly_mode,
                             double *x, double *y);
int robot_joint_rates(const RobotParameters *p, double x, double y, double vx, double vy,
                      double q1, double q2, double *dq1, double *dq2);
int robot_tcp_velocity(const RobotParameters *p, double x, double y, double q1, double q2,
                       double dq1, double dq2, double *vx, double *vy);
void robot_singularity_margins(const RobotParameters *p, double x, double y, double q1, double q2,
                               double *serial, double *parallel);

/* M_c = [[m11, m12], [m12, m22]], f = N + G and J (q' = J c') at a known joint pose. */
typedef struct {
    double m11, m12, m22, f1, f2, j1x, j1y, j2x, j2y;
} GeneralizedTerms;

int robot_generalized_terms(const RobotParameters *p, double x, double y, double vx, double vy,
                            double q1, double q2, GeneralizedTerms *out);
/* c'' = M_c^-1 (J^T tau - N - G) at a known joint pose. */
int robot_forward_dynamics(const RobotParameters *p, double x, double y, double vx, double vy,
                           double tau1, double tau2, double q1, double q2, double *ax, double *ay);
/* tau = D c'' + H, the working mode's inverse kinematics first. */
int robot_inverse_dynamics(const RobotParameters *p, double x, double y, double vx, double vy,
                           double ax, double ay, const int working_mode[2], double *tau1, double *tau2);
/* D (row-major d11, d12, d21, d22) and H of tau = D c'' + H at a known joint pose. */
int robot_dynamics_matrices(const RobotParameters *p, double x, double y, double vx, double vy,
                            double q1, double q2, double D[4], double H[2]);

#endif
