/* posts_closed — the sweep grid's posts straight from a terrain's heights,
 * without voxelizing it (offline.c's sweep-only view of a voxelizer,
 * `vfly render --posts closed`, the default).
 *
 * vtm's splat (docs/modeling.md) makes each voxel's density the partial
 * occupancy of the columns around it filtered by a Gaussian g of radius R
 * in x, y and z: D(I, J, k) = sum_uv g(u) g(v) P(hv(I+u, J+v) - k), P the
 * vertical profile of one column (piecewise linear, integer knots). Where
 * the window's heights lie within P's ramp, sum and P commute, and the
 * column is the profile of a flat column at the filtered height hs = g * g
 * * hv: the iso height is that flat column's (found by the volume path's
 * own scan over its quantized densities), the normal is the volume path's
 * central-difference gradient of that model density, and the colour is
 * vtm's colour of the post (vtm_post_colours, bit for bit). On rough
 * windows (height range over `rough` voxels) the iso is the exact splat's
 * and its normal instead (the 25 columns' P summed at the voxels next to
 * the crossing and at the neighbouring columns). Posts off the column
 * centres (sub > 1) blend the four columns' models bilinearly, or, next
 * to a rough column, the exact columns' densities as the volume path
 * does. Accuracy against the volume path: docs/performance.md. */
#ifndef VF_POSTS_CLOSED_H
#define VF_POSTS_CLOSED_H

#include "arena.h"
#include "err.h"
#include "pool.h"
#include "terrain_map.h"
#include "vtm.h"

/* Window height range (voxels) above which a post's iso and normal are
 * the exact splat's (posts_closed_fill's `rough`; < 0: never, 0: always). */
#ifndef POSTS_CLOSED_ROUGH
#define POSTS_CLOSED_ROUGH 6.0
#endif

/* Fills every post height and lit colour and every bottom-face shade of
 * the streamed build b (render_sweep_stream_begin over the tiles of plan
 * pl, placed as vtm places them) from pl's heights (tile_z0: each tile's
 * z0, vtm_tile_measure's, index ty * tiles_x + tx: the bottom faces' shade
 * points stay inside the tile as the voxel-filled build's do; NULL: not
 * bounded), on pool p (NULL:
 * inline; the result does not depend on p), with scratch from the top of
 * b's arena (rewound). Afterwards render_sweep_stream_end makes the grid
 * (the face voxels of the boundary tiles must be in place for rendering,
 * as for the voxel-filled build). VF_ERR_UNSUPPORTED when b's grid is not
 * pl's level grid; VF_ERR_NOMEM (nothing kept). */
vf_status posts_closed_fill(render_sweep_stream *b, const vtm_plan *pl, const int *tile_z0,
                            double rough, pool *p, vf_err *e);

/* posts_closed_fill with one more job in its pass: side(side_ctx) runs
 * once, on some thread, beside the posts (it must not touch them; it may
 * push and rewind b's arena above the pass's scratch, the only one to). */
vf_status posts_closed_fill_with(render_sweep_stream *b, const vtm_plan *pl, const int *tile_z0,
                                 double rough, pool *p, void (*side)(void *), void *side_ctx,
                                 vf_err *e);

#endif
