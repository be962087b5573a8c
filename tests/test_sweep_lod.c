/* Suite: sweep_lod — the sweep grid's prefiltered levels and the line
 * sweep's level per footprint (render_opts.sweep_lod): the levels' shapes,
 * posts (means of 2 x 2, exact), borders, max-mips and bytes; the colour
 * sets by view azimuth (weighted means, brighter where the view sees the
 * bright faces); a walk at
 * tolerance 0 and one whose first switch lies beyond the far plane equal
 * the level-0 walk byte for byte; images independent of the thread count
 * with the levels in use; a far view of a rough grid closer to the
 * supersampled truth (`reference --ssaa 4`, the volume path) with the
 * levels than without, in fewer cells walked; no allocation per frame. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "camera.h"
#include "pool.h"
#include "render.h"
#include "render_rig.h"
#include "render_surface.h"
#include "render_sweep.h"
#include "scene.h"
#include "sweep_lod.h"
#include "testutil.h"
#include "volume.h"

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
    render_sweep *sw;
    int vsub; /* frame(): sweep_vsub when > 0, else the preset's */
} rig;

static uint32_t hash2(uint32_t x, uint32_t y)
{
    uint32_t h = x * 0x8da6b343u ^ y * 0xd8163841u;
    h ^= h >> 13;
    h *= 0x5bd1e995u;
    h ^= h >> 15;
    return h;
}

/* A terrain of side x side columns, 1 m apart, 1 m voxels: gentle bumps
 * (8..20 voxels high) under a rough texture, one of two colours per column
 * at random, so far ground point-sampled aliases (the case the prefiltered
 * levels are for). */
static void make_rough(volume *v, int side)
{
    const int nz = 32;
    vf_err e;
    ck_assert_int_eq(volume_create_dense(&A, side, side, nz, v, &e), VF_OK);
    for (int j = 0; j < side; j++)
        for (int i = 0; i < side; i++) {
            uint32_t h = hash2((uint32_t)i, (uint32_t)j);
            double hgt = 8 + 6 * (1 + sin(i * 0.057 + 2 * cos(j * 0.043)));
            int bright = (h >> 9) & 1;
            for (int k = 0; k < nz; k++) {
                double f = hgt - k;
                f = f < 0 ? 0 : (f > 1 ? 1 : f);
                v->vox[((size_t)j * side + i) * nz + k] =
                    bright ? vox_pack(200, 190, 120, rig_clamp_u8(f * 255))
                           : vox_pack(40, 90, 30, rig_clamp_u8(f * 255));
            }
        }
    v->spacing[0] = v->spacing[1] = v->spacing[2] = 1;
    volume_build_accel(v);
}

static void rig_make(rig *r, int w, int h, int threads, int side)
{
    vf_err e;
    memset(r, 0, sizeof *r);
    ck_assert_int_eq(scene_init(&r->s, &A, 4, &e), VF_OK);
    if (threads >= 0)
        ck_assert_int_eq(pool_create(&A, threads, &r->p, &e), VF_OK);
    render_desc d = {.max_w = w, .max_h = h, .max_instances = 4, .workers = 4, .sweep = 1};
    ck_assert_msg(render_ctx_create(&A, &d, &r->rc, &e) == VF_OK, "%s", e.msg);
    r->img = arena_push(&A, (size_t)w * h * 3, 64);
    ck_assert_ptr_nonnull(r->img);
    r->w = w;
    r->h = h;
    volume *v = arena_push_zero(&A, sizeof *v, 64);
    ck_assert_ptr_nonnull(v);
    make_rough(v, side);
    scene_inst_desc sd = {.kind = SCENE_TERRAIN, .vol = v};
    ck_assert_msg(scene_add(&r->s, &sd, &e) == VF_OK, "%s", e.msg);
    ck_assert_msg(surface_map_build(&A, &r->s, 127.5f, &r->hf, &e) == VF_OK, "%s", e.msg);
    size_t need = render_sweep_bytes(&r->s), used = A.used;
    ck_assert_msg(render_sweep_build(&A, &r->s, r->hf, &r->sw, &e) == VF_OK, "%s", e.msg);
    ck_assert_uint_le(A.used - used, need);
}

