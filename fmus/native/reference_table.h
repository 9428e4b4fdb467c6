/* The Reference's tabulated trajectory: a mirror of fmus/runtime/reference_table.py (the
 * same checks with the same messages, the same clamped cubic spline and quintic Hermite
 * segments, operation by operation, so the native Reference equals the Python one bit for bit).
 */
#ifndef REFERENCE_TABLE_H
#define REFERENCE_TABLE_H

#include <stddef.h>

/* The resource file that switches the Reference to the table (REFERENCE_TABLE_RESOURCE), like the
 * table's limits, columns and messages, is reference_table.py's, in runtime_data.h: the builder
 * writes it from the Python (fmus/builder/native_data.py). */
#include "runtime_data.h"

typedef struct {
    int rows;
    /* the knots: time, position, velocity and acceleration per axis (rows values each) */
    double *t, *x, *y, *vx, *vy, *ax, *ay;
} ReferenceTable;

enum { REFERENCE_TABLE_READ = 0, REFERENCE_TABLE_ABSENT = 1, REFERENCE_TABLE_INVALID = -1 };

/* Read the table file `path` into `table` (read_reference_table, then TableReference's knot
 * derivatives): REFERENCE_TABLE_READ, REFERENCE_TABLE_ABSENT if there is no such file, or
 * REFERENCE_TABLE_INVALID with the one-line message in `error`. */
int reference_table_read(const char *path, ReferenceTable *table, char *error, size_t size);
/* Parse `length` bytes of `text` (only read) named `name` (parse_reference_table), with the
 * knots' derivatives as TableReference has them: the same results and messages as
 * reference_table_read. */
int reference_table_parse(char *text, size_t length, const char *name, ReferenceTable *table, char *error,
                          size_t size);
void reference_table_free(ReferenceTable *table);
/* TableReference.sample: (x, y, vx, vy, ax, ay) at t. */
void reference_table_sample(const ReferenceTable *table, double t, double out[6]);

#endif
