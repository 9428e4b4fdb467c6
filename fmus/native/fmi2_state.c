/* The FMU state functions of every native FMU (the rest of the glue: fmi2_glue.c).
 *
 * A state is a copy of the instance's block (model.h) behind a head that tags it as a state of
 * this FMU: a pointer that does not carry the tag (a freed state, another FMU's) is refused
 * before anything is read past the head or written. Serialised, it is the block behind a header
 * (a magic, the GUID, the size). Nothing is restored unchecked: fmi2SetFMUstate checks a copy of
 * the block, field by field, against the glue's invariants (a valid phase and failure flag, a
 * NUL-terminated failure text, a finite time within MODEL_TIME_BOUND, finite outputs in a
 * state that has not failed) and the model's
 * (model_state_problem: the rules of its parameters and of its state), and restores it only if
 * every check holds; otherwise it fails with fmi2Error naming the field, the instance unchanged
 * but for the failure.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "model.h"

#define STATE_MAGIC "rmpct-5r.native-fmu-state/1"
#define STATE_TAG 0x726d7063742d5354ULL

/* An FMU state in memory: the head, then the block (16-byte aligned after the head). */
typedef struct {
    unsigned long long tag;     /* STATE_TAG while the state lives (cleared by fmi2FreeFMUstate) */
    unsigned long long token;   /* the FMU's instantiation token, hashed: a state of this build */
    unsigned long long size;    /* bytes of the block */
    unsigned long long unused;
} StateHead;

/* The serialised form's header. */
typedef struct {
    char magic[32];
    char token[64];
    unsigned long long size;
} StateHeader;

static unsigned long long token_hash(void)   /* FNV-1a of INSTANTIATION_TOKEN */
{
    unsigned long long hash = 14695981039346656037ULL;
    for (const char *c = INSTANTIATION_TOKEN; *c; c++) hash = (hash ^ (unsigned char)*c) * 1099511628211ULL;
    return hash;
}

/* `state` as a live state of this FMU and this instance's size, or NULL (failing the instance). */
static StateHead *state_of(ModelInstance *m, fmi2FMUstate state, const char *function)
{
    StateHead *head = state;
    if (!head) {
        model_fail(m, fmi2Error, "%s: no FMU state", function);
        return NULL;
    }
    if (head->tag != STATE_TAG || head->token != token_hash() || head->size != m->block_size) {
        model_fail(m, fmi2Error, "%s: not a live FMU state of this FMU (freed, or another FMU's)", function);
        return NULL;
    }
    return head;
}

static unsigned char *block_of(StateHead *head) { return (unsigned char *)(head + 1); }

static StateHead *new_state(ModelInstance *m, const unsigned char *block, const char *function)
{
    StateHead *head = malloc(sizeof *head + m->block_size);
    if (!head) {
        model_fail(m, fmi2Error, "%s: out of memory", function);
        return NULL;
    }
    *head = (StateHead){STATE_TAG, token_hash(), m->block_size, 0};
    memcpy(block_of(head), block, m->block_size);
    return head;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    ModelInstance *m = model_enter(c, CALL_FMUstate, "fmi2GetFMUstate");
    if (!m) return fmi2Error;
    if (!FMUstate) return model_fail(m, fmi2Error, "fmi2GetFMUstate: no place for the FMU state");
    if (*FMUstate) {   /* update the state given */
        StateHead *head = state_of(m, *FMUstate, "fmi2GetFMUstate");
        if (!head) return fmi2Error;
        memcpy(block_of(head), m->block, m->block_size);
        return fmi2OK;
    }
    StateHead *head = new_state(m, m->block, "fmi2GetFMUstate");
    if (!head) return fmi2Error;
    *FMUstate = head;
    return fmi2OK;
}

/* The glue's invariants of a state's status; 0, or 1 with the field named in `error`. */
static int status_problem(const InstanceStatus *s, char *error, size_t size)
{
    if (s->phase < PHASE_INSTANTIATED || s->phase > PHASE_TERMINATED)
        snprintf(error, size, "the life-cycle phase %d is not one of the glue's", s->phase);
    else if (s->failed < FAILED_NONE || s->failed > FAILED_ERROR)
        snprintf(error, size, "the failure flag %d is not 0, 1 or 2", s->failed);
    else if (s->failed == FAILED_STEP && s->phase != PHASE_RUNNING && s->phase != PHASE_TERMINATED)
        snprintf(error, size, "a failed step (failure flag 1) in phase %d, before the steps", s->phase);
    else if ((s->outputs_stale != 0 && s->outputs_stale != 1) || (s->continuous_time != 0 && s->continuous_time != 1))
        snprintf(error, size, "the Model Exchange flags (%d, %d) are not 0 or 1", s->outputs_stale, s->continuous_time);
    else if (!memchr(s->failure, '\0', sizeof s->failure))
        snprintf(error, size, "the failure text is not NUL-terminated");
    else if (!isfinite(s->time) || fabs(s->time) > MODEL_TIME_BOUND)
        snprintf(error, size, "the time %g s is not finite or beyond the FMUs' time bound of %g s", s->time,
                 MODEL_TIME_BOUND);
    else
        return 0;
    return 1;
}