static render_stats frame(rig *r, pool *p, const camera *c, vf_quality q, double lod,
                          const render_sweep *sw)
{
    render_opts o;
    render_opts_preset(&o, q);
    o.surface = r->hf;
    o.sweep = sw ? sw : r->sw;
    if (lod >= 0)
        o.sweep_lod = (float)lod;
    if (r->vsub > 0)
        o.sweep_vsub = r->vsub;
    vf_err e;
    render_stats st;
    memset(&st, 0, sizeof st);
    ck_assert_msg(render_frame(r->rc, p, &r->s, c, &o, r->img, r->w, r->h, (size_t)r->w * 3, &st,
                               &e) == VF_OK,
                  "%s", e.msg);
    ck_assert_int_eq(st.swept, 1);
    return st;
}

/* The far view: from 150 m beyond the south edge, 60 m up, towards the
 * grid's far half. */
static void far_view(camera *c, int side, double fov)
{
    vf_err e;
    double eye[3] = {0.5 * side, -0.3 * side, 0.4 * side}, look[3] = {0.5 * side, 0.7 * side, 10},
           up[3] = {0, 0, 1};
    ck_assert_int_eq(camera_look_at(c, eye, look, up, fov, &e), VF_OK);
    ck_assert_int_eq(camera_set_range(c, 0.5, 4.0 * side, &e), VF_OK);
}

/* ---- 1. the levels ------------------------------------------------------- */

START_TEST(levels_shape_and_posts)
{
    rig r;
    rig_make(&r, 32, 18, -1, 100);
    const render_sweep *sw = r.sw;
    ck_assert_int_gt(sw->lod_n, 0);
    ck_assert_ptr_eq(sw->lod_base, sw);
    ck_assert_int_eq(sw->lod_level, 0);
    const render_sweep *src = sw;
    for (int l = 1; l <= sw->lod_n; l++) {
        const render_sweep *d = &sw->lod[l - 1];
        ck_assert_int_eq(d->lod_level, l);
        ck_assert_ptr_eq(d->lod_base, sw);
        ck_assert_int_eq(d->lod_n, 0);
        ck_assert_int_eq(d->nx, (src->nx + 1) / 2);
        ck_assert_int_eq(d->ny, (src->ny + 1) / 2);
        ck_assert(d->sx == 2 * src->sx && d->sy == 2 * src->sy);
        /* the same world rectangle */
        ck_assert(fabs((d->cx1 - d->c0) * d->sx - (src->cx1 - src->c0) * src->sx) < 1e-9);
        ck_assert(d->gx0 == sw->gx0 && d->gz0 == sw->gz0);
        for (int q = 0; q < d->ny; q++)
            for (int p = 0; p < d->nx; p++) {
                int x0 = 2 * p, x1 = x0 + 1 < src->nx ? x0 + 1 : x0;
                int y0 = 2 * q, y1 = y0 + 1 < src->ny ? y0 + 1 : y0;
#define SZ(x, y) src->z[(size_t)((y) + 1) * src->bw + (x) + 1]
#define SL(x, y, c) ((src->lit[(size_t)((y) + 1) * src->bw + (x) + 1] >> (c)) & 255u)
                float m = ((SZ(x0, y0) + SZ(x1, y0)) + (SZ(x0, y1) + SZ(x1, y1))) * 0.25f;
                ck_assert(d->z[(size_t)(q + 1) * d->bw + p + 1] == m);
                uint32_t got = d->lit[(size_t)(q + 1) * d->bw + p + 1];
                for (int c = 0; c < 24; c += 8) {
                    uint32_t s4 = SL(x0, y0, c) + SL(x1, y0, c) + SL(x0, y1, c) + SL(x1, y1, c);
                    ck_assert_uint_eq((got >> c) & 255u, (s4 + 2) >> 2);
                }
                ck_assert_uint_eq(got >> 24, 0);
#undef SZ
#undef SL
            }
        /* border copies, max-mip bound, zmax */
        for (int p = 0; p < d->bw; p++)
            ck_assert(d->z[p] == d->z[(size_t)d->bw + p]);
        float zm = -INFINITY;
        for (int q = 0; q <= d->ny; q++)
            for (int p = 0; p <= d->nx; p++) {
                const float *z0 = d->z + (size_t)q * d->bw + p, *z1 = z0 + d->bw;
                float m = fmaxf(fmaxf(z0[0], z0[1]), fmaxf(z1[0], z1[1]));
                ck_assert(d->mx[0][(size_t)q * (d->nx + 1) + p] == m);
                zm = fmaxf(zm, m);
            }
        ck_assert(d->zmax == zm && d->zmax <= src->zmax);
        src = d;
    }
    ck_assert(src->nx == 1 && src->ny == 1);
    ck_assert_uint_gt(sweep_lod_bytes(sw->nx, sw->ny), 0);
    ck_assert_uint_eq(sweep_lod_bytes(0, 5), 0);
}
END_TEST

