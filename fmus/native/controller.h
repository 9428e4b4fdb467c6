/* What every native controller shares: a mirror of fmus/runtime/fmi/controller_slave.py with the
 * delay prediction (fmus/runtime/control/delay.py), the controlled stop (control/stop.py) and the
 * feedback linearisation (control/linearisation.py).
 *
 * A controller computes at measurement_delay + k sample_period and holds its outputs in
 * between; at a sample instant it carries the estimate over the loop delay with the torques
 * it already sent (the identified model, the plant's RK4), stops the robot on a sensor fault
 * (a braking reference, then a standstill hold), and feedback-linearises its virtual input
 * into torques clipped at tau_max. The control law itself is the model file's (ctc.c).
 * Compiled into each controller FMU with that FMU's variables.h (the shared variable names).
 */
#ifndef CONTROLLER_H
#define CONTROLLER_H

#include "model.h"
#include "robot5r.h"
#include "sampling.h"

/* The reference preview's points: now and PREVIEW_STEPS = 3 steps of Ts ahead. */
#define PREVIEW_POINTS 4
/* Torques a loop delay may span (delays up to the sample period are designed). */
#define MAX_DELAY_SAMPLES 4

enum { STOP_NONE, STOP_BRAKING, STOP_HOLDING };

typedef struct {
    RobotParameters model;   /* the identified model */
    SampleClock clock;
    double tau_max;
    /* DelayPrediction: the segments of the delay, oldest torque first, and the torques sent */
    int segments, pose_checked;
    double segment_duration[MAX_DELAY_SAMPLES], history[MAX_DELAY_SAMPLES][2];
    int segment_index[MAX_DELAY_SAMPLES];
    /* ControlledStop */
    double deceleration, hold_kp, hold_kd, hold_after;
    int stop_active, has_hold_point;
    double stop_start_time, stop_start_state[4], hold_point[2];
    double started;   /* the monotonic clock at the start of this sample's computation (compute_time) */
    int built;        /* 1 once controller_build succeeded */
} Controller;

/* The law's step at the application instant on the predicted state x (ControllerSlave.control_step). */
typedef fmi2Status (*ControlStep)(ModelInstance *m, Controller *c, double apply_time, const double x[4]);

/* build_timing, build_linearisation and build_stop from the parameters (fmi2Error, naming the
 * first that is out of range). */
fmi2Status controller_build(ModelInstance *m, Controller *c);
/* ControllerSlave.step: on a sample instant predict, hold still or call `law`, record the torque. */
fmi2Status controller_step(ModelInstance *m, Controller *c, double t, double h, ControlStep law);
/* reference_preview: rows x, y, vx, vy, ax, ay at t, t + Ts, .. (the preview input's, or the
 * braking reference once a sensor fault is reported, which starts the stop). */
fmi2Status controller_preview(ModelInstance *m, Controller *c, double t, const double x[4],
                              double preview[6][PREVIEW_POINTS]);
/* apply_torque: (ux, uy) feedback-linearised at x, clipped, published with the diagnostics. */
fmi2Status controller_apply_torque(ModelInstance *m, Controller *c, const double x[4], double ux, double uy);
/* A restored controller (`saved`, after the initialisation) against a fresh build from the
 * candidate's parameters into `fresh`: 0 if its settings are the parameters' and its state one it
 * can be in (the delay's torque segments, a finite torque history and stop, counters >= 0); else
 * 1 with the first field that is not in `error`. */
int controller_state_problem(ModelInstance *candidate, const Controller *saved, Controller *fresh, char *error,
                             size_t size);
/* `count` + `more`, saturated at INT_MAX (the Integer counters of the outputs). */
int controller_count(int count, int more);

#endif
