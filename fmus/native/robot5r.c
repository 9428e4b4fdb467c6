/* The 5R parallel robot's model in C (see robot5r.h): a mirror of fmus/runtime/robot/. */
#include "robot5r.h"

#include <float.h>
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "runtime_data.h"

const int ROBOT_ELBOWS_OUT[2] = {1, -1};

/* The real robot, the identified model and the parameters' names, in the order of RobotParameters'
 * fields: parameters.py's REAL, IDENTIFIED and field names, in runtime_data.h (the builder writes
 * it from the Python, each value by repr: bit for bit). */
_Static_assert(ROBOT_PARAMETER_FIELDS == ROBOT_PARAMETER_COUNT, "a RobotParameters field for each parameter");

const RobotParameters ROBOT_REAL = ROBOT_REAL_VALUES;

const RobotParameters ROBOT_IDENTIFIED = ROBOT_IDENTIFIED_VALUES;

const char *const ROBOT_PARAMETER_NAMES[ROBOT_PARAMETER_COUNT] = ROBOT_PARAMETER_NAMES_VALUES;

/* Where each field is, in field order (the parameters as an array without assuming a layout). */
static const size_t FIELD_OFFSETS[ROBOT_PARAMETER_COUNT] = {
    offsetof(RobotParameters, a1x), offsetof(RobotParameters, a1y), offsetof(RobotParameters, a2x),
    offsetof(RobotParameters, a2y), offsetof(RobotParameters, L1), offsetof(RobotParameters, L2),
    offsetof(RobotParameters, l1), offsetof(RobotParameters, l2), offsetof(RobotParameters, m_c),
    offsetof(RobotParameters, m_L1), offsetof(RobotParameters, m_L2), offsetof(RobotParameters, m_l1),
    offsetof(RobotParameters, m_l2), offsetof(RobotParameters, I_L1), offsetof(RobotParameters, I_L2),
    offsetof(RobotParameters, I_l1), offsetof(RobotParameters, I_l2), offsetof(RobotParameters, I_c),
    offsetof(RobotParameters, g),
};

static double field(const RobotParameters *p, int i)
{
    double value;
    memcpy(&value, (const unsigned char *)p + FIELD_OFFSETS[i], sizeof value);
    return value;
}

void robot_parameters_from_array(RobotParameters *p, const double values[ROBOT_PARAMETER_COUNT])
{
    for (int i = 0; i < ROBOT_PARAMETER_COUNT; i++)
        memcpy((unsigned char *)p + FIELD_OFFSETS[i], &values[i], sizeof values[i]);
}

/* RobotParameters.__post_init__'s order: every field finite, then the lengths, then the inertias
 * (its messages, ROBOT_MESSAGE_*, are parameters.py's, in runtime_data.h). */
int robot_parameters_problem(const RobotParameters *p, char *text, size_t size)
{
    for (int i = 0; i < ROBOT_PARAMETER_COUNT; i++)
        if (!isfinite(field(p, i))) {
            snprintf(text, size, ROBOT_MESSAGE_NOT_FINITE, ROBOT_PARAMETER_NAMES[i], field(p, i));
            return 1;
        }
    for (int i = 4; i < 8; i++)   /* link lengths */
        if (field(p, i) <= 0.0) {
            snprintf(text, size, ROBOT_MESSAGE_NOT_POSITIVE, ROBOT_PARAMETER_NAMES[i], field(p, i));
            return 1;
        }
    for (int i = 8; i < 18; i++)   /* masses and inertias */
        if (field(p, i) < 0.0) {
            snprintf(text, size, ROBOT_MESSAGE_NEGATIVE, ROBOT_PARAMETER_NAMES[i], field(p, i));
            return 1;
        }
    return 0;
}

/* An exact product x y = hi + lo (the error of the rounded product, by a fused multiply-add). */
static void exact_product(double x, double y, double *hi, double *lo)
{
    *hi = x * y;
    *lo = fma(x, y, -*hi);
}

/* An exact sum a + b = hi + lo for |a| >= |b| (Dekker's fast two-sum). */
static void exact_sum(double a, double b, double *hi, double *lo)
{
    double s = a + b, z = s - a;
    *hi = s;
    *lo = (a - (s - z)) + (b - z);
}

