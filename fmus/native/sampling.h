/* Sample instants of a sampled-data block: a mirror of fmus/runtime/sampling.py.
 *
 * The block computes at t = offset + k period and holds its outputs in between; a step
 * that would pass an instant without stopping on it is refused.
 */
#ifndef SAMPLING_H
#define SAMPLING_H

/* SAMPLE_RELATIVE_TOLERANCE (times closer than this fraction of the period to an instant are on
 * it), SAMPLE_MIN_PERIOD and the messages (SAMPLE_MESSAGE_*) are sampling.py's, in runtime_data.h:
 * the builder writes it from the Python (fmus/builder/native_data.py) into the FMU's sources. */
#include "runtime_data.h"

typedef struct {
    double period, offset, tolerance;
} SampleClock;

/* SampleClock(period, offset) (both checked by the caller: period > 0, offset >= 0). */
SampleClock sample_clock(double period, double offset);
#define SAMPLE_ERROR_SIZE 256

/* The shortest sample period is SAMPLE_MIN_PERIOD (MIN_SAMPLE_PERIOD): with times within
 * MODEL_TIME_BOUND the instant count (t - offset) / period stays far within a long long. */

/* SampleClock's period check: 0 if the period is in [SAMPLE_MIN_PERIOD, MODEL_TIME_BOUND] (model.h),
 * else 1 with the problem in `error`. */
int sample_period_problem(double period, char error[SAMPLE_ERROR_SIZE]);

/* first_sample: 0 if 0 <= offset < period, else 1 with the problem in `error` (the sample_offset
 * parameter of the estimator and the controllers). */
int sample_offset_problem(double offset, double period, char error[SAMPLE_ERROR_SIZE]);

/* SampleClock.is_instant: 1 if the step [t, t + step] starts on an instant, 0 between two,
 * -1 if it would pass an instant strictly inside it (the step and the instant named in `error`). */
int sample_clock_is_instant(const SampleClock *clock, double t, double step, char error[SAMPLE_ERROR_SIZE]);

#endif
