/* render_rig — terrain fixtures shared by the render suites (test_render,
 * test_render_surface, test_render_sweep): a smooth bumpy heightfield cut into
 * dense hard-filled tiles; a real DEM crop; and the checks two of them run alike over their
 * own rigs: bit-identical frames for 0..N threads, no allocation per frame
 * (rig_check_no_alloc; rig_run_no_alloc for a suite's own views).
 * Header-only (static inline), so each suite takes what it uses. */
#ifndef VF_TEST_RENDER_RIG_H
#define VF_TEST_RENDER_RIG_H

#include <check.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "arena.h"
#include "camera.h"
#include "load.h"
#include "render.h"
#include "testutil.h"
#include "volume.h"

/* The suites' fixture arena: a over one heap block of `bytes`, allocated on
 * the first call and reused by every later test's setup (each starts the
 * arena over). */
static inline void rig_arena(arena *a, size_t bytes)
{
    static unsigned char *block;
    static size_t size;
    if (!block) {
        block = malloc(bytes);
        size = bytes;
    }
    ck_assert_ptr_nonnull(block);
    ck_assert_uint_eq(size, bytes);
    arena_init(a, block, bytes, "test");
}

static inline uint8_t rig_clamp_u8(double v)
{
    return v <= 0 ? 0 : (v >= 255 ? 255 : (uint8_t)lrint(v));
}

/* Height (voxels) of the bumpy terrain at column-centre (x, y), in columns. */
static inline double rig_bump(double x, double y)
{
    return 12 + 6 * sin(x * 0.09) * cos(y * 0.07) + 3 * sin((x + y) * 0.21);
}

/* Tile (tx, ty) of the bumpy terrain: side x side x 32 voxels from a, 4 m
 * columns, 2 m voxels, each voxel the fraction of it below the surface,
 * origin at the tile's place, pyramid built. */
static inline void rig_bump_tile(arena *a, volume *v, int tx, int ty, int side)
{
    const int nz = 32;
    vf_err e;
    ck_assert_int_eq(volume_create_dense(a, side, side, nz, v, &e), VF_OK);
    for (int j = 0; j < side; j++)
        for (int i = 0; i < side; i++) {
            double gx = tx * side + i + 0.5, gy = ty * side + j + 0.5;
            double hgt = rig_bump(gx, gy);
            for (int k = 0; k < nz; k++) {
                double f = hgt - k; /* fraction of voxel k below the surface */
                f = f < 0 ? 0 : (f > 1 ? 1 : f);
                v->vox[((size_t)j * side + i) * nz + k] =
                    vox_pack(90 + (unsigned)(gx) % 60, 140, 70, rig_clamp_u8(f * 255));
            }
        }
    v->origin[0] = tx * side * 4.0;
    v->origin[1] = ty * side * 4.0;
    v->origin[2] = 0;
    v->spacing[0] = v->spacing[1] = 4;
    v->spacing[2] = 2;
    volume_build_accel(v);
}

/* What the checks below render through: a suite's scene, renderer, pool and
 * image (w x h, stride w * 3), and the surface maps its frames use. */
typedef struct rig_target {
    const scene *s;
    render_ctx *rc;
    pool *p;
    uint8_t *img;
    int w, h;
    const struct surface_map *surface; /* render_opts.surface (NULL: the volume path) */
} rig_target;

/* The preset q with t's surface maps. */
static inline void rig_target_opts(const rig_target *t, vf_quality q, render_opts *o)
{
    render_opts_preset(o, q);
    o->surface = t->surface;
}

/* Builds a suite's scene from scratch (its arena rewound) on a new pool of
 * `threads` workers and describes it in *t; the same scene and frame size
 * for every thread count. */
typedef void (*rig_make_fn)(void *user, int threads, rig_target *t);

/* The view of the bumpy tiles the checks below render: from beyond their
 * south-west corner, 60 m up, across to (300, 300, 10), fov 55; frame i of
 * a sequence has the eye 3 i m further east. Asserts nothing (callable in
 * an allocation-counting loop): returns camera_look_at's status. */
static inline vf_status rig_tiles_view(camera *c, int i, const double up[3])
{
    double eye[3] = {30 + 3.0 * i, -40, 60}, look[3] = {300, 300, 10};
    vf_err e;
    return camera_look_at(c, eye, look, up, 55, &e);
}

/* Thread-count determinism: for 0..max_threads workers, make() a rig and
 * render rig_tiles_view (up tilted to (0.2, 0, 1)) at every quality below
 * nq (high at ssaa 2); each frame must be byte-identical to the inline
 * (0 threads) one. Destroys each rig's pool. */