/* The colour sets by view azimuth (sweep_lod.h): level l's heights and
 * max-mip shared, colours of their own (RGB8, borders copied); on ground
 * whose faces towards -y are bright and towards +y dark, a line walking +y
 * (its viewer south, seeing the faces turned south) reads a level-1 post
 * brighter than the plain mean and a line walking -y darker; every
 * level-1 colour is the weighted mean of its four posts as documented. */
START_TEST(colour_sets_by_view)
{
    rig r;
    rig_make(&r, 32, 18, -1, 100);
    render_sweep *sw = r.sw;
    /* level 0: bright where the ground rises northwards (faces south) */
    for (int j = 0; j < sw->ny; j++)
        for (int i = 0; i < sw->nx; i++) {
            size_t at = (size_t)(j + 1) * sw->bw + i + 1;
            float gy = sw->z[at + sw->bw] - sw->z[at - sw->bw];
            sw->lit[at] = gy > 0.0f ? 0xC8C8C8u : 0x141414u;
        }
    SWEEP_BORDER(sw->lit, sw->bw, sw->bh);
    vf_err e;
    ck_assert_int_eq(sweep_lod_build(&A, sw, NULL, &e), VF_OK);
    ck_assert_int_gt(sw->lod_n, 1);
    ck_assert(sweep_lod_grid(sw, 0, 2) == sw);
    ck_assert_int_eq(sweep_lod_dir(1, 0.5), 0);
    ck_assert_int_eq(sweep_lod_dir(-0.2, 0.5), 1);
    ck_assert_int_eq(sweep_lod_dir(-1, 0), 2);
    ck_assert_int_eq(sweep_lod_dir(0.3, -0.5), 3);
    for (int l = 1; l <= sw->lod_n; l++) {
        const render_sweep *m = &sw->lod[l - 1];
        for (int k = 0; k < SWEEP_LOD_DIRS; k++) {
            const render_sweep *g = sweep_lod_grid(sw, l, k);
            ck_assert(g->z == m->z && g->mx[0] == m->mx[0] && g->lit != m->lit);
            ck_assert(g->nx == m->nx && g->ny == m->ny && g->zmax == m->zmax);
            ck_assert_int_eq(g->lod_level, l);
            for (int p = 0; p < g->bw * g->bh; p++)
                ck_assert_uint_eq(g->lit[p] >> 24, 0);
            for (int p = 0; p < g->bw; p++)
                ck_assert_uint_eq(g->lit[p], g->lit[(size_t)g->bw + p]);
        }
    }
    const render_sweep *m = &sw->lod[0], *n1 = sweep_lod_grid(sw, 1, 1),
                       *s1 = sweep_lod_grid(sw, 1, 3);
    const double el = SWEEP_LOD_DIR_EL * M_PI / 180.0;
    int mixed = 0;
    for (int q = 0; q < m->ny; q++)
        for (int p = 0; p < m->nx; p++) {
            size_t at = (size_t)(q + 1) * m->bw + p + 1;
            /* the +y line's colour from the documented weights */
            double acc = 0, ws = 0;
            int kinds = 0;
            for (int t = 0; t < 4; t++) {
                int x = 2 * p + (t & 1), y = 2 * q + (t >> 1);
                x = x < sw->nx ? x : sw->nx - 1;
                y = y < sw->ny ? y : sw->ny - 1;
                size_t a0 = (size_t)(y + 1) * sw->bw + x + 1;
                double gx = (sw->z[a0 + 1] - sw->z[a0 - 1]) / (2 * sw->sx);
                double gy = (sw->z[a0 + sw->bw] - sw->z[a0 - sw->bw]) / (2 * sw->sy);
                double nd = (sin(el) + gy * cos(el)) / sqrt(gx * gx + gy * gy + 1);
                double w = (nd > 0 ? nd : 0) + SWEEP_LOD_DIR_EPS;
                acc += w * (double)(sw->lit[a0] & 255u);
                ws += w;
                kinds |= (sw->lit[a0] & 255u) == 0xC8u ? 1 : 2;
            }
            int want = (int)(acc / ws + 0.5), got = (int)(n1->lit[at] & 255u);
            ck_assert_msg(abs(got - want) <= 1, "post %d,%d: %d, want %d", p, q, got, want);
            if (kinds == 3) { /* (gentle slopes weigh their posts nearly alike) */
                int mean = (int)(m->lit[at] & 255u), south = (int)(s1->lit[at] & 255u);
                ck_assert_msg(got >= mean && mean >= south, "post %d,%d: +y %d mean %d -y %d",
                              p, q, got, mean, south);
                mixed += got > mean && mean > south;
            }
        }
    ck_assert_int_gt(mixed, 10);
}
END_TEST

