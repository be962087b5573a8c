/* vtm — volume texture modeling: a height raster (+ colour) becomes voxel tiles.
 *
 * Every terrain post becomes a column of voxels: density 255 below the
 * surface, 0 above, colour from the colour raster (or a height/slope ramp).
 * A Gaussian splat (splat_sigma > 0) turns the hard step into a smooth
 * density ramp so the renderer's iso-surface is sub-voxel accurate. Tiles
 * span only their own height range; the thin sheet stores only the voxels
 * that can be seen. See docs/modeling.md for the exact rules and numbers.
 *
 * World frame (DESIGN.md): metres, X east, Y north, Z up; origin at the
 * terrain's south-west corner at height 0. Raster row 0 is NORTH: level post
 * (I, J) with J counted from the south is raster row height-1-J (at LOD 0).
 * Voxel (i, j, k) of a tile is level post (col0 + i, j0 + j) and covers
 *   x in [(col0+i) * sx, +sx), y in [(j0+j) * sy, +sy), z in [(z0+k) * dz, +dz)
 * so tile voxels share one global lattice and tiles butt without seams. The
 * grid's SW corner (x = y = 0) is half a post west and south of the SW post.
 *
 * Usage: vtm_plan_init once per terrain (no allocation, keeps pointers to the
 * rasters, which must outlive the plan); then per tile vtm_tile_measure
 * (exact byte needs) and vtm_voxelize_tile; or vtm_voxelize for all tiles.
 * Row bands run on the pool; output is bit-identical for any thread count.
 * Plans are read-only after init: tiles may be voxelized concurrently from
 * different threads, each with its own arena (pass pool NULL there). */
#ifndef VF_VTM_H
#define VF_VTM_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "pool.h"
#include "raster.h"
#include "volume.h"

#define VTM_MAX_LOD 12
#define VTM_MAX_RADIUS 8

typedef enum vtm_lod_filter {
    VTM_LOD_BOX = 0, /* mean of the 2^k x 2^k block of posts (default) */
    VTM_LOD_GAUSS,   /* Gaussian (sigma 2^k / 2) over a 2^(k+1)+1 window */
    VTM_LOD_DECIMATE /* the report's "every other pixel": the block's SW post */
} vtm_lod_filter;

/* Zero every field you do not set: zero means the documented default. */
typedef struct vtm_params {
    int tiles_x, tiles_y;        /* tiles across and up; 0 = 1 */
    int lod;                     /* level k: resolution / 2^k; 0..VTM_MAX_LOD */
    vtm_lod_filter lod_filter;   /* default VTM_LOD_BOX */
    double splat_sigma;          /* Gaussian sigma in voxels; 0 = hard fill (no splat) */
    int splat_radius;            /* footprint half-width in voxels; 0 = ceil(2 sigma) */
    int thin;                    /* 1: sparse thin sheet instead of dense columns */
    double zscale;               /* metres per voxel vertically; 0 = min(sx, sy) */
    double exaggeration;         /* heights are multiplied by this; 0 = 1 */
    double spacing_x, spacing_y; /* metres per post (LOD 0); 0 = from georef */
} vtm_params;

/* Derived, read-only description of a terrain to voxelize. */
typedef struct vtm_plan {
    const raster *elev, *color;
    vtm_params p;
    int f;                            /* 2^lod */
    int w, h;                         /* level grid: ceil(width / f) x ceil(height / f) */
    double sx, sy, dz;                /* metres per voxel at this level (x, y, z) */
    double exag;                      /* vertical exaggeration (1 by default) */
    double vscale;                    /* voxel units per metre of raw height: exag / dz */
    int radius;                       /* splat radius (0 without splat) */
    double g[2 * VTM_MAX_RADIUS + 1]; /* splat weights, sum 1 */
    double hmin, hmax;                /* valid raw heights of the raster (0, 0 if all void) */
    int tiles_x, tiles_y;
} vtm_plan;

/* One tile's placement and memory needs (from vtm_tile_measure). */
typedef struct vtm_tile {
    int tx, ty;   /* tile index; ty = 0 is the southern row */
    int col0, j0; /* level post of voxel (0, 0): column, row from south */
    int nx, ny, nz;
    int z0; /* global voxel index of k = 0 */
    int sparse;
    size_t stored;        /* voxels in vox[] */
    size_t volume_bytes;  /* the volume that stays in the arena */
    size_t scratch_bytes; /* temporary, released when voxelizing ends */
    size_t bytes;         /* volume_bytes + scratch_bytes: arena needed */
    double origin[3];     /* world position of voxel (0,0,0)'s min corner */
} vtm_tile;

