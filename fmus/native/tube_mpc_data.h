/* The condensed QP data of a native MPC FMU: its resource tube_mpc_qp.bin, written at build
 * time by fmus/builder/native_mpc_data.py from design.json (the layout is described there).
 *
 * One QpDesign per loop delay the design file has a design for; the previewed variants
 * carry G and C with the feedforward (variant 0) and without (variant 1).
 */
#ifndef TUBE_MPC_DATA_H
#define TUBE_MPC_DATA_H

#include <stddef.h>

#define QP_NX 4
#define QP_NU 2
#define QP_NTHETA 2
/* Loop delays, rows of A_c and feedforward variants this build provides for. */
#define QP_MAX_DESIGNS 8
#define QP_MAX_ROWS 4096
#define QP_MAX_VARIANTS 2
/* The disturbance estimate's map: d = map (x_hat, x_prev, u_prev). */
#define QP_DISTURBANCE_COLUMNS (2 * QP_NX + QP_NU)

typedef struct {
    double loop_delay;
    int rows, phi_rows;
    const double *H, *A_c, *b_c, *E, *K, *A, *B;   /* row by row */
    const double *G[QP_MAX_VARIANTS], *C[QP_MAX_VARIANTS];
    const double *disturbance_map, *disturbance_bound;   /* the compensated variant only */
} QpDesign;

typedef struct {
    int designs, nz, n_preview, horizon, variants, compensated;
    QpDesign design[QP_MAX_DESIGNS];
    double *values;   /* every number of the file; the pointers above point into it */
} QpData;

/* Read `path` into `data`; 0 on success, else -1 with the problem in `error`. */
int qp_data_read(const char *path, QpData *data, char *error, size_t size);
void qp_data_free(QpData *data);

#endif
