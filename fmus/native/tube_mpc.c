/* The tube MPC's on-line step (tube_mpc.h); a mirror of fmus/runtime/control/tube_mpc.py,
 * with DAQP called as its Python binding's Model does (setup, update, solve). */
#include "tube_mpc.h"

#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "daqp/utils.h"
#include "wall_clock.h"

#define PRIMAL_TOL 1e-12
#define ITER_LIMIT 2000
#define DAQP_OPTIMAL 1
#define BLOWER (-1e30)

/* ---- the DAQP model (daqp.Model of the Python binding) ------------------------------------ */

static void model_release(TubeMpcSolver *s)
{
    free_daqp_workspace(&s->work);   /* also the settings */
    free_daqp_ldp(&s->work);
    s->has_model = 0;
}

static void buffers_release(TubeMpcSolver *s)
{
    free(s->f), free(s->b), free(s->blower), free(s->x), free(s->lam), free(s->half_H), free(s->sense);
    s->f = s->b = s->blower = s->x = s->lam = s->half_H = NULL, s->sense = NULL;
}

/* Model.setup(H, f, A_c, b, blower, sense=the working set), then the settings of _setup. */
static int model_setup(TubeMpcSolver *s, const unsigned char *active)
{
    const QpDesign *q = s->design;
    DAQPSettings settings;
    int restore = s->work.settings != NULL;
    if (restore) settings = *s->work.settings;
    if (s->has_model) {
        model_release(s);
    } else if (s->work.settings) {
        free(s->work.settings);
        s->work.settings = NULL;
    }
    allocate_daqp_settings(&s->work);
    if (!s->work.settings) return -1;
    if (restore) *s->work.settings = settings;
    for (int r = 0; r < q->rows; r++) s->sense[r] = active[r] != 0;   /* a restored state's bytes: 0 or 1 */
    s->qp = (DAQPProblem){.n = s->data.nz, .m = q->rows, .ms = 0, .H = (double *)q->H,
                          .f = s->f, .A = (double *)q->A_c, .bupper = s->b, .blower = s->blower, .sense = s->sense,
                          .break_points = NULL, .nh = 0, .problem_type = 0};
    double setup_time = 0.0;
    DAQPSettings *own = s->work.settings;
    int flag = setup_daqp_main(&s->qp, &s->work, &setup_time, 0);
    if (flag < 0) {   /* DAQP freed its workspace and dropped the settings it did not allocate: ours, kept */
        s->work.settings = own;
        s->has_model = 0;
        return -1;
    }
    if (restore) *s->work.settings = settings;
    s->has_model = 1;
    s->work.settings->primal_tol = PRIMAL_TOL;   /* settings.update(primal_tol=..., iter_limit=2000) */
    s->work.settings->iter_limit = ITER_LIMIT;
    return 0;
}

/* Model.update(f=f, bupper=b, sense=the working set). */
static int model_update(TubeMpcSolver *s, const unsigned char *active)
{
    for (int r = 0; r < s->design->rows; r++) s->sense[r] = active[r] != 0;
    s->qp.f = s->f, s->qp.bupper = s->b, s->qp.sense = s->sense;
    return daqp_update_ldp(DAQP_UPDATE_v | DAQP_UPDATE_d | DAQP_UPDATE_sense, &s->work, &s->qp);
}

/* ---- loading and selecting ------------------------------------------------------------------ */

int tube_mpc_load(TubeMpcSolver *s, const char *path, char *error, size_t size)
{
    memset(s, 0, sizeof *s);
    if (qp_data_read(path, &s->data, error, size)) return -1;
    const QpData *d = &s->data;
    int thetas = d->nz - QP_NX - QP_NU * d->horizon;   /* theta(0..N) (RMPC-T) or one theta (RMPC) */
    if (d->horizon > QP_MAX_HORIZON || d->n_preview != 6 * (d->horizon + 1) ||
        (thetas != QP_NTHETA * (d->horizon + 1) && thetas != QP_NTHETA)) {
        qp_data_free(&s->data);
        snprintf(error, size, "%s: a horizon of %d steps with %d decision variables and a preview of %d values is "
                 "not a tube MPC of this build (at most %d steps)", path, d->horizon, d->nz, d->n_preview,
                 QP_MAX_HORIZON);
        return -1;
    }
    return 0;
}

const QpDesign *tube_mpc_design_for(const TubeMpcSolver *s, double loop_delay, double tolerance)
{
    for (int k = 0; k < s->data.designs; k++)
        if (fabs(loop_delay - s->data.design[k].loop_delay) <= tolerance) return &s->data.design[k];
    return NULL;
}

