/* fmt_sgi — SGI RGB / IRIS image files (.rgb .sgi .bw) from and to memory.
 *
 * 512-byte big-endian header (magic 474, storage, bytes per channel,
 * dimension, x/y/z sizes, pixmin/pixmax, name, colormap), then either
 * VERBATIM planes (channel 0's rows, channel 1's, ...) or RLE rows located
 * by a start table and a length table (ysize*zsize big-endian u32 each,
 * index row + channel*ysize). Row 0 in the file is the BOTTOM row. */
#ifndef VF_FMT_SGI_H
#define VF_FMT_SGI_H

#include "fmt_bytes.h"

#define SGI_MAGIC 474
#define SGI_HEADER 512

/* Decodes into out with row 0 = top, type u8 (1 byte per channel) or u16
 * (2 bytes), channels = zsize (1 to 4). RLE tables are checked against the
 * file size, and a run past the end of its row is an error naming the row. */
vf_status fmt_sgi_read(const uint8_t *buf, size_t len, arena *a, raster *out, vf_err *e);

/* Encodes r (row 0 = top, 1 to 4 channels) as an SGI image with bpc 1 or 2
 * bytes per channel, RLE or verbatim. Samples are rounded and clamped to
 * [0, 255] or [0, 65535]; voids are written as 0. The file bytes are pushed
 * on a; *out and *out_len describe them. */
vf_status fmt_sgi_encode(const raster *r, int bpc, int rle, arena *a, uint8_t **out,
                         size_t *out_len, vf_err *e);

#endif