double robot_hypot(double a, double b)
{
    double v[2] = {fabs(a), fabs(b)};
    double largest = v[0] > v[1] ? v[0] : v[1];
    if (isinf(v[0]) || isinf(v[1])) return INFINITY;
    if (isnan(v[0]) || isnan(v[1])) return NAN;
    if (largest == 0.0) return largest;
    int exponent;
    frexp(largest, &exponent);
    if (exponent < -1023) return DBL_MIN * robot_hypot(v[0] / DBL_MIN, v[1] / DBL_MIN);   /* subnormals */
    /* scale into [0.5, 1), sum the exact squares onto 1.0 keeping every lost bit apart, take the
     * square root and correct it by one Newton step on the same doubled-precision sum */
    double scale = ldexp(1.0, -exponent), sum = 1.0, lost_products = 0.0, lost_sums = 0.0, hi, lo;
    for (int i = 0; i < 2; i++) {
        double x = v[i] * scale, square;
        exact_product(x, x, &square, &lo);
        exact_sum(sum, square, &sum, &hi);
        lost_products += lo;
        lost_sums += hi;
    }
    double h = sqrt(sum - 1.0 + (lost_products + lost_sums)), minus_square;
    exact_product(-h, h, &minus_square, &lo);
    exact_sum(sum, minus_square, &sum, &hi);
    lost_products += lo;
    lost_sums += hi;
    double residual = sum - 1.0 + (lost_products + lost_sums);
    h += residual / (2.0 * h);
    return h / scale;
}

const char *robot_error_text(int code)
{
    switch (code) {
    case ROBOT_OK: return "no error";
    case ROBOT_AT_BASE_JOINT: return "the TCP coincides with a base joint";
    case ROBOT_OUT_OF_REACH: return "the TCP is out of reach";
    case ROBOT_SERIAL_SINGULARITY: return "serial singularity";
    case ROBOT_PARALLEL_SINGULARITY: return "parallel singularity: J is not invertible";
    case ROBOT_LOOP_NOT_CLOSED: return "the joint angles do not close the loop";
    default: return "unknown kinematics error";
    }
}

int robot_inverse_kinematics(const RobotParameters *p, double x, double y, const int working_mode[2],
                             double *q1, double *q2)
{
    const double chains[2][4] = {{p->a1x, p->a1y, p->L1, p->l1}, {p->a2x, p->a2y, p->L2, p->l2}};
    double q[2];
    for (int i = 0; i < 2; i++) {
        double ax = chains[i][0], ay = chains[i][1], L = chains[i][2], l = chains[i][3];
        double dx = x - ax, dy = y - ay;
        double d = robot_hypot(dx, dy);
        if (d == 0.0) return ROBOT_AT_BASE_JOINT;
        double cos_beta = (d * d + L * L - l * l) / (2.0 * L * d);
        if (!(-1.0 <= cos_beta && cos_beta <= 1.0)) return ROBOT_OUT_OF_REACH;
        q[i] = atan2(dy, dx) + (double)working_mode[i] * acos(cos_beta);
    }
    *q1 = q[0];
    *q2 = q[1];
    return ROBOT_OK;
}

int robot_forward_kinematics(const RobotParameters *p, double q1, double q2, int assembly_mode,
                             double *x, double *y)
{
    double b1x = p->a1x + p->L1 * cos(q1), b1y = p->a1y + p->L1 * sin(q1);
    double b2x = p->a2x + p->L2 * cos(q2), b2y = p->a2y + p->L2 * sin(q2);
    double vx = b2x - b1x, vy = b2y - b1y;
    double d = robot_hypot(vx, vy);
    if (d == 0.0 || d > p->l1 + p->l2 || d < fabs(p->l1 - p->l2)) return ROBOT_LOOP_NOT_CLOSED;
    double a = (p->l1 * p->l1 - p->l2 * p->l2 + d * d) / (2.0 * d);
    double h2 = p->l1 * p->l1 - a * a;
    double height = sqrt(h2 > 0.0 ? h2 : 0.0);
    double ux = vx / d, uy = vy / d;
    *x = b1x + a * ux - (double)assembly_mode * height * uy;
    *y = b1y + a * uy + (double)assembly_mode * height * ux;
    return ROBOT_OK;
}

typedef struct {
    double c, s, rx, ry, den;
} ChainTerms;

