/* alloc_count — counts the process's heap allocations, for `vfly fly`'s
 * allocs_in_loop line.
 *
 * The binaries are linked with -Wl,--wrap=malloc,calloc,realloc (the test
 * binaries always; build/vfly too): every call to malloc from any object
 * linked into the executable goes through __wrap_malloc. This file provides
 * weak wrappers that count; the test binaries' strong ones (tests/testutil.c)
 * take precedence and alloc_count_now() reads those instead. Allocations
 * made inside shared libraries (libc's own, SDL's) are not seen: the count
 * covers vfly's code, which is what the contract is about. */
#ifndef VF_ALLOC_COUNT_H
#define VF_ALLOC_COUNT_H

#include <stdint.h>

/* Allocations counted so far, or UINT64_MAX when the binary was linked
 * without the wrappers (the count cannot be measured). */
uint64_t alloc_count_now(void);

#endif
