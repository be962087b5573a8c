/* libFuzzer target: the SLC/TEX volume reader on arbitrary bytes; a decoded
 * volume is re-encoded and must read back identically. Seeds:
 * tests/corpus/slc/. */
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "arena.h"
#include "fmt_slc.h"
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
    vol8 v, back;
    vf_err e;
    if (fmt_slc_read(data, size, &a, &v, &e) != VF_OK)
        return 0;
    size_t n = (size_t)v.nx * v.ny * v.nz * v.channels;
    if (n > ((size_t)1 << 24))
        return 0;
    uint8_t *buf;
    size_t len;
    if (fmt_slc_encode(&v, 1, &a, &buf, &len, &e) != VF_OK)
        abort();
    if (fmt_slc_read(buf, len, &a, &back, &e) != VF_OK || memcmp(back.data, v.data, n))
        abort();
    return 0;
}