/* ---- 2. tolerance 0 is the level-0 walk ---------------------------------- */

START_TEST(tolerance_zero_is_level_zero)
{
    const int W = 160, H = 90, side = 128;
    rig r;
    rig_make(&r, W, H, 1, side);
    size_t n = (size_t)W * H * 3;
    uint8_t *ref = arena_push(&A, n, 64);
    /* the grid without its levels: the walk as it was before them */
    render_sweep *bare = arena_push(&A, sizeof *bare, 64);
    ck_assert_ptr_nonnull(ref);
    ck_assert_ptr_nonnull(bare);
    *bare = *r.sw;
    bare->lod_n = 0;
    bare->lod = NULL;
    static const double views[][6] = {
        {64, -150, 60, 0, -15, 0}, {30, 20, 40, 45, -30, 20}, {64, 64, 200, 0, -90, 0},
        {200, 200, 30, 225, -5, 180}, {64, -60, 25, 0, 4, 0},
    };
    for (int vi = 0; vi < 5; vi++) {
        camera c;
        vf_err e;
        ck_assert_int_eq(camera_from_angles(&c, views[vi], views[vi][3], views[vi][4],
                                            views[vi][5], 60, &e), VF_OK);
        for (int q = 0; q < 2; q++) {
            vf_quality qq = q ? VF_QUALITY_FAST : VF_QUALITY_BALANCED;
            render_stats s0 = frame(&r, r.p, &c, qq, -1, bare);
            memcpy(ref, r.img, n);
            render_stats s1 = frame(&r, r.p, &c, qq, 0, NULL);
            ck_assert_msg(memcmp(ref, r.img, n) == 0, "view %d: tolerance 0 differs", vi);
            ck_assert_uint_eq(s1.steps, s0.steps);
            /* a tolerance so small that level 1 starts beyond the far
             * plane: every line walks the level loop, on level 0 only */
            render_stats s2 = frame(&r, r.p, &c, qq, 1e-6, NULL);
            ck_assert_msg(memcmp(ref, r.img, n) == 0, "view %d: tolerance 1e-6 differs", vi);
            ck_assert_uint_eq(s2.steps, s0.steps);
        }
    }
    pool_destroy(r.p);
}
END_TEST

