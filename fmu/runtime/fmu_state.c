/* FMU state snapshots, for both FMI APIs: made and listed by the instance that owns them, looked
 * up before use, serialised behind a header that names the FMU. fmi2_api.c and fmi3_api.c check
 * the call sequence and call the functions below (instance.h, "FMU state"); the messages name the
 * API's own functions and spelling (FMUstate in FMI 2, FMUState in FMI 3).
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "instance.h"

#define STATE_WORD(c) ((c)->fmi3 ? "FMUState" : "FMUstate")
#define SERIALIZE(c) ((c)->fmi3 ? "fmi3SerializeFMUState" : "fmi2SerializeFMUstate")
#define DESERIALIZE(c) ((c)->fmi3 ? "fmi3DeserializeFMUState" : "fmi2DeSerializeFMUstate")
#define REFUSE(...) do { log_message(c, fmi2Error, LOG_ERROR, __VA_ARGS__); return -1; } while (0)

/* --- snapshots in memory -------------------------------------------------------------- */
static void *alloc(ModelInstance *c, size_t size) {
    return c->cb.allocateMemory ? c->cb.allocateMemory(1, size) : calloc(1, size);
}

static void release(ModelInstance *c, void *p) {
    if (c->cb.freeMemory) c->cb.freeMemory(p);
    else free(p);
}

#define STATE_MAGIC 0x534d524f424f5453ULL   /* "SMROBOTS" */
struct StateBox {
    unsigned long long magic, token;        /* STATE_MAGIC and the token of the instance that made it */
    StateBox *next;
    ModelData d;
};

static StateBox *state_new(ModelInstance *c) {
    StateBox *b = (StateBox *)alloc(c, sizeof *b);
    if (!b) return NULL;
    b->magic = STATE_MAGIC;
    b->token = c->token;
    b->next = c->states;
    c->states = b;
    return b;
}

static StateBox **find_state(ModelInstance *c, void *state) {
    for (StateBox **p = &c->states; *p; p = &(*p)->next)
        if ((void *)*p == state) return (*p)->magic == STATE_MAGIC && (*p)->token == c->token ? p : NULL;
    return NULL;
}

/* The snapshot behind a handle, or NULL: not one of this instance's. */
static ModelData *state_data(ModelInstance *c, void *state) {
    StateBox **p = state ? find_state(c, state) : NULL;
    return p ? &(*p)->d : NULL;
}

static int state_free(ModelInstance *c, void *state) {
    StateBox **p = find_state(c, state);
    if (!p) return -1;
    StateBox *b = *p;
    *p = b->next;
    b->magic = 0;                           /* a stale handle to freed memory no longer looks like a state */
    release(c, b);
    return 0;
}

void instance_states_free(ModelInstance *c) {
    while (c->states) state_free(c, c->states);
}

/* The snapshot behind a handle, or NULL with the message that it is not this instance's. */
static ModelData *ours(ModelInstance *c, const char *fn, void *state) {
    ModelData *d = state_data(c, state);
    if (!d)
        log_message(c, fmi2Error, LOG_ERROR,
                    "%s: %s %p was not made by this instance (%s): a state is used only by the instance that made "
                    "it, another instance's or FMU's passes through %s and %s",
                    fn, STATE_WORD(c), state, c->name, SERIALIZE(c), DESERIALIZE(c));
    return d;
}

/* *state's snapshot, a new one if *state is NULL; NULL with a message. */
static ModelData *ours_or_new(ModelInstance *c, const char *fn, void **state) {
    if (*state) return ours(c, fn, *state);
    StateBox *made = state_new(c);
    if (!made) {
        log_message(c, fmi2Error, LOG_ERROR, "%s: out of memory", fn);
        return NULL;
    }
    *state = made;
    return &made->d;
}

/* 0, or -1 with a message: a deserialized state whose time or values are not finite, or whose
 * parameters and inputs leave their declared ranges. */
static int check_values(ModelInstance *c, const ModelData *d, const char *fn) {
    if (!isfinite(d->time)) REFUSE("%s: the state's time %g is not finite", fn, d->time);
    for (int i = 0; i < N_REALS; i++) {
        const VarInfo *v = &MODEL_VARS[i];
        if (!isfinite(d->r[i])) REFUSE("%s: the state's value %g for %s is not finite", fn, d->r[i], v->name);
        if ((v->kind == VK_PARAMETER || v->kind == VK_INPUT) && !(d->r[i] >= v->min && d->r[i] <= v->max))
            REFUSE("%s: the state's value %g for %s is outside its range [%g, %g]", fn, d->r[i], v->name, v->min,
                   v->max);
    }
    for (int k = 0; k < N_EVENTS; k++)
        if ((d->cond[k] != 0 && d->cond[k] != 1) || !isfinite(d->band[k]) || d->band[k] < 0)
            REFUSE("%s: the state's event indicator %d is malformed", fn, k);
    if (!isfinite(d->solver.h) || d->solver.h < 0 || (d->solver.rejected != 0 && d->solver.rejected != 1) ||
        (d->failed != 0 && d->failed != 1))
        REFUSE("%s: the state's integrator memory is malformed", fn);
    return 0;
}

