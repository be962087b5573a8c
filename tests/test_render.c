/* Suite: render — analytic scenes with closed-form hit distances (flat
 * plane, tilted plane, rotated and scaled sphere), thread-count determinism,
 * no allocation per frame, camera extremes (inside the ground, straight up
 * and down, fov 1 and 170 degrees, eye 10^7 m from the origin), no holes at
 * grazing angles and tile borders, bad input refused. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "camera.h"
#include "pool.h"
#include "render.h"
#include "scene.h"
#include "render_rig.h"
#include "testutil.h"
#include "volume.h"

#define MEM_BYTES ((size_t)256 << 20)
static arena A;

static void setup(void) { rig_arena(&A, MEM_BYTES); }

/* Flat ground: solid below k = level (hard fill), colour by column. */
static void make_flat(volume *v, int nx, int ny, int nz, int level, float sp[3])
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

/* Density 127.5 - 40 * (signed distance in voxels), from f(x, y, z). */
typedef double (*sdf_fn)(double x, double y, double z);
static void make_sdf(volume *v, int nx, int ny, int nz, sdf_fn f)
{
    vf_err e;
    ck_assert_int_eq(volume_create_dense(&A, nx, ny, nz, v, &e), VF_OK);
    for (int j = 0; j < ny; j++)
        for (int i = 0; i < nx; i++)
            for (int k = 0; k < nz; k++) {
                double d = f(i + 0.5, j + 0.5, k + 0.5);
                v->vox[((size_t)j * nx + i) * nz + k] =
                    vox_pack(200, 180, 160, rig_clamp_u8(127.5 - 40.0 * d));
            }
    volume_build_accel(v);
}

static double tilted(double x, double y, double z)
{
    /* plane z = 8 + 0.3 x + 0.1 y, distance measured vertically */
    return z - (8.0 + 0.3 * x + 0.1 * y);
}

static double sphere(double x, double y, double z)
{
    double dx = x - 32, dy = y - 32, dz = z - 32;
    return sqrt(dx * dx + dy * dy + dz * dz) - 20.0;
}

typedef struct rig {
    scene s;
    render_ctx *rc;
    pool *p;
    uint8_t *img;
    int w, h;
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
}

static void rig_render(rig *r, const camera *c, vf_quality q)
{
    render_opts o;
    render_opts_preset(&o, q);
    vf_err e;
    ck_assert_msg(render_frame(r->rc, r->p, &r->s, c, &o, r->img, r->w, r->h, (size_t)r->w * 3,
                               NULL, &e) == VF_OK,
                  "%s", e.msg);
}

static void add(rig *r, const volume *v, scene_kind k, const double *tr, double rotz, double sc)
{
    vf_err e;
    scene_inst_desc d = {.kind = k, .vol = v, .translate = tr};
    d.rotate[2] = rotz;
    d.scale[0] = d.scale[1] = d.scale[2] = sc;
    ck_assert_msg(scene_add(&r->s, &d, &e) == VF_OK, "%s", e.msg);
}

/* Ray direction exactly as the back end builds it (float). */
static void pixel_dir(const camera *c, int w, int h, double px, double py, double d[3])
{
    camera_ray_dir(c, w, h, px, py, d);
}

START_TEST(flat_plane_hits)
{
    rig r;
    rig_init(&r, 64, 48, 0);
    volume v;
    float sp[3] = {2, 2, 1};
    make_flat(&v, 64, 64, 32, 10, sp); /* surface exactly at z = 10 m */
    add(&r, &v, SCENE_TERRAIN, NULL, 0, 1);
    camera c;
    vf_err e;
    double eye[3] = {64, -20, 40}, look[3] = {64, 64, 10}, up[3] = {0, 0, 1};
    ck_assert_int_eq(camera_look_at(&c, eye, look, up, 50, &e), VF_OK);
    for (int q = 0; q < VF_QUALITY_COUNT; q++) {
        rig_render(&r, &c, (vf_quality)q);
        double worst = 0;
        for (int y = 0; y < r.h; y += 3)
            for (int x = 0; x < r.w; x += 3) {
                double d[3];
                pixel_dir(&c, r.w, r.h, x + 0.5, y + 0.5, d);
                if (d[2] >= 0)
                    continue;
                double t = (10.0 - eye[2]) / d[2];
                double hx = eye[0] + t * d[0], hy = eye[1] + t * d[1];
                double got = render_pick(r.rc, x + 0.5, y + 0.5);
                if (hx < 1 || hx > 127 || hy < 1 || hy > 127) {
                    continue;
                }
                ck_assert_msg(isfinite(got), "q%d pixel %d,%d missed the plane", q, x, y);
                /* vertical error of the hit point */
                double dzerr = fabs((got - t) * d[2]);
                if (dzerr > worst)
                    worst = dzerr;
            }
        /* reference: exact; the others: within one step along the ray */
        double tol = q == VF_QUALITY_REFERENCE ? 1e-3 : (q == VF_QUALITY_FAST ? 1.0 : 0.05);
        ck_assert_msg(worst <= tol, "quality %d: worst vertical error %g m > %g", q, worst, tol);
    }
}
END_TEST

