/* fmt_pnm — binary PGM (P5) and PPM (P6), maxval 1 to 65535 (two bytes
 * big-endian per sample above 255), from and to memory. */
#ifndef VF_FMT_PNM_H
#define VF_FMT_PNM_H

#include "fmt_bytes.h"

/* Decodes a P5 or P6 image: type u8 (maxval <= 255) or u16, samples as
 * stored (not rescaled to maxval; values above maxval are an error),
 * channels 1 or 3, row 0 = top. */
vf_status fmt_pnm_read(const uint8_t *buf, size_t len, arena *a, raster *out, vf_err *e);

/* Encodes r (1 or 3 channels) as P5/P6 with maxval 255 or 65535; samples
 * rounded and clamped, voids 0. Bytes pushed on a. */
vf_status fmt_pnm_encode(const raster *r, int maxval, arena *a, uint8_t **out, size_t *out_len,
                         vf_err *e);

#endif
