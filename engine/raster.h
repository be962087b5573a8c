/* raster — a decoded 2D grid of samples: elevation or colour.
 *
 * Every reader produces one. Samples are stored as float (exact for every
 * u8, u16 and s16 value), channels interleaved, row 0 the TOP (north) row,
 * column 0 the left (west) column — the order GDAL and image viewers use.
 * A void (no data) sample is NaN; `voids` counts them. `type` is the type the
 * file stored, reported by `vfly info`. The data lives in the arena the
 * reader was given. */
#ifndef VF_RASTER_H
#define VF_RASTER_H

#include <math.h>
#include <stddef.h>

typedef enum vf_type { VF_TYPE_U8 = 0, VF_TYPE_U16, VF_TYPE_S16, VF_TYPE_F32 } vf_type;

/* Georeference. For geographic grids (DTED, HGT, ENVI with a lat/lon map
 * info) the bounds are degrees and dx, dy arc seconds; for projected grids
 * bounds are map units and dx, dy map units. Bounds are post positions. */
typedef struct geo {
    int valid;
    int geographic;
    double west, south, east, north;
    double dx, dy;
} geo;

typedef struct raster {
    int width, height, channels;
    vf_type type;
    float *data;        /* width * height * channels */
    size_t voids;
    geo g;
} raster;

static inline float raster_at(const raster *r, int col, int row, int ch)
{
    return r->data[((size_t)row * (size_t)r->width + (size_t)col) * (size_t)r->channels +
                   (size_t)ch];
}

#endif
