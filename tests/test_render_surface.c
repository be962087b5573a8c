/* Suite: render_surface — the surface path over the surface maps (render_opts.surface):
 * exact surface heights, flat and tilted plane hit distances through
 * render_pick, no holes at grazing angles and tile borders, bit-identical
 * frames for 0..3 threads, no allocation per frame, refresh and threshold
 * matching, and PSNR >= 35 dB against the `reference` volume render on the
 * volcano golden view. */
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
#include "scene.h"
#include "render_rig.h"
#include "testutil.h"
#include "volume.h"
#include "vtm.h"

#define MEM_BYTES ((size_t)256 << 20)
static arena A;

static void setup(void) { rig_arena(&A, MEM_BYTES); }

typedef struct rig {
    scene s;
    render_ctx *rc;
    pool *p;
    uint8_t *img;
    int w, h;
    surface_map *hf;
} rig;

static void rig_init(rig *r, int w, int h, int threads)
{
    vf_err e;
    ck_assert_int_eq(scene_init(&r->s, &A, 64, &e), VF_OK);
    ck_assert_int_eq(pool_create(&A, threads, &r->p, &e), VF_OK);
    render_desc d = {.max_w = w, .max_h = h, .max_instances = 64,
                     .workers = (int)pool_width(r->p)};
    ck_assert_int_eq(render_ctx_create(&A, &d, &r->rc, &e), VF_OK);
    r->img = arena_push(&A, (size_t)w * h * 3, 64);
    ck_assert_ptr_nonnull(r->img);
    r->w = w;
    r->h = h;
    r->hf = NULL;
}

static void rig_map(rig *r)
{
    vf_err e;
    ck_assert_msg(surface_map_build(&A, &r->s, 127.5f, &r->hf, &e) == VF_OK, "%s", e.msg);
}

static void rig_render(rig *r, const camera *c, vf_quality q, int surface)
{
    render_opts o;
    render_opts_preset(&o, q);
    o.surface = surface ? r->hf : NULL;
    vf_err e;
    ck_assert_msg(render_frame(r->rc, r->p, &r->s, c, &o, r->img, r->w, r->h, (size_t)r->w * 3,
                               NULL, &e) == VF_OK,
                  "%s", e.msg);
}

static void add(rig *r, const volume *v, const double *tr)
{
    vf_err e;
    scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = v, .translate = tr};
    ck_assert_msg(scene_add(&r->s, &d, &e) == VF_OK, "%s", e.msg);
}

/* Flat ground: solid below k = level (hard fill). */
static void make_flat(volume *v, int nx, int ny, int nz, int level, const float sp[3])
{
    vf_err e;
    ck_assert_int_eq(volume_create_dense(&A, nx, ny, nz, v, &e), VF_OK);
    for (int j = 0; j < ny; j++)
        for (int i = 0; i < nx; i++)
            for (int k = 0; k < level; k++)
                v->vox[((size_t)j * nx + i) * nz + k] =
                    vox_pack((unsigned)(i * 4) & 255, (unsigned)(j * 4) & 255, 128, 255);
    memcpy(v->spacing, sp, sizeof v->spacing);
    volume_build_accel(v);
}

