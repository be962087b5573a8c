/* terrain_map — the terrain maps built from voxelized terrain once (at
 * load time, never per frame) and read by the renderer's fast paths: the
 * surface map (struct surface_map, render_opts.surface) and the sweep grid
 * (render_sweep, render_opts.sweep and, per streamed tile,
 * render_opts.sweep_set). Below the renderer: it builds from scene
 * instances and their volumes and shades through shade.h, so the loaders
 * (stream_load.c) can build a tile's maps without reaching up into the
 * renderer. The casts over them stay with the renderer (render_surface.c's
 * render_surface_cast, render_sweep.c's frame sweep).
 *
 * Surface map, per terrain instance: a 2.5D map z_s — per column the
 * height where the trilinear density along the column centre falls
 * through the threshold (there trilinear is linear in z, so z_s is exact
 * at column centres) — and a max-mip of the bilinear surface through those
 * heights on the same dual grid as scene_accel (cell u spans x in
 * [u - 0.5, u + 0.5), corners are the centres of columns u - 1 and u,
 * clamped at the edges, as terrain columns continue beyond x/y). The map
 * describes the volume at build time: after scene_refresh of an instance,
 * call surface_map_refresh for it.
 *
 * Sweep grid, per scene (render_sweep_build) or per streamed tile
 * (render_sweep_build_tile, in steps for the loaders): one grid over the
 * terrain instances (they must tile an axis-aligned rectangle with one
 * column spacing) of posts, RENDER_SWEEP_SUB per column spacing through the
 * column centres: per post the volume path's iso-surface height over it
 * (render_iso_local; exact: trilinear density is linear in z at a fixed
 * x, y) and the lit colour the volume path gives there (render_shade_local,
 * the scene's sun); a border of clamped posts; a max-mip of the bilinear
 * patches between posts.
 *
 * Both are built from an arena, serially or (render_sweep_build_pool) by
 * pool jobs with the same result, and are read-only afterwards (any number
 * of threads). */
#ifndef VF_TERRAIN_MAP_H
#define VF_TERRAIN_MAP_H

#include <stddef.h>
#include <stdint.h>

#include "arena.h"
#include "err.h"
#include "pool.h"
#include "scene.h"

/* ---- the surface map (struct surface_map) --------------------------------- */

typedef struct surface_map_inst {
    const scene_inst *si; /* NULL: not a terrain instance (no map) */
    int nx, ny;
    float thr;            /* the threshold z_s was built for */
    float *zs;            /* nx * ny column surface heights, voxel units */
    int levels;
    int w[SCENE_ACCEL_LEVELS], h[SCENE_ACCEL_LEVELS];
    float *mx[SCENE_ACCEL_LEVELS]; /* max of the bilinear patches below each cell */
} surface_map_inst;

typedef struct surface_map {
    const scene *s;
    int count; /* s->count at build time */
    surface_map_inst *inst;
} surface_map;

/* Arena bytes surface_map_build takes for s (0 on overflow). */
size_t surface_map_bytes(const scene *s);

/* Builds the surface maps of every terrain instance of s for density
 * threshold thr (render_opts.threshold) from a. Serial; allocates only from
 * a; VF_ERR_NOMEM (a rewound) when it does not fit, VF_ERR_INVALID for a
 * threshold outside (0, 255). */
vf_status surface_map_build(arena *a, const scene *s, float thr, surface_map **out, vf_err *e);

/* Arena bytes surface_map_build_inst takes for an nx x ny volume (0 when
 * the size is invalid or overflows). */
size_t surface_map_inst_bytes(int nx, int ny);

/* Builds the surface map of one terrain instance si (its volume) for
 * threshold thr into *out, its arrays from a (e.g. a streamed tile's ring
 * slot, at load time). *out->si = si. VF_ERR_INVALID for a threshold
 * outside (0, 255) or a non-terrain instance, VF_ERR_NOMEM (a rewound). */
vf_status surface_map_build_inst(arena *a, const scene_inst *si, float thr, surface_map_inst *out,
                               vf_err *e);

/* Assembles hf over scene s from prebuilt per-instance maps (maps[k] for
 * s->inst[k], NULL = none): inst (s->count entries, caller memory, e.g. a
 * per-frame arena) gets struct copies rebound to s's instances, so
 * surface_map_find matches them; the map arrays stay shared (read-only). A
 * map whose nx/ny differ from the instance's volume is dropped. */
