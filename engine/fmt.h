/* fmt — terrain file formats: content detection, dispatch and the helpers
 * every reader shares (raster allocation with size limits, statistics,
 * big/little-endian loads).
 *
 * Readers parse from a memory buffer with an explicit length; they never
 * touch files (the platform layer maps them) and allocate only from the
 * arena they are given. Every size read from a header is checked against
 * the buffer length and against FMT_MAX_* before anything is allocated, so
 * absurd headers are refused with a reason, not an allocation failure.
 * PNG is decoded by platform/plat_png.c (libpng allocates internally); the
 * tools route it there, fmt_decode refuses it. */
#ifndef VF_FMT_H
#define VF_FMT_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "err.h"
#include "raster.h"

typedef enum fmt_kind {
    FMT_UNKNOWN = 0,
    FMT_DTED,
    FMT_SGI,
    FMT_RAW,
    FMT_HGT,
    FMT_PNG,
    FMT_PGM,
    FMT_PPM,
    FMT_SLC,
    FMT_TEX,
    FMT_KIND_COUNT
} fmt_kind;

/* Largest accepted width or height, and largest width*height*channels of a
 * decoded raster (2^28 samples = 1 GiB of floats). */
#define FMT_MAX_SIDE 65535
#define FMT_MAX_SAMPLES ((size_t)1 << 28)

/* The `vfly info` name of a kind: "dted", "sgi", "raw", "hgt", "png",
 * "pgm", "ppm", "slc", "tex"; "unknown" otherwise. */
const char *fmt_kind_name(fmt_kind k);

/* "u8", "u16", "s16", "f32". */
const char *fmt_type_name(vf_type t);

/* Detects a format from content alone: magic numbers, and for SRTM HGT the
 * exact size (1201^2 or 3601^2 16-bit posts). Raw files have no signature:
 * they are FMT_UNKNOWN here and need a layout (ENVI header or --raw). */
fmt_kind fmt_detect(const uint8_t *buf, size_t len);

struct fmt_raw_layout;
/* What a reader may need beyond the bytes: the file name (HGT takes its
 * origin from it) and the raw layout (FMT_RAW only). Both may be NULL. */
typedef struct fmt_hint {
    const char *name;
    const struct fmt_raw_layout *raw;
} fmt_hint;

/* Decodes buf as kind k into out (samples in a). Messages name no file: the
 * caller prefixes "PATH: ". FMT_PNG, FMT_SLC and FMT_TEX are refused with
 * VF_ERR_UNSUPPORTED (PNG: plat_png_decode; volumes: fmt_vol_read). */
vf_status fmt_decode(fmt_kind k, const uint8_t *buf, size_t len, const fmt_hint *hint, arena *a,
                     raster *out, vf_err *e);

/* Allocates out->data for w x h x ch samples after checking the limits
 * above; sets the size fields, type, voids = 0 and an invalid georeference.
 * VF_ERR_RANGE for nonsense sizes, VF_ERR_NOMEM when the arena is short. */
vf_status fmt_raster_alloc(arena *a, int w, int h, int ch, vf_type t, raster *out, vf_err *e);

/* Statistics over every non-void sample of every channel, in a fixed order
 * (deterministic). With no valid sample min = max = mean = NaN. */
typedef struct fmt_stats {
    double min, max, mean;
    size_t valid, voids;
} fmt_stats;
void fmt_stats_compute(const raster *r, fmt_stats *s);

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
