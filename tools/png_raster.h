/* png_raster — PNG files as rasters: the glue between the platform's PNG
 * codec (plat.h, "PNG": samples in caller memory, no engine types) and the
 * engine's rasters and arenas. */
#ifndef VF_PNG_RASTER_H
#define VF_PNG_RASTER_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "err.h"
#include "raster.h"

/* Decodes a PNG: grey, grey+alpha, RGB, RGBA at 8 or 16 bits (palette and
 * low bit depths are expanded to 8 bits). Type u8 or u16 by the file's
 * depth; channels 1 to 4; row 0 = top. The samples and a staging copy of
 * the file's rows come from a (rewound on failure). Errors name what libpng
 * objected to. */
vf_status png_raster_decode(const uint8_t *buf, size_t len, arena *a, raster *out, vf_err *e);

/* Encodes r (1 to 4 channels) as an 8- or 16-bit PNG; samples rounded and
 * clamped, voids 0. The file bytes are pushed on a. */
vf_status png_raster_encode(const raster *r, int bits, arena *a, uint8_t **out, size_t *out_len,
                            vf_err *e);

#endif
