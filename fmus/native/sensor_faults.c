/* Fault injection on the estimator's encoders (sensor_faults.h); a mirror of
 * fmus/runtime/sensor_faults.py, operation for operation (its messages, FAULTS_OFF and
 * FAULTS_ON_TOLERANCE are the Python's: runtime_data.h). */
#include "sensor_faults.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#define PI 3.141592653589793

static uint64_t splitmix64(uint64_t x)
{
    x += 0x9E3779B97F4A7C15ULL;
    x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
    x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
    return x ^ (x >> 31);
}

double faults_standard_normal(long long seed, long long k)
{
    uint64_t a = splitmix64((uint64_t)seed * 0x100000001B3ULL + 2ULL * (uint64_t)k);
    uint64_t b = splitmix64(a ^ (2ULL * (uint64_t)k + 1ULL));
    double u1 = (double)((a >> 11) + 1) / 9007199254740992.0;   /* (0, 1] */
    double u2 = (double)(b >> 11) / 9007199254740992.0;         /* [0, 1) */
    return sqrt(-2.0 * log(u1)) * cos(2.0 * PI * u2);
}

static int check_time(const char *name, double value, char error[FAULTS_ERROR_SIZE])
{
    if (!isfinite(value) || (value < 0.0 && value != FAULTS_OFF)) {
        snprintf(error, FAULTS_ERROR_SIZE, FAULTS_MESSAGE_TIME, name, value);
        return -1;
    }
    return 0;
}

int faults_init(MeasurementFaults *f, double stuck_after, int drop_every, int joint, double jump_at,
                double jump_size, double noise_after, double noise_std, long long noise_seed,
                char error[FAULTS_ERROR_SIZE])
{
    if (check_time("stuck_after", stuck_after, error) || check_time("jump_at", jump_at, error) ||
        check_time("noise_after", noise_after, error))
        return -1;
    if (drop_every < 0 || drop_every == 1) {
        snprintf(error, FAULTS_ERROR_SIZE, FAULTS_MESSAGE_DROP_EVERY, drop_every);
        return -1;
    }
    if (joint != 1 && joint != 2) {
        snprintf(error, FAULTS_ERROR_SIZE, FAULTS_MESSAGE_JOINT, joint);
        return -1;
    }
    if (!(isfinite(jump_size) && jump_size != 0.0)) {
        snprintf(error, FAULTS_ERROR_SIZE, FAULTS_MESSAGE_JUMP_SIZE, jump_size);
        return -1;
    }
    if (!(isfinite(noise_std) && noise_std > 0.0)) {
        snprintf(error, FAULTS_ERROR_SIZE, FAULTS_MESSAGE_NOISE_STD, noise_std);
        return -1;
    }
    const MeasurementFaults fresh = {
        .stuck_after = stuck_after, .jump_at = jump_at, .jump_size = jump_size, .noise_after = noise_after,
        .noise_std = noise_std, .noise_seed = noise_seed, .drop_every = drop_every, .joint = joint};
    *f = fresh;
    return 0;
}

static int fault_on(double start, double t)
{
    return start >= 0.0 && t >= start - FAULTS_ON_TOLERANCE * (start > 1.0 ? start : 1.0);
}

static void acted_at(MeasurementFaults *f, double t)
{
    if (!f->has_first) f->has_first = 1, f->first_fault_time = t;
}

int faults_measure(MeasurementFaults *f, double t, double q[2])
{
    long long k = f->steps++;
    if (f->drop_every && k > 0 && k % f->drop_every == 0) {
        acted_at(f, t);
        return 0;
    }
    int j = f->joint - 1, acted = 0;
    double reading = q[j];
    if (fault_on(f->jump_at, t)) reading = reading + f->jump_size, acted = 1;
    if (fault_on(f->noise_after, t))
        reading = reading + f->noise_std * faults_standard_normal(f->noise_seed, k), acted = 1;
    if (fault_on(f->stuck_after, t)) {
        if (!f->has_stuck) f->has_stuck = 1, f->stuck_value = reading;
        reading = f->stuck_value, acted = 1;
    }
    if (acted) {
        acted_at(f, t);
        q[j] = reading;
    }
    return 1;
}

int faults_state_problem(const MeasurementFaults *f, const MeasurementFaults *fresh, char error[FAULTS_ERROR_SIZE])
{
    if (f->joint != fresh->joint) {   /* the index of the reading it acts on */
        snprintf(error, FAULTS_ERROR_SIZE, "the fault injection's joint %d differs from its parameter fault_joint = %d",
                 f->joint, fresh->joint);
        return 1;
    }
    const char *field = NULL;
    if (f->drop_every != fresh->drop_every || f->noise_seed != fresh->noise_seed ||
        memcmp(&f->stuck_after, &fresh->stuck_after, 5 * sizeof(double)) != 0)   /* stuck_after .. noise_std */
        field = "settings (times, sizes, seed, drop period) differ from its parameters'";
    else if (f->steps < 0 || f->steps > (1LL << 53))
        field = "step count is negative or beyond 2^53";
    else if ((f->has_stuck != 0 && f->has_stuck != 1) || (f->has_first != 0 && f->has_first != 1) ||
             (f->has_first && !isfinite(f->first_fault_time)))
        field = "flags are not 0 or 1, or its first fault time is not finite";
    if (!field) return 0;
    snprintf(error, FAULTS_ERROR_SIZE, "the fault injection's %s", field);
    return 1;
}
