/* Suite: tile_sweep — the line sweep through per-tile grids
 * (render_sweep_build_tile + render_sweep_set, the streamed path's
 * renderer): on a cropped real DEM cut into 4x4 tiles, the set's frame
 * against the `reference` volume path and against the one scene-wide grid;
 * a set mixing levels (one quadrant drawn by a level-1 tile covering 2x2
 * cells) leaves no sky below the horizon from above; lookup cells without
 * a tile are passed; byte-identical frames inline and on pools of 1 and 3
 * workers; no allocation per frame; a sparse copy of a tile builds the
 * same grid; the builder's refusals. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "camera.h"
#include "load.h"
#include "pool.h"
#include "render.h"
#include "render_surface.h"
#include "render_rig.h"
#include "render_sweep.h"
#include "scene.h"
#include "testutil.h"
#include "volume.h"
#include "vtm.h"

#define MEM_BYTES ((size_t)256 << 20)
#define SIDE 256 /* posts of the crop */
#define T0 4     /* level-0 tiles per side (64^2 posts each) */
#define W 240
#define H 160

static arena A;

static void setup(void) { rig_arena(&A, MEM_BYTES); }

typedef struct fix {
    scene s0, s1;                  /* level-0 tiles (16), level-1 tiles (4) */
    surface_map *hf0, *hf1;
    render_sweep *whole;           /* the scene-wide grid of s0 */
    render_sweep *g0[T0 * T0], *g1[4]; /* per-tile grids */
    int32_t cell[T0 * T0];
    const render_sweep *grid[T0 * T0];
    render_sweep_set set;
    render_ctx *rc;
    pool *p[4]; /* NULL (inline), 1, 3 workers; [3] unused */
    uint8_t *img;
    double lo[3], hi[3];
} fix;

/* Level lod of the crop as vtm tiles (dense, no splat, a common dz). */
static void voxelize(const raster *crop, int lod, int tiles, scene *s, surface_map **hf, pool *p)
{
    vf_err e;
    vtm_params vp;
    memset(&vp, 0, sizeof vp);
    vp.tiles_x = vp.tiles_y = tiles;
    vp.lod = lod;
    vp.zscale = 20.0; /* metres per voxel at both levels */
    vtm_plan plan;
    vtm_result res;
    ck_assert_msg(vtm_plan_init(&plan, crop, NULL, &vp, &e) == VF_OK, "%s", e.msg);
    ck_assert_msg(vtm_voxelize(&plan, &A, p, &res, &e) == VF_OK, "%s", e.msg);
    ck_assert_int_eq(scene_init(s, &A, res.count, &e), VF_OK);
    for (int i = 0; i < res.count; i++) {
        scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = &res.vols[i], .surface_accel = 1};
        ck_assert_msg(scene_add(s, &d, &e) == VF_OK, "%s", e.msg);
    }
    ck_assert_msg(surface_map_build(&A, s, 127.5f, hf, &e) == VF_OK, "%s", e.msg);
}

/* The tile index (tx, ty) of instance k of s, tiles tw x th metres. */
static void tile_of(const scene *s, int k, const double lo[3], double tw, double th, int *tx,
                    int *ty)
{
    *tx = (int)floor((s->inst[k].translate[0] - lo[0]) / tw + 0.5);
    *ty = (int)floor((s->inst[k].translate[1] - lo[1]) / th + 0.5);
}