/* ---- 3. thread count ----------------------------------------------------- */

START_TEST(threads_same_bytes)
{
    const int W = 151, H = 83, side = 128;
    rig r;
    rig_make(&r, W, H, -1, side);
    vf_err e;
    pool *p1, *p3;
    ck_assert_int_eq(pool_create(&A, 1, &p1, &e), VF_OK);
    ck_assert_int_eq(pool_create(&A, 3, &p3, &e), VF_OK);
    size_t n = (size_t)W * H * 3;
    uint8_t *ref = arena_push(&A, n, 64);
    ck_assert_ptr_nonnull(ref);
    for (int vi = 0; vi < 3; vi++) {
        camera c;
        far_view(&c, side, 30 + 20 * vi);
        for (int q = 0; q < 4; q++) { /* each preset, and with 4 rays a row (sweep_vsub) */
            vf_quality qq = q & 1 ? VF_QUALITY_FAST : VF_QUALITY_BALANCED;
            r.vsub = q >= 2 ? 4 : -1;
            render_stats s0 = frame(&r, NULL, &c, qq, 2.0, NULL);
            memcpy(ref, r.img, n);
            pool *ps[2] = {p1, p3};
            for (int k = 0; k < 2; k++) {
                memset(r.img, 0x5a, n);
                render_stats s1 = frame(&r, ps[k], &c, qq, 2.0, NULL);
                ck_assert_msg(memcmp(ref, r.img, n) == 0, "view %d differs on %u workers", vi,
                              pool_width(ps[k]));
                ck_assert_uint_eq(s1.steps, s0.steps);
            }
        }
    }
    pool_destroy(p1);
    pool_destroy(p3);
}
END_TEST

/* ---- 4. closer to the supersampled truth, fewer cells -------------------- */

START_TEST(far_view_closer_to_truth)
{
    const int W = 128, H = 72, side = 256;
    rig r;
    rig_make(&r, W, H, 1, side);
    size_t n = (size_t)W * H * 3;
    uint8_t *truth = arena_push(&A, n, 64);
    ck_assert_ptr_nonnull(truth);
    camera c;
    far_view(&c, side, 55);
    render_opts o;
    render_opts_preset(&o, VF_QUALITY_REFERENCE);
    o.ssaa = 4;
    vf_err e;
    ck_assert_msg(render_frame(r.rc, r.p, &r.s, &c, &o, truth, W, H, (size_t)W * 3, NULL, &e) ==
                      VF_OK,
                  "%s", e.msg);
    for (int q = 0; q < 2; q++) {
        vf_quality qq = q ? VF_QUALITY_FAST : VF_QUALITY_BALANCED;
        render_stats s0 = frame(&r, r.p, &c, qq, 0, NULL);
        double p0 = render_psnr(truth, r.img, W, H, (size_t)W * 3);
        render_stats s1 = frame(&r, r.p, &c, qq, -1, NULL); /* the preset's levels */
        double p1 = render_psnr(truth, r.img, W, H, (size_t)W * 3);
        render_stats s2 = frame(&r, r.p, &c, qq, 1.0, NULL); /* tolerance 1 */
        double p2 = render_psnr(truth, r.img, W, H, (size_t)W * 3);
        printf("sweep_lod far view (%s): level 0 %.2f dB, %llu cells; the preset's levels "
               "%.2f dB, %llu cells; tolerance 1 %.2f dB, %llu cells\n", q ? "fast" : "balanced",
               p0, (unsigned long long)s0.steps, p1, (unsigned long long)s1.steps, p2,
               (unsigned long long)s2.steps);
        fflush(stdout);
        ck_assert_msg(p1 > p0 + 0.5 && p2 > p0 + 0.5, "%s: %.2f / %.2f dB with the levels, %.2f "
                      "without", q ? "fast" : "balanced", p1, p2, p0);
        ck_assert_uint_lt(s1.steps, s0.steps);
        ck_assert_uint_lt(s2.steps * 2, s0.steps);
    }
    pool_destroy(r.p);
}
END_TEST

