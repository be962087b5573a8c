/* load — read any supported terrain file into arena memory.
 *
 * Maps the file (platform layer), finds an ENVI sidecar (PATH.hdr or
 * PATH-without-extension.hdr), detects the format from content (never from
 * the extension alone) and decodes it. Errors are "PATH: reason". */
#ifndef VF_LOAD_H
#define VF_LOAD_H

#include "arena.h"
#include "err.h"
#include "fmt.h"
#include "fmt_slc.h"
#include "raster.h"

typedef struct load_opts {
    const char *raw_spec; /* NULL, or "WxH:TYPE[:le|be][:planar|interleaved]" */
} load_opts;

/* Decodes a raster (DTED, SGI, raw, HGT, PNG, PGM/PPM natively; anything
 * else GDAL opens, when built with it: tools/gdal_in.h) into a. A native
 * raster without georeference takes it from a world file (georef.h).
 * Volumes (SLC/TEX) are refused: use load_vol8. opt may be NULL. */
vf_status load_raster(const char *path, const load_opts *opt, arena *a, raster *out, vf_err *e);

/* A raster or a volume, whichever the file holds. */
typedef struct load_result {
    fmt_kind kind;
    int is_volume;
    raster r; /* when !is_volume */
    vol8 v;   /* when is_volume */
    char driver[32]; /* read through GDAL: its driver ("gtiff"); else "" */
} load_result;
vf_status load_any(const char *path, const load_opts *opt, arena *a, load_result *out,
                   vf_err *e);

/* 1 when a native reader takes path (a signature, an ENVI sidecar or a
 * raw layout): load_any then never asks GDAL. */
int load_is_native(const char *path, const load_opts *opt);

/* The memory half of load_any: detects and decodes buf (name supplies the
 * HGT origin; raw, when not NULL, forces a raw layout). Messages name no
 * file. Used by load_any and by the hostile-input tests. */
struct fmt_raw_layout;
vf_status load_mem(const uint8_t *buf, size_t len, const char *name,
                   const struct fmt_raw_layout *raw, arena *a, load_result *out, vf_err *e);

/* Formats a number the way info/probe print them: integers without a
 * fraction ("-1", "65535"), others with `digits` significant digits;
 * NaN as "void". Returns buf. */
const char *load_num(char *buf, size_t cap, double v, int digits);

#endif