void surface_map_view(surface_map *hf, const scene *s, surface_map_inst *inst,
                    const surface_map_inst *const *maps);

/* Recomputes instance idx's map from its volume (after scene_refresh; the
 * volume keeps its nx, ny). Allocates nothing. */
vf_status surface_map_refresh(surface_map *hf, int idx, vf_err *e);

/* The map of scene instance si when hf has one for threshold thr, else
 * NULL (the renderer then uses the volume path for it). hf may be NULL. */
const surface_map_inst *surface_map_find(const surface_map *hf, const scene_inst *si, float thr);

/* ---- the sweep grid (render_sweep) -------------------------------------- */

#define RENDER_SWEEP_LEVELS 16
#define RENDER_SWEEP_SKY_LUT 1024
/* Posts (height + lit colour samples) per column spacing. Measured against
 * the volume reference (bench terrain 640x480 / TERR2 256² at 384x216): heights at
 * the column centres only (lit colours at 2) 39.9 / 27.9 dB, 2: 40.3 /
 * 29.0 dB, 4: 43.9 / 31.2 dB at 4x the memory and 8x the build time. */
#ifndef RENDER_SWEEP_SUB
#define RENDER_SWEEP_SUB 2
#endif
#define RENDER_SWEEP_MAX_SUB 4
/* Posts per column of a streamed tile's own grid (render_sweep_build_tile):
 * 1 keeps the slot small (a 128^2 tile's grid ~0.23 MB, 2 would be ~0.9 MB). */
#ifndef RENDER_SWEEP_TILE_SUB
#define RENDER_SWEEP_TILE_SUB 1
#endif
enum { SWEEP_FACE_S = 0, SWEEP_FACE_N, SWEEP_FACE_W, SWEEP_FACE_E };

/* Copies the outer ring of a bh x bw post array from its neighbours (the
 * clamped border of a sweep grid and of each of its prefiltered levels). */
#define SWEEP_BORDER(arr, bw, bh)                                                                  \
    do {                                                                                           \
        for (int x_ = 1; x_ < (bw) - 1; x_++) {                                                    \
            (arr)[x_] = (arr)[(size_t)(bw) + x_];                                                  \
            (arr)[(size_t)((bh) - 1) * (bw) + x_] = (arr)[(size_t)((bh) - 2) * (bw) + x_];         \
        }                                                                                          \
        for (int y_ = 0; y_ < (bh); y_++) {                                                        \
            (arr)[(size_t)y_ * (bw)] = (arr)[(size_t)y_ * (bw) + 1];                               \
            (arr)[(size_t)y_ * (bw) + (bw) - 1] = (arr)[(size_t)y_ * (bw) + (bw) - 2];             \
        }                                                                                          \
    } while (0)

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
    /* Prefiltered levels (sweep_lod.h), for the walk's level per footprint
     * (render_opts.sweep_lod): lod_n grids, lod[l - 1] with posts 2^l
     * apart; 0 / NULL for a tile's grid and on the levels themselves. */
    int lod_n;
    struct render_sweep *lod;
    int lod_level;                      /* this grid's level (0: the built grid) */
    const struct render_sweep *lod_base; /* the level-0 grid (face and bottom shades) */
} render_sweep;

/* Arena bytes render_sweep_build may take for s (0 on overflow);
 * render_sweep_bytes_sub for sub posts a column spacing (1..
 * RENDER_SWEEP_MAX_SUB; 0 when out of range). */
size_t render_sweep_bytes(const scene *s);
size_t render_sweep_bytes_sub(const scene *s, int sub);

/* Posts per column spacing for frames of at most max_w x max_h pixels
 * over s's terrain: RENDER_SWEEP_SUB while the terrain has no more columns
 * than a frame has pixels, else 1. Sub-column posts resolve the iso-surface
 * between column centres, which shows only where a column spans several
 * pixels; once the columns outnumber the pixels they cost 4x the posts
 * (build time and memory) for no measured gain: 1201² and 1201x3601 DEMs
 * at 1280x720, default and close low views, 0.00-0.11 dB against
 * `reference --ssaa 2` (docs/performance.md). */
