/* An exported SSP run through libcosim's C API (libcosimc), with no Python in the process.
 *
 *   ssp_host FILE.ssp STEPS
 *
 * Creates the execution from the SSP alone (cosim_ssp_execution_create: the step from the
 * SSD's fixed-step annotation, libcosim's Jacobi fixed_step_algorithm), observes every slave's
 * Real outputs with a last-value observer, steps STEPS times and prints, first, one line
 * "slave.variable ..." naming the columns, then one line of values (%.17g) after each step.
 * Exit status: 0 after the last step; 2 if a step failed (the line "failed step N" on stderr);
 * 3 if a Python interpreter is in the process; 1 for a usage or loading error.
 *
 * libcosimc ships in the libcosimpy wheel without its header: the declarations below are
 * those of its cosim.h (libcosim 0.10) that this host uses.
 */
#define _GNU_SOURCE  /* RTLD_DEFAULT */
#include <dlfcn.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define SLAVE_NAME_MAX_SIZE 1024
#define MAX_SLAVES 16
#define MAX_OUTPUTS 128
#define CAUSALITY_OUTPUT 2
#define TYPE_REAL 0
#define LOG_WARNING 3

typedef struct cosim_execution_s cosim_execution;
typedef struct cosim_observer_s cosim_observer;
typedef struct {
    char name[SLAVE_NAME_MAX_SIZE];
    int index;
} cosim_slave_info;
typedef struct {
    char name[SLAVE_NAME_MAX_SIZE];
    uint32_t reference;
    int type, causality, variability;
} cosim_variable_description;

cosim_execution *cosim_ssp_execution_create(const char *ssp, bool start_time_defined, int64_t start_time);
int cosim_execution_destroy(cosim_execution *execution);
int cosim_execution_step(cosim_execution *execution, int64_t steps);
int cosim_execution_get_num_slaves(cosim_execution *execution);
int cosim_execution_get_slave_infos(cosim_execution *execution, cosim_slave_info infos[], size_t n);
int cosim_slave_get_num_variables(cosim_execution *execution, int slave);
int cosim_slave_get_variables(cosim_execution *execution, int slave, cosim_variable_description variables[], size_t n);
cosim_observer *cosim_last_value_observer_create(void);
int cosim_observer_destroy(cosim_observer *observer);
int cosim_execution_add_observer(cosim_execution *execution, cosim_observer *observer);
int cosim_observer_slave_get_real(cosim_observer *observer, int slave, const uint32_t vrs[], size_t n, double values[]);
void cosim_log_set_output_level(int level);
const char *cosim_last_error_message(void);

typedef struct {
    int index;
    size_t n;
    uint32_t vrs[MAX_OUTPUTS];
    double values[MAX_OUTPUTS];
} Observed;

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: ssp_host FILE.ssp STEPS\n");
        return 1;
    }
    if (dlsym(RTLD_DEFAULT, "Py_IsInitialized")) {
        fprintf(stderr, "ssp_host: a Python interpreter is in the process\n");
        return 3;
    }
    long steps = strtol(argv[2], NULL, 10);
    cosim_log_set_output_level(LOG_WARNING);
    cosim_execution *execution = cosim_ssp_execution_create(argv[1], false, 0);
    if (!execution) {
        fprintf(stderr, "ssp_host: cannot load %s: %s\n", argv[1], cosim_last_error_message());
        return 1;
    }
    cosim_observer *observer = cosim_last_value_observer_create();
    int count = cosim_execution_get_num_slaves(execution);
    if (!observer || cosim_execution_add_observer(execution, observer) != 0 || count < 1 || count > MAX_SLAVES) {
        fprintf(stderr, "ssp_host: cannot observe the execution: %s\n", cosim_last_error_message());
        return 1;
    }
    cosim_slave_info *infos = calloc((size_t)count, sizeof *infos);
    Observed *slaves = calloc((size_t)count, sizeof *slaves);
    if (!infos || !slaves || cosim_execution_get_slave_infos(execution, infos, (size_t)count) < 0) {
        fprintf(stderr, "ssp_host: cannot list the slaves: %s\n", cosim_last_error_message());
        return 1;
    }
    for (int s = 0; s < count; s++) {
        int n = cosim_slave_get_num_variables(execution, infos[s].index);
        cosim_variable_description *vars = n > 0 ? calloc((size_t)n, sizeof *vars) : NULL;
        if (!vars || cosim_slave_get_variables(execution, infos[s].index, vars, (size_t)n) < 0) {
            fprintf(stderr, "ssp_host: cannot list the variables of %s: %s\n", infos[s].name,
                    cosim_last_error_message());
            return 1;
        }
        slaves[s].index = infos[s].index;
        for (int v = 0; v < n && slaves[s].n < MAX_OUTPUTS; v++) {
            if (vars[v].causality != CAUSALITY_OUTPUT || vars[v].type != TYPE_REAL) continue;
            slaves[s].vrs[slaves[s].n++] = vars[v].reference;
            printf("%s%s.%s", s || slaves[s].n > 1 ? " " : "", infos[s].name, vars[v].name);
        }
        free(vars);
    }
    putchar('\n');
    int status = 0;
    for (long k = 1; k <= steps; k++) {
        if (cosim_execution_step(execution, 1) != 0) {
            fprintf(stderr, "failed step %ld: %s\n", k, cosim_last_error_message());
            status = 2;
            break;
        }
        for (int s = 0; s < count; s++) {
            cosim_observer_slave_get_real(observer, slaves[s].index, slaves[s].vrs, slaves[s].n, slaves[s].values);
            for (size_t v = 0; v < slaves[s].n; v++) printf(s || v ? " %.17g" : "%.17g", slaves[s].values[v]);
        }
        putchar('\n');
    }
    cosim_execution_destroy(execution);
    cosim_observer_destroy(observer);
    free(slaves);
    free(infos);
    return status;
}