START_TEST(surface_heights)
{
    rig r;
    rig_init(&r, 8, 8, 0);
    volume v;
    float sp[3] = {1, 1, 1};
    make_flat(&v, 8, 6, 16, 5, sp);
    /* column (2, 3): a partial voxel 5 of density 200 -> crossing inside it */
    v.vox[((size_t)3 * 8 + 2) * 16 + 5] = vox_pack(1, 2, 3, 200);
    /* column (4, 1): empty -> crosses just below k = 0 */
    for (int k = 0; k < 16; k++)
        v.vox[((size_t)1 * 8 + 4) * 16 + k] = 0;
    volume_build_accel(&v);
    add(&r, &v, NULL);
    rig_map(&r);
    const surface_map_inst *h = surface_map_find(r.hf, &r.s.inst[0], 127.5f);
    ck_assert_ptr_nonnull(h);
    ck_assert_ptr_null(surface_map_find(r.hf, &r.s.inst[0], 100.0f));
    ck_assert_ptr_null(surface_map_find(NULL, &r.s.inst[0], 127.5f));
    /* 255 at centre 4.5, 0 at 5.5: 4.5 + 127.5 / 255 = 5.0 */
    ck_assert_float_eq_tol(h->zs[0], 5.0f, 1e-6f);
    /* 200 at 5.5, 0 at 6.5: 5.5 + 72.5 / 200 */
    ck_assert_float_eq_tol(h->zs[3 * 8 + 2], 5.5f + 72.5f / 200.0f, 1e-6f);
    /* 255 at -0.5 (solid below), 0 at 0.5 */
    ck_assert_float_eq_tol(h->zs[1 * 8 + 4], 0.0f, 1e-6f);
    /* top of the max-mip = the highest column */
    ck_assert_float_eq_tol(h->mx[h->levels - 1][0], 5.5f + 72.5f / 200.0f, 1e-6f);
    ck_assert_int_eq(h->w[0], 9);
    ck_assert_int_eq(h->h[0], 7);
    /* refresh follows a changed volume */
    for (int c = 0; c < 8 * 6; c++)
        for (int k = 3; k < 16; k++)
            v.vox[(size_t)c * 16 + k] = 0;
    volume_build_accel(&v);
    vf_err e;
    ck_assert_int_eq(scene_refresh(&r.s, 0, &e), VF_OK);
    ck_assert_int_eq(surface_map_refresh(r.hf, 0, &e), VF_OK);
    ck_assert_float_eq_tol(h->zs[3 * 8 + 2], 3.0f, 1e-6f);
    ck_assert_float_eq_tol(h->mx[h->levels - 1][0], 3.0f, 1e-6f);
    ck_assert_int_ne(surface_map_refresh(r.hf, 5, &e), VF_OK);
}
END_TEST

START_TEST(flat_plane_hits)
{
    rig r;
    rig_init(&r, 64, 48, 0);
    volume v;
    float sp[3] = {2, 2, 1};
    make_flat(&v, 64, 64, 32, 10, sp); /* surface exactly at z = 10 m */
    add(&r, &v, NULL);
    rig_map(&r);
    camera c;
    vf_err e;
    double eye[3] = {64, -20, 40}, look[3] = {64, 64, 10}, up[3] = {0, 0, 1};
    ck_assert_int_eq(camera_look_at(&c, eye, look, up, 50, &e), VF_OK);
    rig_render(&r, &c, VF_QUALITY_BALANCED, 1);
    double worst = 0;
    int tested = 0;
    for (int y = 0; y < r.h; y += 2)
        for (int x = 0; x < r.w; x += 2) {
            double d[3];
            camera_ray_dir(&c, r.w, r.h, x + 0.5, y + 0.5, d);
            if (d[2] >= 0)
                continue;
            double t = (10.0 - eye[2]) / d[2];
            double hx = eye[0] + t * d[0], hy = eye[1] + t * d[1];
            if (hx < 1 || hx > 127 || hy < 1 || hy > 127)
                continue;
            double got = render_pick(r.rc, x + 0.5, y + 0.5);
            ck_assert_msg(isfinite(got), "pixel %d,%d missed the plane", x, y);
            double dzerr = fabs((got - t) * d[2]);
            worst = dzerr > worst ? dzerr : worst;
            tested++;
        }
    ck_assert_int_gt(tested, 200);
    ck_assert_msg(worst <= 1e-3, "worst vertical error %g m", worst);
}
END_TEST

