/* fmt_raw — raw sample grids: elevation as u8/u16/s16/f32, colour as band
 * planes (R plane, G plane, B plane: "band sequential", the report's Hughes
 * layout), by line, or interleaved RGB; the layout comes from an ENVI .hdr
 * sidecar (what GDAL writes beside raw files) or from a spec string
 * "WxH:TYPE[:le|be][:planar|interleaved]". A size mismatch is an error. */
#ifndef VF_FMT_RAW_H
#define VF_FMT_RAW_H

#include "fmt_bytes.h"

typedef enum fmt_interleave { RAW_BSQ = 0, RAW_BIL, RAW_BIP } fmt_interleave;

typedef struct fmt_raw_layout {
    int width, height, bands;
    vf_type type;
    int big_endian;
    fmt_interleave interleave;
    size_t offset;       /* header bytes to skip */
    int has_nodata;
    double nodata;       /* samples equal to it become voids */
    geo g;               /* from ENVI "map info"; post (pixel centre) positions */
} fmt_raw_layout;

/* Parses an ENVI header (text, len bytes, need not be NUL-terminated):
 * samples, lines, bands, data type (1 u8, 2 s16, 4 f32, 12 u16), interleave
 * (bsq, bil, bip), byte order, header offset, data ignore value, map info. */
vf_status fmt_raw_parse_envi(const char *text, size_t len, fmt_raw_layout *out, vf_err *e);

/* Parses "WxH:TYPE[:le|be][:planar|interleaved]"; TYPE u8 u16 s16 f32 (or
 * "rgb" = u8). "planar" (or bsq) / "interleaved" (or bip) mean three bands,
 * R G B; without either there is one band. Little-endian by default. */
vf_status fmt_raw_parse_spec(const char *spec, fmt_raw_layout *out, vf_err *e);

/* Bytes one sample of type t takes. */
int fmt_raw_type_size(vf_type t);

/* Decodes buf with layout l; the buffer must hold exactly offset +
 * width*height*bands*size bytes. Bands become interleaved channels. */
vf_status fmt_raw_read(const uint8_t *buf, size_t len, const fmt_raw_layout *l, arena *a,
                       raster *out, vf_err *e);

#endif
