/* Reading tube_mpc_qp.bin (tube_mpc_data.h); every count is checked against the file's size,
 * every value is finite and each Hessian's diagonal positive (a necessary condition of the
 * positive definite H the MPC's QP has). */
#include "tube_mpc_data.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAGIC "rmpct-5r.tube-mpc-qp/1"
#define MAGIC_SIZE 32

typedef struct {
    const double *next, *end;
    int short_read;   /* a take() found fewer values than it asked for: the file is unusable */
} Cursor;

/* The next `n` values, or NULL (and short_read set) if the file has fewer. */
static const double *take(Cursor *cursor, size_t n)
{
    if (cursor->short_read || (size_t)(cursor->end - cursor->next) < n) {
        cursor->short_read = 1;
        return NULL;
    }
    const double *values = cursor->next;
    cursor->next += n;
    return values;
}

static int count(double value, int low, int high)
{
    return value >= low && value <= high && value == (double)(int)value ? (int)value : -1;
}

/* 0 if the rows x columns values of the matrix `name` of design `k` are finite, else -1 naming one. */
static int finite_matrix(const double *v, size_t rows, size_t columns, int k, const char *name, char *error,
                         size_t size)
{
    for (size_t e = 0; e < rows * columns; e++)
        if (!isfinite(v[e])) {
            snprintf(error, size, "design %d: %s[%zu][%zu] = %g is not finite", k, name, e / columns, e % columns,
                     v[e]);
            return -1;
        }
    return 0;
}

/* The values of the designs: finite, and every H positive on its diagonal; 0 or -1 naming the first. */
static int check_values(const QpData *d, char *error, size_t size)
{
    size_t nz = (size_t)d->nz, np = (size_t)d->n_preview;
    for (int k = 0; k < d->designs; k++) {
        const QpDesign *q = &d->design[k];
        size_t m = (size_t)q->rows;
        const struct {
            const double *values;   /* NULL: not in this file (a second variant, the disturbance estimate) */
            size_t rows, columns;
            const char *name;
        } matrices[] = {
            {&q->loop_delay, 1, 1, "the loop delay"}, {q->H, nz, nz, "H"}, {q->A_c, m, nz, "A_c"},
            {q->b_c, m, 1, "b_c"}, {q->E, (size_t)q->phi_rows, QP_NX, "E"}, {q->K, QP_NU, QP_NX, "K"},
            {q->A, QP_NX, QP_NX, "A"}, {q->B, QP_NX, QP_NU, "B"}, {q->G[0], nz, np, "G"}, {q->C[0], np, np, "C"},
            {q->G[1], nz, np, "G (without feedforward)"}, {q->C[1], np, np, "C (without feedforward)"},
            {q->disturbance_map, QP_NU, QP_DISTURBANCE_COLUMNS, "the disturbance map"},
            {q->disturbance_bound, QP_NU, 1, "the disturbance bound"},
        };
        for (size_t a = 0; a < sizeof matrices / sizeof matrices[0]; a++)
            if (matrices[a].values && finite_matrix(matrices[a].values, matrices[a].rows, matrices[a].columns, k,
                                                    matrices[a].name, error, size))
                return -1;
        for (size_t e = 0; e < nz; e++)
            if (!(q->H[e * nz + e] > 0.0)) {
                snprintf(error, size, "design %d: the Hessian's diagonal H[%zu][%zu] = %g is not positive (H must be "
                         "positive definite)", k, e, e, q->H[e * nz + e]);
                return -1;
            }
    }
    return 0;
}

static int parse(QpData *d, Cursor *c, char *error, size_t size)
{
    const double *head = take(c, 7);
    if (!head || head[0] != 1.0) {
        snprintf(error, size, "its header is not a little-endian one of this build");
        return -1;
    }
    d->designs = count(head[1], 1, QP_MAX_DESIGNS), d->nz = count(head[2], 1, 1000);
    d->n_preview = count(head[3], 1, 1000), d->horizon = count(head[4], 1, 100);
    d->variants = count(head[5], 1, QP_MAX_VARIANTS), d->compensated = count(head[6], 0, 1);
    if (d->designs < 0 || d->nz < 0 || d->n_preview < 0 || d->horizon < 0 || d->variants < 0 || d->compensated < 0) {
        snprintf(error, size, "its counts are out of range (at most %d designs and %d variants)", QP_MAX_DESIGNS,
                 QP_MAX_VARIANTS);
        return -1;
    }
    size_t nz = (size_t)d->nz, np = (size_t)d->n_preview;
    for (int k = 0; k < d->designs; k++) {
        QpDesign *q = &d->design[k];
        const double *sizes = take(c, 3);
        if (!sizes) break;
        q->loop_delay = sizes[0], q->rows = count(sizes[1], 1, QP_MAX_ROWS), q->phi_rows = count(sizes[2], 0, q->rows);
        if (q->rows < 0 || q->phi_rows < 0) {
            snprintf(error, size, "design %d has %g rows (at most %d are provided)", k, sizes[1], QP_MAX_ROWS);
            return -1;
        }
        size_t m = (size_t)q->rows;
        q->H = take(c, nz * nz), q->A_c = take(c, m * nz), q->b_c = take(c, m);
        q->E = take(c, (size_t)q->phi_rows * QP_NX), q->K = take(c, QP_NU * QP_NX);
        q->A = take(c, QP_NX * QP_NX), q->B = take(c, QP_NX * QP_NU);
        for (int v = 0; v < d->variants; v++) q->G[v] = take(c, nz * np), q->C[v] = take(c, np * np);
        q->disturbance_map = d->compensated ? take(c, QP_NU * QP_DISTURBANCE_COLUMNS) : NULL;
        q->disturbance_bound = d->compensated ? take(c, QP_NU) : NULL;
        if (c->short_read) break;
    }
    if (c->short_read || c->next != c->end) {
        snprintf(error, size, "its size does not match its counts");
        return -1;
    }
    return check_values(d, error, size);
}

int qp_data_read(const char *path, QpData *data, char *error, size_t size)
{
    memset(data, 0, sizeof *data);
    FILE *file = fopen(path, "rb");
    if (!file) {
        snprintf(error, size, "cannot open %s", path);
        return -1;
    }
    char magic[MAGIC_SIZE];
    long bytes = -1;
    if (fread(magic, 1, MAGIC_SIZE, file) == MAGIC_SIZE && fseek(file, 0, SEEK_END) == 0) bytes = ftell(file) - MAGIC_SIZE;
    if (bytes < 0 || memcmp(magic, MAGIC, sizeof MAGIC) != 0 || bytes % (long)sizeof(double) != 0) {
        fclose(file);
        snprintf(error, size, "%s is not a QP data file of this build (%s)", path, MAGIC);
        return -1;
    }
    size_t n = (size_t)bytes / sizeof(double);
    data->values = malloc(n ? n * sizeof(double) : 1);
    int ok = data->values && fseek(file, MAGIC_SIZE, SEEK_SET) == 0 && fread(data->values, sizeof(double), n, file) == n;
    fclose(file);
    if (!ok) {
        qp_data_free(data);
        snprintf(error, size, "cannot read %s", path);
        return -1;
    }
    Cursor cursor = {data->values, data->values + n, 0};
    char problem[160];
    if (parse(data, &cursor, problem, sizeof problem)) {
        qp_data_free(data);
        snprintf(error, size, "%s: %s", path, problem);
        return -1;
    }
    return 0;
}

void qp_data_free(QpData *data)
{
    free(data->values);
    data->values = NULL;
}
