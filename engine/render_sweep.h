/* render_sweep — the terrain line sweep of the VTR renderer
 * (render_opts.sweep): vertical ray coherence in image space.
 *
 * Every vertical plane through the eye projects to an image line through
 * the vanishing point V of the world vertical (the nadir or the zenith on
 * the image plane, possibly far outside the frame, Lee and Shin 1997). The
 * rays of one such line cross the same ground cells, and their hit
 * distances grow with their elevation, so one front-to-back walk along the
 * plane's ground line resolves all of them (the rays are ordered, each hit
 * is the first root of ray minus terrain in the cell where it occurs).
 * That is the voxel-space column renderer's y-buffer, done with true
 * perspective, pitch and roll and an exact hit on the bilinear surface.
 *
 * The frame is cut into up to four regions by the two diagonals through V;
 * in a region the lines run from V towards its far edge, at most `spacing`
 * pixels apart on every pixel row (column) of the region, and are sampled
 * where they cross the pixel rows. A pixel is then linearly interpolated
 * between the two lines on either side of it in its row: that resampling
 * (at most half a line spacing) is the only approximation beyond the
 * surface and shading maps below, and it is measured (docs/rendering.md).
 *
 * Built once per scene (render_sweep_build, from an arena): one scene-wide
 * grid over the terrain instances (they must tile an axis-aligned
 * rectangle with one column spacing) of posts, RENDER_SWEEP_SUB per column
 * spacing through the column centres: per post the volume path's
 * iso-surface height over it (exact: trilinear density is linear in z at a
 * fixed x, y) and the lit colour the volume path gives there
 * (render_shade_local, the scene's sun); a border of clamped posts; a
 * max-mip of the bilinear patches between posts. A hit is the exact first
 * root on those patches; its colour the bilinear blend of the cell's four
 * lit colours, then fog.
 *
 * Knobs (render_opts): sweep_spacing widens the lines; sweep_tol walks
 * every 4th line first, then the lines halfway between, where a row whose
 * two neighbours agree within the tolerance takes their mean instead of a
 * walk (a skipped ray leaves the walk where it is: later rays hit no
 * nearer); sweep_recast walks a pixel's own ray where its two lines hit at
 * different depths (silhouettes) instead of blending them.
 *
 * The image is bit-identical for any thread count: lines and rows are pool
 * jobs that read the shared maps and write only their own samples/pixels.
 * Nothing is allocated per frame (the sample buffer is the render_ctx's,
 * render_desc.sweep). */
#ifndef VF_RENDER_SWEEP_H
#define VF_RENDER_SWEEP_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "err.h"
#include "pool.h"
#include "render_hf.h"
#include "scene.h"

#define RENDER_SWEEP_LEVELS 16
#define RENDER_SWEEP_SKY_LUT 1024
/* Posts (height + lit colour samples) per column spacing. Measured against
 * the volume reference (bench terrain 640x480 / TERR2 256² at 384x216): heights at
 * the column centres only (lit colours at 2) 39.9 / 27.9 dB, 2: 40.3 /
 * 29.0 dB, 4: 43.9 / 31.2 dB at 4x the memory and 8x the build time. */
#ifndef RENDER_SWEEP_SUB
#define RENDER_SWEEP_SUB 2
#endif
enum { SWEEP_FACE_S = 0, SWEEP_FACE_N, SWEEP_FACE_W, SWEEP_FACE_E };

typedef struct render_sweep {
    const scene *s;
    int count;          /* s->count at build time */
    float thr;          /* the threshold the map was built for */
    float sun[3];       /* the sun the lit colours were built for */
    double gx0, gy0;    /* world x, y of the terrain rectangle's minimum corner */
    double gz0;         /* heights are stored minus gz0 (metres) */
    double sx, sy;      /* post spacing, metres (column spacing / RENDER_SWEEP_SUB) */
    int nx, ny;         /* posts */
    double c0, cx1, cy1; /* grid units x = (world x - gx0) / sx + c0: post p at p + 1,
                            the terrain in [c0, cx1] x [c0, cy1] */
    int bw, bh;         /* nx + 2, ny + 2: posts with a border of clamped copies */
    float *z;           /* bh x bw iso-surface heights, metres above gz0 */
    uint32_t *lit;      /* bh x bw lit colours, RGB8 (R in the low byte) */
    int cols_x, cols_y; /* terrain columns */
    uint32_t *side;     /* per column: the shade deep inside its solid (what the
                           bottom face shows), RGB8 */
    int32_t *face_inst[4]; /* side faces S, N, W, E: per boundary column the instance
                              whose face it is (a face hit is shaded there, by
                              render_shade_local: the volume path's own shade) */
    int levels;
    int w[RENDER_SWEEP_LEVELS], h[RENDER_SWEEP_LEVELS];
    float *mx[RENDER_SWEEP_LEVELS]; /* level 0: (nx+1) x (ny+1) cells, the max of
                                       their 4 posts; level l: max of 2x2 */
    float zmax;         /* highest surface point */
    uint32_t sky[RENDER_SWEEP_SKY_LUT + 1]; /* sky colour by sqrt of the ray's height */
} render_sweep;

/* Arena bytes render_sweep_build may take for s (0 on overflow). */
size_t render_sweep_bytes(const scene *s);

/* Builds the sweep grid of s's terrain, from a, for the threshold of hf
 * (the scene's surface maps: the sweep takes their threshold, their column
 * heights for the bottom-face shade, and checks they match s) and the
 * scene's sun.
 * VF_ERR_UNSUPPORTED (message says why; the renderer then keeps the ray
 * path) when s has no terrain, a non-terrain instance, a rotated or
 * differently spaced tile, or tiles that leave a hole in their rectangle;
 * VF_ERR_INVALID when hf is missing or for another scene; VF_ERR_NOMEM
 * (a rewound). Serial. */
vf_status render_sweep_build(arena *a, const scene *s, const render_hf *hf,
                             render_sweep **out, vf_err *e);

/* The same, with the posts (most of the build: the volume path's iso height
 * and shading at RENDER_SWEEP_SUB^2 posts per column) filled by pool jobs on
 * p (NULL: inline). The result does not depend on p. Call from p's owner
 * thread. */
vf_status render_sweep_build_pool(arena *a, const scene *s, const render_hf *hf, struct pool *p,
                                  render_sweep **out, vf_err *e);

/* 1 when sw can render scene s at threshold thr (same scene, instance
 * count and sun as at build time). */
int render_sweep_matches(const render_sweep *sw, const scene *s, float thr);

/* Entries per worker of the row resample's contiguous line row (a
 * render_ctx with render_desc.sweep holds workers x this many uint32). */
size_t render_sweep_line_row(int max_w, int max_h);

/* Sample-buffer bytes a render_ctx needs for frames up to max_w x max_h
 * at line spacing 1 pixel (render_desc.sweep). */
size_t render_sweep_buffer_bytes(int max_w, int max_h);

#endif