/* ---- 5. vertical sub-rays (render_opts.sweep_vsub) ------------------------ */

/* The far view of the rough grid: each preset with 1, 2 and 4 rays a pixel
 * row on each line against the supersampled truth. */
START_TEST(vsub_far_view_closer_to_truth)
{
    const int W = 128, H = 72, side = 256;
    rig r;
    rig_make(&r, W, H, 1, side);
    size_t n = (size_t)W * H * 3;
    uint8_t *truth = arena_push(&A, n, 64);
    ck_assert_ptr_nonnull(truth);
    camera c;
    far_view(&c, side, 55);
    render_opts o;
    render_opts_preset(&o, VF_QUALITY_REFERENCE);
    o.ssaa = 4;
    vf_err e;
    ck_assert_msg(render_frame(r.rc, r.p, &r.s, &c, &o, truth, W, H, (size_t)W * 3, NULL, &e) ==
                      VF_OK,
                  "%s", e.msg);
    for (int q = 0; q < 2; q++) {
        vf_quality qq = q ? VF_QUALITY_FAST : VF_QUALITY_BALANCED;
        double p[5];
        for (int k = 1; k <= 4; k++) {
            render_opts_preset(&o, qq);
            o.surface = r.hf;
            o.sweep = r.sw;
            o.sweep_vsub = k;
            ck_assert_msg(render_frame(r.rc, r.p, &r.s, &c, &o, r.img, W, H, (size_t)W * 3,
                                       NULL, &e) == VF_OK, "%s", e.msg);
            p[k] = render_psnr(truth, r.img, W, H, (size_t)W * 3);
        }
        printf("sweep_vsub far view (%s): 1 ray a row %.2f dB, 2 %.2f, 3 %.2f, 4 %.2f\n",
               q ? "fast" : "balanced", p[1], p[2], p[3], p[4]);
        fflush(stdout);
        /* balanced gains 2 dB and more; fast's error is across its 2.5 px lines,
         * where fewer rows span the sub-rays' 4 cells of its coarser levels */
        if (q)
            ck_assert_msg(p[2] >= p[1] && p[4] >= p[1], "fast: %.2f / %.2f / %.2f dB", p[1],
                          p[2], p[4]);
        else
            ck_assert_msg(p[2] > p[1] + 1.5 && p[4] > p[2], "balanced: %.2f / %.2f / %.2f dB",
                          p[1], p[2], p[4]);
    }
    pool_destroy(r.p);
}
END_TEST

/* A known edge: a flat plateau's far edge against the sky, seen level from
 * south of it. The pixel row that the edge crosses is covered by the
 * plateau below the edge's image row y_e = h/2 (1 - (ztop - zeye) / (D ty))
 * (D: the forward distance to the edge); with 4 rays a row, at row
 * fractions 1/8, 3/8, 5/8, 7/8, n of them hit the plateau, and the pixel is
 * the mean n/4 of the plateau's colour and (4 - n)/4 of the sky's (taken
 * from the rows below and above it at 1 ray a row). */