static void chain_terms(const RobotParameters *p, double x, double y, double q1, double q2, ChainTerms t[2])
{
    const double chains[2][4] = {{p->a1x, p->a1y, p->L1, q1}, {p->a2x, p->a2y, p->L2, q2}};
    for (int i = 0; i < 2; i++) {
        double ax = chains[i][0], ay = chains[i][1], L = chains[i][2], q = chains[i][3];
        double c = cos(q), s = sin(q);
        double rx = x - ax - L * c, ry = y - ay - L * s;
        t[i].c = c;
        t[i].s = s;
        t[i].rx = rx;
        t[i].ry = ry;
        t[i].den = L * (-rx * s + ry * c);
    }
}

int robot_joint_rates(const RobotParameters *p, double x, double y, double vx, double vy,
                      double q1, double q2, double *dq1, double *dq2)
{
    ChainTerms t[2];
    chain_terms(p, x, y, q1, q2, t);
    if (t[0].den == 0.0 || t[1].den == 0.0) return ROBOT_SERIAL_SINGULARITY;
    double j11 = t[0].rx / t[0].den, j12 = t[0].ry / t[0].den;
    double j21 = t[1].rx / t[1].den, j22 = t[1].ry / t[1].den;
    *dq1 = j11 * vx + j12 * vy;
    *dq2 = j21 * vx + j22 * vy;
    return ROBOT_OK;
}

int robot_tcp_velocity(const RobotParameters *p, double x, double y, double q1, double q2,
                       double dq1, double dq2, double *vx, double *vy)
{
    ChainTerms t[2];
    chain_terms(p, x, y, q1, q2, t);
    double det = t[0].rx * t[1].ry - t[0].ry * t[1].rx;
    if (det == 0.0) return ROBOT_PARALLEL_SINGULARITY;
    double b1 = t[0].den * dq1, b2 = t[1].den * dq2;
    *vx = (t[1].ry * b1 - t[0].ry * b2) / det;
    *vy = (-t[1].rx * b1 + t[0].rx * b2) / det;
    return ROBOT_OK;
}

void robot_singularity_margins(const RobotParameters *p, double x, double y, double q1, double q2,
                               double *serial, double *parallel)
{
    ChainTerms t[2];
    chain_terms(p, x, y, q1, q2, t);
    double s1 = fabs(t[0].den) / (p->L1 * p->l1), s2 = fabs(t[1].den) / (p->L2 * p->l2);
    *serial = s2 < s1 ? s2 : s1;
    *parallel = fabs(t[0].rx * t[1].ry - t[0].ry * t[1].rx) / (p->l1 * p->l2);
}

int robot_generalized_terms(const RobotParameters *p, double x, double y, double vx, double vy,
                            double q1, double q2, GeneralizedTerms *out)
{
    double m11 = p->m_c, m22 = p->m_c, m12 = 0.0, f1 = 0.0, f2 = p->m_c * p->g;
    const double g = p->g;
    ChainTerms t[2];
    chain_terms(p, x, y, q1, q2, t);
    const double chains[2][5] = {
        {p->L1, p->m_L1, p->I_L1, p->m_l1, p->I_l1 + p->I_c},
        {p->L2, p->m_L2, p->I_L2, p->m_l2, p->I_l2},
    };
    double jrow[2][2];
    for (int i = 0; i < 2; i++) {
        double c = t[i].c, s = t[i].s, rx = t[i].rx, ry = t[i].ry, den = t[i].den;
        double L = chains[i][0], m_L = chains[i][1], I_L = chains[i][2], m_l = chains[i][3];
        double I_rot = chains[i][4];
        if (den == 0.0) return ROBOT_SERIAL_SINGULARITY;
        double jx = rx / den, jy = ry / den;
        jrow[i][0] = jx;
        jrow[i][1] = jy;
        double dq = jx * vx + jy * vy;
        /* relative velocity of the distal link ends and the centripetal part of q'' */
        double rdx = vx + L * s * dq, rdy = vy - L * c * dq;
        double kappa = (rdx * rdx + rdy * rdy + L * (rx * c + ry * s) * dq * dq) / den;
        /* proximal link about its base joint */
        double J_L = I_L + 0.25 * m_L * L * L;
        m11 += J_L * jx * jx;
        m12 += J_L * jx * jy;
        m22 += J_L * jy * jy;
        f1 += J_L * kappa * jx + 0.5 * m_L * g * L * c * jx;
        f2 += J_L * kappa * jy + 0.5 * m_L * g * L * c * jy;
        /* distal link: centre-of-mass velocity Jv c', angular velocity jw . c' */
        double v00 = 0.5 * (1.0 - L * s * jx), v01 = -0.5 * L * s * jy;
        double v10 = 0.5 * L * c * jx, v11 = 0.5 * (1.0 + L * c * jy);
        double a0x = 0.5 * L * (-s * kappa - c * dq * dq);
        double a0y = 0.5 * L * (c * kappa - s * dq * dq);
        m11 += m_l * (v00 * v00 + v10 * v10);
        m12 += m_l * (v00 * v01 + v10 * v11);
        m22 += m_l * (v01 * v01 + v11 * v11);
        f1 += m_l * (v00 * a0x + v10 * a0y + g * v10);
        f2 += m_l * (v01 * a0x + v11 * a0y + g * v11);
        double l2 = rx * rx + ry * ry;
        double s00 = 1.0 + L * s * jx, s01 = L * s * jy;
        double s10 = -L * c * jx, s11 = 1.0 - L * c * jy;
        double wx = (-ry * s00 + rx * s10) / l2;
        double wy = (-ry * s01 + rx * s11) / l2;
        double alpha0 = L * (-ry * (s * kappa + c * dq * dq) + rx * (-c * kappa + s * dq * dq)) / l2;
        m11 += I_rot * wx * wx;
        m12 += I_rot * wx * wy;
        m22 += I_rot * wy * wy;
        f1 += I_rot * alpha0 * wx;
        f2 += I_rot * alpha0 * wy;
    }
    out->m11 = m11;
    out->m12 = m12;
    out->m22 = m22;
    out->f1 = f1;
    out->f2 = f2;
    out->j1x = jrow[0][0];
    out->j1y = jrow[0][1];
    out->j2x = jrow[1][0];
    out->j2y = jrow[1][1];
    return ROBOT_OK;
}

