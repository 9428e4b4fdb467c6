/* Fault injection on the estimator's encoders: a mirror of fmus/runtime/sensor_faults.py.
 *
 * Four faults, each from a time on: stuck, jump and noise on one joint's reading, and every
 * N-th measurement lost; OFF (-1) switches a fault off. The noise is a counter-based draw
 * (splitmix64 + Box-Muller) of the seed and the step index, the same in any host. FAULTS_OFF
 * and the messages (FAULTS_MESSAGE_*) are sensor_faults.py's, in runtime_data.h: the builder
 * writes it from the Python (fmus/builder/native_data.py) into the FMU's sources.
 */
#ifndef SENSOR_FAULTS_H
#define SENSOR_FAULTS_H

#include "runtime_data.h"
#define FAULTS_ERROR_SIZE 256

typedef struct {
    double stuck_after, jump_at, jump_size, noise_after, noise_std;
    long long noise_seed, steps;
    int drop_every, joint;
    int has_stuck, has_first;   /* has_*: the Python value is not None */
    double stuck_value, first_fault_time;
} MeasurementFaults;

/* MeasurementFaults(...): 0, or -1 with the first parameter out of range named in `error`. */
int faults_init(MeasurementFaults *f, double stuck_after, int drop_every, int joint, double jump_at,
                double jump_size, double noise_after, double noise_std, long long noise_seed,
                char error[FAULTS_ERROR_SIZE]);
/* The readings at step time t, changed in place in q[]; 0 if this step's measurement is lost.
 * Call once per step, in order. */
int faults_measure(MeasurementFaults *f, double t, double q[2]);
/* The k-th standard normal draw of the stream `seed`. */
double faults_standard_normal(long long seed, long long k);
/* A restored fault injection against `fresh` (faults_init of the same parameters): 0 if its
 * settings are fresh's and its state one it can be in (a step count >= 0, flags 0 or 1, a finite
 * first fault time); else 1 with the first field that is not in `error`. */
int faults_state_problem(const MeasurementFaults *f, const MeasurementFaults *fresh, char error[FAULTS_ERROR_SIZE]);

#endif
