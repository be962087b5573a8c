/* libFuzzer target: SRTM HGT. The first up to 15 bytes (to a NUL) are the
 * file name whose origin is parsed; the rest is the tile (only the two
 * exact sizes are tiles). Also runs content detection on the whole input.
 * Seeds: tests/corpus/hgt/. */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "arena.h"
#include "fmt_hgt.h"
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
    char name[16];
    size_t nl = 0;
    while (nl < size && nl < 15 && data[nl])
        nl++;
    memcpy(name, data, nl);
    name[nl] = 0;
    size_t skip = nl < size ? nl + 1 : nl;
    (void)fmt_detect(data, size);
    raster r;
    vf_err e;
    int lat, lon;
    (void)fmt_hgt_name_origin(name, &lat, &lon);
    (void)fmt_hgt_read(data + skip, size - skip, name, &a, &r, &e);
    return 0;
}
