/* render — volume texture rendering (VTR): perspective ray casting of a
 * scene of volume instances into an RGB8 frame.
 *
 * The front end (render.c) validates the request, culls instances against
 * the view frustum, sorts them by distance and prepares camera-relative
 * per-instance ray setup; the back end (render_cast.c) casts one scanline
 * per pool job. Both share render_local.h.
 *
 * Memory: render_ctx_create takes everything (frame state, per-worker
 * instance lists, per-row counters) from an arena once; render_frame
 * allocates nothing. The image is bit-identical for any thread count: a
 * pixel depends only on the scene, camera, options and its coordinates. */
#ifndef VF_RENDER_H
#define VF_RENDER_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "camera.h"
#include "pool.h"
#include "scene.h"
#include "shade.h"
#include "vfly.h"

/* The values shade.c takes (SHADE_*). */
typedef enum render_interp {
    RENDER_NEAREST = SHADE_NEAREST,
    RENDER_TRILINEAR = SHADE_TRILINEAR
} render_interp;
typedef enum render_normal {
    RENDER_NORMAL_CELL = SHADE_NORMAL_CELL,
    RENDER_NORMAL_CENTRAL = SHADE_NORMAL_CENTRAL
} render_normal;

/* Every speed/accuracy knob. render_opts_preset fills a consistent set. */
typedef struct render_opts {
    float step;           /* near-surface sample spacing, voxels along the ray, > 0 */
    render_interp interp; /* density and colour interpolation */
    int refine;           /* refinement steps on the threshold crossing (false position;
                             bisection for nearest), 0..64 */
    render_normal normal; /* CELL: gradient of the trilinear cell at the hit;
                             CENTRAL: central differences, 1 voxel apart */
    int skip;             /* 1: empty-space skipping over the max-height pyramid */
    int ssaa;             /* N: N x N samples per pixel, 1..8 */
    float media_step;     /* media sample spacing, voxels, > 0 */
    int media_res;        /* the fast path's media pass (render_media.h): a ray every
                             media_res pixels across and down, blended (0, 1 = every
                             pixel); the volume path ignores it */
    float threshold;      /* surface density, in (0, 255) */
    int packets;          /* 1: scanline packets bound where rays may start (with skip);
                             the image is bit-identical either way, only faster */
    const struct surface_map *surface; /* the surface path (render_surface.h): terrain instances
                             it maps for this threshold are cast against their 2.5D
                             surface map instead of the volume; NULL (default) = off */
    const struct render_sweep *sweep; /* terrain line sweep (render_sweep.h): used when it
                             was built for this scene, sun and threshold, ssaa is 1 and
                             the ctx reserved its buffer; else the ray path runs.
                             NULL (default) = off */
    const struct render_sweep_set *sweep_set; /* streamed terrain tiles with their own
                             grids (render_sweep.h): when set (and ssaa is 1 and the
                             ctx reserved the buffer) the frame is swept through them,
                             whatever the scene holds; NULL (default) = off */
    float sweep_spacing;  /* line sweep: the most pixels between two lines on a pixel row,
                             1..4 (0 = 1); wider is faster and blurs across the lines */
    int sweep_tol;        /* line sweep refinement: 0 = every line walked; 1..255 = every
                             4th line first, then the lines halfway between (2, then 1
                             apart), where a row whose two neighbours differ by less than
                             this on every channel takes their mean instead of a walk
                             (edges are still walked) */
    int sweep_recast;     /* line sweep silhouettes: 0 = off; N in 1..255 = a pixel whose
                             two lines hit N or more depth codes apart (1/16 octave of
                             view depth each), or sky beside terrain, walks its own ray
                             instead of blending them */
    float sweep_lod;      /* line sweep level per footprint (sweep_lod.h): 0 = level 0
                             everywhere; t > 0 = a line's ground walk moves to level l
                             (posts 2^l apart, prefiltered) where 2^l post spacings are
                             at most t footprints (ground distance x the angle of a pixel
                             x the line spacing), 0..64 */
    int sweep_vsub;       /* line sweep vertical anti-aliasing: rays a pixel row on each
                             line, spread over the row's height, their mean (0 or 1 = one
                             ray through the row's centre), 0..4 */
} render_opts;

/* The knobs of a quality preset (VF_QUALITY_* from vfly.h); see
 * docs/rendering.md for what each costs and its measured PSNR. */
void render_opts_preset(render_opts *o, vf_quality q);

/* "fast", "balanced", "high", "reference". */
const char *render_quality_name(vf_quality q);
/* Parses a preset name; 0 on success. */
int render_quality_parse(const char *name, vf_quality *q);

/* VF_ERR_INVALID (message in e) when a knob is out of range. */
vf_status render_opts_check(const render_opts *o, vf_err *e);

typedef struct render_desc {
    int max_w, max_h;  /* largest frame; 0 = 4096 */
    int max_instances; /* largest scene; 0 = 4096 */
    int workers;       /* pool_width() of the pool that will run frames; 0 = 1 */
    int sweep;         /* 1: reserve the line sweep's sample buffer (render_sweep.h;
                          render_sweep_buffer_bytes(max_w, max_h), ~17 MB at 1280x720) */
} render_desc;

typedef struct render_stats {
    uint64_t rays;      /* primary samples cast (w * h * ssaa^2) */
    uint64_t steps;     /* traversal iterations + density samples, all rays */
    uint64_t misses;    /* primary samples that hit no opaque instance (sky) */
    int visible;        /* instances left after frustum culling */
    int swept;          /* 1: the frame was rendered by the line sweep */
} render_stats;

typedef struct render_ctx render_ctx;

/* Bytes render_ctx_create takes from an arena for d (0 on overflow). */
size_t render_ctx_bytes(const render_desc *d);

/* Creates the renderer's fixed state in a. Not thread safe; call once. */
vf_status render_ctx_create(arena *a, const render_desc *d, render_ctx **out, vf_err *e);

/* Renders one frame of s seen by c into rgb (w x h, 3 bytes per pixel, rows
 * stride bytes apart, row 0 the top). Runs one job per scanline on p (NULL
 * runs inline). Allocates nothing. Errors (VF_ERR_INVALID: bad camera,
 * size, options, too many instances for the ctx; rgb untouched).
 * st may be NULL. Call from the pool's owner thread. */
vf_status render_frame(render_ctx *rc, pool *p, const scene *s, const camera *c,
                       const render_opts *o, uint8_t *rgb, int w, int h, size_t stride,
                       render_stats *st, vf_err *e);

/* PSNR in dB of two RGB8 images (w x h, same stride); INFINITY when equal. */
double render_psnr(const uint8_t *a, const uint8_t *b, int w, int h, size_t stride);

/* Casts one primary ray through image point (px, py) (pixel units) and
 * returns the world distance of the first opaque hit, or INFINITY. Uses
 * the state of the last successful render_frame (same scene and camera);
 * for tests and picking. Not thread safe with render_frame. */
double render_pick(render_ctx *rc, double px, double py);

#endif
