/* libFuzzer target: an ENVI header and raw data. The input is split at the
 * first NUL byte: header text before it, sample bytes after. Seeds:
 * tests/corpus/raw/. */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "arena.h"
#include "fmt_raw.h"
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
    const uint8_t *nul = memchr(data, 0, size);
    size_t hl = nul ? (size_t)(nul - data) : size;
    fmt_raw_layout l;
    vf_err e;
    if (fmt_raw_parse_envi((const char *)data, hl, &l, &e) != VF_OK)
        return 0;
    raster r;
    const uint8_t *body = nul ? nul + 1 : data + size;
    if (fmt_raw_read(body, size - (size_t)(body - data), &l, &a, &r, &e) == VF_OK) {
        fmt_stats s;
        fmt_stats_compute(&r, &s);
    }
    return 0;
}
