/* tile_ring — fixed tile slots with lock-free publish, pin and evict.
 *
 * Per slot, `sg` packs (generation << 2 | state). It is the slot's one source
 * of truth: the key and data of a slot are only meaningful for the sg value
 * under which they were read.
 *
 * Publication: the claimer writes `key` and sets sg to LOADING; the loader
 * writes data and stores sg = READY with release. A reader that loads READY
 * with acquire sees the data and the key complete (the claimer's writes
 * happen-before the loader's through the hand-off of the ref, and the
 * loader's release store carries them to the reader).
 *
 * Pin versus evict (the only real race): a reader increments `pins`, then
 * re-reads sg; the evicting claimer changes sg with a CAS, then reads
 * `pins`. All four operations are seq_cst, so in their single total order
 * either the reader's re-read follows the CAS (the reader sees a new sg and
 * backs off) or the claimer's read of pins follows the increment (the
 * claimer sees the pin and backs off). Never both proceed.
 *
 * LRU: `used` holds the tick of the last acquire; claims take FREE slots
 * first, then the READY slot with the oldest tick and no pins. */
#include "tile_ring.h"

#include <stdatomic.h>
#include <string.h>

typedef struct ring_slot {
    _Atomic uint32_t sg;
    _Atomic uint32_t pins;
    _Atomic uint64_t key;
    _Atomic uint64_t used;
    unsigned char *data;
} ring_slot;

struct tile_ring {
    uint32_t nslots;
    size_t slot_bytes;
    _Atomic uint64_t tick;
    ring_slot *slots;
};

#define SG(gen, st) (((uint32_t)(gen) << 2) | (uint32_t)(st))
#define SG_STATE(sg) ((tile_state)((sg)&3u))
#define SG_GEN(sg) ((sg) >> 2)

static size_t round64(size_t n) { return (n + 63u) & ~(size_t)63u; }

size_t tile_ring_bytes(uint32_t slots, size_t slot_bytes)
{
    if (slots == 0 || slot_bytes == 0 || slot_bytes > SIZE_MAX / 2)
        return 0;
    size_t per = round64(slot_bytes);
    if (per > (SIZE_MAX - 4096) / slots)
        return 0;
    return round64(sizeof(tile_ring)) + round64((size_t)slots * sizeof(ring_slot)) +
           (size_t)slots * per + 192;
}

vf_status tile_ring_create(arena *a, uint32_t slots, size_t slot_bytes, tile_ring **out,
                           vf_err *e)
{
    *out = NULL;
    if (slots < 1 || slots > 65536 || slot_bytes < 1)
        return err_set(e, VF_ERR_RANGE, "tile ring: %u slots of %zu bytes", slots, slot_bytes);
    size_t need = tile_ring_bytes(slots, slot_bytes);
    if (need == 0 || need > arena_free_bytes(a))
        return err_set(e, VF_ERR_NOMEM, "tile ring: %u slots x %zu bytes need %zu bytes, %zu free",
                       slots, slot_bytes, need, arena_free_bytes(a));
    tile_ring *r = arena_push_zero(a, sizeof *r, 64);
    ring_slot *s = r ? arena_push_zero(a, (size_t)slots * sizeof *s, 64) : NULL;
    unsigned char *data = s ? arena_push(a, (size_t)slots * round64(slot_bytes), 64) : NULL;
    if (!data)
        return err_set(e, VF_ERR_NOMEM, "tile ring: %s", a->error);
    r->nslots = slots;
    r->slot_bytes = slot_bytes;
    r->slots = s;
    atomic_init(&r->tick, 1);
    for (uint32_t i = 0; i < slots; i++) {
        atomic_init(&s[i].sg, SG(0, TILE_FREE));
        atomic_init(&s[i].pins, 0);
        atomic_init(&s[i].key, TILE_KEY_NONE);
        atomic_init(&s[i].used, 0);
        s[i].data = data + (size_t)i * round64(slot_bytes);
    }
    *out = r;
    return VF_OK;
}

uint32_t tile_ring_slots(const tile_ring *r) { return r->nslots; }
size_t tile_ring_slot_bytes(const tile_ring *r) { return r->slot_bytes; }

/* Index of the slot holding key in a non-FREE state, with its sg; -1 if none. */
static int64_t find(const tile_ring *r, uint64_t key, uint32_t *sg_out)
{
    for (uint32_t i = 0; i < r->nslots; i++) {
        ring_slot *s = &r->slots[i];
        if (atomic_load_explicit(&s->key, memory_order_relaxed) != key)
            continue;
        uint32_t sg = atomic_load_explicit(&s->sg, memory_order_acquire);
        if (SG_STATE(sg) == TILE_FREE)
            continue;
        /* The key must still belong to this sg: re-read after sg. */
        if (atomic_load_explicit(&s->key, memory_order_relaxed) != key)
            continue;
        *sg_out = sg;
        return i;
    }
    return -1;
}

