/* save — write rasters and volumes; every writer encodes in memory and goes
 * through plat_write_atomic (temporary name + rename), so a failure never
 * leaves a half-written file. The format comes from the extension. */
#ifndef VF_SAVE_H
#define VF_SAVE_H

#include <stdint.h>

#include "arena.h"
#include "err.h"
#include "fmt_slc.h"
#include "raster.h"

/* 8-bit pixels, rows top to bottom, channels 1 or 3 (or 4 for png);
 * extensions .png .ppm .pgm .rgb .sgi .bw (SGI written RLE). */
vf_status save_image(const char *path, const uint8_t *pix, int w, int h, int channels,
                     vf_err *e);

/* General raster writer. bits 8 or 16 (0 = 8); sgi_verbatim 1 writes SGI
 * uncompressed (default RLE). Samples are rounded and clamped to the
 * range; voids become 0. */
typedef struct save_opts {
    int bits;
    int sgi_verbatim;
    const char *format;   /* "png", "ppm", ...: overrides the extension; NULL = extension */
    const char *sgi_name; /* SGI only: the header's image name (79 chars kept), or NULL */
} save_opts;
/* save_image with the format named ("png", "ppm", ...; NULL = from the
 * extension): for "-" (stdout), /dev/null or a pipe (plat_write_atomic). */
vf_status save_image_as(const char *path, const char *format, const uint8_t *pix, int w, int h,
                        int channels, vf_err *e);

vf_status save_raster(const char *path, const raster *r, const save_opts *o, vf_err *e);

vf_status save_slc(const char *path, const vol8 *v, vf_err *e); /* channels 1 */
vf_status save_tex(const char *path, const vol8 *v, vf_err *e); /* channels 3 */

/* Reads an SLC or TEX file (told apart by content) into a. */
vf_status load_vol8(const char *path, arena *a, vol8 *out, vf_err *e);

#endif
