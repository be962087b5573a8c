/* gdal_in — rasters through libgdal: any format GDAL opens (GeoTIFF, COG,
 * VRT, JPEG/PNG with world files, ...), as elevation or colour.
 *
 * The native readers (tools/load.c) stay the default for the formats they
 * know; load_any falls back to gdal_load when a file has no native
 * signature. Reads go through GDALDatasetRasterIO on windows (strips of
 * whole blocks for a full load, one window per pack tile), never pixel by
 * pixel. Without GDAL at build time (VF_HAVE_GDAL undefined) every function
 * here fails with "not a format vfly reads natively; this vfly was built
 * without GDAL", and gdal_available() is 0.
 *
 * Georeference (struct geo): an axis-aligned geotransform is required
 * (rotated or east-to-west ones are refused); a south-up one is read
 * flipped, so row 0 is always the north row. Bounds are post (pixel-centre)
 * positions: west = GT0 + GT1/2, north = GT3 + GT5/2. A geographic CRS
 * gives degrees and dx, dy in arc seconds (as DTED); a projected CRS gives
 * metres (map units times the CRS's metres per unit). With no CRS (a bare
 * world file) the grid counts as geographic when it lies inside +-180 x +-90
 * with cells under 0.1 degree, else as projected in metres.
 * Samples are floats: raw * scale + offset as the band states them, times
 * the band's unit in metres where it names a length (ft, US survey foot,
 * cm, ...); nodata (compared with the raw value) and a per-dataset or alpha
 * mask become NaN voids. Thread-safe only under the caller's lock: one dataset, one thread
 * at a time. */
#ifndef VF_GDAL_IN_H
#define VF_GDAL_IN_H

#include "arena.h"
#include "err.h"
#include "raster.h"

/* 1 when this build reads through GDAL. */
int gdal_available(void);

typedef struct gdal_ds gdal_ds;

typedef struct gdal_desc {
    int width, height, channels; /* channels: bands, at most 4 */
    vf_type type;                /* of band 1: u8, u16, s16, else f32 */
    geo g;
    char driver[32];             /* GDAL driver short name, lower case ("gtiff") */
    int overviews;               /* overview levels of band 1 */
} gdal_desc;

/* Opens one file, or n > 1 files as one mosaic (an in-memory VRT, as
 * gdalbuildvrt makes). Messages are "FILE: reason". */
vf_status gdal_open(const char *const *paths, int n, gdal_ds **out, vf_err *e);
void gdal_close(gdal_ds *ds);
const gdal_desc *gdal_describe(const gdal_ds *ds);
/* Rows a whole-raster read takes at a time: whole block rows of about 4 Mi
 * samples, never over 16 Mi (a file stored as one block of the whole image
 * is read in parts), at most the raster's height. */
int gdal_strip_rows(const gdal_ds *ds);

/* Reads bands 1..nb (nb < 1: all) of the window of columns [x0, x0+w)
 * and rows [y0, y0+h) (row 0 north; parts outside the raster are NaN) into
 * out: bw x bh posts of nb interleaved samples. bw == w and bh == h (whole
 * numbers) read the posts as they are; smaller buffers average (GDAL's
 * average resampling, from overviews where the file has them). */
vf_status gdal_read(gdal_ds *ds, int nb, double x0, double y0, double w, double h, int bw, int bh,
                    float *out, vf_err *e);

/* The whole raster into a (read in strips of blocks); driver receives the
 * driver name (cap 32) when not NULL. Messages name no file. */
vf_status gdal_load(const char *path, arena *a, raster *out, char *driver, vf_err *e);

/* 1 when buf starts like a file GDAL reads and vfly does not (TIFF,
 * BigTIFF, JPEG, JPEG 2000, GIF, BMP, a VRT): for the one-line message of
 * a build without GDAL. */
int gdal_looks_foreign(const unsigned char *buf, size_t len);

#endif
