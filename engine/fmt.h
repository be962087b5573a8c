/* fmt — terrain file formats: content detection, dispatch and statistics.
 * The helpers every reader shares (raster allocation with size limits,
 * big-endian loads and stores) are fmt_bytes.h, which the readers include
 * instead of this header, so no reader depends on the dispatcher.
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
#include "fmt_bytes.h"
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

/* The `vfly info` name of a kind: "dted", "sgi", "raw", "hgt", "png",
 * "pgm", "ppm", "slc", "tex"; "unknown" otherwise. */
const char *fmt_kind_name(fmt_kind k);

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

/* Statistics over every non-void sample of every channel, in a fixed order
 * (deterministic). With no valid sample min = max = mean = NaN. */
typedef struct fmt_stats {
    double min, max, mean;
    size_t valid, voids;
} fmt_stats;
void fmt_stats_compute(const raster *r, fmt_stats *s);

/* The same statistics over samples that arrive in parts (strips of a file
 * read by windows): start, add each part in raster order, end. Adding the
 * whole raster at once is fmt_stats_compute. */
typedef struct fmt_stats_sum {
    double mn, mx, sum;
    size_t valid, voids;
} fmt_stats_sum;
void fmt_stats_start(fmt_stats_sum *a);
void fmt_stats_add(fmt_stats_sum *a, const float *v, size_t n);
void fmt_stats_end(const fmt_stats_sum *a, fmt_stats *s);

#endif
