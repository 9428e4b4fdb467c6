/* Sample instants of a sampled-data block (sampling.h); a mirror of fmus/runtime/sampling.py. */
#include "sampling.h"

#include <math.h>
#include <stdio.h>

#include "model.h"

SampleClock sample_clock(double period, double offset)
{
    const SampleClock clock = {period, offset, SAMPLE_RELATIVE_TOLERANCE * period};
    return clock;
}

int sample_period_problem(double period, char error[SAMPLE_ERROR_SIZE])
{
    if (period >= SAMPLE_MIN_PERIOD && period <= MODEL_TIME_BOUND) return 0;
    snprintf(error, SAMPLE_ERROR_SIZE, SAMPLE_MESSAGE_PERIOD_RANGE, period, SAMPLE_MIN_PERIOD, MODEL_TIME_BOUND);
    return 1;
}

int sample_offset_problem(double offset, double period, char error[SAMPLE_ERROR_SIZE])
{
    if (offset >= 0.0 && offset < period) return 0;
    snprintf(error, SAMPLE_ERROR_SIZE, SAMPLE_MESSAGE_OFFSET, offset, period);
    return 1;
}

int sample_clock_is_instant(const SampleClock *clock, double t, double step, char error[SAMPLE_ERROR_SIZE])
{
    int on_instant = 0;
    long long k_next = 0;
    if (!(t < clock->offset - clock->tolerance)) {
        double k = nearbyint((t - clock->offset) / clock->period);   /* round half to even, as Python's round */
        on_instant = fabs(t - (clock->offset + k * clock->period)) <= clock->tolerance;
        k_next = on_instant ? (long long)k + 1 : (long long)floor((t - clock->offset) / clock->period) + 1;
    }
    double instant = clock->offset + (double)k_next * clock->period;
    if (instant < t + step - clock->tolerance) {
        snprintf(error, SAMPLE_ERROR_SIZE, SAMPLE_MESSAGE_PASSED_INSTANT, step, t, instant, clock->period,
                 clock->offset);
        return -1;
    }
    return on_instant;
}