START_TEST(tilted_plane_hits)
{
    rig r;
    rig_init(&r, 48, 36, 0);
    volume v;
    make_sdf(&v, 64, 64, 48, tilted);
    double tr[3] = {100, 200, 5};
    add(&r, &v, SCENE_OBJECT, tr, 0, 1);
    camera c;
    vf_err e;
    double eye[3] = {132, 170, 60}, look[3] = {132, 232, 20}, up[3] = {0, 0, 1};
    ck_assert_int_eq(camera_look_at(&c, eye, look, up, 40, &e), VF_OK);
    r.s.fog = 0;
    rig_render(&r, &c, VF_QUALITY_REFERENCE);
    int tested = 0;
    for (int y = 0; y < r.h; y += 2)
        for (int x = 0; x < r.w; x += 2) {
            double d[3];
            pixel_dir(&c, r.w, r.h, x + 0.5, y + 0.5, d);
            /* plane in world: z - 5 = 8 + 0.3 (x - 100) + 0.1 (y - 200) */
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
            /* uint8 rounding of density: 0.5 / 40 voxel vertically */
            double err = fabs((got - t) * slope);
            ck_assert_msg(err < 0.02, "pixel %d,%d: t %g, expected %g", x, y, got, t);
            tested++;
        }
    ck_assert_int_gt(tested, 50);
}
END_TEST

START_TEST(sphere_rotated_scaled)
{
    rig r;
    rig_init(&r, 40, 40, 0);
    volume v;
    make_sdf(&v, 64, 64, 64, sphere);
    double tr[3] = {1000, -500, 30};
    add(&r, &v, SCENE_OBJECT, tr, 30, 2.0); /* voxel spacing 1 m * scale 2 */
    /* centre: translate + Rz(30) * 2 * (32, 32, 32) */
    double a = 30 * M_PI / 180;
    double cx = 1000 + 64 * (cos(a) - sin(a)), cy = -500 + 64 * (sin(a) + cos(a)), cz = 30 + 64;
    double R = 40.0;
    camera c;
    vf_err e;
    double eye[3] = {cx + 60, cy - 150, cz + 40}, look[3] = {cx, cy, cz}, up[3] = {0, 0, 1};
    ck_assert_int_eq(camera_look_at(&c, eye, look, up, 45, &e), VF_OK);
    rig_render(&r, &c, VF_QUALITY_REFERENCE);
    int hits = 0;
    for (int y = 0; y < r.h; y++)
        for (int x = 0; x < r.w; x++) {
            double d[3];
            pixel_dir(&c, r.w, r.h, x + 0.5, y + 0.5, d);
            double oc[3] = {eye[0] - cx, eye[1] - cy, eye[2] - cz};
            double b = oc[0] * d[0] + oc[1] * d[1] + oc[2] * d[2];
            double cc = oc[0] * oc[0] + oc[1] * oc[1] + oc[2] * oc[2] - R * R;
            double disc = b * b - cc;
            double got = render_pick(r.rc, x + 0.5, y + 0.5);
            if (disc < 0.02 * R * R) { /* miss or too near the silhouette */
                if (disc < -0.02 * R * R)
                    ck_assert_msg(!isfinite(got), "pixel %d,%d hit outside the sphere", x, y);
                continue;
            }
            double t = -b - sqrt(disc);
            /* trilinear of a curved field: 0.1 voxel = 0.2 m here */
            ck_assert_msg(fabs(got - t) < 0.25 / sqrt(1 - cc / (b * b)) + 0.2,
                          "pixel %d,%d: t %g, expected %g", x, y, got, t);
            hits++;
        }
    ck_assert_int_gt(hits, 300);
}
END_TEST