ring_claim tile_ring_claim(tile_ring *r, uint64_t key, tile_ref *out)
{
    uint32_t sg;
    if (find(r, key, &sg) >= 0)
        return RING_PRESENT;
    for (int pass = 0; pass < 2; pass++) {
        /* Candidate: a FREE slot, else the least recently used READY one. */
        int64_t best = -1;
        uint64_t best_used = UINT64_MAX;
        for (uint32_t i = 0; i < r->nslots; i++) {
            ring_slot *s = &r->slots[i];
            uint32_t v = atomic_load_explicit(&s->sg, memory_order_relaxed);
            if (SG_STATE(v) == TILE_FREE) {
                best = i;
                break;
            }
            if (SG_STATE(v) != TILE_READY ||
                atomic_load_explicit(&s->pins, memory_order_relaxed) != 0)
                continue;
            uint64_t u = atomic_load_explicit(&s->used, memory_order_relaxed);
            if (u < best_used) {
                best_used = u;
                best = i;
            }
        }
        if (best < 0)
            return RING_FULL;
        ring_slot *s = &r->slots[best];
        uint32_t old = atomic_load_explicit(&s->sg, memory_order_relaxed);
        if (SG_STATE(old) == TILE_LOADING)
            continue;
        uint32_t claimed = SG(SG_GEN(old) + 1, TILE_LOADING);
        if (!atomic_compare_exchange_strong(&s->sg, &old, claimed))
            continue; /* it changed under us (a publish or abandon); rescan */
        if (atomic_load(&s->pins) != 0) {
            /* A reader pinned it between our scan and the CAS: keep the
             * tile (its data is untouched) under the new generation. */
            atomic_store(&s->sg, SG(SG_GEN(claimed), SG_STATE(old)));
            continue;
        }
        atomic_store_explicit(&s->key, key, memory_order_relaxed);
        atomic_store_explicit(&s->used, atomic_load(&r->tick), memory_order_relaxed);
        out->slot = (uint32_t)best;
        out->gen = SG_GEN(claimed);
        out->key = key;
        out->data = s->data;
        return RING_CLAIMED;
    }
    return RING_FULL;
}

void tile_ring_publish(tile_ring *r, const tile_ref *ref)
{
    ring_slot *s = &r->slots[ref->slot];
    /* release: the loader's writes to data become visible with READY. */
    atomic_store_explicit(&s->sg, SG(ref->gen, TILE_READY), memory_order_release);
}

void tile_ring_abandon(tile_ring *r, const tile_ref *ref)
{
    ring_slot *s = &r->slots[ref->slot];
    atomic_store_explicit(&s->key, TILE_KEY_NONE, memory_order_relaxed);
    atomic_store_explicit(&s->sg, SG(ref->gen, TILE_FREE), memory_order_release);
}

int tile_ring_acquire(tile_ring *r, uint64_t key, tile_ref *out)
{
    uint32_t sg;
    int64_t i = find(r, key, &sg);
    if (i < 0 || SG_STATE(sg) != TILE_READY)
        return 0;
    ring_slot *s = &r->slots[i];
    atomic_fetch_add(&s->pins, 1); /* seq_cst: see the pin/evict note above */
    if (atomic_load(&s->sg) != sg || atomic_load_explicit(&s->key, memory_order_relaxed) != key) {
        atomic_fetch_sub(&s->pins, 1);
        return 0;
    }
    atomic_store_explicit(&s->used, atomic_load_explicit(&r->tick, memory_order_relaxed),
                          memory_order_relaxed);
    out->slot = (uint32_t)i;
    out->gen = SG_GEN(sg);
    out->key = key;
    out->data = s->data;
    return 1;
}

void tile_ring_release(tile_ring *r, const tile_ref *ref)
{
    atomic_fetch_sub_explicit(&r->slots[ref->slot].pins, 1, memory_order_release);
}

tile_state tile_ring_state(const tile_ring *r, uint64_t key)
{
    uint32_t sg;
    return find(r, key, &sg) < 0 ? TILE_FREE : SG_STATE(sg);
}

void tile_ring_tick(tile_ring *r)
{
    atomic_fetch_add_explicit(&r->tick, 1, memory_order_relaxed);
}

void tile_ring_counts(const tile_ring *r, uint32_t *ready, uint32_t *loading, uint32_t *pinned)
{
    uint32_t rd = 0, ld = 0, pn = 0;
    for (uint32_t i = 0; i < r->nslots; i++) {
        tile_state st = SG_STATE(atomic_load_explicit(&r->slots[i].sg, memory_order_relaxed));
        rd += st == TILE_READY;
        ld += st == TILE_LOADING;
        pn += atomic_load_explicit(&r->slots[i].pins, memory_order_relaxed) != 0;
    }
    if (ready)
        *ready = rd;
    if (loading)
        *loading = ld;
    if (pinned)
        *pinned = pn;
}