/* --- serialised: a ModelData behind a header with a hash of the instantiation token ---- */
static const char SERIAL_MAGIC[8] = {'S', 'M', 'R', 'O', 'B', 'O', 'T', '1'};
typedef struct { char magic[8]; uint64_t token; uint64_t size; } SerialHeader;

static uint64_t token_hash(void) {          /* FNV-1a of the instantiation token */
    uint64_t h = 1469598103934665603ULL;
    for (const char *s = INSTANTIATION_TOKEN; *s; s++) h = (h ^ (unsigned char)*s) * 1099511628211ULL;
    return h;
}

static size_t serialized_size(void) { return sizeof(SerialHeader) + sizeof(ModelData); }

static int check_serialized(ModelInstance *c, const char *fn, const fmi2Byte *in, size_t size) {
    SerialHeader h;
    if (size < sizeof h) REFUSE("%s: %zu bytes are not a serialized smarobot FMU state", fn, size);
    memcpy(&h, in, sizeof h);
    if (memcmp(h.magic, SERIAL_MAGIC, sizeof h.magic)) REFUSE("%s: not a serialized smarobot FMU state", fn);
    if (h.token != token_hash() || h.size != sizeof(ModelData))
        REFUSE("%s: the state was serialized by a different FMU (model token mismatch)", fn);
    if (size != serialized_size())
        REFUSE("%s: %zu bytes given, a state of this FMU has %zu", fn, size, serialized_size());
    return 0;
}

/* --- the API's functions -------------------------------------------------------------- */
int fmu_state_get(ModelInstance *c, const char *fn, void **state) {
    if (!state) REFUSE("%s: %s is NULL", fn, STATE_WORD(c));
    ModelData *d = ours_or_new(c, fn, state);
    if (!d) return -1;
    memcpy(d, &c->d, sizeof(ModelData));
    return 0;
}

int fmu_state_set(ModelInstance *c, const char *fn, void *state) {
    if (!state) REFUSE("%s: %s is NULL", fn, STATE_WORD(c));
    const ModelData *d = ours(c, fn, state);
    if (!d) return -1;
    memcpy(&c->d, d, sizeof(ModelData));
    if (c->state == S_ERROR && !c->d.failed) c->state = c->type == fmi2CoSimulation ? S_STEP_COMPLETE : S_EVENT_MODE;
    c->dirty = 1;
    return 0;
}

int fmu_state_free(ModelInstance *c, const char *fn, void **state) {
    if (!state) REFUSE("%s: %s is NULL", fn, STATE_WORD(c));
    if (*state && !ours(c, fn, *state)) return -1;
    if (*state) state_free(c, *state);
    *state = NULL;
    return 0;
}

int fmu_state_size(ModelInstance *c, const char *fn, void *state, size_t *size) {
    if (!state || !size) REFUSE("%s: %s or size is NULL", fn, STATE_WORD(c));
    if (!ours(c, fn, state)) return -1;
    *size = serialized_size();
    return 0;
}

int fmu_state_serialize(ModelInstance *c, const char *fn, void *state, fmi2Byte *out, size_t size) {
    if (!state || !out) REFUSE("%s: %s or serializedState is NULL", fn, STATE_WORD(c));
    const ModelData *d = ours(c, fn, state);
    if (!d) return -1;
    if (size < serialized_size()) REFUSE("%s: buffer of %zu bytes is too small (%zu needed)", fn, size,
                                         serialized_size());
    SerialHeader h;
    memcpy(h.magic, SERIAL_MAGIC, sizeof h.magic);
    h.token = token_hash();
    h.size = sizeof(ModelData);
    memcpy(out, &h, sizeof h);
    memcpy(out + sizeof h, d, sizeof(ModelData));
    return 0;
}

int fmu_state_deserialize(ModelInstance *c, const char *fn, const fmi2Byte *in, size_t size, void **state) {
    if (!in || !state) REFUSE("%s: serializedState or %s is NULL", fn, STATE_WORD(c));
    if (check_serialized(c, fn, in, size)) return -1;
    ModelData *tmp = (ModelData *)alloc(c, sizeof(ModelData));   /* checked before a state is touched */
    if (!tmp) REFUSE("%s: out of memory", fn);
    memcpy(tmp, in + sizeof(SerialHeader), sizeof(ModelData));
    ModelData *d = check_values(c, tmp, fn) ? NULL : ours_or_new(c, fn, state);
    if (d) memcpy(d, tmp, sizeof(ModelData));
    release(c, tmp);
    return d ? 0 : -1;
}
