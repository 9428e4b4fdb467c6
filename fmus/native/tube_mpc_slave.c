/* Native RmpcT, Rmpc and RmpcTDC: a mirror of fmus/runtime/fmi/tube_mpc_slave.py over the
 * controllers' shared part (controller.c) and the MPC's on-line step (tube_mpc.c).
 *
 * The three FMUs compile this one model file, as the three Python slaves share one class:
 * USES_PREVIEW (RMPC-T and RMPC-T+DC) and COMPENSATED (RMPC-T+DC) come from variables.h.
 * The condensed QP data are the resource tube_mpc_qp.bin, read at initialisation; the
 * design for the loop delay and the feedforward variant are picked from the parameters.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "controller.h"
#include "resource_path.h"
#include "tube_mpc.h"

#define QP_RESOURCE "tube_mpc_qp.bin"

typedef struct {
    Controller controller;
    TubeMpcState mpc;
} TubeMpcFmu;

const size_t MODEL_STATE_SIZE = sizeof(TubeMpcFmu);

static TubeMpcFmu *fmu_of(ModelInstance *m) { return (TubeMpcFmu *)m->state; }

/* The QP data (read once per instance) and the design for the loop delay in the variant the
 * parameters name; a new DAQP model if `fresh` or if either changed (restore_controller). */
static fmi2Status prepare_solver(ModelInstance *m, int fresh)
{
    char error[512];
    TubeMpcSolver *s = m->runtime;
    if (!s) {
        char path[4096];
        if (model_resource_path(m, QP_RESOURCE, path, sizeof path)) return model_fail(m, fmi2Error, "no QP data");
        s = malloc(sizeof *s);
        if (!s) return model_fail(m, fmi2Error, "out of memory for the QP data");
        if (tube_mpc_load(s, path, error, sizeof error)) {
            free(s);
            return model_fail(m, fmi2Error, "the QP data: %s (rebuild the FMU: python -m fmus build)", error);
        }
        m->runtime = s, m->free_runtime = tube_mpc_free;
    }
    /* checked on every call: a failed instance may be reset or restored, and still holds the data */
    if (s->data.horizon + 1 != PREVIEW_POINTS || s->data.compensated != COMPENSATED ||
        s->data.variants != (USES_PREVIEW ? 2 : 1))
        return model_fail(m, fmi2Error, "the QP data are another controller's (a horizon of %d steps, %d feedforward "
                          "variants, compensated %d; this FMU's: %d, %d, %d): rebuild the FMU (python -m fmus build)",
                          s->data.horizon, s->data.variants, s->data.compensated, PREVIEW_POINTS - 1,
                          USES_PREVIEW ? 2 : 1, COMPENSATED);
    const QpDesign *design = tube_mpc_design_for(s, m->r[VR_loop_delay], DESIGN_DELAY_TOLERANCE);
    if (!design)
        return model_fail(m, fmi2Error, "the QP data have no design for the loop delay %g s (rebuild the FMU: "
                          "python -m fmus build)", m->r[VR_loop_delay]);
#if USES_PREVIEW
    int feedforward = m->i[VR_feedforward] != 0;
#else
    int feedforward = 0;
#endif
    if (fresh || s->design != design || s->variant != tube_mpc_variant(s, feedforward))
        if (tube_mpc_select(s, design, feedforward, error, sizeof error)) return model_fail(m, fmi2Error, "%s", error);
    return fmi2OK;
}

