/* source — a pack tile source that reads its input by windows (GDAL).
 *
 * `vfly pack` builds from it when an input is not a native format (or is
 * several GDAL files: one mosaic, an in-memory VRT). Each tile of level l
 * reads the level-0 window under it (tile + apron posts, times 2^l) and box
 * filters it l times with pack_downsample, so its posts equal those of the
 * whole-raster levels packer_raster_prepare builds. When that window's
 * samples (heights + 3 colour channels) would exceed SOURCE_EXACT_SAMPLES
 * (8 Mi: a tile then needs at most ~42 MB, ~64 MB with colour), the
 * tile is read at its level's resolution
 * instead: GDAL's average resampling, from the file's overviews where it
 * has them. Memory per tile stays below that bound, whatever the input's size.
 * Colour comes from a GDAL file (read by windows) or a decoded raster, and
 * is sampled bilinearly at each post's position (georef_color_px).
 * source_tile is safe to call from several threads (one lock around the
 * reads); a read error is kept and returned by source_status. */
#ifndef VF_SOURCE_H
#define VF_SOURCE_H

#include <pthread.h>

#include "arena.h"
#include "err.h"
#include "gdal_in.h"
#include "pack.h"
#include "raster.h"

#define SOURCE_EXACT_SAMPLES ((size_t)1 << 23)

/* The bound in force (SOURCE_EXACT_SAMPLES; tests lower it to reach the
 * coarse path on small files). */
extern size_t source_exact_samples;

typedef struct pack_source {
    gdal_ds *elev;
    gdal_desc ed;
    gdal_ds *cds;        /* colour through GDAL, or */
    raster cmem;         /* colour decoded (cmem.data != NULL) */
    int has_color;
    int cw, ch, cnc;     /* colour size, channels */
    geo cg;
    double cscale;       /* 1/257 for 16-bit colour */
    char name[512];      /* the first input, for messages */
    pthread_mutex_t mu;
    vf_status st;
    vf_err err;
} pack_source;

/* Opens the inputs (n > 1: one mosaic) and the optional colour; the
 * elevation's size and georeference are in s->ed. Colour in a native
 * format is decoded into a. */
vf_status source_open(pack_source *s, const char *const *paths, int n, const char *color,
                      arena *a, vf_err *e);
void source_close(pack_source *s);

/* packer_tile_fn over a pack_source. */
void source_tile(void *user, const pack_info *pi, unsigned level, uint32_t tx, uint32_t ty,
                 float *h, uint8_t *rgb);

/* VF_OK, or the first read error of source_tile (into e, as "INPUT: reason"). */
vf_status source_status(pack_source *s, vf_err *e);

#endif
