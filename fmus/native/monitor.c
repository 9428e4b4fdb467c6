/* The plausibility monitor of the joint encoders (monitor.h); a mirror of
 * fmus/runtime/monitor.py, operation for operation (its fault codes and messages are the
 * Python's: runtime_data.h). */
#include "monitor.h"

#include <math.h>
#include <stdio.h>

int monitor_init(PlausibilityMonitor *mon, double resolution, double jerk_bound, int enabled,
                 char error[MONITOR_ERROR_SIZE])
{
    if (!(isfinite(resolution) && resolution >= 0.0)) {
        snprintf(error, MONITOR_ERROR_SIZE, MONITOR_MESSAGE_RESOLUTION, resolution);
        return -1;
    }
    if (!(isfinite(jerk_bound) && jerk_bound > 0.0)) {
        snprintf(error, MONITOR_ERROR_SIZE, MONITOR_MESSAGE_JERK_BOUND, jerk_bound);
        return -1;
    }
    const PlausibilityMonitor fresh = {.half_resolution = 0.5 * resolution, .jerk_bound = jerk_bound,
                                       .enabled = enabled, .fault_time = -1.0};
    *mon = fresh;
    return 0;
}

/* eps = h^3 J / 12, the trapezoid rule's error bound over a step of h. */
static double allowance(const PlausibilityMonitor *mon, double h) { return pow(h, 3.0) * mon->jerk_bound / 12.0; }

static void detect(PlausibilityMonitor *mon, int code, int joint, double t)
{
    if (mon->code == FAULT_NONE) mon->code = code, mon->joint = joint, mon->fault_time = t;
}

double monitor_angle_bound(const PlausibilityMonitor *mon)
{
    double bound = 0.0;
    int any = 0;
    for (int i = 0; i < 2; i++)
        if (mon->joints[i].degraded && (!any || mon->joints[i].bound > bound)) bound = mon->joints[i].bound, any = 1;
    return bound;
}

void monitor_rate_sample(PlausibilityMonitor *mon, double t, const double rates[2])
{
    if (!mon->enabled || !mon->has_time) return;
    int bad1 = !isfinite(rates[0]), bad2 = !isfinite(rates[1]);
    if (bad1 || bad2) {
        detect(mon, FAULT_NON_FINITE, bad1 && bad2 ? 0 : bad1 ? 1 : 2, t);
        return;
    }
    double last, eps, steps[2], last_rates[2];
    if (!mon->has_partial) {
        if (!mon->joints[0].has_rate || !mon->joints[1].has_rate) return;
        last = mon->time, eps = 0.0, steps[0] = steps[1] = 0.0;
        last_rates[0] = mon->joints[0].rate, last_rates[1] = mon->joints[1].rate;
    } else {
        last = mon->partial[0], eps = mon->partial[1], steps[0] = mon->partial[2], steps[1] = mon->partial[3];
        last_rates[0] = mon->partial[4], last_rates[1] = mon->partial[5];
    }
    double h = t - last;
    if (!(h > 0.0)) return;
    for (int i = 0; i < 2; i++) steps[i] = steps[i] + 0.5 * h * (last_rates[i] + rates[i]);
    const double partial[6] = {t, eps + allowance(mon, h), steps[0], steps[1], rates[0], rates[1]};
    for (int i = 0; i < 6; i++) mon->partial[i] = partial[i];
    mon->has_partial = 1;
}

/* The rate's trapezoid since the last measurement; prior: {so far, last rate, rest} or NULL (_step). */
static double trapezoid(const JointTrack *track, double h, double rate, const double *prior)
{
    if (!prior) return 0.5 * h * (track->rate + rate);
    return prior[0] + 0.5 * prior[2] * (prior[1] + rate);
}

/* Start carrying the angle on from the last consistent interval (the reading is not finite). */
static int degrade(const PlausibilityMonitor *mon, JointTrack *track, int joint, double rate,
                   char error[MONITOR_ERROR_SIZE])
{
    if (!track->has_reading || !isfinite(track->reading)) {
        snprintf(error, MONITOR_ERROR_SIZE, MONITOR_MESSAGE_NO_READING, joint);
        return -1;
    }
    track->degraded = 1;
    if (!track->has_interval) {
        track->angle = track->reading, track->bound = mon->half_resolution;
    } else {
        track->angle = 0.5 * (track->lo + track->hi);
        track->bound = 0.5 * (track->hi - track->lo);
    }
    if (!track->has_rate) track->has_rate = 1, track->rate = rate;
    return 0;
}