static void fix_make(fix *f)
{
    vf_err e;
    memset(f, 0, sizeof *f);
    raster crop;
    rig_dem_crop(&A, SIDE, &crop);
    ck_assert_int_eq(pool_create(&A, 1, &f->p[1], &e), VF_OK);
    ck_assert_int_eq(pool_create(&A, 3, &f->p[2], &e), VF_OK);
    voxelize(&crop, 0, T0, &f->s0, &f->hf0, f->p[1]);
    voxelize(&crop, 1, 2, &f->s1, &f->hf1, f->p[1]);
    ck_assert_int_eq(f->s0.count, T0 * T0);
    ck_assert_int_eq(f->s1.count, 4);
    ck_assert_msg(render_sweep_build(&A, &f->s0, f->hf0, &f->whole, &e) == VF_OK, "%s", e.msg);
    scene_bounds(&f->s0, f->lo, f->hi);
    for (int k = 0; k < f->s0.count; k++) {
        size_t need = render_sweep_tile_bytes(f->s0.inst[k].vol->nx, f->s0.inst[k].vol->ny);
        size_t used = A.used;
        ck_assert_uint_gt(need, 0);
        ck_assert_msg(render_sweep_build_tile(&A, &f->s0.inst[k], &f->hf0->inst[k],
                                              f->s0.sun_dir, &f->g0[k], &e) == VF_OK,
                      "%s", e.msg);
        ck_assert_uint_le(A.used - used, need);
        ck_assert_ptr_null(f->g0[k]->s);
        ck_assert_ptr_null(f->g0[k]->side);
    }
    for (int k = 0; k < 4; k++)
        ck_assert_msg(render_sweep_build_tile(&A, &f->s1.inst[k], &f->hf1->inst[k],
                                              f->s1.sun_dir, &f->g1[k], &e) == VF_OK,
                      "%s", e.msg);
    f->set.grid = f->grid;
    f->set.x0 = f->lo[0];
    f->set.y0 = f->lo[1];
    f->set.cw = (f->hi[0] - f->lo[0]) / T0;
    f->set.ch = (f->hi[1] - f->lo[1]) / T0;
    f->set.cx = f->set.cy = T0;
    f->set.cell = f->cell;
    render_desc d = {.max_w = W, .max_h = H, .max_instances = 32, .workers = 4, .sweep = 1};
    ck_assert_msg(render_ctx_create(&A, &d, &f->rc, &e) == VF_OK, "%s", e.msg);
    f->img = arena_push(&A, (size_t)W * H * 3, 64);
    ck_assert_ptr_nonnull(f->img);
}

static void fix_done(fix *f)
{
    pool_destroy(f->p[1]);
    pool_destroy(f->p[2]);
}

/* The set: every cell its level-0 tile, or (mixed) the SW quadrant's 2x2
 * cells drawn by the level-1 tile over them; skip >= 0 leaves that cell
 * without a tile. */
static void set_fill(fix *f, int mixed, int skip)
{
    double tw = f->set.cw, th = f->set.ch;
    int n = 0;
    for (int c = 0; c < T0 * T0; c++)
        f->cell[c] = -1;
    for (int k = 0; k < f->s0.count; k++) {
        int tx, ty;
        tile_of(&f->s0, k, f->lo, tw, th, &tx, &ty);
        ck_assert(tx >= 0 && tx < T0 && ty >= 0 && ty < T0);
        if ((mixed && tx < 2 && ty < 2) || ty * T0 + tx == skip)
            continue;
        f->grid[n] = f->g0[k];
        f->cell[ty * T0 + tx] = n++;
    }
    if (mixed) {
        for (int k = 0; k < 4; k++) {
            int tx, ty;
            tile_of(&f->s1, k, f->lo, 2 * tw, 2 * th, &tx, &ty);
            if (tx || ty)
                continue;
            f->grid[n] = f->g1[k];
            for (int j = 0; j < 2; j++)
                for (int i = 0; i < 2; i++)
                    f->cell[j * T0 + i] = n;
            n++;
        }
    }
    f->set.count = n;
    double zmax = -INFINITY;
    for (int i = 0; i < n; i++) {
        double z = f->grid[i]->gz0 + (double)f->grid[i]->zmax;
        zmax = z > zmax ? z : zmax;
    }
    f->set.zmax = zmax;
}

static void cam_at(const fix *f, camera *c, double fx, double fy, double above, double yaw,
                   double pitch, double roll)
{
    vf_err e;
    double ext = f->hi[0] - f->lo[0], eyt = f->hi[1] - f->lo[1];
    double eye[3] = {f->lo[0] + fx * ext, f->lo[1] + fy * eyt, f->hi[2] + above};
    ck_assert_int_eq(camera_from_angles(c, eye, yaw, pitch, roll, 60, &e), VF_OK);
    ck_assert_int_eq(camera_set_range(c, 0.5, sqrt(ext * ext + eyt * eyt) + 2000, &e), VF_OK);
}

