/* sweep_lod — prefiltered levels of a sweep grid (render_sweep), so the
 * line sweep can walk far ground at a post spacing that matches a pixel's
 * footprint there (render_opts.sweep_lod, docs/rendering.md "Level per
 * footprint").
 *
 * Level l (1 .. lod_n) is a render_sweep of its own (lod[l - 1]) whose posts are 2^l
 * level-0 posts apart in x and y: post q of level l is the mean of the
 * (up to) 2 x 2 posts 2q, 2q + 1 of level l - 1 in each axis (the last
 * post of an odd row pairs with itself), heights in float, lit colours per
 * 8-bit channel rounded ((a + b + c + d + 2) >> 2); its own border of
 * clamped copies, its own max-mip over its bilinear patches, its zmax.
 * A level's grid units relate to its parent's by x_l = x_{l-1} / 2 + 1/4
 * (post q at q + 1 in both), so c0, cx1, cy1 follow the same map and the
 * world rectangle is the same. Everything else (scene, sun, threshold,
 * sky table, bottom and side-face tables) is the level-0 grid's, shared.
 * After the lod_n levels, lod[lod_n + (l - 1) SWEEP_LOD_DIRS + d] is level
 * l again with the colours of view azimuth d (below; the same heights,
 * max-mip and tables).
 *
 * Built once, from the arena, at the end of render_sweep_build /
 * render_sweep_build_pool (terrain_map.c); read-only afterwards. Nothing
 * per frame. A streamed tile's grid has no levels (lod_n = 0). */
#ifndef VF_SWEEP_LOD_H
#define VF_SWEEP_LOD_H

#include <stddef.h>

#include "arena.h"
#include "err.h"
#include "pool.h"
#include "terrain_map.h"

/* Levels built above level 0, at most (a 2^15-post side needs 15 to reach
 * one post). */
#define SWEEP_LOD_MAX 15

/* Colours by view direction. A level post's plain mean colour (lod[l - 1]
 * .lit) is the mean over the ground it stands for; a grazing view sees
 * mostly the faces turned towards it (on rough ground, 3-8 % darker or
 * brighter than the mean, by the sun). So each level also holds
 * SWEEP_LOD_DIRS colour sets, one per view azimuth (the line's ground
 * direction nearest +x, +y, -x, -y): level-0 post i weighs
 * max(0, n_i . v) + SWEEP_LOD_DIR_EPS, n_i its unit normal (central
 * differences of the level-0 heights), v the unit direction towards a
 * viewer at that azimuth SWEEP_LOD_DIR_EL degrees above the ground; a
 * level post's colour is the weighted mean of its level-0 posts' (level l
 * from level l - 1's colours with their summed weights), per channel
 * rounded. The walk reads the set of its line's azimuth
 * (sweep_lod_grid). */
#define SWEEP_LOD_DIRS 4
#define SWEEP_LOD_DIR_EL 10.0
#define SWEEP_LOD_DIR_EPS 0.02

/* The grid a line walks at level l (0: sw itself) when its ground
 * direction is (hx, hy): the colour set of that azimuth. */
static inline int sweep_lod_dir(double hx, double hy)
{
    return (hx < 0.0 ? -hx : hx) >= (hy < 0.0 ? -hy : hy) ? (hx >= 0.0 ? 0 : 2)
                                                          : (hy >= 0.0 ? 1 : 3);
}
static inline const render_sweep *sweep_lod_grid(const render_sweep *sw, int l, int dir)
{
    return l ? &sw->lod[sw->lod_n + (l - 1) * SWEEP_LOD_DIRS + dir] : sw;
}

/* Arena bytes sweep_lod_build takes over a grid of nx x ny posts (0 when
 * invalid). */
size_t sweep_lod_bytes(int nx, int ny);

/* Builds sw's levels (sw->lod, sw->lod_n; every level's lod_base = sw,
 * lod_level = l) from its posts, rows by jobs on p (NULL: inline; the
 * result does not depend on p). Call after sw's posts, border and max-mip
 * are final. VF_ERR_NOMEM (a rewound, sw->lod_n = 0). */
vf_status sweep_lod_build(arena *a, render_sweep *sw, struct pool *p, vf_err *e);

#endif
