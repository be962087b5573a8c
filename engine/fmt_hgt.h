/* fmt_hgt — SRTM .hgt tiles: a square grid of 1201x1201 (3 arc second) or
 * 3601x3601 (1 arc second) big-endian two's-complement s16 posts, north row
 * first, void -32768. The file name (N40W105.hgt) gives the south-west
 * corner; posts lie on the cell edges, as in DTED. */
#ifndef VF_FMT_HGT_H
#define VF_FMT_HGT_H

#include "fmt_bytes.h"

#define HGT_VOID (-32768)

/* Decodes buf; name (a path or base name, may be NULL) supplies the origin.
 * A name that does not parse leaves the georeference invalid (not an error).
 * The size must be exactly one of the two grids. */
vf_status fmt_hgt_read(const uint8_t *buf, size_t len, const char *name, arena *a, raster *out,
                       vf_err *e);

/* Parses the south-west corner from a file name ("[NS]dd[EW]ddd", any case,
 * directories skipped); returns 0 and sets *lat, *lon, or -1. */
int fmt_hgt_name_origin(const char *name, int *lat, int *lon);

#endif
