/* maxpyr — the max pyramid every empty-space skip in the engine stands on,
 * and the walk over it.
 *
 * A pyramid is an array of levels: level 0 is w x h cells, level l + 1 is
 * ceil(w_l / 2) x ceil(h_l / 2) and each of its cells holds the max of the
 * (up to) 2 x 2 cells below it, until 1 x 1. Four pyramids use it: the
 * volume's maxmip (uint16 column tops, volume.c), scene_accel's m and s
 * (uint16 on the dual grid, scene.c), the surface map (float heights,
 * render_surface.c) and the sweep grid (float post heights, render_sweep.c).
 * Level 0 is each owner's own (column tops, dual-cell corner maxima of
 * tops or heights, bordered post heights); maxpyr_corners_* builds the
 * dual-grid one from column values for the two that share it.
 *
 * The walk (maxpyr_cell_at, maxpyr_skip, maxpyr_leave) steps a ray
 * through the pyramid in the xy plane as Tevs et al. (2008) do: on a cell
 * the ray passes above, skip it and climb a level when it leaves the
 * parent too; on a cell it dips below, descend; at level 0 the caller
 * tests the cell and leaves it. The bound of a cell is the caller's (it
 * may combine pyramids and offsets), so the caller writes the loop:
 *
 *     while (t < tb) {
 *         maxpyr_cell c = maxpyr_cell_at(&r, l, w[l], h[l], t, tb);
 *         float H = bound of cell (c.cx, c.cy) at level l;
 *         if (maxpyr_skip(&r, &c, H, &l, &t))
 *             continue;
 *         ... level-0 test of the cell over [t, c.te]; return on a hit ...
 *         maxpyr_leave(&c, &l, &t);
 *     }
 *
 * Two other traversals read these pyramids and do not use this walk: the
 * line sweep's (render_sweep.c) steps a ground line in double through
 * fixed levels 6 and 3 of the sweep grid, and render_cast.c's packet start
 * bounds a whole packet's footprint at one level; each is its own
 * arithmetic (folding them into this float per-ray walk would change the
 * cells they test and so the bytes).
 *
 * Memory: levels come from the arena handed to maxpyr_alloc_*; building
 * and walking allocate nothing and only read (walk) or write the levels
 * given, so distinct rows or pyramids may be built from several threads. */
#ifndef VF_MAXPYR_H
#define VF_MAXPYR_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "vmath.h"

/* Level sizes of a pyramid over a w x h level 0 (halve, rounding up,
 * until 1 x 1) into ws, hs; stops after maxl levels. Returns the count. */
int maxpyr_shape(int w, int h, int maxl, int *ws, int *hs);

/* The most levels maxpyr_bytes counts (a 2^31-wide level 0 has 32). */
#define MAXPYR_MAX_LEVELS 32

/* Arena bytes of the pyramid of maxpyr_shape(w, h, maxl) with esize-byte
 * cells, each level pushed 64-aligned (its size + 64 of alignment slack). */
size_t maxpyr_bytes(int w, int h, int maxl, size_t esize);

/* Pushes levels from..n-1 of the pyramid of maxpyr_shape(w, h, maxl) from
 * a, 64-aligned (zeroed when zero), into lv, and fills ws, hs for every
 * level (level 0 .. from-1 are the caller's). Returns the level count, 0
 * when a push failed (the caller rewinds). */
int maxpyr_alloc_u16(arena *a, int w, int h, int maxl, int from, int zero, int *ws, int *hs,
                     uint16_t **lv);
int maxpyr_alloc_f32(arena *a, int w, int h, int maxl, int from, int zero, int *ws, int *hs,
                     float **lv);

/* Rows y0..y1-1 of dst (ceil(sw / 2) wide) from the sw x sh level src
 * below it: each cell the max of its (up to) 2 x 2, the first largest in
 * the order (0,0), (1,0), (0,1), (1,1) (float: comparisons only, no NaN
 * arithmetic, as the level-by-level loop the renderers used). */
void maxpyr_reduce_u16(const uint16_t *src, int sw, int sh, uint16_t *dst, int y0, int y1);
void maxpyr_reduce_f32(const float *src, int sw, int sh, float *dst, int y0, int y1);

