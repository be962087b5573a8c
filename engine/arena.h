/* arena — bump allocation from a caller-owned block.
 *
 * An arena never frees piece by piece: it is rewound to a mark. Sub-arenas
 * (frame scratch, tiles, scene) are carved from a parent once, at start, and
 * then live their own life. Exhaustion returns NULL and records a message in
 * the arena (arena_error); it never aborts. Not thread safe: each arena has
 * one owner thread at a time (workers get their own scratch sub-arenas). */
#ifndef VF_ARENA_H
#define VF_ARENA_H

#include <stddef.h>
#include <stdint.h>

#include "err.h"

/* Fault injection for tests (as SQLite's faultsim): a countdown shared by an
 * arena and every sub-arena carved from it after it is set. Armed with n, the
 * n-th push counted from then fails once, as if the arena were full, with the
 * message "injected fault"; later pushes succeed again, so a path that went on
 * after a failure instead of returning shows up. Pushes on any thread count
 * (relaxed atomics: the count only needs to be exact when one thread pushes). */
typedef struct arena_fault {
    _Atomic long left;  /* pushes until the failing one; <= 0 = disarmed */
    _Atomic long fired; /* failures injected since armed */
} arena_fault;

/* Arms f so that the n-th push from now fails (n >= 1); n <= 0 disarms. */
void arena_fault_arm(arena_fault *f, long n);

typedef struct arena {
    unsigned char *base;
    size_t cap;
    size_t used;
    size_t high;          /* high-water mark of used */
    const char *name;     /* static string, for reports */
    char error[96];       /* last exhaustion, "" when none */
    arena_fault *fault;   /* tests only: NULL, or the countdown this arena and its
                             later sub-arenas share (arena_fault_arm) */
} arena;

/* Starts an arena over [mem, mem+size). mem is aligned up to 64 bytes. */
void arena_init(arena *a, void *mem, size_t size, const char *name);

/* size bytes aligned to align (a power of two, <= 4096); NULL when the arena
 * cannot hold them. Debug builds (VF_POISON) fill new memory with 0xCD
 * (its first MiB: a lazily reserved arena stays uncommitted). */
void *arena_push(arena *a, size_t size, size_t align);

/* As arena_push, but the bytes keep what they held, in debug builds too:
 * for a caller that staged data past the arena's top (at base + used, in
 * memory it owns) and now claims it in place, without a copy. */
void *arena_push_keep(arena *a, size_t size, size_t align);

/* As arena_push, zero-filled. */
void *arena_push_zero(arena *a, size_t size, size_t align);

/* count * size with overflow check; NULL on overflow or exhaustion. */
void *arena_push_array(arena *a, size_t count, size_t size, size_t align);

/* Carves a child arena of size bytes from a (64-byte aligned). */
vf_status arena_sub(arena *a, arena *child, size_t size, const char *name, vf_err *e);

typedef size_t arena_mark;
static inline arena_mark arena_get_mark(const arena *a) { return a->used; }
/* Frees everything pushed since m. Debug builds poison it with 0xDD (its
 * first MiB). */
void arena_rewind(arena *a, arena_mark m);

static inline size_t arena_free_bytes(const arena *a) { return a->cap - a->used; }

/* Rewrites one byte of every page of a's bytes [from, to) (offsets from
 * its base, clamped to its capacity) with its own value, so the OS commits
 * the pages now, not in the first frame or chunk that writes them (a first
 * write faults: ~1 ms per MB measured). Contents are unchanged. */
void arena_prefault(const arena *a, size_t from, size_t to);

#endif
