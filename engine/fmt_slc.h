/* fmt_slc — VolVis SLC slice volumes and TEX RGB texture volumes, from and
 * to memory.
 *
 * SLC (as VTK's vtkSLCReader and Woolz's WlzExtFFSlc read it): ASCII
 *   11111 / X Y Z BITS / SX SY SZ / UNITS ORIGIN MODIFICATION COMPRESSION /
 *   ICONW ICONH X<icon: ICONW*ICONH bytes R, then G, then B>
 * then Z slices of X*Y bytes, x fastest; with COMPRESSION 1 each slice is
 * "N X" followed by N bytes of run-length code (control c, n = c & 0x7f,
 * 0 ends, c & 0x80 copies n bytes, else repeats the next byte n times).
 * TEX is this project's definition (no public one exists): the same header
 * with magic 11112 and BITS 24, and each slice three planes R, G, B, each
 * coded like an SLC slice. See docs/formats.md. */
#ifndef VF_FMT_SLC_H
#define VF_FMT_SLC_H

#include "fmt_bytes.h"

typedef struct vol8 {
    int nx, ny, nz, channels;
    float spacing[3];
    uint8_t *data;
} vol8;
/* data: slice-major (z slowest), then y, x fastest; channels interleaved
 * (1 = SLC, 3 = TEX): data[((z * ny + y) * nx + x) * channels + c]. */

#define SLC_MAGIC 11111
#define TEX_MAGIC 11112
/* Largest volume accepted, in bytes (nx*ny*nz*channels). */
#define SLC_MAX_BYTES ((size_t)1 << 30)

/* Reads an SLC (channels 1) or TEX (channels 3) file, told apart by the
 * magic. Tolerates a missing icon line. Sizes are checked against the
 * buffer before allocating; runs past a slice are errors naming it. */
vf_status fmt_slc_read(const uint8_t *buf, size_t len, arena *a, vol8 *out, vf_err *e);

/* Encodes v as SLC (channels 1) or TEX (channels 3), run-length coded when
 * compress is 1, always with an icon (at most 100x100, from the middle
 * slice). Units 0 (metre), origin 0, modification 0. Bytes pushed on a. */
vf_status fmt_slc_encode(const vol8 *v, int compress, arena *a, uint8_t **out, size_t *out_len,
                         vf_err *e);

#endif