START_TEST(vsub_edge_coverage)
{
    const int W = 48, H = 48, side = 128, nz = 16;
    vf_err e;
    rig r;
    memset(&r, 0, sizeof r);
    ck_assert_int_eq(scene_init(&r.s, &A, 4, &e), VF_OK);
    render_desc d = {.max_w = W, .max_h = H, .max_instances = 4, .workers = 4, .sweep = 1};
    ck_assert_int_eq(render_ctx_create(&A, &d, &r.rc, &e), VF_OK);
    r.w = W;
    r.h = H;
    r.img = arena_push(&A, (size_t)W * H * 3, 64);
    uint8_t *one = arena_push(&A, (size_t)W * H * 3, 64);
    volume *v = arena_push_zero(&A, sizeof *v, 64);
    ck_assert_ptr_nonnull(one);
    ck_assert_int_eq(volume_create_dense(&A, side, side, nz, v, &e), VF_OK);
    for (size_t c = 0; c < (size_t)side * side; c++)
        for (int k = 0; k < nz; k++)
            v->vox[c * nz + k] = vox_pack(200, 120, 60, k < 8 ? 255 : 0);
    v->spacing[0] = v->spacing[1] = v->spacing[2] = 1;
    volume_build_accel(v);
    scene_inst_desc sd = {.kind = SCENE_TERRAIN, .vol = v};
    ck_assert_int_eq(scene_add(&r.s, &sd, &e), VF_OK);
    ck_assert_int_eq(surface_map_build(&A, &r.s, 127.5f, &r.hf, &e), VF_OK);
    ck_assert_int_eq(render_sweep_build(&A, &r.s, r.hf, &r.sw, &e), VF_OK);
    const render_sweep *sw = r.sw;
    double ztop = sw->z[(size_t)(sw->bh / 2) * sw->bw + sw->bw / 2] + sw->gz0;
    double yedge = sw->gy0 + (sw->cy1 - sw->c0) * sw->sy, yeye = -10;
    int mixed = 0;
    for (int t = 0; t < 12; t++) {
        double zeye = ztop + 3 + 0.37 * t;
        double eye[3] = {0.5 * side, yeye, zeye};
        camera c;
        ck_assert_int_eq(camera_from_angles(&c, eye, 0, 0, 0, 30, &e), VF_OK);
        ck_assert_int_eq(camera_set_range(&c, 0.5, 4.0 * side, &e), VF_OK);
        double ty = tan(15 * M_PI / 180);
        double ye = 0.5 * H * (1 - (ztop - zeye) / ((yedge - yeye) * ty));
        int row = (int)floor(ye), n = 0;
        for (int j = 0; j < 4; j++)
            n += row + (j + 0.5) / 4 > ye;
        render_opts o;
        render_opts_preset(&o, VF_QUALITY_BALANCED);
        o.surface = r.hf;
        o.sweep = r.sw;
        o.sweep_lod = 0;
        o.sweep_tol = 0;
        o.sweep_spacing = 1;
        ck_assert_int_eq(render_frame(r.rc, NULL, &r.s, &c, &o, one, W, H, (size_t)W * 3, NULL, &e),
                         VF_OK);
        o.sweep_vsub = 4;
        ck_assert_int_eq(render_frame(r.rc, NULL, &r.s, &c, &o, r.img, W, H, (size_t)W * 3, NULL,
                                      &e), VF_OK);
        for (int x = W / 2 - 4; x < W / 2 + 4; x++) {
            const uint8_t *sky = one + ((size_t)(row - 1) * W + x) * 3;
            const uint8_t *top = one + ((size_t)(row + 1) * W + x) * 3;
            const uint8_t *got = r.img + ((size_t)row * W + x) * 3;
            for (int ch = 0; ch < 3; ch++) {
                double want = (n * top[ch] + (4 - n) * sky[ch]) / 4.0;
                ck_assert_msg(fabs(got[ch] - want) <= 3.0, "eye %.2f m: row %d (edge at %.3f, "
                              "%d of 4 rays on the plateau), x %d channel %d: %d, want %.1f",
                              zeye, row, ye, n, x, ch, got[ch], want);
            }
            /* rows wholly on one side are the 1-ray frame's */
            for (int ch = 0; ch < 3; ch++) {
                ck_assert_int_le(abs(r.img[((size_t)(row - 2) * W + x) * 3 + ch] -
                                     one[((size_t)(row - 2) * W + x) * 3 + ch]), 1);
                ck_assert_int_le(abs(r.img[((size_t)(row + 2) * W + x) * 3 + ch] -
                                     one[((size_t)(row + 2) * W + x) * 3 + ch]), 1);
            }
        }
        mixed += n > 0 && n < 4;
    }
    ck_assert_int_ge(mixed, 6); /* the edge crossed rows at several fractions */
}
END_TEST

