/* tile_ring — the fixed ring of tile slots that terrain streams through.
 *
 * A ring has `slots` slots of `slot_bytes` each, carved from an arena once.
 * Each slot holds at most one tile, keyed by (level, x, y), in one of three
 * states: FREE, LOADING (claimed by a loader, data being written) or READY
 * (published, immutable until evicted). A generation number counts the
 * slot's claims, so a stale reference can be recognised.
 *
 * Protocol:
 *   loader:  tile_ring_claim -> fill ref.data -> tile_ring_publish
 *            (or tile_ring_abandon when the load fails)
 *   reader:  tile_ring_acquire (pins; only READY tiles are returned, and their
 *            data is complete) ... tile_ring_release (unpins)
 * Claiming evicts the least recently used READY slot that nobody pins; a
 * pinned or loading slot is never evicted. When every slot is pinned or
 * loading, claim reports RING_FULL and the caller draws a coarser level.
 *
 * Thread safety: acquire/release/publish/abandon/state may be called from any
 * thread. Claims and tile_ring_tick come from one thread (the scheduler). No
 * locks; no allocation after tile_ring_create. */
#ifndef VF_TILE_RING_H
#define VF_TILE_RING_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"

typedef enum tile_state { TILE_FREE = 0, TILE_LOADING = 1, TILE_READY = 2 } tile_state;

/* A tile's key packed in 64 bits: level (0..255), x and y (0..2^24-1). */
static inline uint64_t tile_key(unsigned level, uint32_t x, uint32_t y)
{
    return ((uint64_t)(level & 0xffu) << 48) | ((uint64_t)(x & 0xffffffu) << 24) |
           (uint64_t)(y & 0xffffffu);
}
/* The parts of a tile_key. */
static inline unsigned tile_key_level(uint64_t k) { return (unsigned)(k >> 48) & 0xffu; }
static inline uint32_t tile_key_x(uint64_t k) { return (uint32_t)(k >> 24) & 0xffffffu; }
static inline uint32_t tile_key_y(uint64_t k) { return (uint32_t)k & 0xffffffu; }
#define TILE_KEY_NONE UINT64_MAX

typedef struct tile_ref {
    uint32_t slot;
    uint32_t gen;
    uint64_t key;
    void *data;      /* slot_bytes bytes, 64-byte aligned */
} tile_ref;

typedef struct tile_ring tile_ring;

typedef enum ring_claim {
    RING_CLAIMED = 0, /* ref is a LOADING slot for the key: fill, then publish */
    RING_PRESENT,     /* the key is already loading or ready: nothing to do */
    RING_FULL         /* every slot is pinned or loading */
} ring_claim;

/* Arena bytes a ring needs (0 on overflow). */
size_t tile_ring_bytes(uint32_t slots, size_t slot_bytes);

/* Creates the ring in a. slots in [1, 65536]; slot_bytes >= 1. */
vf_status tile_ring_create(arena *a, uint32_t slots, size_t slot_bytes, tile_ring **out,
                           vf_err *e);

uint32_t tile_ring_slots(const tile_ring *r);
size_t tile_ring_slot_bytes(const tile_ring *r);

/* Scheduler thread: claims a slot for key (evicting LRU). */
ring_claim tile_ring_claim(tile_ring *r, uint64_t key, tile_ref *out);

/* Loader: the slot's data is complete; readers may now see it. */
void tile_ring_publish(tile_ring *r, const tile_ref *ref);

/* Loader: the load failed; the slot returns to FREE. */
void tile_ring_abandon(tile_ring *r, const tile_ref *ref);

/* Any thread: pins the READY tile for key; returns 1 and fills out, or 0 when
 * the tile is absent or still loading. Marks the slot as used this tick. */
int tile_ring_acquire(tile_ring *r, uint64_t key, tile_ref *out);

/* Any thread: unpins a tile from tile_ring_acquire. */
void tile_ring_release(tile_ring *r, const tile_ref *ref);

/* Any thread: the state of key (TILE_FREE when absent). */
tile_state tile_ring_state(const tile_ring *r, uint64_t key);

/* Scheduler thread: advances the LRU clock (once per frame). */
void tile_ring_tick(tile_ring *r);

/* Counts for stats: slots READY, LOADING, pinned. */
void tile_ring_counts(const tile_ring *r, uint32_t *ready, uint32_t *loading, uint32_t *pinned);

#endif