static inline void rig_check_threads(rig_make_fn make, void *user, int nq, int max_threads)
{
    const double up[3] = {0.2, 0, 1};
    camera c;
    ck_assert_int_eq(rig_tiles_view(&c, 0, up), VF_OK);
    uint8_t *ref = NULL;
    size_t n = 0;
    for (int t = 0; t <= max_threads; t++) {
        rig_target r;
        make(user, t, &r);
        if (t == 0) {
            n = (size_t)r.w * r.h * 3;
            ref = malloc(n * (size_t)nq);
            ck_assert_ptr_nonnull(ref);
        }
        ck_assert_uint_eq((size_t)r.w * r.h * 3, n);
        for (int q = 0; q < nq; q++) {
            render_opts o;
            rig_target_opts(&r, (vf_quality)q, &o);
            if (q == VF_QUALITY_HIGH)
                o.ssaa = 2;
            vf_err e;
            ck_assert_msg(render_frame(r.rc, r.p, r.s, &c, &o, r.img, r.w, r.h, (size_t)r.w * 3,
                                       NULL, &e) == VF_OK,
                          "%s", e.msg);
            if (t == 0)
                memcpy(ref + n * q, r.img, n);
            else
                ck_assert_msg(memcmp(ref + n * q, r.img, n) == 0,
                              "quality %d differs with %d threads", q, t);
        }
        pool_destroy(r.p);
    }
    free(ref);
}

/* Frame i (from 0) of a no-allocation loop: sets its camera and may change
 * the pool and the frame size (*p, *w, *h come in as the target's; the
 * stride stays the target's w * 3). Returns non-zero on failure. Runs inside
 * the counted loop: must not assert nor allocate. */
typedef int (*rig_frame_fn)(void *user, int i, camera *c, pool **p, int *w, int *h);

/* What a no-allocation loop saw: failed calls, swept frames, the last
 * frame's stats (for the suite's own checks). */
typedef struct rig_alloc_run {
    int bad, swept;
    render_stats last;
} rig_alloc_run;

/* No allocation per frame: renders `frames` frames of t with o, each set up
 * by fn; asserts they took nothing from the heap nor from a. */
static inline rig_alloc_run rig_run_no_alloc(const rig_target *t, const arena *a,
                                             const render_opts *o, int frames, rig_frame_fn fn,
                                             void *user)
{
    rig_alloc_run r;
    memset(&r, 0, sizeof r);
    size_t used = a->used;
    uint64_t before = test_alloc_count(); /* (Check's assertions allocate: assert after) */
    for (int i = 0; i < frames; i++) {
        camera c;
        pool *p = t->p;
        int w = t->w, h = t->h;
        vf_err e;
        if (fn(user, i, &c, &p, &w, &h)) {
            r.bad++;
            continue;
        }
        r.bad += render_frame(t->rc, p, t->s, &c, o, t->img, w, h, (size_t)t->w * 3, &r.last,
                              &e) != VF_OK;
        r.swept += r.last.swept;
    }
    uint64_t after = test_alloc_count();
    ck_assert_uint_eq(after, before);
    ck_assert_uint_eq(a->used, used); /* nor from the arena */
    return r;
}

/* rig_check_no_alloc's frames: frame i at rig_tiles_view i + 1, z up. */
static inline int rig_tiles_frame(void *user, int i, camera *c, pool **p, int *w, int *h)
{
    (void)user;
    (void)p;
    (void)w;
    (void)h;
    const double up[3] = {0, 0, 1};
    return rig_tiles_view(c, i + 1, up) != VF_OK;
}

/* No allocation per frame: renders `frames` frames of t with o, frame i
 * (from 1) at rig_tiles_view i (z up); asserts they took nothing from the
 * heap nor from a and cast one ray a pixel. Returns the last frame's stats
 * for the suite's own checks. */
static inline render_stats rig_check_no_alloc(const rig_target *t, const arena *a,
                                              const render_opts *o, int frames)
{
    const double up[3] = {0, 0, 1};
    camera c;
    ck_assert_int_eq(rig_tiles_view(&c, 0, up), VF_OK);
    rig_alloc_run r = rig_run_no_alloc(t, a, o, frames, rig_tiles_frame, NULL);
    ck_assert_int_eq(r.bad, 0);
    ck_assert_uint_eq(r.last.rays, (uint64_t)t->w * (uint64_t)t->h);
    return r.last;
}

/* A real DEM for the accuracy checks: the side x side posts at the south
 * end of tests/data's N40W105 fractal DTED cell (rows from the north,
 * as the reader gives them), no voids, from a. */
static inline void rig_dem_crop(arena *a, int side, raster *crop)
{
    vf_err e;
    raster full;
    ck_assert_msg(load_raster(test_data_path("dted/N40W105_fractal_l1.dt1"), NULL, a, &full,
                              &e) == VF_OK,
                  "%s", e.msg);
    ck_assert_int_ge(full.width, side);
    ck_assert_int_ge(full.height, side);
    *crop = full;
    crop->width = crop->height = side;
    crop->data = arena_push_array(a, (size_t)side * side, sizeof(float), 64);
    ck_assert_ptr_nonnull(crop->data);
    for (int row = 0; row < side; row++)
        memcpy(crop->data + (size_t)row * side,
               full.data + (size_t)(full.height - side + row) * full.width,
               (size_t)side * sizeof(float));
    crop->voids = 0;
}

#endif
