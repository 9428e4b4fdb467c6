/* The plausibility monitor of the joint encoders against the drives' rate signals: a mirror
 * of fmus/runtime/monitor.py (its docstring gives the hypotheses H1-H3 and the reasoning).
 *
 * Each joint's reading is checked against the trapezoid of its rates: the true angle lies in
 * (the previous interval + the trapezoid +- eps) and within the reading +- delta/2; an empty
 * intersection is a fault. A faulty joint's angle is then carried on by its rate. The first
 * fault is latched (code, joint, time). The fault codes (FAULT_*) and the messages
 * (MONITOR_MESSAGE_*) are monitor.py's, in runtime_data.h: the builder writes it from the
 * Python (fmus/builder/native_data.py) into the FMU's sources.
 */
#ifndef MONITOR_H
#define MONITOR_H

#include "runtime_data.h"

#define MONITOR_ERROR_SIZE 256

typedef struct {   /* _JointTrack; has_*: the Python value is not None */
    int has_interval, has_rate, has_reading, degraded;
    double lo, hi, rate, reading, angle, bound, held;
    long long held_steps;
} JointTrack;

typedef struct {
    double half_resolution, jerk_bound;
    int enabled;
    int code, joint;   /* the latched fault */
    double fault_time;
    int has_time, has_partial;
    double time, partial[6];   /* the rates since the last measurement: [time, eps, step 1, step 2, rate 1, rate 2] */
    JointTrack joints[2];
} PlausibilityMonitor;

/* PlausibilityMonitor(resolution, jerk_bound, enabled): 0, or -1 with the reason in `error`. */
int monitor_init(PlausibilityMonitor *mon, double resolution, double jerk_bound, int enabled,
                 char error[MONITOR_ERROR_SIZE]);
/* The rate signals of a communication point between two measurements (rate_sample). */
void monitor_rate_sample(PlausibilityMonitor *mon, double t, const double rates[2]);
/* One measurement (`readings` NULL: lost): 1 and (q1, q2, dq1, dq2) to estimate from in out[],
 * 0 to hold the previous estimate, -1 with the reason in `error` (update). */
int monitor_update(PlausibilityMonitor *mon, double t, const double *readings, const double rates[2], double out[4],
                   char error[MONITOR_ERROR_SIZE]);
/* Bound of the error of the degraded angles [rad] (0 while none is degraded). */
double monitor_angle_bound(const PlausibilityMonitor *mon);
/* A restored monitor against `fresh` (monitor_init of the same parameters): 0 if its settings are
 * fresh's and its state is one the monitor can be in (flags 0 or 1, a fault code and joint of the
 * enum, finite times, counts >= 0); else 1 with the first field that is not in `error`. */
int monitor_state_problem(const PlausibilityMonitor *mon, const PlausibilityMonitor *fresh,
                          char error[MONITOR_ERROR_SIZE]);

#endif
