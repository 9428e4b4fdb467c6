/* Native Ctc: computed torque control, a mirror of fmus/runtime/control/ctc.py and its slave
 * (fmus/runtime/slaves/fmu_ctc.py), over the controllers' shared part (controller.c).
 *
 * u = a_ff + Kd (v_r - v) + Kp (r - p) per axis on the state predicted at the application
 * instant and the first point of the reference (the braking reference after a sensor fault,
 * then with the stop's gains and the feedforward on), feedback-linearised into torques. The
 * gains' messages (CTC_MESSAGE_*) are ctc.py's and fmu_ctc.py's, in runtime_data.h.
 */
#include <math.h>
#include <stdio.h>

#include "controller.h"

typedef struct {
    Controller controller;
    double kp, kd, stop_kp, stop_kd;
    int feedforward;
} Ctc;

const size_t MODEL_STATE_SIZE = sizeof(Ctc);

static Ctc *ctc_of(ModelInstance *m) { return (Ctc *)m->state; }

/* ComputedTorqueController.virtual_input. */
static void virtual_input(double kp, double kd, int feedforward, const double x[4], const double ref[6], double *ux,
                          double *uy)
{
    double ff = feedforward ? 1.0 : 0.0;
    *ux = ff * ref[4] + kd * (ref[2] - x[2]) + kp * (ref[0] - x[0]);
    *uy = ff * ref[5] + kd * (ref[3] - x[3]) + kp * (ref[1] - x[1]);
}

static fmi2Status control_step(ModelInstance *m, Controller *c, double apply_time, const double x[4])
{
    const Ctc *ctc = ctc_of(m);
    double preview[6][PREVIEW_POINTS], ref[6], ux, uy;
    fmi2Status status = controller_preview(m, c, apply_time, x, preview);
    if (status != fmi2OK) return status;
    for (int q = 0; q < 6; q++) ref[q] = preview[q][0];   /* the CTC tracks the preview's first point */
    if (c->stop_active) virtual_input(ctc->stop_kp, ctc->stop_kd, 1, x, ref, &ux, &uy);
    else virtual_input(ctc->kp, ctc->kd, ctc->feedforward, x, ref, &ux, &uy);
    return controller_apply_torque(m, c, x, ux, uy);
}

fmi2Status model_enter_initialization(ModelInstance *m)
{
    (void)m;
    return fmi2OK;
}

/* ControllerSlave.exit_initialization_mode and Ctc.build_controller. */
fmi2Status model_exit_initialization(ModelInstance *m)
{
    static const fmi2ValueReference gains[] = {VR_kp, VR_kd, VR_stop_kp, VR_stop_kd};
    Ctc *ctc = ctc_of(m);
    const double *r = m->r;
    if (controller_build(m, &ctc->controller) != fmi2OK) return fmi2Error;
    if (model_require_finite(m, gains, 4, "parameter", fmi2Error)) return fmi2Error;
    if (!(r[VR_stop_kp] > 0.0)) return model_fail(m, fmi2Error, CTC_MESSAGE_STOP_GAIN, "stop_kp", r[VR_stop_kp]);
    if (!(r[VR_stop_kd] > 0.0)) return model_fail(m, fmi2Error, CTC_MESSAGE_STOP_GAIN, "stop_kd", r[VR_stop_kd]);
    if (!(r[VR_kp] > 0.0 && r[VR_kd] > 0.0)) return model_fail(m, fmi2Error, CTC_MESSAGE_GAINS, r[VR_kp], r[VR_kd]);
    ctc->kp = r[VR_kp], ctc->kd = r[VR_kd], ctc->stop_kp = r[VR_stop_kp], ctc->stop_kd = r[VR_stop_kd];
    ctc->feedforward = m->i[VR_feedforward] != 0;
    return fmi2OK;
}

fmi2Status model_do_step(ModelInstance *m, double t, double h)
{
    return controller_step(m, &ctc_of(m)->controller, t, h, control_step);
}

/* A restored Python controller builds a fresh delay prediction, which checks its first pose again. */
fmi2Status model_state_restored(ModelInstance *m)
{
    ctc_of(m)->controller.pose_checked = 0;
    return fmi2OK;
}

/* After the initialisation: the controller's checks, then the gains are the parameters'. */
int model_state_problem(ModelInstance *candidate, const void *saved, char *error, size_t size)
{
    const Ctc *ctc = saved;
    Controller fresh;
    if (candidate->status->phase < PHASE_RUNNING) return 0;   /* built by the initialisation */
    if (controller_state_problem(candidate, &ctc->controller, &fresh, error, size)) return 1;
    Ctc *built = ctc_of(candidate);   /* the candidate's copy, built afresh from its parameters */
    if (model_exit_initialization(candidate) != fmi2OK) {
        snprintf(error, size, "%s", candidate->status->failure);
        return 1;
    }
    if (!MODEL_SAME(ctc, built, kp) || !MODEL_SAME(ctc, built, kd) || !MODEL_SAME(ctc, built, stop_kp) ||
        !MODEL_SAME(ctc, built, stop_kd) || !MODEL_SAME(ctc, built, feedforward)) {
        snprintf(error, size, "the CTC's gains or feedforward differ from its parameters'");
        return 1;
    }
    return 0;
}