START_TEST(tilted_plane_hits)
{
    rig r;
    rig_init(&r, 48, 36, 0);
    volume v;
    vf_err e;
    int nx = 64, ny = 64, nz = 48;
    ck_assert_int_eq(volume_create_dense(&A, nx, ny, nz, &v, &e), VF_OK);
    /* plane z = 8 + 0.3 x + 0.1 y, density 127.5 - 40 * (vertical distance) */
    for (int j = 0; j < ny; j++)
        for (int i = 0; i < nx; i++)
            for (int k = 0; k < nz; k++) {
                double dd = (k + 0.5) - (8.0 + 0.3 * (i + 0.5) + 0.1 * (j + 0.5));
                v.vox[((size_t)j * nx + i) * nz + k] =
                    vox_pack(200, 180, 160, rig_clamp_u8(127.5 - 40.0 * dd));
            }
    volume_build_accel(&v);
    double tr[3] = {100, 200, 5};
    add(&r, &v, tr);
    rig_map(&r);
    r.s.fog = 0;
    camera c;
    double eye[3] = {132, 170, 60}, look[3] = {132, 232, 20}, up[3] = {0, 0, 1};
    ck_assert_int_eq(camera_look_at(&c, eye, look, up, 40, &e), VF_OK);
    rig_render(&r, &c, VF_QUALITY_BALANCED, 1);
    int tested = 0;
    for (int y = 0; y < r.h; y += 2)
        for (int x = 0; x < r.w; x += 2) {
            double d[3];
            camera_ray_dir(&c, r.w, r.h, x + 0.5, y + 0.5, d);
            double o = eye[2] - 5 - 8 - 0.3 * (eye[0] - 100) - 0.1 * (eye[1] - 200);
            double slope = d[2] - 0.3 * d[0] - 0.1 * d[1];
            if (slope >= 0)
                continue;
            double t = -o / slope;
            double lx = eye[0] + t * d[0] - 100, ly = eye[1] + t * d[1] - 200;
            double lz = eye[2] + t * d[2] - 5;
            if (lx < 4 || lx > 60 || ly < 4 || ly > 60 || lz < 4 || lz > 44)
                continue;
            double got = render_pick(r.rc, x + 0.5, y + 0.5);
            double err = fabs((got - t) * slope);
            ck_assert_msg(err < 0.02, "pixel %d,%d: t %g, expected %g", x, y, got, t);
            tested++;
        }
    ck_assert_int_gt(tested, 50);
}
END_TEST

/* A bumpy terrain split into tiles x tiles instances of side^2 columns. */
static void make_tiles(rig *r, int tiles, int side, volume *vols)
{
    for (int ty = 0; ty < tiles; ty++)
        for (int tx = 0; tx < tiles; tx++) {
            volume *v = &vols[ty * tiles + tx];
            rig_bump_tile(&A, v, tx, ty, side);
            add(r, v, NULL);
        }
}

START_TEST(no_holes_tiles_grazing)
{
    rig r;
    rig_init(&r, 96, 64, 0);
    volume vols[16];
    make_tiles(&r, 4, 32, vols); /* 512 m x 512 m */
    rig_map(&r);
    static const double views[][6] = {
        {256, 256, 300, 300, 300, 0},
        {10, 10, 40, 500, 500, 20},
        {256, -50, 45, 256, 512, 25},
        {100, 300, 70, 400, 100, 10},
        {128, 128, 30, 384, 129, 24}, /* grazing along a tile border row */
    };
    for (int vi = 0; vi < 5; vi++) {
        camera c;
        vf_err e;
        const double *vw = views[vi];
        double up[3] = {0, 0, 1};
        ck_assert_int_eq(camera_look_at(&c, vw, vw + 3, up, 60, &e), VF_OK);
        for (int q = 0; q < VF_QUALITY_REFERENCE; q++) {
            rig_render(&r, &c, (vf_quality)q, 1);
            for (int y = 0; y < r.h; y++)
                for (int x = 0; x < r.w; x++) {
                    double d[3];
                    camera_ray_dir(&c, r.w, r.h, x + 0.5, y + 0.5, d);
                    if (d[2] >= -1e-6)
                        continue;
                    double t = (0 - vw[2]) / d[2];
                    double hx = vw[0] + t * d[0], hy = vw[1] + t * d[1];
                    if (hx < 0.01 || hx > 511.99 || hy < 0.01 || hy > 511.99)
                        continue;
                    double got = render_pick(r.rc, x + 0.5, y + 0.5);
                    ck_assert_msg(isfinite(got) && got <= t + 1e-3,
                                  "view %d quality %d: hole at pixel %d,%d", vi, q, x, y);
                }
        }
    }
}
END_TEST

/* The frame target of a rig: its frames through the surface maps. */
static rig_target target(rig *r)
{
    return (rig_target){.s = &r->s, .rc = r->rc, .p = r->p, .img = r->img, .w = r->w, .h = r->h,
                        .surface = r->hf};
}

/* The determinism scene: 4 x 4 bumpy tiles, mapped, with fog at 120 x 80. */
typedef struct tiles_rig {
    rig r;
    volume vols[16];
} tiles_rig;