/* One frame into f->img: kind 0 = the set, 1 = the whole grid, 2 = reference. */
static render_stats frame(fix *f, pool *p, const camera *c, int kind)
{
    vf_err e;
    render_opts o;
    render_opts_preset(&o, kind == 2 ? VF_QUALITY_REFERENCE : VF_QUALITY_BALANCED);
    if (kind < 2) {
        o.sweep_spacing = 1.0f; /* geometry, not the preset's line spacing */
        o.sweep_tol = 0;
        o.surface = f->hf0;
    }
    if (kind == 0)
        o.sweep_set = &f->set;
    if (kind == 1)
        o.sweep = f->whole;
    render_stats st;
    memset(&st, 0, sizeof st);
    ck_assert_msg(render_frame(f->rc, p, &f->s0, c, &o, f->img, W, H, (size_t)W * 3, &st, &e) ==
                      VF_OK,
                  "%s", e.msg);
    ck_assert_int_eq(st.swept, kind < 2);
    return st;
}

static const double views[][6] = { /* eye fractions, height above the top, yaw, pitch, roll */
    {0.20, 0.10, 150, 30, -10, 0}, {0.50, 0.35, 250, 50, -14, 12}, {0.30, 0.60, 200, 120, -8, -25},
    {0.50, 0.50, 1500, 0, -60, 20}, {0.45, 0.55, 2500, 45, -90, 0}, {0.10, 0.90, 300, 135, -20, 180},
};
#define NV ((int)(sizeof views / sizeof views[0]))

START_TEST(set_against_reference_and_whole_grid)
{
    fix f;
    fix_make(&f);
    set_fill(&f, 0, -1);
    size_t n = (size_t)W * H * 3;
    uint8_t *ref = arena_push(&A, n, 64), *whole = arena_push(&A, n, 64);
    ck_assert_ptr_nonnull(whole);
    double se_set = 0, se_whole = 0;
    for (int v = 0; v < NV; v++) {
        camera c;
        cam_at(&f, &c, views[v][0], views[v][1], views[v][2], views[v][3], views[v][4],
               views[v][5]);
        frame(&f, f.p[2], &c, 2);
        memcpy(ref, f.img, n);
        frame(&f, f.p[2], &c, 1);
        memcpy(whole, f.img, n);
        render_stats st = frame(&f, f.p[2], &c, 0);
        ck_assert_uint_eq(st.rays, (uint64_t)W * H);
        double ps = render_psnr(ref, f.img, W, H, (size_t)W * 3);
        double pw = render_psnr(ref, whole, W, H, (size_t)W * 3);
        double pp = render_psnr(whole, f.img, W, H, (size_t)W * 3);
        printf("view %d: set %.2f dB, whole grid %.2f dB vs reference; set vs whole %.2f dB\n", v,
               ps, pw, pp);
        /* measured 32.7 .. 36.3 (whole grid 34.8 .. 39.7) */
        ck_assert_msg(ps >= 30.0, "view %d: set %.2f dB vs reference", v, ps);
        se_set += pow(10.0, -ps / 10.0);
        se_whole += pow(10.0, -pw / 10.0);
    }
    double ms = -10.0 * log10(se_set / NV), mw = -10.0 * log10(se_whole / NV);
    printf("mean-MSE: set %.2f dB, whole grid %.2f dB\n", ms, mw);
    /* measured 34.6 against 37.6: the tiles' posts at column centres only
     * (RENDER_SWEEP_TILE_SUB 1; the whole grid has 2 a column) and the
     * flat half columns at tile edges; most in the top-down views, where a
     * column spans several pixels */
    ck_assert_msg(ms >= 33.0 && ms >= mw - 4.0, "set %.2f dB against the whole grid's %.2f", ms,
                  mw);
    fix_done(&f);
}
END_TEST

/* From above every pixel below the horizon is terrain (the crop is closed:
 * a gap at a tile seam or a level change would show sky). */
static int sky_below(const fix *f, const camera *c)
{
    int bad = 0;
    for (int y = 0; y < H; y++)
        for (int x = 0; x < W; x++) {
            double d[3];
            camera_ray_dir(c, W, H, x + 0.5, y + 0.5, d);
            if (d[2] > -0.2) /* near the horizon the ray may leave the crop */
                continue;
            /* where does it reach the lowest terrain height? inside the crop? */
            double t = (f->lo[2] - c->eye[2]) / d[2];
            double px = c->eye[0] + t * d[0], py = c->eye[1] + t * d[1];
            if (px < f->lo[0] + 1 || px > f->hi[0] - 1 || py < f->lo[1] + 1 || py > f->hi[1] - 1)
                continue;
            const uint8_t *q = f->img + ((size_t)y * W + x) * 3;
            bad += q[2] > 190 && q[2] > q[0] + 40; /* sky blue */
        }
    return bad;
}

