/* alloc_count — weak --wrap=malloc counters (see alloc_count.h). */
#include "alloc_count.h"

#include <stdatomic.h>
#include <stdlib.h>

static _Atomic uint64_t count, probes;

void *__real_malloc(size_t n);
void *__real_calloc(size_t n, size_t s);
void *__real_realloc(void *p, size_t n);
void __real_free(void *p);
void *__wrap_malloc(size_t n) __attribute__((weak));
void *__wrap_calloc(size_t n, size_t s) __attribute__((weak));
void *__wrap_realloc(void *p, size_t n) __attribute__((weak));
void __wrap_free(void *p) __attribute__((weak));
uint64_t test_alloc_count(void) __attribute__((weak));

void *__wrap_malloc(size_t n)
{
    atomic_fetch_add_explicit(&count, 1, memory_order_relaxed);
    return __real_malloc(n);
}
void *__wrap_calloc(size_t n, size_t s)
{
    atomic_fetch_add_explicit(&count, 1, memory_order_relaxed);
    return __real_calloc(n, s);
}
void *__wrap_realloc(void *p, size_t n)
{
    atomic_fetch_add_explicit(&count, 1, memory_order_relaxed);
    return __real_realloc(p, n);
}
void __wrap_free(void *p) { __real_free(p); }

uint64_t alloc_count_now(void)
{
    if (test_alloc_count)
        return test_alloc_count();
    /* probe: is malloc really routed through the wrapper? */
    uint64_t before = atomic_load_explicit(&count, memory_order_relaxed);
    void *volatile p = malloc(1);
    free(p);
    uint64_t after = atomic_load_explicit(&count, memory_order_relaxed);
    if (after == before)
        return UINT64_MAX;
    /* the probes themselves are not counted */
    return after - atomic_fetch_add_explicit(&probes, 1, memory_order_relaxed) - 1;
}
