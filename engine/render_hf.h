/* render_hf — the terrain heightfield fast path of the VTR renderer
 * (render_opts.coherent).
 *
 * Per terrain instance, built once (render_hf_build, from an arena, never
 * per frame): a 2.5D surface map z_s — per column the height where the
 * trilinear density along the column centre falls through the threshold
 * (there trilinear is linear in z, so z_s is exact at column centres) — and
 * a max-mip of the bilinear surface through those heights on the same dual
 * grid as scene_accel (cell u spans x in [u - 0.5, u + 0.5), corners are
 * the centres of columns u - 1 and u, clamped at the edges, as terrain
 * columns continue beyond x/y). A ray walks the max-mip in float and
 * intersects the bilinear patch of its level-0 cell exactly (the quadratic
 * in t). Shading stays the volume path's (render_cast.c shades the hit
 * point), so only the hit distance comes from here.
 *
 * The map describes the volume at build time: after scene_refresh of an
 * instance, call render_hf_refresh for it. Read-only while rendering. */
#ifndef VF_RENDER_HF_H
#define VF_RENDER_HF_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "err.h"
#include "scene.h"

typedef struct render_hf_inst {
    const scene_inst *si; /* NULL: not a terrain instance (no map) */
    int nx, ny;
    float thr;            /* the threshold z_s was built for */
    float *zs;            /* nx * ny column surface heights, voxel units */
    int levels;
    int w[SCENE_ACCEL_LEVELS], h[SCENE_ACCEL_LEVELS];
    float *mx[SCENE_ACCEL_LEVELS]; /* max of the bilinear patches below each cell */
} render_hf_inst;

typedef struct render_hf {
    const scene *s;
    int count; /* s->count at build time */
    render_hf_inst *inst;
} render_hf;

/* Arena bytes render_hf_build takes for s (0 on overflow). */
size_t render_hf_bytes(const scene *s);

/* Builds the surface maps of every terrain instance of s for density
 * threshold thr (render_opts.threshold) from a. Serial; allocates only from
 * a; VF_ERR_NOMEM (a rewound) when it does not fit, VF_ERR_INVALID for a
 * threshold outside (0, 255). */
vf_status render_hf_build(arena *a, const scene *s, float thr, render_hf **out, vf_err *e);

/* Arena bytes render_hf_build_inst takes for an nx x ny volume (0 when
 * the size is invalid or overflows). */
size_t render_hf_inst_bytes(int nx, int ny);

/* Builds the surface map of one terrain instance si (its volume) for
 * threshold thr into *out, its arrays from a (e.g. a streamed tile's ring
 * slot, at load time). *out->si = si. VF_ERR_INVALID for a threshold
 * outside (0, 255) or a non-terrain instance, VF_ERR_NOMEM (a rewound). */
vf_status render_hf_build_inst(arena *a, const scene_inst *si, float thr, render_hf_inst *out,
                               vf_err *e);

/* Assembles hf over scene s from prebuilt per-instance maps (maps[k] for
 * s->inst[k], NULL = none): inst (s->count entries, caller memory, e.g. a
 * per-frame arena) gets struct copies rebound to s's instances, so
 * render_hf_find matches them; the map arrays stay shared (read-only). A
 * map whose nx/ny differ from the instance's volume is dropped. */
void render_hf_view(render_hf *hf, const scene *s, render_hf_inst *inst,
                    const render_hf_inst *const *maps);

/* Recomputes instance idx's map from its volume (after scene_refresh; the
 * volume keeps its nx, ny). Allocates nothing. */
vf_status render_hf_refresh(render_hf *hf, int idx, vf_err *e);

/* The map of scene instance si when hf has one for threshold thr, else
 * NULL (the renderer then uses the volume path for it). hf may be NULL. */
const render_hf_inst *render_hf_find(const render_hf *hf, const scene_inst *si, float thr);

/* Casts o + t d (o the eye and d the direction in voxel units, t in world
 * metres as render_cast.c's rays) against the surface over t in [t0, t1];
 * l0 = the pyramid level to start at (higher is clamped). Returns 1 with the
 * first hit in *t_hit. Pure: the result depends only on the arguments. */
int render_hf_cast(const render_hf_inst *h, const float o[3], const float d[3], float t0,
                   float t1, int l0, float *t_hit, uint64_t *steps);

#endif
