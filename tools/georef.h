/* georef — georeference helpers of the tools: world files, and colour fitted
 * onto the elevation's posts.
 *
 * A world file (PATH's extension with its first and last letters + "w", as
 * .pgw for .png; or the extension + "w"; or .wld) holds six numbers: x and y
 * pixel size, the two rotation terms (must be 0) and the x, y of the centre
 * of the north-west pixel. Without a CRS beside it the grid counts as
 * geographic (degrees) when it lies inside +-180 x +-90 with cells under 0.1
 * degree, else as projected (map units) — georef_guess_geographic.
 *
 * Colour whose grid differs from the elevation's (other size, or other
 * bounds) is resampled onto the elevation's posts: by coordinates when both
 * are georeferenced (same kind of CRS), bilinear between the four nearest
 * colour pixels (voids left out); colour posts outside the image are 0. */
#ifndef VF_GEOREF_H
#define VF_GEOREF_H

#include "arena.h"
#include "err.h"
#include "raster.h"

struct load_opts;

/* Gives r the georeference of PATH's world file when one exists. 1 when set. */
int georef_world_file(const char *path, raster *r);

/* NW pixel centre (x0, y0), cell size (sx, sy > 0) and size w x h: 1 when
 * the grid reads as longitude/latitude. */
int georef_guess_geographic(double x0, double y0, double sx, double sy, int w, int h);

/* Colour pixel (u, v) (column, row from the north; fractional) under the
 * elevation post (i, j) of grid (eg, ew x eh), colour grid (cg, cw x ch):
 * by coordinates when both are valid, else by proportion. */
void georef_color_px(const geo *eg, int ew, int eh, const geo *cg, int cw, int ch, double i,
                     double j, double *u, double *v);

/* Bilinear sample of nc channels of a w x h image (row stride w) at (u, v);
 * NaN neighbours are left out; outside [-0.5, w-0.5] x [-0.5, h-0.5]: 0. */
void georef_bilinear(const float *img, int w, int h, int nc, double u, double v, float *out);

/* 1 when the two grids have the same posts (size and bounds). */
int georef_same_grid(const raster *a, const raster *b);

/* Loads the colour image path (any format load_raster reads) and fits it
 * onto elev's posts (see above); an unchanged image when the grids agree
 * or either lacks a georeference. Messages are "PATH: reason". */
vf_status load_color(const char *path, const struct load_opts *opt, const raster *elev, arena *a,
                     raster *out, vf_err *e);

#endif