START_TEST(mixed_levels_no_gaps)
{
    fix f;
    fix_make(&f);
    set_fill(&f, 1, -1);
    ck_assert_int_eq(f.set.count, T0 * T0 - 4 + 1);
    size_t n = (size_t)W * H * 3;
    uint8_t *fine = arena_push(&A, n, 64);
    ck_assert_ptr_nonnull(fine);
    static const double top[][6] = {
        {0.50, 0.50, 2500, 0, -90, 0},  {0.50, 0.50, 1200, 30, -60, 0},
        {0.25, 0.25, 800, 45, -45, 10}, {0.60, 0.70, 900, 200, -50, 0},
    };
    int changed = 0;
    for (int v = 0; v < 4; v++) {
        camera c;
        cam_at(&f, &c, top[v][0], top[v][1], top[v][2], top[v][3], top[v][4], top[v][5]);
        set_fill(&f, 1, -1);
        frame(&f, f.p[1], &c, 0);
        int bad = sky_below(&f, &c);
        ck_assert_msg(bad == 0, "view %d: %d sky pixels below the horizon with mixed levels", v,
                      bad);
        memcpy(fine, f.img, n);
        set_fill(&f, 0, -1);
        frame(&f, f.p[1], &c, 0);
        ck_assert_int_eq(sky_below(&f, &c), 0);
        double ps = render_psnr(fine, f.img, W, H, (size_t)W * 3);
        printf("mixed view %d: %.2f dB against all level 0\n", v, ps);
        changed += memcmp(fine, f.img, n) != 0;
        ck_assert_msg(ps >= 20.0, "view %d: mixed levels %.2f dB against level 0", v, ps);
    }
    ck_assert_msg(changed >= 2, "the level-1 quadrant changed %d of 4 views", changed);
    fix_done(&f);
}
END_TEST

START_TEST(cells_without_a_tile_are_passed)
{
    fix f;
    fix_make(&f);
    camera c;
    cam_at(&f, &c, 0.5, 0.5, 2500, 0, -90, 0);
    set_fill(&f, 0, 5); /* cell (1, 1) has no tile */
    frame(&f, f.p[1], &c, 0);
    /* the rays over that cell see what lies beyond it: below the crop there
     * is nothing, so sky; elsewhere terrain as before */
    int sky = 0;
    for (int k = 0; k < W * H; k++)
        sky += f.img[3 * k + 2] > 190 && f.img[3 * k + 2] > f.img[3 * k] + 40;
    ck_assert_msg(sky > 0 && sky < W * H / 4, "%d sky pixels with one of 16 cells empty", sky);
    fix_done(&f);
}
END_TEST

START_TEST(thread_count_determinism)
{
    fix f;
    fix_make(&f);
    size_t n = (size_t)W * H * 3;
    uint8_t *first = arena_push(&A, n, 64);
    ck_assert_ptr_nonnull(first);
    for (int mixed = 0; mixed <= 1; mixed++) {
        set_fill(&f, mixed, -1);
        for (int v = 0; v < NV; v++) {
            camera c;
            cam_at(&f, &c, views[v][0], views[v][1], views[v][2], views[v][3], views[v][4],
                   views[v][5]);
            for (int pi = 0; pi < 3; pi++) {
                frame(&f, f.p[pi], &c, 0);
                if (pi == 0)
                    memcpy(first, f.img, n);
                else
                    ck_assert_msg(memcmp(first, f.img, n) == 0,
                                  "view %d mixed %d: pool %d differs from inline", v, mixed, pi);
            }
        }
    }
    fix_done(&f);
}
END_TEST

/* Frames of one view, through f's pools in turn (inline, 1, 3 workers). */
typedef struct pool_cycle {
    const fix *f;
    camera c;
} pool_cycle;

