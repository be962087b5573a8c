/* render_media — media volumes (clouds, smoke, fog banks) composited over a
 * frame that a terrain path (the line sweep, the surface maps or the volume
 * ray path) has already drawn.
 *
 * render_media_run runs right after render_frame on the same render_ctx:
 * it reuses that frame's camera set-up and visible terrain instances. Per
 * media instance it finds the screen rectangle of its world box (the whole
 * frame when the eye is inside or beside it); only the pixels of those
 * rectangles are touched. For such a pixel it
 *  - builds the primary ray exactly as render_cast.c does (same float
 *    operations, so the same direction and near/far distances),
 *  - skips it when the ray meets no media box between the near and far
 *    planes,
 *  - finds the terrain's depth along it only up to the farthest media exit
 *    (render_cast_opaque over the frame's terrain instances: the surface
 *    maps where the frame has them, else the volume),
 *  - composites the media front to back up to that depth with the volume
 *    path's own model (render_composite_media: emission/absorption, the
 *    scene's sun, early termination below 1/256 transmittance, media in
 *    order of distance), over the pixel already drawn:
 *      out = emitted + transmittance * pixel.
 * At res > 1 the rays run on a grid every res pixels, filled coarse to
 * fine (render_media.c: a sample between coarser ones that agree is their
 * blend), then blended per pixel where the depth allows. Two pool runs
 * (the top-level grid rows; then per block between two of them its finer
 * rows and its pixel rows; at res 1 one run of pixel rows), each job
 * writing only its own rows, so the image does not depend on the thread
 * count. Nothing is allocated per frame (render_media_create carves the
 * scratch once). */
#ifndef VF_RENDER_MEDIA_H
#define VF_RENDER_MEDIA_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "err.h"
#include "media_occ.h"
#include "pool.h"
#include "render.h"
#include "scene.h"

typedef struct render_media render_media;

typedef struct render_media_stats {
    int drawn;       /* media instances with pixels in the frame */
    uint64_t pixels; /* pixels whose ray met a media box */
    uint64_t steps;  /* terrain traversal + media samples */
} render_media_stats;

/* Arena bytes render_media_create takes (0 on overflow). */
size_t render_media_bytes(int max_media, int max_instances, int workers, int max_w, int max_h);

/* Scratch for up to max_media media instances over frames of up to
 * max_w x max_h (the reduced-resolution grid for res >= 2) of render
 * contexts with at most max_instances instances and workers workers. */
vf_status render_media_create(arena *a, int max_media, int max_instances, int workers,
                              int max_w, int max_h, render_media **out, vf_err *e);

/* Composites media[0..n) (SCENE_MEDIA instances) over the frame rc last
 * rendered (render_frame; its image in place), media samples media_step
 * voxels apart (render_opts.media_step). res 1: every pixel's own ray;
 * res R > 1: rays on a grid every R pixels (clamped to the last row and
 * column), a pixel the bilinear blend of the emitted light and
 * transmittance of the four around it, except where the terrain cuts their
 * media at depths more than MEDIA_DEPTH_TOL (4 %) apart (a silhouette
 * through the media): such a pixel casts its own ray. dens8 (may be NULL,
 * or hold NULLs): per medium its density, a byte a voxel in its volume's
 * layout (vox's top byte), which the march reads instead of vox (the same
 * values, a quarter of the memory traffic). occ (may be NULL, or hold
 * NULLs): per medium its empty-space grid (media_occ.h), which the march
 * uses to skip samples that read zero (the same image). VF_ERR_INVALID when rc has no
 * frame, n exceeds max_media or the frame more instances than
 * max_instances. st may be NULL. Call from p's owner thread. */
vf_status render_media_run(render_media *rm, render_ctx *rc, pool *p,
                           const scene_inst *const *media, const uint8_t *const *dens8,
                           const struct media_occ *const *occ, int n, float media_step, int res,
                           render_media_stats *st, vf_err *e);

/* What the media pass over rc's last frame at media_step would march,
 * estimated from a lattice of at most 24 x 14 probe rays over the union of
 * the media's screen rectangles (each the pass's own ray: the terrain depth
 * under the media, then the front-to-back march with its early
 * termination and empty-space skips), on the calling thread. */
typedef struct render_media_est {
    double area;          /* pixels in the union of the rectangles (0: none in view) */
    double hit;           /* fraction of the probes that meet a media box */
    double cut;           /* fraction whose terrain depth is before the media's exit */
    double terrain_steps; /* mean terrain traversal steps of a probe that meets media */
    double media_steps;   /* mean media samples of a probe that meets media */
    double instances;     /* mean terrain instances its terrain cast tries */
    int opaque;           /* the frame's terrain instances */
    int rays;             /* probes cast */
} render_media_est;

/* Fills *est for media[0..n) (render_media_run's arguments, without the
 * resolution: the estimate is per ray). VF_ERR_INVALID as
 * render_media_run. */
vf_status render_media_estimate(render_media *rm, render_ctx *rc, const scene_inst *const *media,
                                const uint8_t *const *dens8,
                                const struct media_occ *const *occ, int n, float media_step,
                                render_media_est *est, vf_err *e);

#endif
