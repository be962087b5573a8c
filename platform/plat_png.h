/* plat_png — PNG decode/encode between memory buffers, through libpng.
 *
 * libpng allocates internally and reports errors by longjmp, so it lives in
 * the platform layer, not in engine/. The pixels themselves go to and from
 * the caller's arena; libpng's own allocations are freed before return. */
#ifndef VF_PLAT_PNG_H
#define VF_PLAT_PNG_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "err.h"
#include "raster.h"

/* Largest PNG side accepted (also set as libpng's user limit). */
#define PLAT_PNG_MAX_SIDE 32768

/* Decodes a PNG: grey, grey+alpha, RGB, RGBA at 8 or 16 bits (palette and
 * low bit depths are expanded to 8 bits). Type u8 or u16 by the file's
 * depth; channels 1 to 4; row 0 = top. Errors name what libpng objected to. */
vf_status plat_png_decode(const uint8_t *buf, size_t len, arena *a, raster *out, vf_err *e);

/* Encodes r (1 to 4 channels) as an 8- or 16-bit PNG; samples rounded and
 * clamped, voids 0. The file bytes are pushed on a. */
vf_status plat_png_encode(const raster *r, int bits, arena *a, uint8_t **out, size_t *out_len,
                          vf_err *e);

#endif