static int cycle_frame(void *user, int i, camera *c, pool **p, int *w, int *h)
{
    (void)w;
    (void)h;
    const pool_cycle *cy = user;
    *c = cy->c;
    *p = cy->f->p[i % 3];
    return 0;
}

START_TEST(no_allocation_per_frame)
{
    fix f;
    fix_make(&f);
    set_fill(&f, 1, -1);
    camera c;
    cam_at(&f, &c, views[1][0], views[1][1], views[1][2], views[1][3], views[1][4], views[1][5]);
    frame(&f, f.p[2], &c, 0);
    render_opts o;
    render_opts_preset(&o, VF_QUALITY_BALANCED);
    o.surface = f.hf0;
    o.sweep_set = &f.set;
    rig_target t = {.s = &f.s0, .rc = f.rc, .p = NULL, .img = f.img, .w = W, .h = H};
    pool_cycle cy = {&f, c};
    rig_alloc_run run = rig_run_no_alloc(&t, &A, &o, 8, cycle_frame, &cy);
    ck_assert_int_eq(run.bad, 0);
    ck_assert_int_eq(run.swept, 8);
    fix_done(&f);
}
END_TEST

/* A tile's grid from the same voxels stored sparse (every column whole:
 * col_lo 0, col_n nz) equals the dense tile's byte for byte: the posts'
 * density samples on the sparse path read one column (gather_blend), the
 * dense path reads the 8 corners directly, the blend is the same. */
START_TEST(sparse_copy_builds_the_same_grid)
{
    fix f;
    fix_make(&f);
    vf_err e;
    for (int k = 0; k < 3; k++) {
        const volume *dv = f.s0.inst[k * 5].vol;
        ck_assert_int_eq(dv->sparse, 0);
        size_t cols = (size_t)dv->nx * (size_t)dv->ny, n = cols * (size_t)dv->nz;
        volume sv;
        ck_assert_int_eq(volume_create_sparse(&A, dv->nx, dv->ny, dv->nz, n, &sv, &e), VF_OK);
        memcpy(sv.vox, dv->vox, n * sizeof(uint32_t)); /* the dense layout: whole columns */
        for (size_t c = 0; c < cols; c++) {
            sv.col_off[c] = (uint32_t)(c * (size_t)dv->nz);
            sv.col_lo[c] = 0;
            sv.col_n[c] = (uint16_t)dv->nz;
        }
        volume_build_accel(&sv);
        memcpy(sv.origin, dv->origin, sizeof sv.origin);
        memcpy(sv.spacing, dv->spacing, sizeof sv.spacing);
        scene ss;
        ck_assert_int_eq(scene_init(&ss, &A, 1, &e), VF_OK);
        scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = &sv, .surface_accel = 1};
        ck_assert_msg(scene_add(&ss, &d, &e) == VF_OK, "%s", e.msg);
        surface_map *shf;
        ck_assert_int_eq(surface_map_build(&A, &ss, 127.5f, &shf, &e), VF_OK);
        render_sweep *sg;
        ck_assert_msg(render_sweep_build_tile(&A, &ss.inst[0], &shf->inst[0], f.s0.sun_dir, &sg,
                                              &e) == VF_OK,
                      "%s", e.msg);
        const render_sweep *dg = f.g0[k * 5];
        ck_assert_int_eq(sg->bw, dg->bw);
        ck_assert_int_eq(sg->bh, dg->bh);
        size_t np = (size_t)sg->bw * (size_t)sg->bh;
        ck_assert_msg(memcmp(sg->z, dg->z, np * sizeof(float)) == 0, "tile %d: heights differ",
                      k * 5);
        ck_assert_msg(memcmp(sg->lit, dg->lit, np * sizeof(uint32_t)) == 0,
                      "tile %d: lit colours differ", k * 5);
    }
    fix_done(&f);
}
END_TEST

/* A grid built a few post rows at a time (a stream loader's GRID chunks)
 * equals the one-call build, for every split; before the last rows are in,
 * end gives nothing. */