static void keep(JointTrack *track, double rate, double reading)
{
    track->has_rate = 1, track->rate = rate;
    track->has_reading = 1, track->reading = reading;
}

/* One joint of a measurement: the angle and rate to estimate from in out[0..1] (_joint). */
static int check_joint(PlausibilityMonitor *mon, JointTrack *track, int joint, double t, double h, double eps,
                       double reading, double rate, const double *prior, double out[2], char error[MONITOR_ERROR_SIZE])
{
    int reading_ok = isfinite(reading), rate_ok = isfinite(rate);
    if (!(reading_ok && rate_ok)) {
        detect(mon, FAULT_NON_FINITE, joint, t);
        if (!(reading_ok || rate_ok)) {
            snprintf(error, MONITOR_ERROR_SIZE, MONITOR_MESSAGE_NOTHING_FINITE, joint, reading, rate);
            return -1;
        }
        if (!rate_ok) {   /* the reading stays, the rate from its backward difference */
            if (track->degraded) {
                snprintf(error, MONITOR_ERROR_SIZE, MONITOR_MESSAGE_RATE_AFTER_READING, joint, rate);
                return -1;
            }
            rate = !track->has_reading || h <= 0.0 ? 0.0 : (reading - track->reading) / h;
            if (!isfinite(rate)) {
                snprintf(error, MONITOR_ERROR_SIZE, MONITOR_MESSAGE_NO_DIFFERENCE, joint);
                return -1;
            }
            track->has_interval = 0;   /* no consistency to check without a rate */
            keep(track, rate, reading);
            out[0] = reading, out[1] = rate;
            return 0;
        }
        if (!track->degraded && degrade(mon, track, joint, rate, error)) return -1;
    }
    if (track->degraded) {
        double step = !track->has_rate ? 0.0 : trapezoid(track, h, rate, prior);
        track->angle += step;
        track->bound += eps;
        keep(track, rate, reading);
        out[0] = track->angle, out[1] = rate;
        return 0;
    }
    double tol = 1e-12 * (1.0 + fabs(reading));
    double half = mon->half_resolution + tol;
    if (!track->has_interval || !track->has_rate) {
        track->has_interval = 1, track->lo = reading - half, track->hi = reading + half;
        track->held = reading, track->held_steps = 0;
    } else {
        double step = trapezoid(track, h, rate, prior);
        double lo = track->lo + step - eps - tol, hi = track->hi + step + eps + tol;
        double new_lo = reading - half > lo ? reading - half : lo;   /* max(lo, ...), min(hi, ...) */
        double new_hi = reading + half < hi ? reading + half : hi;
        int unchanged = track->has_reading && reading == track->reading;
        if (unchanged) track->held = track->held + step, track->held_steps += 1;
        else track->held = reading, track->held_steps = 0;
        if (new_lo > new_hi) {   /* no angle fits both the reading and the rate: a fault */
            detect(mon, FAULT_INCONSISTENT, joint, t);
            track->degraded = 1;
            if (unchanged) {   /* a reading that stopped changing: carried on from its last change */
                track->angle = track->held;
                track->bound = half + (double)track->held_steps * (eps + tol);
            } else {   /* a reading that moved wrongly: from the interval the readings before allow */
                track->angle = 0.5 * (lo + hi), track->bound = 0.5 * (hi - lo);
            }
            keep(track, rate, reading);
            out[0] = track->angle, out[1] = rate;
            return 0;
        }
        track->lo = new_lo, track->hi = new_hi;
    }
    keep(track, rate, reading);
    out[0] = reading, out[1] = rate;
    return 0;
}