/* Every check of the block `block` (a state's) before it is restored into `m`; 0 or 1 (`error`). */
static int block_problem(ModelInstance *m, const unsigned char *block, char *error, size_t size)
{
    unsigned char *scratch = malloc(m->block_size);
    if (!scratch) {
        snprintf(error, size, "out of memory to check it");
        return 1;
    }
    memcpy(scratch, block, m->block_size);
    ModelInstance candidate = *m;   /* over the copy; logs nothing, owns nothing */
    candidate.callbacks.logger = NULL;
    candidate.logging_on = fmi2False;
    candidate.free_runtime = NULL;
    candidate.block = scratch;
    candidate.status = (InstanceStatus *)scratch;
    candidate.r = (double *)(scratch + ((unsigned char *)m->r - m->block));
    candidate.i = (int *)(scratch + ((unsigned char *)m->i - m->block));
    candidate.state = scratch + ((unsigned char *)m->state - m->block);
    const void *saved = block + ((unsigned char *)m->state - m->block);
    int problem = status_problem(candidate.status, error, size);
    int healthy = candidate.status->phase >= PHASE_RUNNING && candidate.status->failed == FAILED_NONE;
    for (size_t vr = 0; vr < N_VARIABLES && healthy && !problem; vr++)   /* every successful call left them finite */
        if (VARIABLE_CAUSALITY[vr] == 'o' && VARIABLE_KIND[vr] == 'r' && !isfinite(candidate.r[vr])) {
            snprintf(error, size, "output %s = %g is not finite in a state that has not failed", VARIABLE_NAMES[vr],
                     candidate.r[vr]);
            problem = 1;
        }
    problem = problem || model_state_problem(&candidate, saved, error, size);
    free(scratch);
    return problem;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    ModelInstance *m = model_enter(c, CALL_FMUstate, "fmi2SetFMUstate");
    if (!m) return fmi2Error;
    StateHead *head = state_of(m, FMUstate, "fmi2SetFMUstate");
    if (!head) return fmi2Error;
    char problem[384];
    if (block_problem(m, block_of(head), problem, sizeof problem))
        return model_fail(m, fmi2Error, "fmi2SetFMUstate: the FMU state is refused, nothing restored: %s", problem);
    memcpy(m->block, block_of(head), m->block_size);
    m->refusal_logged = 0;
    return model_state_restored(m);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    ModelInstance *m = model_enter(c, CALL_FMUstate, "fmi2FreeFMUstate");
    if (!m) return fmi2Error;
    if (!FMUstate) return model_fail(m, fmi2Error, "fmi2FreeFMUstate: no FMU state");
    if (!*FMUstate) return fmi2OK;   /* a NULL state: nothing to free */
    StateHead *head = state_of(m, *FMUstate, "fmi2FreeFMUstate");
    if (!head) return fmi2Error;
    head->tag = 0;
    free(head);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    ModelInstance *m = model_enter(c, CALL_FMUstate, "fmi2SerializedFMUstateSize");
    if (!m) return fmi2Error;
    if (!size) return model_fail(m, fmi2Error, "fmi2SerializedFMUstateSize: no place for the size");
    if (!state_of(m, FMUstate, "fmi2SerializedFMUstateSize")) return fmi2Error;
    *size = sizeof(StateHeader) + m->block_size;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    ModelInstance *m = model_enter(c, CALL_FMUstate, "fmi2SerializeFMUstate");
    if (!m) return fmi2Error;
    StateHead *head = state_of(m, FMUstate, "fmi2SerializeFMUstate");
    if (!head) return fmi2Error;
    if (!serializedState) return model_fail(m, fmi2Error, "fmi2SerializeFMUstate: no buffer");
    if (size < sizeof(StateHeader) + m->block_size)
        return model_fail(m, fmi2Error, "fmi2SerializeFMUstate: buffer of %zu bytes, %zu needed", size,
                          sizeof(StateHeader) + m->block_size);
    StateHeader header;
    memset(&header, 0, sizeof header);
    strncpy(header.magic, STATE_MAGIC, sizeof header.magic - 1);
    strncpy(header.token, INSTANTIATION_TOKEN, sizeof header.token - 1);
    header.size = m->block_size;
    memcpy(serializedState, &header, sizeof header);
    memcpy(serializedState + sizeof header, block_of(head), m->block_size);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    ModelInstance *m = model_enter(c, CALL_FMUstate, "fmi2DeSerializeFMUstate");
    StateHeader header;
    if (!m) return fmi2Error;
    if (!serializedState || !FMUstate) return model_fail(m, fmi2Error, "fmi2DeSerializeFMUstate: no bytes or place");
    if (size != sizeof header + m->block_size)
        return model_fail(m, fmi2Error, "fmi2DeSerializeFMUstate: %zu bytes, a state of this FMU has %zu", size,
                          sizeof header + m->block_size);
    memcpy(&header, serializedState, sizeof header);
    if (strncmp(header.magic, STATE_MAGIC, sizeof header.magic) != 0 ||
        strncmp(header.token, INSTANTIATION_TOKEN, sizeof header.token) != 0 || header.size != m->block_size)
        return model_fail(m, fmi2Error, "fmi2DeSerializeFMUstate: not a state of this FMU (%s %s)",
                          STATE_MAGIC, INSTANTIATION_TOKEN);
    StateHead *head = new_state(m, (const unsigned char *)serializedState + sizeof header, "fmi2DeSerializeFMUstate");
    if (!head) return fmi2Error;
    *FMUstate = head;
    return fmi2OK;
}