START_TEST(stepped_build_equals_the_whole)
{
    fix f;
    fix_make(&f);
    vf_err e;
    const scene_inst *si = &f.s1.inst[1];
    const surface_map_inst *hi = &f.hf1->inst[1];
    const render_sweep *ref = f.g1[1];
    static const int steps[] = {1, 3, 7, 1000};
    for (size_t n = 0; n < sizeof steps / sizeof steps[0]; n++) {
        arena_mark m = arena_get_mark(&A);
        render_sweep_tile_build b;
        ck_assert_int_eq(render_sweep_tile_begin(&A, si, hi, f.s1.sun_dir, &b, &e), VF_OK);
        ck_assert_ptr_null(render_sweep_tile_end(&b));
        int left = b.sw->ny, calls = 0;
        while (left > 0) {
            render_sweep_tile_build moved = b; /* the state may move between calls */
            int now = render_sweep_tile_rows(&moved, steps[n]);
            ck_assert_int_eq(now, left > steps[n] ? left - steps[n] : 0);
            left = now;
            b = moved;
            calls++;
        }
        ck_assert_int_eq(calls, (ref->ny + steps[n] - 1) / steps[n]);
        const render_sweep *sw = render_sweep_tile_end(&b);
        ck_assert_ptr_nonnull(sw);
        ck_assert_int_eq(sw->nx, ref->nx);
        ck_assert_int_eq(sw->ny, ref->ny);
        size_t np = (size_t)sw->bw * (size_t)sw->bh;
        ck_assert_int_eq(memcmp(sw->z, ref->z, np * sizeof(float)), 0);
        ck_assert_int_eq(memcmp(sw->lit, ref->lit, np * sizeof(uint32_t)), 0);
        ck_assert_int_eq(sw->levels, ref->levels);
        for (int l = 0; l < sw->levels; l++)
            ck_assert_int_eq(memcmp(sw->mx[l], ref->mx[l],
                                    (size_t)sw->w[l] * (size_t)sw->h[l] * sizeof(float)),
                             0);
        ck_assert(sw->zmax == ref->zmax);
        ck_assert_int_eq(memcmp(sw->sky, ref->sky, sizeof sw->sky), 0);
        ck_assert_int_eq(render_sweep_tile_rows(&b, 1), 0); /* ended */
        arena_rewind(&A, m);
    }
    fix_done(&f);
}
END_TEST

START_TEST(build_refusals)
{
    fix f;
    fix_make(&f);
    vf_err e;
    render_sweep *sw = (render_sweep *)&f; /* must be reset */
    /* another instance's map */
    ck_assert_int_eq(render_sweep_build_tile(&A, &f.s0.inst[0], &f.hf0->inst[1], f.s0.sun_dir,
                                             &sw, &e),
                     VF_ERR_INVALID);
    ck_assert_ptr_null(sw);
    ck_assert(strstr(e.msg, "surface map") != NULL);
    ck_assert_int_eq(render_sweep_build_tile(&A, &f.s0.inst[0], NULL, f.s0.sun_dir, &sw, &e),
                     VF_ERR_INVALID);
    /* an arena too small: NOMEM, rewound */
    unsigned char small[4096];
    arena sa;
    arena_init(&sa, small, sizeof small, "small");
    ck_assert_int_eq(render_sweep_build_tile(&sa, &f.s0.inst[0], &f.hf0->inst[0], f.s0.sun_dir,
                                             &sw, &e),
                     VF_ERR_NOMEM);
    ck_assert_uint_eq(sa.used, 0);
    ck_assert_uint_eq(render_sweep_tile_bytes(0, 5), 0);
    ck_assert_uint_eq(render_sweep_tile_bytes(64, 70000), 0);
    fix_done(&f);
}
END_TEST

int main(void)
{
    setvbuf(stdout, NULL, _IONBF, 0); /* a failing check's child exits without a flush */
    Suite *s = suite_create("tile_sweep");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 240);
    tcase_add_checked_fixture(tc, setup, NULL);
    tcase_add_test(tc, set_against_reference_and_whole_grid);
    tcase_add_test(tc, mixed_levels_no_gaps);
    tcase_add_test(tc, cells_without_a_tile_are_passed);
    tcase_add_test(tc, thread_count_determinism);
    tcase_add_test(tc, no_allocation_per_frame);
    tcase_add_test(tc, sparse_copy_builds_the_same_grid);
    tcase_add_test(tc, stepped_build_equals_the_whole);
    tcase_add_test(tc, build_refusals);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? 1 : 0;
}