int tube_mpc_variant(const TubeMpcSolver *s, int feedforward) { return feedforward || s->data.variants == 1 ? 0 : 1; }

int tube_mpc_select(TubeMpcSolver *s, const QpDesign *design, int feedforward, char *error, size_t size)
{
    if (s->has_model || s->work.settings) model_release(s);   /* a new daqp.Model */
    buffers_release(s);
    memset(&s->work, 0, sizeof s->work);
    allocate_daqp_settings(&s->work);
    s->design = design;
    s->variant = tube_mpc_variant(s, feedforward);
    size_t nz = (size_t)s->data.nz, m = (size_t)design->rows;
    s->f = malloc(nz * sizeof *s->f), s->b = malloc(m * sizeof *s->b), s->blower = malloc(m * sizeof *s->blower);
    s->x = calloc(nz, sizeof *s->x), s->lam = calloc(m, sizeof *s->lam), s->half_H = malloc(nz * nz * sizeof(double));
    s->sense = calloc(m, sizeof *s->sense);
    if (!s->work.settings || !s->f || !s->b || !s->blower || !s->x || !s->lam || !s->half_H || !s->sense) {
        s->design = NULL;   /* nothing selected: the next prepare selects again */
        snprintf(error, size, "out of memory for the QP");
        return -1;
    }
    for (size_t r = 0; r < m; r++) s->blower[r] = BLOWER;
    /* b(x_hat) = b_c - E x_hat: the rows after the tube's do not depend on x_hat and are set once
     * (DAQP reads bupper; it writes it only in its mixed-integer presolve, unused here) */
    memcpy(s->b, design->b_c, m * sizeof *s->b);
    for (size_t k = 0; k < nz * nz; k++) s->half_H[k] = 0.5 * design->H[k];
    return 0;
}

void tube_mpc_free(void *solver)
{
    TubeMpcSolver *s = solver;
    if (s->has_model || s->work.settings) model_release(s);
    buffers_release(s);
    qp_data_free(&s->data);
    free(s);
}

/* ---- the step (TubeMpcController.make_step) -------------------------------------------------- */

static void mat_vec(const double *M, int rows, int columns, const double *v, double *out)
{
    for (int i = 0; i < rows; i++) {
        double sum = 0.0;
        for (int k = 0; k < columns; k++) sum += M[i * columns + k] * v[k];
        out[i] = sum;
    }
}

static double dot(const double *a, const double *b, int n)
{
    double sum = 0.0;
    for (int k = 0; k < n; k++) sum += a[k] * b[k];
    return sum;
}

/* u = u_ref + K (x_hat - x_ref), summed as the Python does. */
static void feedback(const double *K, const double u_ref[QP_NU], const double x_hat[QP_NX],
                     const double x_ref[QP_NX], double u[QP_NU])
{
    double dx[QP_NX];
    for (int k = 0; k < QP_NX; k++) dx[k] = x_hat[k] - x_ref[k];
    for (int i = 0; i < QP_NU; i++) u[i] = u_ref[i] + dot(K + i * QP_NX, dx, QP_NX);
}

/* DisturbanceEstimate.estimate: sat(map (x_hat, x_prev, u_prev)), zero without a last step. */
static void disturbance_estimate(const QpDesign *q, const TubeMpcState *st, const double x_hat[QP_NX],
                                 double d[QP_NU])
{
    double stacked[QP_DISTURBANCE_COLUMNS];
    d[0] = d[1] = 0.0;
    if (!st->has_last) return;
    memcpy(stacked, x_hat, QP_NX * sizeof(double));
    memcpy(stacked + QP_NX, st->last, (QP_NX + QP_NU) * sizeof(double));
    mat_vec(q->disturbance_map, QP_NU, QP_DISTURBANCE_COLUMNS, stacked, d);
    for (int i = 0; i < QP_NU; i++) {
        double bound = q->disturbance_bound[i];
        d[i] = fmin(bound, fmax(-bound, d[i]));
    }
}

