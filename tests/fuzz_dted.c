/* libFuzzer target: the dted reader on arbitrary bytes. Any status is fine;
 * a crash, leak, hang or out-of-bounds access is not. Seeds: tests/corpus/dted/. */
#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "fmt_dted.h"
#include "plat.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static void *mem;
    static const size_t cap = (size_t)1 << 30;
    if (!mem && !(mem = plat_mem_reserve(cap)))
        return 0;
    arena a;
    arena_init(&a, mem, cap, "fuzz");
    raster r;
    vf_err e;
    if (fmt_dted_read(data, size, &a, &r, &e) == VF_OK) {
        fmt_stats s;
        fmt_stats_compute(&r, &s);
    }
    return 0;
}
