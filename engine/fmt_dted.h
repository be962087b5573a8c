/* fmt_dted — DTED levels 0, 1 and 2 (MIL-PRF-89020B) from memory.
 *
 * Layout: optional 80-byte VOL/HDR tape labels, UHL (80 bytes), DSI (648),
 * ACC (2700), then one data record per longitude line, west to east, each
 * 12 + 2*ny bytes: 0xAA, 3-byte block count, 2-byte longitude and latitude
 * counts, ny signed-magnitude big-endian posts south to north, and a 32-bit
 * big-endian checksum (sum of the preceding bytes). */
#ifndef VF_FMT_DTED_H
#define VF_FMT_DTED_H

#include "fmt_bytes.h"

#define DTED_UHL_SIZE 80
#define DTED_DSI_SIZE 648
#define DTED_ACC_SIZE 2700
#define DTED_VOID (-32767)

/* Decodes a whole DTED cell into out: row 0 = northernmost post, column 0 =
 * westernmost longitude line, type s16, voids (-32767) as NaN. The
 * georeference gives the outermost post positions in degrees and the post
 * spacing in arc seconds. Every record's sentinel, counts and checksum are
 * verified; a bad one is VF_ERR_FORMAT naming the record. */
vf_status fmt_dted_read(const uint8_t *buf, size_t len, arena *a, raster *out, vf_err *e);

/* The elevation a 2-byte post encodes (signed magnitude; two's-complement
 * negatives below -16000 other than the void are taken as such, as GDAL
 * does). Exposed for tests. */
int fmt_dted_post(const uint8_t p[2]);

/* Number of longitude lines for a level (121, 1201 or 3601 latitude points)
 * at a latitude (degrees of the cell's south edge): the zone rule. */
int fmt_dted_lon_lines(int lat_points, int south_lat);

#endif