/* A bumpy terrain split into 4x4 tiles (each its own instance). */
static void make_tiles(rig *r, int tiles, int side, volume *vols)
{
    for (int ty = 0; ty < tiles; ty++)
        for (int tx = 0; tx < tiles; tx++) {
            volume *v = &vols[ty * tiles + tx];
            rig_bump_tile(&A, v, tx, ty, side);
            add(r, v, SCENE_TERRAIN, NULL, 0, 1);
        }
}

START_TEST(no_holes_tiles_grazing)
{
    rig r;
    rig_init(&r, 96, 64, 0);
    volume vols[16];
    make_tiles(&r, 4, 32, vols); /* 512 m x 512 m */
    double zmin = 0; /* every ray reaching z = 0 inside the footprint must hit */
    static const double views[][6] = {
        {256, 256, 300, 300, 300, 0},  /* from above, borders in view */
        {10, 10, 40, 500, 500, 20},    /* grazing, low over the ground */
        {256, -50, 45, 256, 512, 25},  /* across from the south edge */
        {100, 300, 70, 400, 100, 10},  /* oblique over tile corners */
    };
    for (int vi = 0; vi < 4; vi++) {
        camera c;
        vf_err e;
        const double *vw = views[vi];
        double up[3] = {0, 0, 1};
        ck_assert_int_eq(camera_look_at(&c, vw, vw + 3, up, 60, &e), VF_OK);
        for (int q = 0; q < VF_QUALITY_COUNT; q++) {
            rig_render(&r, &c, (vf_quality)q);
            for (int y = 0; y < r.h; y++)
                for (int x = 0; x < r.w; x++) {
                    double d[3];
                    pixel_dir(&c, r.w, r.h, x + 0.5, y + 0.5, d);
                    if (d[2] >= -1e-6)
                        continue;
                    double t = (zmin - vw[2]) / d[2];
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

/* The frame target of a rig. */
static rig_target target(rig *r)
{
    return (rig_target){.s = &r->s, .rc = r->rc, .p = r->p, .img = r->img, .w = r->w, .h = r->h};
}

/* The determinism scene: 4 x 4 bumpy tiles with fog at 120 x 80. */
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
    tr->r.s.fog = 0.002;
    *t = target(&tr->r);
}

START_TEST(thread_count_determinism)
{
    tiles_rig tr;
    rig_check_threads(tiles_make, &tr, VF_QUALITY_COUNT, 3);
}
END_TEST

START_TEST(no_allocation_per_frame)
{
    rig r;
    rig_init(&r, 80, 60, 2);
    volume vols[16];
    make_tiles(&r, 4, 32, vols);
    rig_target t = target(&r);
    render_opts o;
    rig_target_opts(&t, VF_QUALITY_BALANCED, &o);
    render_stats st = rig_check_no_alloc(&t, &A, &o, 20);
    ck_assert_int_gt(st.visible, 0);
    pool_destroy(r.p);
}
END_TEST

static int count_colour_runs(const uint8_t *img, int n)
{
    int distinct = 0;
    for (int i = 1; i < n; i++)
        distinct += memcmp(img + 3 * i, img, 3) != 0;
    return distinct;
}

START_TEST(camera_extremes)
{
    rig r;
    rig_init(&r, 64, 48, 1);
    volume vols[16];
    make_tiles(&r, 4, 32, vols);
    camera c;
    vf_err e;
    render_stats st;
    render_opts o;
    render_opts_preset(&o, VF_QUALITY_BALANCED);
    double up[3] = {0, 0, 1};
    /* inside the ground: every ray starts in solid -> all hit, no sky */
    double in_eye[3] = {200, 200, 5}, in_look[3] = {300, 260, 6};
    ck_assert_int_eq(camera_look_at(&c, in_eye, in_look, up, 60, &e), VF_OK);
    ck_assert_int_eq(render_frame(r.rc, r.p, &r.s, &c, &o, r.img, 64, 48, 192, &st, &e), VF_OK);
    ck_assert_uint_eq(st.misses, 0);
    /* straight down (up parallel to the view): north is up; all ground */
    double dn_eye[3] = {256, 256, 200}, dn_look[3] = {256, 256, 0};
    ck_assert_int_eq(camera_look_at(&c, dn_eye, dn_look, up, 60, &e), VF_OK);
    ck_assert(fabs(c.up[1] - 1) < 1e-12);
    ck_assert_int_eq(render_frame(r.rc, r.p, &r.s, &c, &o, r.img, 64, 48, 192, &st, &e), VF_OK);
    ck_assert_uint_eq(st.misses, 0);
    ck_assert_int_gt(count_colour_runs(r.img, 64 * 48), 100); /* shaded, not flat */
    /* the centre ray hits the surface under the eye */
    double t = render_pick(r.rc, 32, 24);
    double hz = rig_bump(256 / 4.0, 256 / 4.0) * 2; /* height in metres near there */
    ck_assert_msg(fabs((200 - t) - hz) < 2.5, "down: hit z %g, surface near %g", 200 - t, hz);
    /* straight up from above the terrain: all sky */
    double upl[3] = {256, 256, 400};
    ck_assert_int_eq(camera_look_at(&c, dn_eye, upl, up, 60, &e), VF_OK);
    ck_assert_int_eq(render_frame(r.rc, r.p, &r.s, &c, &o, r.img, 64, 48, 192, &st, &e), VF_OK);
    ck_assert_uint_eq(st.misses, 64 * 48);
    /* pitch -90 by angles, rolled: still all ground */
    ck_assert_int_eq(camera_from_angles(&c, dn_eye, 37, -90, 20, 60, &e), VF_OK);
    ck_assert_int_eq(render_frame(r.rc, r.p, &r.s, &c, &o, r.img, 64, 48, 192, &st, &e), VF_OK);
    ck_assert_uint_eq(st.misses, 0);
    /* fov 1 and 170: the centre pixel sees the same point */
    double eye[3] = {256, -100, 120}, look[3] = {256, 256, 20};
    double tc[2];
    for (int k = 0; k < 2; k++) {
        ck_assert_int_eq(camera_look_at(&c, eye, look, up, k ? 170 : 1, &e), VF_OK);
        ck_assert_int_eq(render_frame(r.rc, r.p, &r.s, &c, &o, r.img, 64, 48, 192, &st, &e),
                         VF_OK);
        tc[k] = render_pick(r.rc, 32, 24);
        ck_assert(isfinite(tc[k]));
        if (k == 1)
            ck_assert_uint_gt(st.misses, 0); /* 170 degrees sees the sky too */
    }
    ck_assert_msg(fabs(tc[0] - tc[1]) < 0.05, "fov 1: %g, fov 170: %g", tc[0], tc[1]);
    pool_destroy(r.p);
}
END_TEST

START_TEST(far_from_origin)
{
    /* The same view, scene and camera moved by 1e7 m: the image matches. */
    static const double off[3] = {1e7, -1e7, 0};
    uint8_t *img0 = malloc(96 * 64 * 3);
    for (int pass = 0; pass < 2; pass++) {
        setup();
        rig r;
        rig_init(&r, 96, 64, 0);
        volume vols[16];
        make_tiles(&r, 4, 32, vols);
        if (pass)
            for (int k = 0; k < r.s.count; k++) {
                scene_inst *in = &r.s.inst[k];
                for (int i = 0; i < 3; i++) {
                    in->translate[i] += off[i];
                    in->lo[i] += off[i];
                    in->hi[i] += off[i];
                }
            }
        camera c;
        vf_err e;
        double eye[3] = {40, -30, 70}, look[3] = {300, 280, 15}, up[3] = {0, 0, 1};
        for (int i = 0; pass && i < 3; i++) {
            eye[i] += off[i];
            look[i] += off[i];
        }
        ck_assert_int_eq(camera_look_at(&c, eye, look, up, 60, &e), VF_OK);
        rig_render(&r, &c, VF_QUALITY_HIGH);
        if (!pass) {
            memcpy(img0, r.img, 96 * 64 * 3);
        } else {
            double p = render_psnr(img0, r.img, 96, 64, 96 * 3);
            ck_assert_msg(p > 50, "far view PSNR %g dB", p);
        }
    }
    free(img0);
}
END_TEST

START_TEST(bad_camera_and_options)
{
    camera c;
    vf_err e;
    double eye[3] = {0, 0, 10}, look[3] = {10, 10, 0}, up[3] = {0, 0, 1}, zero[3] = {0, 0, 0};
    double nan3[3] = {NAN, 0, 0};
    ck_assert_int_eq(camera_look_at(&c, nan3, look, up, 60, &e), VF_ERR_INVALID);
    ck_assert_int_eq(camera_look_at(&c, eye, nan3, up, 60, &e), VF_ERR_INVALID);
    ck_assert_int_eq(camera_look_at(&c, eye, look, zero, 60, &e), VF_ERR_INVALID);
    ck_assert_int_eq(camera_look_at(&c, eye, eye, up, 60, &e), VF_ERR_INVALID);
    ck_assert_int_eq(camera_look_at(&c, eye, look, up, 0, &e), VF_ERR_INVALID);
    ck_assert_int_eq(camera_look_at(&c, eye, look, up, -5, &e), VF_ERR_INVALID);
    ck_assert_int_eq(camera_look_at(&c, eye, look, up, 180, &e), VF_ERR_INVALID);
    ck_assert_int_eq(camera_look_at(&c, eye, look, up, NAN, &e), VF_ERR_INVALID);
    ck_assert(strstr(e.msg, "field of view") != NULL);
    rig r;
    rig_init(&r, 16, 16, 0);
    volume v;
    float sp[3] = {1, 1, 1};
    make_flat(&v, 8, 8, 8, 3, sp);
    add(&r, &v, SCENE_TERRAIN, NULL, 0, 1);
    ck_assert_int_eq(camera_look_at(&c, eye, look, up, 60, &e), VF_OK);
    render_opts o;
    render_opts_preset(&o, VF_QUALITY_FAST);
    memset(r.img, 0x5A, 16 * 16 * 3);
    camera bad = c;
    bad.eye[1] = NAN;
    ck_assert_int_eq(render_frame(r.rc, r.p, &r.s, &bad, &o, r.img, 16, 16, 48, NULL, &e),
                     VF_ERR_INVALID);
    bad = c;
    bad.fov_y = 0;
    ck_assert_int_eq(render_frame(r.rc, r.p, &r.s, &bad, &o, r.img, 16, 16, 48, NULL, &e),
                     VF_ERR_INVALID);
    bad = c;
    memset(bad.up, 0, sizeof bad.up);
    ck_assert_int_eq(render_frame(r.rc, r.p, &r.s, &bad, &o, r.img, 16, 16, 48, NULL, &e),
                     VF_ERR_INVALID);
    ck_assert_int_eq(r.img[0], 0x5A); /* untouched: an error, not a black frame */
    ck_assert_int_eq(render_frame(r.rc, r.p, &r.s, &c, &o, r.img, 17, 16, 51, NULL, &e),
                     VF_ERR_INVALID);
    ck_assert_int_eq(render_frame(r.rc, r.p, &r.s, &c, &o, r.img, 16, 16, 40, NULL, &e),
                     VF_ERR_INVALID);
    render_opts ob = o;
    ob.step = 0;
    ck_assert_int_eq(render_frame(r.rc, r.p, &r.s, &c, &ob, r.img, 16, 16, 48, NULL, &e),
                     VF_ERR_INVALID);
    ob = o;
    ob.ssaa = 9;
    ck_assert_int_eq(render_frame(r.rc, r.p, &r.s, &c, &ob, r.img, 16, 16, 48, NULL, &e),
                     VF_ERR_INVALID);
    ck_assert_int_eq(render_frame(r.rc, r.p, &r.s, &c, &o, r.img, 16, 16, 48, NULL, &e), VF_OK);
    vf_quality q;
    ck_assert_int_eq(render_quality_parse("balanced", &q), 0);
    ck_assert_int_eq(q, VF_QUALITY_BALANCED);
    ck_assert_int_ne(render_quality_parse("best", &q), 0);
    ck_assert_str_eq(render_quality_name(VF_QUALITY_REFERENCE), "reference");
}
END_TEST

START_TEST(media_composite_and_occlusion)
{
    rig r;
    rig_init(&r, 48, 32, 0);
    volume g, fogv;
    float sp[3] = {4, 4, 2};
    make_flat(&g, 64, 64, 16, 5, sp); /* ground at z = 10 m */
    add(&r, &g, SCENE_TERRAIN, NULL, 0, 1);
    vf_err e;
    ck_assert_int_eq(volume_create_dense(&A, 16, 16, 16, &fogv, &e), VF_OK);
    for (size_t i = 0; i < 16 * 16 * 16; i++)
        fogv.vox[i] = vox_pack(255, 255, 255, 255);
    fogv.spacing[0] = fogv.spacing[1] = fogv.spacing[2] = 2;
    volume_build_accel(&fogv);
    camera c;
    double eye[3] = {128, -60, 40}, look[3] = {128, 128, 10}, up[3] = {0, 0, 1};
    ck_assert_int_eq(camera_look_at(&c, eye, look, up, 50, &e), VF_OK);
    rig_render(&r, &c, VF_QUALITY_BALANCED);
    uint8_t *clear = malloc(48 * 32 * 3);
    memcpy(clear, r.img, 48 * 32 * 3);
    /* a white cloud block in front of the ground, centred on the view */
    double ctr[3] = {112, 40, 14};
    scene_inst_desc d = {.kind = SCENE_MEDIA, .vol = &fogv, .translate = ctr, .sigma = 0.05f};
    ck_assert_int_eq(scene_add(&r.s, &d, &e), VF_OK);
    rig_render(&r, &c, VF_QUALITY_BALANCED);
    int brighter = 0, same = 0;
    for (int i = 0; i < 48 * 32; i++) {
        int s0 = clear[3 * i] + clear[3 * i + 1] + clear[3 * i + 2];
        int s1 = r.img[3 * i] + r.img[3 * i + 1] + r.img[3 * i + 2];
        brighter += s1 > s0 + 30;
        same += s1 == s0;
    }
    ck_assert_int_gt(brighter, 20);
    ck_assert_int_gt(same, 200); /* outside the cloud nothing changed */
    /* a cloud buried under the ground is occluded: image identical */
    r.s.count = 1;
    double under[3] = {112, 40, -40};
    d.translate = under;
    ck_assert_int_eq(scene_add(&r.s, &d, &e), VF_OK);
    rig_render(&r, &c, VF_QUALITY_BALANCED);
    ck_assert_int_eq(memcmp(clear, r.img, 48 * 32 * 3), 0);
    free(clear);
}
END_TEST

START_TEST(culling_counts)
{
    rig r;
    rig_init(&r, 32, 32, 0);
    volume vols[16];
    make_tiles(&r, 4, 32, vols);
    camera c;
    vf_err e;
    render_opts o;
    render_opts_preset(&o, VF_QUALITY_FAST);
    render_stats st;
    /* looking away from the terrain (south, level): nothing visible */
    double eye[3] = {256, -100, 50}, look[3] = {256, -1000, 50}, up[3] = {0, 0, 1};
    ck_assert_int_eq(camera_look_at(&c, eye, look, up, 40, &e), VF_OK);
    ck_assert_int_eq(render_frame(r.rc, r.p, &r.s, &c, &o, r.img, 32, 32, 96, &st, &e), VF_OK);
    ck_assert_int_eq(st.visible, 0);
    /* straight down over one tile's interior with a narrow view: 1 tile */
    double e2[3] = {64, 64, 100}, l2[3] = {64, 64, 0};
    ck_assert_int_eq(camera_look_at(&c, e2, l2, up, 20, &e), VF_OK);
    ck_assert_int_eq(render_frame(r.rc, r.p, &r.s, &c, &o, r.img, 32, 32, 96, &st, &e), VF_OK);
    ck_assert_int_eq(st.visible, 1);
    ck_assert_uint_eq(st.misses, 0);
}
END_TEST

/* Packet start bounds only skip traversal: with the fixed sample lattice the
 * image is bit-identical with and without them, for rolled, pitched,
 * straight-down, grazing and inside-the-ground views, every preset, ssaa,
 * a rotated object in the scene; and they must actually save steps. */
START_TEST(packet_bounds_invariant)
{
    rig r;
    rig_init(&r, 97, 61, 1); /* odd width: a partial packet at the row end */
    volume vols[16], ball;
    make_tiles(&r, 4, 32, vols);
    make_sdf(&ball, 64, 64, 64, sphere);
    double btr[3] = {200, 260, 30};
    add(&r, &ball, SCENE_OBJECT, btr, 30, 0.5);
    uint8_t *with = arena_push(&A, (size_t)r.w * r.h * 3, 64);
    ck_assert_ptr_nonnull(with);
    static const double views[][6] = {
        /* eye, yaw, pitch, roll */
        {20, 20, 45, 45, -10, 25},   /* grazing, rolled */
        {256, 256, 300, 10, -90, 0}, /* straight down */
        {100, 300, 70, 120, -30, -40},
        {300, 100, 9, 300, 5, 10}, /* eye inside the ground */
        {-60, -60, 80, 45, -20, 170},
    };
    uint64_t st_with = 0, st_without = 0; /* balanced */
    for (int vi = 0; vi < 5; vi++) {
        camera c;
        vf_err e;
        const double *vw = views[vi];
        ck_assert_int_eq(camera_from_angles(&c, vw, vw[3], vw[4], vw[5], 60, &e), VF_OK);
        for (int q = 0; q < VF_QUALITY_COUNT; q++)
            for (int ss = 1; ss <= 2; ss++) {
                render_opts o;
                render_opts_preset(&o, (vf_quality)q);
                o.ssaa = ss;
                render_stats st;
                ck_assert_int_eq(render_frame(r.rc, r.p, &r.s, &c, &o, with, r.w, r.h,
                                              (size_t)r.w * 3, &st, &e), VF_OK);
                if (q == VF_QUALITY_BALANCED)
                    st_with += st.steps;
                o.packets = 0;
                ck_assert_int_eq(render_frame(r.rc, r.p, &r.s, &c, &o, r.img, r.w, r.h,
                                              (size_t)r.w * 3, &st, &e), VF_OK);
                if (q == VF_QUALITY_BALANCED)
                    st_without += st.steps;
                ck_assert_msg(memcmp(with, r.img, (size_t)r.w * r.h * 3) == 0,
                              "view %d quality %d ssaa %d: packets change the image", vi, q, ss);
            }
    }
    {
        /* ssaa 5: 25 samples a pixel, so a packet holds 20 pixels (not a multiple of the
         * 8-pixel sub-packets) */
        camera c;
        vf_err e;
        ck_assert_int_eq(camera_from_angles(&c, views[0], 45, -10, 25, 60, &e), VF_OK);
        render_opts o;
        render_opts_preset(&o, VF_QUALITY_BALANCED);
        o.ssaa = 5;
        ck_assert_int_eq(render_frame(r.rc, r.p, &r.s, &c, &o, with, r.w, r.h, (size_t)r.w * 3,
                                      NULL, &e), VF_OK);
        o.packets = 0;
        ck_assert_int_eq(render_frame(r.rc, r.p, &r.s, &c, &o, r.img, r.w, r.h, (size_t)r.w * 3,
                                      NULL, &e), VF_OK);
        ck_assert_msg(memcmp(with, r.img, (size_t)r.w * r.h * 3) == 0, "ssaa 5: packets differ");
    }
    ck_assert_msg(st_with * 10 < st_without * 9, "packets save too little: %llu vs %llu steps",
                  (unsigned long long)st_with, (unsigned long long)st_without);
}
END_TEST

/* A splat-like terrain (density ramps over ~3 voxels above the surface):
 * the optional surface pyramid bounds where density can reach 128, is exact
 * at level 0, follows scene_refresh, and skipping with it leaves every image
 * bit-identical while saving steps. */
START_TEST(surface_pyramid)
{
    volume v;
    make_sdf(&v, 64, 64, 40, tilted);
    scene sa, sb;
    vf_err e;
    ck_assert_int_eq(scene_init(&sa, &A, 2, &e), VF_OK);
    ck_assert_int_eq(scene_init(&sb, &A, 2, &e), VF_OK);
    scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = &v, .surface_accel = -1};
    ck_assert_int_eq(scene_add(&sa, &d, &e), VF_OK);
    d.surface_accel = 0; /* the default: built for a dense volume */
    ck_assert_int_eq(scene_add(&sb, &d, &e), VF_OK);
    const scene_accel *ac = &sb.inst[0].accel;
    ck_assert_ptr_null(sa.inst[0].accel.s[0]);
    ck_assert_ptr_nonnull(ac->s[0]);
    /* level 0: max over the 2x2 columns of 1 + highest k with density >= 128 */
    int below = 0;
    for (int y = 0; y <= v.ny; y++)
        for (int x = 0; x <= v.nx; x++) {
            int want = 0;
            for (int dy = -1; dy <= 0; dy++)
                for (int dx = -1; dx <= 0; dx++) {
                    int i = x + dx < 0 ? 0 : (x + dx >= v.nx ? v.nx - 1 : x + dx);
                    int j = y + dy < 0 ? 0 : (y + dy >= v.ny ? v.ny - 1 : y + dy);
                    for (int k = v.nz - 1; k >= 0; k--)
                        if (vox_density(v.vox[((size_t)j * v.nx + i) * v.nz + k]) >= 128) {
                            want = k + 1 > want ? k + 1 : want;
                            break;
                        }
                }
            int got = ac->s[0][(size_t)y * (v.nx + 1) + x];
            ck_assert_int_eq(got, want);
            below += got < ac->m[0][(size_t)y * (v.nx + 1) + x];
        }
    ck_assert_int_gt(below, v.nx * v.ny / 2); /* tighter than m[] almost everywhere */
    for (int l = 1; l < ac->levels; l++)
        for (int y = 0; y < ac->h[l]; y++)
            for (int x = 0; x < ac->w[l]; x++) {
                int mx = 0;
                for (int q = 0; q < 4; q++) {
                    int cx = 2 * x + (q & 1), cy = 2 * y + (q >> 1);
                    if (cx < ac->w[l - 1] && cy < ac->h[l - 1] &&
                        ac->s[l - 1][(size_t)cy * ac->w[l - 1] + cx] > mx)
                        mx = ac->s[l - 1][(size_t)cy * ac->w[l - 1] + cx];
                }
                ck_assert_int_eq(ac->s[l][(size_t)y * ac->w[l] + x], mx);
            }
    pool *p;
    ck_assert_int_eq(pool_create(&A, 1, &p, &e), VF_OK);
    render_desc rd = {.max_w = 80, .max_h = 60, .max_instances = 2, .workers = 2};
    render_ctx *rc;
    ck_assert_int_eq(render_ctx_create(&A, &rd, &rc, &e), VF_OK);
    uint8_t *ia = arena_push(&A, 80 * 60 * 3, 64), *ib = arena_push(&A, 80 * 60 * 3, 64);
    ck_assert_ptr_nonnull(ib);
    static const double views[][6] = {{-10, -10, 45, 45, -12, 10}, {32, 32, 60, 0, -90, 0},
                                      {70, 10, 22, 300, -3, -20}};
    uint64_t st_a = 0, st_b = 0;
    for (int vi = 0; vi < 3; vi++) {
        camera c;
        ck_assert_int_eq(camera_from_angles(&c, views[vi], views[vi][3], views[vi][4],
                                            views[vi][5], 60, &e), VF_OK);
        for (int q = 0; q < VF_QUALITY_COUNT; q++) {
            render_opts o;
            render_opts_preset(&o, (vf_quality)q);
            render_stats ra, rb;
            ck_assert_int_eq(render_frame(rc, p, &sa, &c, &o, ia, 80, 60, 240, &ra, &e), VF_OK);
            ck_assert_int_eq(render_frame(rc, p, &sb, &c, &o, ib, 80, 60, 240, &rb, &e), VF_OK);
            ck_assert_msg(memcmp(ia, ib, 80 * 60 * 3) == 0,
                          "view %d quality %d: the surface pyramid changes the image", vi, q);
            st_a += ra.steps;
            st_b += rb.steps;
        }
    }
    ck_assert_msg(st_b * 10 < st_a * 8, "surface pyramid saves too little: %llu vs %llu steps",
                  (unsigned long long)st_b, (unsigned long long)st_a);
    /* refresh: lower the whole surface by 4 voxels, the pyramid follows */
    for (size_t c = 0; c < (size_t)v.nx * v.ny; c++) {
        uint32_t *col = v.vox + c * v.nz;
        memmove(col, col + 4, (size_t)(v.nz - 4) * sizeof *col);
        for (int k = v.nz - 4; k < v.nz; k++)
            col[k] = 0;
    }
    int before = ac->s[0][33 * (v.nx + 1) + 33];
    volume_build_accel(&v);
    ck_assert_int_eq(scene_refresh(&sb, 0, &e), VF_OK);
    ck_assert_int_eq(ac->s[0][33 * (v.nx + 1) + 33], before - 4);
    pool_destroy(p);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("render");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 300);
    tcase_add_checked_fixture(tc, setup, NULL);
    tcase_add_test(tc, flat_plane_hits);
    tcase_add_test(tc, tilted_plane_hits);
    tcase_add_test(tc, sphere_rotated_scaled);
    tcase_add_test(tc, no_holes_tiles_grazing);
    tcase_add_test(tc, thread_count_determinism);
    tcase_add_test(tc, no_allocation_per_frame);
    tcase_add_test(tc, camera_extremes);
    tcase_add_test(tc, far_from_origin);
    tcase_add_test(tc, bad_camera_and_options);
    tcase_add_test(tc, media_composite_and_occlusion);
    tcase_add_test(tc, culling_counts);
    tcase_add_test(tc, packet_bounds_invariant);
    tcase_add_test(tc, surface_pyramid);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
