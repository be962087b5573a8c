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
/* Posts per column of a streamed tile's own grid (render_sweep_build_tile):
 * 1 keeps the slot small (a 128^2 tile's grid ~0.23 MB, 2 would be ~0.9 MB). */
#ifndef RENDER_SWEEP_TILE_SUB
#define RENDER_SWEEP_TILE_SUB 1
#endif
enum { SWEEP_FACE_S = 0, SWEEP_FACE_N, SWEEP_FACE_W, SWEEP_FACE_E };

typedef struct render_sweep {
    const scene *s;     /* NULL for a tile's grid (drawn through a render_sweep_set) */
    int count;          /* s->count at build time */
    int sub;            /* posts per column spacing */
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
                           bottom face shows), RGB8; NULL for a tile's grid */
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

/* Streamed terrain: each tile gets its own grid when it is loaded
 * (render_sweep_build_tile: posts at its column centres, no bottom or
 * side faces), and a frame draws whatever tiles the stream resolved, at
 * whatever levels, through a render_sweep_set: a line's ground ray walks
 * from tile to tile (a lookup of cells over the terrain gives the tile
 * under a point), each tile's cells through its own max-mip, the pending
 * ray carried across. Where two tiles meet the surface steps from one's
 * edge height to the other's (a wall, never a gap: a ray below the next
 * tile's surface where it enters hits there). */

/* Arena bytes render_sweep_build_tile takes for an nx x ny tile (0 when
 * invalid). */
size_t render_sweep_tile_bytes(int nx, int ny);

/* Builds one terrain instance's grid (si with its surface map hi, as a
 * stream slot holds them) for the sun direction sun_dir (unit, towards the
 * sun), from a. VF_ERR_INVALID when hi is not si's map, VF_ERR_NOMEM (a
 * rewound); VF_ERR_UNSUPPORTED as render_sweep_build. Serial. */
vf_status render_sweep_build_tile(arena *a, const scene_inst *si, const render_hf_inst *hi,
                                  const double sun_dir[3], render_sweep **out, vf_err *e);

/* The same in steps, so a stream loader can bound each chunk of its work
 * (docs/streaming.md): begin lays the grid out in a (cheap); each
 * render_sweep_tile_rows call fills up to `rows` more post rows (the iso
 * height and the lit colour of each post: nearly all the build's time) and
 * returns how many are left; end, once none are, makes the max-mip and
 * returns the grid (NULL before). si and hi must stay put until the end;
 * b may move between calls. The grid equals render_sweep_build_tile's for
 * any split. */
typedef struct render_sweep_geom {
    double gx0, gy0, gz0, sx, sy; /* the column lattice (world metres) */
    int nx, ny;                   /* columns */
} render_sweep_geom;
typedef struct render_sweep_tile_build {
    struct render_sweep *sw; /* the grid being built; NULL once ended */
    const scene_inst *si;
    render_sweep_geom g;
    int row; /* post rows filled */
} render_sweep_tile_build;
vf_status render_sweep_tile_begin(arena *a, const scene_inst *si, const render_hf_inst *hi,
                                  const double sun_dir[3], render_sweep_tile_build *b,
                                  vf_err *e);
int render_sweep_tile_rows(render_sweep_tile_build *b, int rows);
struct render_sweep *render_sweep_tile_end(render_sweep_tile_build *b);

/* A frame's tiles (render_opts.sweep_set). Grids' footprints must not
 * overlap, and each must lie on the lookup cells (a tile of level L covers
 * 2^L x 2^L cells of the finest tile size). */
typedef struct render_sweep_set {
    const render_sweep *const *grid; /* count grids */
    int count;
    double x0, y0;     /* world x, y of the lookup's minimum corner */
    double cw, ch;     /* lookup cell size, metres */
    int cx, cy;        /* lookup cells */
    const int32_t *cell; /* cy x cx: the grid over each cell, -1 = none */
    double zmax;       /* world height of the highest point of any grid */
} render_sweep_set;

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