static void tiles_make(void *user, int threads, rig_target *t)
{
    tiles_rig *tr = user;
    setup();
    rig_init(&tr->r, 120, 80, threads);
    make_tiles(&tr->r, 4, 32, tr->vols);
    rig_map(&tr->r);
    tr->r.s.fog = 0.002;
    *t = target(&tr->r);
}

START_TEST(thread_count_determinism)
{
    tiles_rig tr;
    rig_check_threads(tiles_make, &tr, VF_QUALITY_REFERENCE, 3);
}
END_TEST

START_TEST(no_allocation_per_frame)
{
    rig r;
    rig_init(&r, 80, 60, 2);
    volume vols[16];
    make_tiles(&r, 4, 32, vols);
    rig_map(&r);
    rig_target t = target(&r);
    render_opts o;
    rig_target_opts(&t, VF_QUALITY_BALANCED, &o);
    render_stats st = rig_check_no_alloc(&t, &A, &o, 20);
    ck_assert_uint_lt(st.misses, 80 * 60);
    pool_destroy(r.p);
}
END_TEST

/* The golden view of test_render_golden (volcano, 2x2 vtm tiles). */
START_TEST(volcano_psnr)
{
    const int W = 320, H = 240;
    vf_err e;
    raster elev, col;
    ck_assert_msg(load_raster(test_data_path("raw/volcano_elev_61x87_s16le.raw"), NULL, &A, &elev,
                              &e) == VF_OK, "%s", e.msg);
    ck_assert_msg(load_raster(test_data_path("raw/volcano_color_61x87_rgb_planar.raw"), NULL, &A,
                              &col, &e) == VF_OK, "%s", e.msg);
    vtm_params vp;
    memset(&vp, 0, sizeof vp);
    vp.tiles_x = vp.tiles_y = 2;
    vp.zscale = 2.5;
    vtm_plan plan;
    vtm_result res;
    ck_assert_msg(vtm_plan_init(&plan, &elev, &col, &vp, &e) == VF_OK, "%s", e.msg);
    ck_assert_msg(vtm_voxelize(&plan, &A, NULL, &res, &e) == VF_OK, "%s", e.msg);
    rig r;
    rig_init(&r, W, H, 1);
    for (int i = 0; i < res.count; i++)
        add(&r, &res.vols[i], NULL);
    rig_map(&r);
    r.s.fog = 0.0005;
    double lo[3], hi[3];
    scene_bounds(&r.s, lo, hi);
    double eye[3] = {0.5 * (lo[0] + hi[0]) - 150, lo[1] - 120, hi[2] + 160};
    double look[3] = {0.5 * (lo[0] + hi[0]), 0.55 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2])};
    double up[3] = {0.1, 0, 1};
    camera c;
    ck_assert_int_eq(camera_look_at(&c, eye, look, up, 50, &e), VF_OK);
    size_t n = (size_t)W * H * 3;
    uint8_t *ref = arena_push(&A, n, 64), *vol = arena_push(&A, n, 64);
    rig_render(&r, &c, VF_QUALITY_REFERENCE, 0);
    memcpy(ref, r.img, n);
    rig_render(&r, &c, VF_QUALITY_BALANCED, 0);
    memcpy(vol, r.img, n);
    rig_render(&r, &c, VF_QUALITY_BALANCED, 1);
    ck_assert_msg(memcmp(vol, r.img, n) != 0, "surface path frame equals the volume path's");
    for (int q = 0; q < VF_QUALITY_REFERENCE; q++) {
        rig_render(&r, &c, (vf_quality)q, 1);
        double ps = render_psnr(ref, r.img, W, H, (size_t)W * 3);
        printf("volcano surface path %s: %.2f dB vs reference\n", render_quality_name((vf_quality)q),
               ps);
        ck_assert_msg(ps >= 35.0, "%s: %.2f dB", render_quality_name((vf_quality)q), ps);
    }
    pool_destroy(r.p);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("render_surface");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 120);
    tcase_add_checked_fixture(tc, setup, NULL);
    tcase_add_test(tc, surface_heights);
    tcase_add_test(tc, flat_plane_hits);
    tcase_add_test(tc, tilted_plane_hits);
    tcase_add_test(tc, no_holes_tiles_grazing);
    tcase_add_test(tc, thread_count_determinism);
    tcase_add_test(tc, no_allocation_per_frame);
    tcase_add_test(tc, volcano_psnr);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? 1 : 0;
}