/* Solve J^T tau = b for tau. */
static int solve_transposed(const GeneralizedTerms *t, double b1, double b2, double *tau1, double *tau2)
{
    double det = t->j1x * t->j2y - t->j2x * t->j1y;
    if (det == 0.0) return ROBOT_PARALLEL_SINGULARITY;
    *tau1 = (t->j2y * b1 - t->j2x * b2) / det;
    *tau2 = (-t->j1y * b1 + t->j1x * b2) / det;
    return ROBOT_OK;
}

int robot_dynamics_matrices(const RobotParameters *p, double x, double y, double vx, double vy,
                            double q1, double q2, double D[4], double H[2])
{
    GeneralizedTerms t;
    int rc = robot_generalized_terms(p, x, y, vx, vy, q1, q2, &t);
    if (rc) return rc;
    if ((rc = solve_transposed(&t, t.m11, t.m12, &D[0], &D[2]))) return rc;
    if ((rc = solve_transposed(&t, t.m12, t.m22, &D[1], &D[3]))) return rc;
    return solve_transposed(&t, t.f1, t.f2, &H[0], &H[1]);
}

int robot_inverse_dynamics(const RobotParameters *p, double x, double y, double vx, double vy,
                           double ax, double ay, const int working_mode[2], double *tau1, double *tau2)
{
    double q1, q2;
    GeneralizedTerms t;
    int rc = robot_inverse_kinematics(p, x, y, working_mode, &q1, &q2);
    if (rc) return rc;
    if ((rc = robot_generalized_terms(p, x, y, vx, vy, q1, q2, &t))) return rc;
    return solve_transposed(&t, t.m11 * ax + t.m12 * ay + t.f1, t.m12 * ax + t.m22 * ay + t.f2, tau1, tau2);
}

int robot_forward_dynamics(const RobotParameters *p, double x, double y, double vx, double vy,
                           double tau1, double tau2, double q1, double q2, double *ax, double *ay)
{
    GeneralizedTerms t;
    int rc = robot_generalized_terms(p, x, y, vx, vy, q1, q2, &t);
    if (rc) return rc;
    double b1 = t.j1x * tau1 + t.j2x * tau2 - t.f1;
    double b2 = t.j1y * tau1 + t.j2y * tau2 - t.f2;
    double det = t.m11 * t.m22 - t.m12 * t.m12;
    *ax = (t.m22 * b1 - t.m12 * b2) / det;
    *ay = (-t.m12 * b1 + t.m11 * b2) / det;
    return ROBOT_OK;
}