/* Checks rasters and params and derives the plan. elev: 1 channel; color
 * (may be NULL): 1 (grey) or >= 3 channels (RGB first), any size (sampled
 * at the nearest pixel of each post), values 0..255 (u16 scaled by 1/257).
 * Scans elev once (min/max). No allocation. VF_ERR_INVALID / VF_ERR_RANGE
 * with a reason on bad input. */
vf_status vtm_plan_init(vtm_plan *plan, const raster *elev, const raster *color,
                        const vtm_params *params, vf_err *e);

/* Arena bytes vtm_tile_measure needs as scratch for any tile of the plan,
 * run on `workers` (NULL = inline). */
size_t vtm_measure_bytes(const vtm_plan *plan, pool *workers);

/* Measures tile (tx, ty): placement, z range, stored voxels, bytes. Uses
 * vtm_measure_bytes(plan, workers) of `scratch` temporarily (rewound before
 * returning). workers may be NULL (inline). VF_ERR_RANGE when the tile's
 * height range does not fit 65535 voxels (zscale too small). */
vf_status vtm_tile_measure(const vtm_plan *plan, int tx, int ty, arena *scratch, pool *workers,
                           vtm_tile *t, vf_err *e);

/* Voxelizes a measured tile into arena a: the volume (t->volume_bytes) stays,
 * the scratch is rewound (t->scratch_bytes holds for a pool of the width
 * used to measure; scratch grows with the pool width). Fills vox, top and the pyramid, origin and
 * spacing. VF_ERR_NOMEM (nothing left allocated) when a has fewer than t->bytes free. workers may
 * be NULL; with a pool, call from the pool's owner thread. */
vf_status vtm_voxelize_tile(const vtm_plan *plan, const vtm_tile *t, arena *a, pool *workers,
                            volume *out, vf_err *e);

/* vtm_voxelize_tile's allocations and column layout (thin sheets: col_lo,
 * col_n, col_off; origin, spacing) without the voxel values: vox is left
 * unwritten, top and the pyramid zero. For measuring a tile's bytes (the
 * arena use equals vtm_voxelize_tile's) at a fraction of the cost. */
vf_status vtm_layout_tile(const vtm_plan *plan, const vtm_tile *t, arena *a, pool *workers,
                          volume *out, vf_err *e);

/* vtm_voxelize_tile for the columns [i0, i0 + nx) x [j0, j0 + ny) of a
 * measured dense tile only, on the tile's z range (z0, nz): each voxel
 * equals the whole tile's (a thin strip along a tile's edge costs its
 * columns, not the tile's). VF_ERR_INVALID for a thin tile or a
 * rectangle outside it. */
vf_status vtm_voxelize_rect(const vtm_plan *plan, const vtm_tile *t, int i0, int j0, int nx,
                            int ny, arena *a, pool *workers, volume *out, vf_err *e);

/* For closed-form readers of the terrain (posts_closed.c): hv = h *
 * exaggeration / dz, voxel units, voids filled, of level posts I0 .. I0 +
 * n - 1 of level row J (J clamped, posts beyond the edges repeat the edge
 * post): the grid every tile's columns are filled from. */
void vtm_hv_row(const vtm_plan *plan, int J, int I0, int n, double *row);

/* The colours (alpha 0) vtm gives level posts I0 .. I0 + n - 1 of row J,
 * from the hv rows (vtm_hv_row) of J (c, readable at c[-1 .. n + 1]),
 * J + 1 (nr) and J - 1 (sr) (both readable at [0 .. n]); out has n + 1
 * entries (the last is scratch). The voxels' colours bit for bit. */
void vtm_post_colours(const vtm_plan *plan, int J, int I0, int n, const double *c,
                      const double *nr, const double *sr, uint32_t *out);

/* All tiles of a terrain, index ty * tiles_x + tx. */
typedef struct vtm_result {
    int count;
    vtm_tile *tiles;
    volume *vols;
    size_t bytes; /* arena bytes taken by the result */
} vtm_result;

/* Measures and voxelizes every tile into a (arrays and volumes stay there).
 * On failure the arena is rewound to where it was. */
vf_status vtm_voxelize(const vtm_plan *plan, arena *a, pool *workers, vtm_result *out, vf_err *e);

/* The height (raw metres, voids filled by the documented rule) the plan
 * uses for level post (I, J), J from the south; I, J clamped to the grid.
 * For tests and for placing things on the terrain. Not fast. */
double vtm_height_at(const vtm_plan *plan, int I, int J);

#endif