int render_sweep_sub_for(const scene *s, int max_w, int max_h);

/* Builds the sweep grid of s's terrain, from a, for the threshold of hf
 * (the scene's surface maps: the sweep takes their threshold, their column
 * heights for the bottom-face shade, and checks they match s) and the
 * scene's sun.
 * VF_ERR_UNSUPPORTED (message says why; the renderer then keeps the ray
 * path) when s has no terrain, a non-terrain instance, a rotated or
 * differently spaced tile, or tiles that leave a hole in their rectangle;
 * VF_ERR_INVALID when hf is missing or for another scene; VF_ERR_NOMEM
 * (a rewound). Serial. */
vf_status render_sweep_build(arena *a, const scene *s, const surface_map *hf,
                             render_sweep **out, vf_err *e);

/* The same, with the posts (most of the build: the volume path's iso height
 * and shading at RENDER_SWEEP_SUB^2 posts per column) filled by pool jobs on
 * p (NULL: inline). The result does not depend on p. Call from p's owner
 * thread. */
vf_status render_sweep_build_pool(arena *a, const scene *s, const surface_map *hf, struct pool *p,
                                  render_sweep **out, vf_err *e);
/* The same with sub posts a column spacing (render_sweep_build_pool's is
 * RENDER_SWEEP_SUB); VF_ERR_INVALID outside 1..RENDER_SWEEP_MAX_SUB. */
vf_status render_sweep_build_sub(arena *a, const scene *s, const surface_map *hf, struct pool *p,
                                 int sub, render_sweep **out, vf_err *e);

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
vf_status render_sweep_build_tile(arena *a, const scene_inst *si, const surface_map_inst *hi,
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
vf_status render_sweep_tile_begin(arena *a, const scene_inst *si, const surface_map_inst *hi,
                                  const double sun_dir[3], render_sweep_tile_build *b,
                                  vf_err *e);
int render_sweep_tile_rows(render_sweep_tile_build *b, int rows);
struct render_sweep *render_sweep_tile_end(render_sweep_tile_build *b);

/* The scene's grid (render_sweep_build's, the same values) built one
 * instance at a time, so that no more than one instance's voxels need
 * exist at once (offline.c's sweep-only view of a voxelizer): begin lays
 * the grid out over s for threshold thr, sub posts a column spacing
 * (render_sweep_build_sub's) and s's sun (each instance needs
 * only its placement and its volume's nx, ny; cheap); then, once for each
 * instance k in any order, render_sweep_stream_inst fills the posts and
 * bottom-face shades of k's columns while s->inst[k].vol holds its voxels
 * (any volume with them: the pointer may change between calls), on pool p
 * (NULL: inline), with scratch from the top of begin's arena (rewound;
 * VF_ERR_NOMEM); end, once every instance is filled, makes the max-mip
 * and the prefiltered levels (sweep_lod.h, on p, from begin's arena) and
 * sets *out to the grid (VF_ERR_INVALID before, VF_ERR_NOMEM when the
 * levels do not fit). The grid equals
 * render_sweep_build's for any order and pool. Face shading at render
 * time (render_shade_local) still reads the volumes of the instances on
 * the terrain's outer boundary: their outermost two column rows (or
 * columns) on each boundary side. */
typedef struct render_sweep_stream {
    struct render_sweep *sw; /* the grid being built; NULL once ended */
    const scene *s;
    render_sweep_geom g;
    int filled; /* instances filled */
    arena *a;   /* begin's: each instance's scratch comes from its top */
} render_sweep_stream;
vf_status render_sweep_stream_begin(arena *a, const scene *s, float thr, int sub,
                                    render_sweep_stream *b, vf_err *e);
vf_status render_sweep_stream_inst(render_sweep_stream *b, int k, struct pool *p, vf_err *e);
vf_status render_sweep_stream_end(render_sweep_stream *b, struct pool *p, struct render_sweep **out,
                                  vf_err *e);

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

/* sw's max-mip (mx, every level) and zmax from its bordered posts z, rows
 * by jobs on p (NULL: inline; the result does not depend on p). */
void render_sweep_maxmip(render_sweep *sw, struct pool *p);

#endif