static void fallback(TubeMpcSolver *s, TubeMpcState *st, const double x_hat[QP_NX], const double *preview,
                     int preview_points, MpcStep *out)
{
    const QpDesign *q = s->design;
    int N = s->data.horizon;
    if (st->fallback_count < INT_MAX) st->fallback_count += 1;
    st->has_last = 0;
    st->ready = 0;   /* set up afresh: the working set of a failed solve is no warm start */
    memset(st->active, 0, sizeof st->active);
    double reference[2] = {preview[0], preview[preview_points]};
    out->theta0[0] = reference[0], out->theta0[1] = reference[1];
    out->cost = NAN;
    out->disturbance[0] = out->disturbance[1] = 0.0;
    if (st->has_previous) {
        double ax[QP_NX], bu[QP_NX];
        mat_vec(q->A, QP_NX, QP_NX, st->previous_x0, ax);
        mat_vec(q->B, QP_NX, QP_NU, st->previous_u[0], bu);
        for (int k = 0; k < QP_NX; k++) st->previous_x0[k] = ax[k] + bu[k];
        for (int j = 0; j + 1 < N; j++) memcpy(st->previous_u[j], st->previous_u[j + 1], sizeof st->previous_u[j]);
        memcpy(out->x_bar0, st->previous_x0, sizeof out->x_bar0);
        memcpy(out->u_bar0, st->previous_u[0], sizeof out->u_bar0);
        feedback(q->K, st->previous_u[0], x_hat, st->previous_x0, out->u);
        out->status = MPC_FALLBACK_SHIFTED;
        return;
    }
    double x_s[QP_NX] = {reference[0], reference[1], 0.0, 0.0}, zero[QP_NU] = {0.0, 0.0};
    feedback(q->K, zero, x_hat, x_s, out->u);   /* u = K (x_hat - x_s) */
    memcpy(out->x_bar0, x_s, sizeof out->x_bar0);
    memcpy(out->u_bar0, zero, sizeof out->u_bar0);
    out->status = MPC_FALLBACK_LQR;
}

int tube_mpc_step(TubeMpcSolver *s, TubeMpcState *st, const double x_hat[QP_NX], const double *preview,
                  int preview_points, MpcStep *out)
{
    const QpDesign *q = s->design;
    int nz = s->data.nz, np = s->data.n_preview, N = s->data.horizon;
    double p[QP_MAX_PREVIEW];
    for (int j = 0; j < preview_points; j++)
        for (int k = 0; k < 6; k++) p[6 * j + k] = preview[k * preview_points + j];   /* preview.T.reshape(-1) */
    mat_vec(q->G[s->variant], nz, np, p, s->f);
    for (int r = 0; r < q->phi_rows; r++) s->b[r] = q->b_c[r] - dot(q->E + r * QP_NX, x_hat, QP_NX);   /* the tube rows */
    double start = wall_clock_seconds();
    if (!st->ready) {
        if (model_setup(s, st->active)) return -1;
        st->ready = 1;
    } else {
        model_update(s, st->active);
    }
    DAQPResult result = {.x = s->x, .lam = s->lam};
    daqp_solve(&result, &s->work);
    out->solve_time = wall_clock_seconds() - start;
    out->solver_exitflag = result.exitflag;
    out->iterations = result.iter;
    double cost = NAN;
    const double *z = s->x;
    if (result.exitflag == DAQP_OPTIMAL) {   /* z'Hz/2 + f'z + p'C p, not finite if z is not */
        double hz[QP_MAX_NZ], cp[QP_MAX_PREVIEW];
        mat_vec(s->half_H, nz, nz, z, hz);
        for (int k = 0; k < nz; k++) hz[k] += s->f[k];
        mat_vec(q->C[s->variant], np, np, p, cp);
        cost = dot(z, hz, nz) + dot(p, cp, np);
    }
    if (!isfinite(cost)) {
        fallback(s, st, x_hat, preview, preview_points, out);
        return 0;
    }
    st->has_previous = 1;
    memcpy(st->previous_x0, z, sizeof st->previous_x0);
    for (int j = 0; j < N; j++) memcpy(st->previous_u[j], z + QP_NX + QP_NU * j, sizeof st->previous_u[j]);
    for (int r = 0; r < q->rows; r++) st->active[r] = s->lam[r] != 0.0;
    out->status = MPC_OPTIMAL;
    out->cost = cost;
    memcpy(out->x_bar0, z, sizeof out->x_bar0);
    memcpy(out->u_bar0, z + QP_NX, sizeof out->u_bar0);
    memcpy(out->theta0, z + QP_NX + QP_NU * N, sizeof out->theta0);
    feedback(q->K, out->u_bar0, x_hat, out->x_bar0, out->u);
    out->disturbance[0] = out->disturbance[1] = 0.0;
    if (s->data.compensated) {
        disturbance_estimate(q, st, x_hat, out->disturbance);
        for (int i = 0; i < QP_NU; i++) out->u[i] -= out->disturbance[i];
        memcpy(st->last, x_hat, QP_NX * sizeof(double));   /* DisturbanceEstimate.record */
        memcpy(st->last + QP_NX, out->u, QP_NU * sizeof(double));
        st->has_last = 1;
    }
    return 0;
}