/* Levels 1..levels-1 of lv from level 0. */
void maxpyr_build_u16(uint16_t *const *lv, const int *ws, const int *hs, int levels);
void maxpyr_build_f32(float *const *lv, const int *ws, const int *hs, int levels);

/* Level 0 on the dual grid of an nx x ny column array src: cell (u, w),
 * u in 0..nx, w in 0..ny, is the max of columns u-1, u x w-1, w (clamped to
 * the array), so a bilinear (or nearest) patch between column centres
 * never exceeds its cell. dst is (nx + 1) x (ny + 1). */
void maxpyr_corners_u16(const uint16_t *src, int nx, int ny, uint16_t *dst);
void maxpyr_corners_f32(const float *src, int nx, int ny, float *dst);

/* The walk's steps are inlined early (before scalar replacement), so the
 * ray and cell structs stay in registers in the casters' loops. */
#if defined(__GNUC__) || defined(__clang__)
#define MAXPYR_INLINE static inline __attribute__((always_inline))
#else
#define MAXPYR_INLINE static inline
#endif

/* A ray in pyramid-grid units: (ox + dx t, oy + dy t, oz + dz t); idx, idy
 * are 1/dx, 1/dy (INFINITY where 0); ax, ay are 1 when the ray leaves cells
 * through their + edge; eps is the minimum sideways progress; top is the
 * highest level. */
typedef struct maxpyr_ray {
    float ox, oy, oz, dx, dy, dz, idx, idy, eps;
    int ax, ay, top;
} maxpyr_ray;

/* The level-l cell (cx, cy) under the ray at t, clamped to the wl x hl
 * grid; te, where the ray leaves it (at least a minimum step past t, so
 * rounding cannot stall; at most tb); xexit when through an x edge; up
 * when leaving it leaves its parent cell too. */
typedef struct maxpyr_cell {
    int cx, cy, xexit, up;
    float te;
} maxpyr_cell;

MAXPYR_INLINE maxpyr_cell maxpyr_cell_at(const maxpyr_ray *r, int l, int wl, int hl, float t,
                                         float tb)
{
    maxpyr_cell s;
    const float ox = r->ox, oy = r->oy, dx = r->dx, dy = r->dy;
    float px = ox + dx * t, py = oy + dy * t;
    int ix = vm_ifloor(px), iy = vm_ifloor(py);
    ix = ix < 0 ? 0 : ix;
    iy = iy < 0 ? 0 : iy;
    int cx = ix >> l, cy = iy >> l;
    cx = cx >= wl ? wl - 1 : cx;
    cy = cy >= hl ? hl - 1 : cy;
    float tx = dx != 0.0f ? ((float)((cx + r->ax) << l) - ox) * r->idx : INFINITY;
    float ty = dy != 0.0f ? ((float)((cy + r->ay) << l) - oy) * r->idy : INFINITY;
    s.xexit = tx <= ty;
    float te = s.xexit ? tx : ty;
    float minstep = t * 2.5e-7f;
    minstep = minstep > r->eps ? minstep : r->eps;
    if (te < t + minstep)
        te = t + minstep;
    if (te > tb)
        te = tb;
    s.cx = cx;
    s.cy = cy;
    s.te = te;
    int c = s.xexit ? cx : cy;
    s.up = l < r->top && (c & 1) == (s.xexit ? r->ax : r->ay);
    return s;
}

/* Given the bound H of cell c at level *l: when the ray stays at or above
 * H over the cell, skips it (and climbs when c.up) and returns 1; when it
 * dips below H above level 0, descends a level and returns 1; otherwise
 * (a level-0 cell the ray dips into) returns 0 for the caller's test. */
MAXPYR_INLINE int maxpyr_skip(const maxpyr_ray *r, const maxpyr_cell *c, float H, int *l,
                              float *t)
{
    float z0 = r->oz + r->dz * *t, z1 = r->oz + r->dz * c->te;
    float zmin = z0 < z1 ? z0 : z1;
    if (zmin >= H) {
        *l += c->up;
        *t = c->te;
        return 1;
    }
    if (*l > 0) {
        (*l)--;
        return 1;
    }
    return 0;
}

/* After a level-0 test without a hit: on to the next cell. */
MAXPYR_INLINE void maxpyr_leave(const maxpyr_cell *c, int *l, float *t)
{
    *l += c->up;
    *t = c->te;
}

#endif