/* ---- 6. nothing allocated per frame -------------------------------------- */

static int lod_frame(void *user, int i, camera *c, pool **p, int *w, int *h)
{
    (void)user;
    (void)w;
    (void)h;
    double eye[3] = {20 + 9 * i, -100 + 6 * i, 30 + 4 * i};
    vf_err e;
    *p = i % 3 ? *p : NULL;
    return camera_from_angles(c, eye, 10 * i, -8 - 3 * i, 15 * i, 55, &e) != VF_OK;
}

START_TEST(no_allocation_per_frame)
{
    rig r;
    rig_make(&r, 96, 54, 2, 128);
    render_opts o;
    render_opts_preset(&o, VF_QUALITY_FAST);
    o.surface = r.hf;
    o.sweep = r.sw;
    ck_assert(o.sweep_lod > 0);
    o.sweep_vsub = 4;
    rig_target t = {.s = &r.s, .rc = r.rc, .p = r.p, .img = r.img, .w = r.w, .h = r.h};
    rig_alloc_run run = rig_run_no_alloc(&t, &A, &o, 16, lod_frame, NULL);
    ck_assert_int_eq(run.bad, 0);
    ck_assert_int_eq(run.swept, 16);
    pool_destroy(r.p);
}
END_TEST

START_TEST(bad_tolerance)
{
    render_opts o;
    render_opts_preset(&o, VF_QUALITY_BALANCED);
    vf_err e;
    ck_assert_int_eq(render_opts_check(&o, &e), VF_OK);
    render_opts_preset(&o, VF_QUALITY_REFERENCE);
    ck_assert(o.sweep_lod == 0.0f);
    o.sweep_lod = -1;
    ck_assert_int_eq(render_opts_check(&o, &e), VF_ERR_INVALID);
    ck_assert_ptr_nonnull(strstr(e.msg, "level tolerance"));
    o.sweep_lod = NAN;
    ck_assert_int_eq(render_opts_check(&o, &e), VF_ERR_INVALID);
    o.sweep_lod = 65;
    ck_assert_int_eq(render_opts_check(&o, &e), VF_ERR_INVALID);
    render_opts_preset(&o, VF_QUALITY_BALANCED);
    o.sweep_vsub = 5;
    ck_assert_int_eq(render_opts_check(&o, &e), VF_ERR_INVALID);
    ck_assert_ptr_nonnull(strstr(e.msg, "rays a row"));
    o.sweep_vsub = -1;
    ck_assert_int_eq(render_opts_check(&o, &e), VF_ERR_INVALID);
    o.sweep_vsub = 4;
    ck_assert_int_eq(render_opts_check(&o, &e), VF_OK);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("sweep_lod");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 120);
    tcase_add_checked_fixture(tc, setup, NULL);
    tcase_add_test(tc, levels_shape_and_posts);
    tcase_add_test(tc, colour_sets_by_view);
    tcase_add_test(tc, tolerance_zero_is_level_zero);
    tcase_add_test(tc, threads_same_bytes);
    tcase_add_test(tc, far_view_closer_to_truth);
    tcase_add_test(tc, vsub_far_view_closer_to_truth);
    tcase_add_test(tc, vsub_edge_coverage);
    tcase_add_test(tc, no_allocation_per_frame);
    tcase_add_test(tc, bad_tolerance);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? 1 : 0;
}
