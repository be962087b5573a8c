/* arena — bump allocation from one caller-owned block.
 *
 * Invariants: base is 64-byte aligned; used <= cap; high >= used and only
 * grows. Memory handed out stays valid until the arena is rewound below it.
 * The block belongs to whoever called arena_init; the arena never frees it. */
#include "arena.h"

#include <stdatomic.h>
#include <stdio.h>
#include <string.h>

void arena_fault_arm(arena_fault *f, long n)
{
    atomic_store_explicit(&f->fired, 0, memory_order_relaxed);
    atomic_store_explicit(&f->left, n > 0 ? n : 0, memory_order_relaxed);
}

/* 1 when this push is the armed one. The load keeps a disarmed countdown
 * from being decremented below zero on every push. */
static int fault_fires(arena_fault *f)
{
    if (atomic_load_explicit(&f->left, memory_order_relaxed) <= 0)
        return 0;
    if (atomic_fetch_sub_explicit(&f->left, 1, memory_order_relaxed) != 1)
        return 0;
    atomic_fetch_add_explicit(&f->fired, 1, memory_order_relaxed);
    return 1;
}

void arena_init(arena *a, void *mem, size_t size, const char *name)
{
    uintptr_t p = (uintptr_t)mem;
    uintptr_t aligned = (p + 63u) & ~(uintptr_t)63u;
    size_t skip = (size_t)(aligned - p);
    memset(a, 0, sizeof *a);
    a->name = name ? name : "arena";
    if (!mem || size <= skip)
        return; /* an empty arena: every push fails with a message */
    a->base = (unsigned char *)aligned;
    a->cap = size - skip;
}

/* Debug builds poison at most this much of a push or a rewind: its first
 * bytes, where a read of memory never written (or already freed) shows.
 * Tools reserve multi-GiB arenas lazily and carve sub-arenas of all that is
 * free; filling those whole would commit every page. */
#define POISON_MAX ((size_t)1 << 20)

/* arena_push without the poison fill. */
static void *push_raw(arena *a, size_t size, size_t align)
{
    if (align == 0)
        align = 1;
    if ((align & (align - 1)) != 0 || align > 4096) {
        snprintf(a->error, sizeof a->error, "%s: bad alignment %zu", a->name, align);
        return NULL;
    }
    if (a->fault && fault_fires(a->fault)) {
        snprintf(a->error, sizeof a->error, "%s: %zu bytes requested: injected fault", a->name,
                 size);
        return NULL;
    }
    /* Align the address, not the offset: base is only 64-byte aligned. */
    uintptr_t at = (uintptr_t)a->base + a->used;
    size_t pad = (size_t)((align - (at & (align - 1))) & (align - 1));
    size_t start = a->used + pad;
    if (!a->base || pad > a->cap - a->used || size > a->cap - start) {
        snprintf(a->error, sizeof a->error, "%s: %zu bytes requested, %zu free of %zu",
                 a->name, size, a->cap - a->used, a->cap);
        return NULL;
    }
    a->used = start + size;
    if (a->used > a->high)
        a->high = a->used;
    return a->base + start;
}

void *arena_push(arena *a, size_t size, size_t align)
{
    void *p = push_raw(a, size, align);
#ifdef VF_POISON
    if (p)
        memset(p, 0xCD, size < POISON_MAX ? size : POISON_MAX);
#endif
    return p;
}

void *arena_push_keep(arena *a, size_t size, size_t align) { return push_raw(a, size, align); }

void *arena_push_zero(arena *a, size_t size, size_t align)
{
    void *p = arena_push(a, size, align);
    if (p)
        memset(p, 0, size);
    return p;
}

void *arena_push_array(arena *a, size_t count, size_t size, size_t align)
{
    if (size != 0 && count > SIZE_MAX / size) {
        snprintf(a->error, sizeof a->error, "%s: %zu x %zu bytes overflows", a->name, count,
                 size);
        return NULL;
    }
    return arena_push(a, count * size, align);
}

vf_status arena_sub(arena *a, arena *child, size_t size, const char *name, vf_err *e)
{
    void *mem = arena_push(a, size, 64);
    if (!mem) {
        arena_init(child, NULL, 0, name);
        return err_set(e, VF_ERR_NOMEM, "sub-arena %s (%zu bytes): %s", name ? name : "?",
                       size, a->error);
    }
    arena_init(child, mem, size, name);
    child->fault = a->fault;
    return VF_OK;
}

void arena_prefault(const arena *a, size_t from, size_t to)
{
    to = to < a->cap ? to : a->cap;
    volatile unsigned char *base = a->base;
    for (size_t q = from & ~(size_t)4095; q < to; q += 4096) {
        unsigned char b = base[q];
        base[q] = b;
    }
}

void arena_rewind(arena *a, arena_mark m)
{
    if (m > a->used)
        return; /* a mark from the future: ignore rather than corrupt */
#ifdef VF_POISON
    memset(a->base + m, 0xDD, a->used - m < POISON_MAX ? a->used - m : POISON_MAX);
#endif
    a->used = m;
}
