/* fuzz_raster — the shared body of the raster-reader libFuzzer targets.
 * Any status is fine; a crash, leak, hang or out-of-bounds access is not.
 * A decoded raster also goes through the statistics pass `vfly info` runs. */
#ifndef VF_FUZZ_RASTER_H
#define VF_FUZZ_RASTER_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "fmt.h"
#include "plat.h"
#include "raster.h"

typedef vf_status (*fuzz_reader)(const uint8_t *buf, size_t len, arena *a, raster *out,
                                 vf_err *e);

static inline int fuzz_raster(const uint8_t *data, size_t size, fuzz_reader read)
{
    static void *mem;
    static const size_t cap = (size_t)1 << 30;
    if (!mem && !(mem = plat_mem_reserve(cap)))
        return 0;
    arena a;
    arena_init(&a, mem, cap, "fuzz");
    raster r;
    vf_err e;
    if (read(data, size, &a, &r, &e) == VF_OK) {
        fmt_stats s;
        fmt_stats_compute(&r, &s);
    }
    return 0;
}

#endif
