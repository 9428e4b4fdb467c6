/* Tube-based robust MPC for tracking, the on-line step: a mirror of
 * fmus/runtime/control/tube_mpc.py (TubeMpcController) with condensed_qp.py's step-time
 * part and disturbance.py.
 *
 * One warm-started DAQP solve of the condensed QP per step (the data of tube_mpc_data.h,
 * built by the Python code at build time); u = u(0) + K (x_hat - x(0)) [- d_hat]. A failed
 * solve applies the shifted previous plan, or u = K (x_hat - [r(0); 0]) before any plan, and
 * is counted. The dynamic state (TubeMpcState) lives in the FMU's snapshot block; DAQP's
 * workspace (TubeMpcSolver) outside it, set up afresh from the stored working set after a
 * restore, as the Python controller does. `daqp/` is not in this folder: the builder unpacks
 * DAQP's C sources there from the pinned source distribution (fmus/builder/daqp_source.py),
 * beside these files in the FMU's sources/.
 */
#ifndef TUBE_MPC_H
#define TUBE_MPC_H

#include "daqp/api.h"
#include "tube_mpc_data.h"

#define QP_MAX_HORIZON 16
/* Decision variables and preview values at that horizon (RMPC-T: a theta per preview point). */
#define QP_MAX_NZ (QP_NX + QP_NU * QP_MAX_HORIZON + QP_NTHETA * (QP_MAX_HORIZON + 1))
#define QP_MAX_PREVIEW (6 * (QP_MAX_HORIZON + 1))

/* MpcStep.status: the QP solved; the shifted previous plan; the LQR law (no plan yet). */
enum { MPC_OPTIMAL = 1, MPC_FALLBACK_SHIFTED = -1, MPC_FALLBACK_LQR = -2 };

typedef struct {
    int ready;          /* DAQP holds a set-up problem */
    int has_previous;   /* the last plan: x(0) and u(0..N-1) */
    double previous_x0[QP_NX], previous_u[QP_MAX_HORIZON][QP_NU];
    unsigned char active[QP_MAX_ROWS];   /* the working set the next solve starts from */
    int fallback_count;
    int has_last;       /* the disturbance estimate's last step (x_hat, u) */
    double last[QP_NX + QP_NU];
} TubeMpcState;

typedef struct {
    QpData data;
    const QpDesign *design;   /* the design for the loop delay */
    int variant;              /* 0 with the feedforward, 1 without */
    /* daqp.Model */
    DAQPWorkspace work;
    DAQPProblem qp;
    int has_model;
    double *f, *b, *blower, *x, *lam, *half_H;
    int *sense;
} TubeMpcSolver;

typedef struct {
    double u[QP_NU], x_bar0[QP_NX], u_bar0[QP_NU], theta0[QP_NTHETA];
    int status, solver_exitflag, iterations;
    double solve_time, cost, disturbance[QP_NU];
} MpcStep;

/* Load `path` into a fresh solver; 0, or -1 with the problem in `error`. */
int tube_mpc_load(TubeMpcSolver *s, const char *path, char *error, size_t size);
/* The design for `loop_delay` (within `tolerance`; the first, as ControllerDesign.for_delay)
 * or NULL. */
const QpDesign *tube_mpc_design_for(const TubeMpcSolver *s, double loop_delay, double tolerance);
/* The feedforward variant's index into QpDesign.G and .C: 0 with it (or RMPC's only one), 1 without. */
int tube_mpc_variant(const TubeMpcSolver *s, int feedforward);
/* Run `design` in the variant with a new DAQP model (a new TubeMpcController); 0 or -1. */
int tube_mpc_select(TubeMpcSolver *s, const QpDesign *design, int feedforward, char *error, size_t size);
void tube_mpc_free(void *solver);
/* TubeMpcController.make_step; 0, or -1 if DAQP cannot set the problem up. */
int tube_mpc_step(TubeMpcSolver *s, TubeMpcState *state, const double x_hat[QP_NX], const double *preview,
                  int preview_points, MpcStep *out);

#endif
