/* The master's macro steps in C: orchestrator.stepping.stepper.Stepper.advance's loop, compiled.
 *
 * orchestrator/stepping/step_loop.py compiles this file with the system's C compiler (C99, warnings
 * as errors, no floating-point contraction), loads it with ctypes and fills the plan below
 * from the master's layout: per component the fmi2Component, the FMI functions of its
 * loaded library, the value references, the buffers of its ports (the very ctypes buffers
 * the Python loop uses), which bus entry drives each input, its slice of the bus, the Real
 * outputs the NaN guard checks, its Integer/Boolean outputs and its columns in the input
 * record. step_loop_run then makes, per step and component, the calls the Python loop
 * makes in the same order with the same values: fmi2SetReal of the inputs, fmi2DoStep,
 * fmi2GetReal of the Real outputs, one fmi2GetInteger/fmi2GetBoolean per kind of extra
 * output, and writes the same recorded rows. It needs no header but the C library's: the
 * FMI types are spelled out (fmi2Status is an int-sized enum, fmi2ValueReference an
 * unsigned int, fmi2Boolean an int).
 *
 * On a failed call (a status above fmi2Warning) or a non-finite checked output it stops and
 * says which component, which call and which status; Python raises the error, with the
 * same message as its own loop, from that.
 */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

/* The worst status of a call that succeeded (fmi2Warning). */
#define WORST_SUCCESS 1

/* What stopped a step (loop_failure.call); FAILED_EXTRA + j: the j-th extra read. */
enum { FAILED_SET_REAL = 0, FAILED_DO_STEP = 1, FAILED_GET_REAL = 2, NOT_FINITE = 3, FAILED_EXTRA = 4 };

/* fmi2SetReal, fmi2GetReal, fmi2GetInteger, fmi2GetBoolean */
typedef int (*array_call)(void *component, const unsigned int *vr, size_t n, void *values);
/* fmi2DoStep */
typedef int (*do_step_call)(void *component, double t, double h, int no_set_state_prior);

/* The Integer (and Enumeration) or the Boolean outputs of a component: one call. */
typedef struct {
    array_call read;
    const unsigned int *vr;
    size_t n;
    int *values;
    int64_t bus_start;
} extra_outputs;

/* One component, in the order of the scenario. */
typedef struct {
    void *handle;
    array_call set_real;
    do_step_call do_step;
    array_call get_real;
    size_t n_inputs;
    const unsigned int *inputs_vr;
    double *inputs;
    const int64_t *inputs_from_bus; /* the bus entry driving each input */
    int64_t input_column;           /* its first column in rec_in; -1: not recorded */
    size_t n_outputs;
    const unsigned int *outputs_vr;
    double *outputs;
    int64_t bus_start;              /* the Real outputs are bus[bus_start : bus_start + n_outputs] */
    size_t n_checked;
    const int64_t *checked;         /* positions in outputs of the connected ones (the NaN guard's) */
    size_t n_extras;
    const extra_outputs *extras;
} component_plan;

/* The co-simulation: its components, the bus and the records. */
typedef struct {
    size_t n_components;
    const component_plan *components;
    double *bus;
    double *source;       /* Jacobi: the bus as the step began (n_bus entries) */
    size_t n_bus;
    size_t n_step_start;  /* bus[:n_step_start]: step_start outputs, recorded after the step */
    double *rec;          /* n_steps x n_bus, row-major */
    double *rec_in;       /* n_steps x n_rec_in, row-major; NULL: inputs not recorded */
    size_t n_rec_in;
    double start_time;
    double step_size;
    int jacobi;
    int bookkeeping;      /* 0: the FMI calls and the bus alone (no rows, no NaN guard) */
} loop_plan;

/* Why step_loop_run stopped early: component -1 when it did not. */
typedef struct {
    int64_t component;
    int64_t call;
    int64_t status;
} loop_failure;

/* One component's macro step at t: -1, or what failed (*status: the failed call's status). */
static int64_t component_step(const loop_plan *plan, const component_plan *c, const double *source,
                              double *rec_in_row, double t, int *status)
{
    double *bus = plan->bus;
    if (c->n_inputs) {
        for (size_t i = 0; i < c->n_inputs; i++)
            c->inputs[i] = source[c->inputs_from_bus[i]];
        *status = c->set_real(c->handle, c->inputs_vr, c->n_inputs, c->inputs);
        if (*status > WORST_SUCCESS)
            return FAILED_SET_REAL;
        if (rec_in_row != NULL && c->input_column >= 0)
            memcpy(rec_in_row + c->input_column, c->inputs, c->n_inputs * sizeof(double));
    }
    *status = c->do_step(c->handle, t, plan->step_size, 1);
    if (*status > WORST_SUCCESS)
        return FAILED_DO_STEP;
    if (c->n_outputs) {
        *status = c->get_real(c->handle, c->outputs_vr, c->n_outputs, c->outputs);
        if (*status > WORST_SUCCESS)
            return FAILED_GET_REAL;
        memcpy(bus + c->bus_start, c->outputs, c->n_outputs * sizeof(double));
        if (plan->bookkeeping)
            for (size_t i = 0; i < c->n_checked; i++)
                if (!isfinite(c->outputs[c->checked[i]])) {
                    *status = 0;
                    return NOT_FINITE;
                }
    }
    for (size_t j = 0; j < c->n_extras; j++) {
        const extra_outputs *e = &c->extras[j];
        *status = e->read(c->handle, e->vr, e->n, e->values);
        if (*status > WORST_SUCCESS)
            return FAILED_EXTRA + (int64_t)j;
        for (size_t i = 0; i < e->n; i++)
            bus[e->bus_start + (int64_t)i] = (double)e->values[i];
    }
    return -1;
}

/* The sizes of the structures, for the loader's check of its own declarations (0 for an unknown one). */
size_t step_loop_struct_size(int which)
{
    switch (which) {
    case 0: return sizeof(extra_outputs);
    case 1: return sizeof(component_plan);
    case 2: return sizeof(loop_plan);
    case 3: return sizeof(loop_failure);
    default: return 0;
    }
}

/* The macro steps k .. k_end - 1 at t_k = start_time + k * step_size; returns the step reached
 * (k_end, or the step that failed, *failure then saying how). */
int64_t step_loop_run(const loop_plan *plan, int64_t k, int64_t k_end, loop_failure *failure)
{
    double *bus = plan->bus;
    const size_t n_start = plan->n_step_start, n_end = plan->n_bus - plan->n_step_start;
    const int record = plan->bookkeeping;
    failure->component = -1;
    for (; k < k_end; k++) {
        const double t = plan->start_time + (double)k * plan->step_size;
        double *row = record ? plan->rec + (size_t)k * plan->n_bus : NULL;
        double *rec_in_row = record && plan->rec_in != NULL ? plan->rec_in + (size_t)k * plan->n_rec_in : NULL;
        if (record && n_end)
            memcpy(row + n_start, bus + n_start, n_end * sizeof(double));
        const double *source = bus;
        if (plan->jacobi) {
            memcpy(plan->source, bus, plan->n_bus * sizeof(double));
            source = plan->source;
        }
        for (size_t i = 0; i < plan->n_components; i++) {
            int status = 0;
            const int64_t failed = component_step(plan, &plan->components[i], source, rec_in_row, t, &status);
            if (failed >= 0) {
                failure->component = (int64_t)i;
                failure->call = failed;
                failure->status = status;
                return k;
            }
        }
        if (record && n_start)
            memcpy(row, bus, n_start * sizeof(double));
    }
    return k;
}
