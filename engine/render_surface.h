/* render_surface — the surface path of the VTR renderer
 * (render_opts.surface): the cast over the surface map.
 *
 * The map itself (surface_map_inst: z_s per column and a max-mip of the
 * bilinear surface through those heights) and its builders are in
 * terrain_map.h, which this header includes. A ray walks the max-mip in float and
 * intersects the bilinear patch of its level-0 cell exactly (the quadratic
 * in t). Shading stays the volume path's (render_cast.c shades the hit
 * point), so only the hit distance comes from here. Read-only while
 * rendering. */
#ifndef VF_RENDER_SURFACE_H
#define VF_RENDER_SURFACE_H

#include <stddef.h>
#include <stdint.h>

#include "terrain_map.h"

/* Casts o + t d (o the eye and d the direction in voxel units, t in world
 * metres as render_cast.c's rays) against the surface over t in [t0, t1];
 * l0 = the pyramid level to start at (higher is clamped). Returns 1 with the
 * first hit in *t_hit. Pure: the result depends only on the arguments. */
int render_surface_cast(const surface_map_inst *h, const float o[3], const float d[3], float t0,
                   float t1, int l0, float *t_hit, uint64_t *steps);

#endif