static fmi2Status control_step(ModelInstance *m, Controller *c, double apply_time, const double x[4])
{
    double preview[6][PREVIEW_POINTS];
    fmi2Status status = controller_preview(m, c, apply_time, x, preview);
    if (status != fmi2OK) return status;
    MpcStep step;
    if (tube_mpc_step(m->runtime, &fmu_of(m)->mpc, x, &preview[0][0], PREVIEW_POINTS, &step))
        return model_fail(m, fmi2Discard, "t = %.6g s: DAQP could not set the QP up", apply_time);
    double *r = m->r;
    r[VR_xbar_x] = step.x_bar0[0], r[VR_xbar_y] = step.x_bar0[1];
    r[VR_xbar_vx] = step.x_bar0[2], r[VR_xbar_vy] = step.x_bar0[3];
    r[VR_ubar_x] = step.u_bar0[0], r[VR_ubar_y] = step.u_bar0[1];
    r[VR_theta_x] = step.theta0[0], r[VR_theta_y] = step.theta0[1];
    int solved = step.status == MPC_OPTIMAL;
    r[VR_qp_cost] = solved ? step.cost : 0.0;
    r[VR_solve_time] = step.solve_time;
    m->i[VR_qp_status] = step.status, m->i[VR_qp_iterations] = step.iterations;
#if COMPENSATED
    r[VR_dhat_x] = step.disturbance[0], r[VR_dhat_y] = step.disturbance[1];
#endif
    if (!solved) {
        m->i[VR_infeasible_steps] = controller_count(m->i[VR_infeasible_steps], 1);
        model_log(m, fmi2OK, "t = %.6g s: QP failed (DAQP exit flag %d); fallback %d used", apply_time,
                  step.solver_exitflag, step.status);
    }
    return controller_apply_torque(m, c, x, step.u[0], step.u[1]);
}

fmi2Status model_enter_initialization(ModelInstance *m)
{
    (void)m;
    return fmi2OK;
}

/* ControllerSlave.exit_initialization_mode and TubeMpcSlave.build_controller. */
fmi2Status model_exit_initialization(ModelInstance *m)
{
    TubeMpcFmu *fmu = fmu_of(m);
    if (controller_build(m, &fmu->controller) != fmi2OK) return fmi2Error;
    memset(&fmu->mpc, 0, sizeof fmu->mpc);   /* a new TubeMpcController */
    return prepare_solver(m, 1);
}

fmi2Status model_do_step(ModelInstance *m, double t, double h)
{
    return controller_step(m, &fmu_of(m)->controller, t, h, control_step);
}

/* set_internal_state: a fresh delay prediction (its first pose checked again), the MPC for the
 * restored parameters, and DAQP set up afresh from the restored working set. */
fmi2Status model_state_restored(ModelInstance *m)
{
    TubeMpcFmu *fmu = fmu_of(m);
    fmu->controller.pose_checked = 0;
    fmu->mpc.ready = 0;
    if (m->status->phase < PHASE_RUNNING) return fmi2OK;   /* a state from before initialisation */
    return prepare_solver(m, 0);
}

/* After the initialisation: the controller's checks, then the MPC's state (flags 0 or 1, a
 * working set of 0s and 1s, counts >= 0). The QP data are checked against the restored
 * parameters when they are prepared, after the restore. */
int model_state_problem(ModelInstance *candidate, const void *saved, char *error, size_t size)
{
    const TubeMpcFmu *fmu = saved;
    const TubeMpcState *st = &fmu->mpc;
    const int *i = candidate->i;
    Controller fresh;
    if (candidate->status->phase < PHASE_RUNNING) return 0;   /* built by the initialisation */
    if (controller_state_problem(candidate, &fmu->controller, &fresh, error, size)) return 1;
    const char *field = NULL;
    int binary = 1;
    for (int r = 0; r < QP_MAX_ROWS; r++) binary &= st->active[r] <= 1;
    if ((st->ready != 0 && st->ready != 1) || (st->has_previous != 0 && st->has_previous != 1) ||
        (st->has_last != 0 && st->has_last != 1))
        field = "flags are not 0 or 1";
    else if (!binary)
        field = "working set holds a value other than 0 or 1";
    else if (st->fallback_count < 0 || i[VR_infeasible_steps] < 0 || i[VR_qp_iterations] < 0)
        field = "counts (fallbacks, infeasible_steps, qp_iterations) are negative";
    if (!field) return 0;
    snprintf(error, size, "the MPC's %s", field);
    return 1;
}