/* A lost measurement: each angle advanced with its last rate (_predict_lost). */
static void predict_lost(PlausibilityMonitor *mon, double h, double out[4])
{
    for (int i = 0; i < 2; i++) {
        JointTrack *track = &mon->joints[i];
        double rate = track->has_rate && track->rate != 0.0 ? track->rate : 0.0;   /* `track.rate or 0.0` */
        if (track->degraded) {
            track->angle += h * rate;
            out[i] = track->angle;
        } else {
            double base = !track->has_interval ? track->reading : 0.5 * (track->lo + track->hi);
            out[i] = base + h * rate;
            track->has_interval = 0;   /* consistency restarts from the next reading */
            track->has_reading = 1, track->reading = out[i];
        }
        out[2 + i] = rate;
    }
}

int monitor_update(PlausibilityMonitor *mon, double t, const double *readings, const double rates[2], double out[4],
                   char error[MONITOR_ERROR_SIZE])
{
    double h = !mon->has_time ? 0.0 : t - mon->time;
    if (h < 0.0) {
        snprintf(error, MONITOR_ERROR_SIZE, MONITOR_MESSAGE_TIME_ORDER, t, mon->time);
        return -1;
    }
    int had_partial = mon->has_partial;
    double partial[6];
    for (int i = 0; i < 6; i++) partial[i] = mon->partial[i];
    mon->has_partial = 0;
    if (!readings) {
        if (!mon->enabled || !mon->has_time) return 0;
        detect(mon, FAULT_LOST, 0, t);
        mon->has_time = 1, mon->time = t;
        predict_lost(mon, h, out);
        return 1;
    }
    if (!mon->enabled) {
        const double values[4] = {readings[0], readings[1], rates[0], rates[1]};
        for (int i = 0; i < 4; i++)
            if (!isfinite(values[i])) {
                snprintf(error, MONITOR_ERROR_SIZE, MONITOR_MESSAGE_NOT_FINITE, values[0], values[1], values[2],
                         values[3]);
                return -1;
            }
        for (int i = 0; i < 4; i++) out[i] = values[i];
        return 1;
    }
    double eps, rest = 0.0;
    if (!had_partial) {
        eps = allowance(mon, h);
    } else {   /* the composite trapezoid over the communication steps since the last measurement */
        rest = t - partial[0];
        eps = partial[1] + allowance(mon, rest);
    }
    for (int i = 0; i < 2; i++) {
        const double prior[3] = {partial[2 + i], partial[4 + i], rest};
        double joint[2];
        if (check_joint(mon, &mon->joints[i], i + 1, t, h, eps, readings[i], rates[i], had_partial ? prior : NULL,
                        joint, error))
            return -1;
        out[i] = joint[0], out[2 + i] = joint[1];
    }
    mon->has_time = 1, mon->time = t;
    return 1;
}

static int flag(int value) { return value == 0 || value == 1; }

int monitor_state_problem(const PlausibilityMonitor *mon, const PlausibilityMonitor *fresh,
                          char error[MONITOR_ERROR_SIZE])
{
    const char *field = NULL;
    if (mon->half_resolution != fresh->half_resolution || mon->jerk_bound != fresh->jerk_bound ||
        mon->enabled != fresh->enabled)
        field = "settings (resolution, jerk bound, on/off) differ from its parameters'";
    else if (mon->code < FAULT_NONE || mon->code > FAULT_LOST || mon->joint < 0 || mon->joint > 2)
        field = "latched fault (code, joint) is not one of the monitor's";
    else if (!isfinite(mon->fault_time) || !flag(mon->has_time) || !flag(mon->has_partial) ||
             (mon->has_time && !isfinite(mon->time)))
        field = "times or their flags are not finite, 0 or 1";
    for (int i = 0; i < 2 && !field; i++) {
        const JointTrack *track = &mon->joints[i];
        if (!flag(track->has_interval) || !flag(track->has_rate) || !flag(track->has_reading) ||
            !flag(track->degraded) || track->held_steps < 0 || track->held_steps > (1LL << 53))
            field = i ? "joint 2's track (flags 0 or 1, a count >= 0) is not one of the monitor's"
                      : "joint 1's track (flags 0 or 1, a count >= 0) is not one of the monitor's";
    }
    if (!field) return 0;
    snprintf(error, MONITOR_ERROR_SIZE, "the plausibility monitor's %s", field);
    return 1;
}
