/* fmt_bytes — what every format reader and writer shares, below the
 * dispatcher (fmt.c): raster allocation under the size limits, type names,
 * big-endian loads and stores, and the writers' rounding. The readers
 * (fmt_dted, fmt_hgt, fmt_pnm, fmt_raw, fmt_sgi, fmt_slc) include this,
 * never fmt.h, so the dependency runs one way: fmt.c -> readers ->
 * fmt_bytes. */
#ifndef VF_FMT_BYTES_H
#define VF_FMT_BYTES_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "err.h"
#include "raster.h"

/* Largest accepted width or height, and largest width*height*channels of a
 * decoded raster (2^28 samples = 1 GiB of floats). */
#define FMT_MAX_SIDE 65535
#define FMT_MAX_SAMPLES ((size_t)1 << 28)

/* "u8", "u16", "s16", "f32". */
const char *fmt_type_name(vf_type t);

/* Allocates out->data for w x h x ch samples after checking the limits
 * above; sets the size fields, type, voids = 0 and an invalid georeference.
 * VF_ERR_RANGE for nonsense sizes, VF_ERR_NOMEM when the arena is short. */
vf_status fmt_raster_alloc(arena *a, int w, int h, int ch, vf_type t, raster *out, vf_err *e);

static inline uint16_t fmt_be16(const uint8_t *p) { return (uint16_t)(p[0] << 8 | p[1]); }
static inline uint32_t fmt_be32(const uint8_t *p)
{
    return (uint32_t)p[0] << 24 | (uint32_t)p[1] << 16 | (uint32_t)p[2] << 8 | p[3];
}
static inline void fmt_put_be16(uint8_t *p, unsigned v)
{
    p[0] = (uint8_t)(v >> 8);
    p[1] = (uint8_t)v;
}
static inline void fmt_put_be32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v >> 24);
    p[1] = (uint8_t)(v >> 16);
    p[2] = (uint8_t)(v >> 8);
    p[3] = (uint8_t)v;
}

/* Rounds a sample to an integer in [lo, hi]; NaN becomes lo. Writers use it. */
static inline long fmt_clamp_round(float v, long lo, long hi)
{
    if (!(v == v))
        return lo;
    if (v <= (float)lo)
        return lo;
    if (v >= (float)hi)
        return hi;
    return (long)(v < 0 ? v - 0.5f : v + 0.5f);
}

#endif
