/* Suite: sweep_knobs — the line sweep's speed/accuracy knobs:
 *   - line spacing (render_opts.sweep_spacing, vfly render --sweep-spacing):
 *     frames at 1, 2 and 3 px are byte-identical inline and on pools of 1
 *     and 2 workers; a wider spacing changes the image (the knob acts) but
 *     stays close to the 1 px frame;
 *   - refinement (render_opts.sweep_tol, --sweep-tol): the same for
 *     tolerances 1, 8 and 32, which walk fewer cells and trace fewer sky
 *     samples as the tolerance grows, and tolerance 8 stays above 40 dB
 *     against every line walked;
 *   - silhouette re-cast (render_opts.sweep_recast, --sweep-recast): byte-
 *     identical for any thread count (refined or not), and closer to the
 *     `reference` volume path than the plain sweep on every view;
 *   - the presets carry their documented values;
 *   - bad values (spacing outside 1..4, NaN; tolerance or re-cast outside
 *     0..255) are VF_ERR_INVALID with the frame left untouched, and the
 *     command line refuses them with one clean error. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "camera.h"
#include "pool.h"
#include "render.h"
#include "render_surface.h"
#include "render_rig.h"
#include "render_sweep.h"
#include "scene.h"
#include "testutil.h"
#include "volume.h"

#define MEM_BYTES ((size_t)256 << 20)
#define W 160
#define H 96
#define TILE 32

static arena A;

static void setup(void) { rig_arena(&A, MEM_BYTES); }

typedef struct spacing_rig {
    scene s;
    render_ctx *rc;
    surface_map *hf;
    render_sweep *sw;
    volume v[4];
} spacing_rig;

/* 2 x 2 bumpy tiles, the surface map and the sweep grid. */
static void rig_make(spacing_rig *r)
{
    vf_err e;
    memset(r, 0, sizeof *r);
    ck_assert_int_eq(scene_init(&r->s, &A, 4, &e), VF_OK);
    for (int t = 0; t < 4; t++) {
        rig_bump_tile(&A, &r->v[t], t % 2, t / 2, TILE);
        scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = &r->v[t], .surface_accel = 1};
        ck_assert_int_eq(scene_add(&r->s, &d, &e), VF_OK);
    }
    render_desc rd = {.max_w = W, .max_h = H, .max_instances = 4, .workers = 4, .sweep = 1};
    ck_assert_msg(render_ctx_create(&A, &rd, &r->rc, &e) == VF_OK, "%s", e.msg);
    ck_assert_msg(surface_map_build(&A, &r->s, 127.5f, &r->hf, &e) == VF_OK, "%s", e.msg);
    ck_assert_msg(render_sweep_build_pool(&A, &r->s, r->hf, NULL, &r->sw, &e) == VF_OK, "%s",
                  e.msg);
}

/* Three views over the 256 m square: forward and rolled, steep down, and
 * pitched up across the terrain. */
static void view_cam(int i, camera *c)
{
    static const double v[3][6] = {
        {-20, -30, 60, 30, -12, 25}, {128, 100, 150, 70, -65, -10}, {250, 240, 40, 225, 5, 0}};
    vf_err e;
    double eye[3] = {v[i][0], v[i][1], v[i][2]};
    ck_assert_int_eq(camera_from_angles(c, eye, v[i][3], v[i][4], v[i][5], 60, &e), VF_OK);
    ck_assert_int_eq(camera_set_range(c, 0.5, 2000, &e), VF_OK);
}

static render_stats render_rc(spacing_rig *r, pool *p, const camera *c, float spacing, int tol,
                              int recast, uint8_t *img)
{
    render_opts o;
    render_opts_preset(&o, VF_QUALITY_BALANCED);
    o.surface = r->hf;
    o.sweep = r->sw;
    o.sweep_spacing = spacing;
    o.sweep_tol = tol;
    o.sweep_recast = recast;
    o.sweep_vsub = 1; /* one ray a row: the knobs under test alone */
    render_stats st;
    vf_err e;
    ck_assert_msg(render_frame(r->rc, p, &r->s, c, &o, img, W, H, (size_t)W * 3, &st, &e) ==
                      VF_OK,
                  "%s", e.msg);
    ck_assert_int_eq(st.swept, 1);
    return st;
}

static render_stats render_with(spacing_rig *r, pool *p, const camera *c, float spacing, int tol,
                                uint8_t *img)
{
    return render_rc(r, p, c, spacing, tol, 0, img);
}

/* Spacing alone: every line walked. */
static void render_at(spacing_rig *r, pool *p, const camera *c, float spacing, uint8_t *img)
{
    render_with(r, p, c, spacing, 0, img);
}

/* The rig, three frame buffers and pools of 1 and 2 workers. */
typedef struct knob_fix {
    spacing_rig r;
    uint8_t *base, *img, *other;
    pool *p[2];
} knob_fix;

static void fix_make(knob_fix *k)
{
    rig_make(&k->r);
    size_t fb = (size_t)W * H * 3;
    k->base = arena_push(&A, fb, 64);
    k->img = arena_push(&A, fb, 64);
    k->other = arena_push(&A, fb, 64);
    ck_assert_ptr_nonnull(k->other);
    vf_err e;
    for (int q = 0; q < 2; q++)
        ck_assert_int_eq(pool_create(&A, q + 1, &k->p[q], &e), VF_OK);
}

static void fix_done(knob_fix *k)
{
    for (int q = 0; q < 2; q++)
        pool_destroy(k->p[q]);
}

/* Renders the knobs inline into k->img and asserts the same bytes on both
 * pools; the inline frame's stats. */
static render_stats same_on_pools(knob_fix *k, const camera *c, float spacing, int tol,
                                  int recast, int view)
{
    render_stats st = render_rc(&k->r, NULL, c, spacing, tol, recast, k->img);
    for (int q = 0; q < 2; q++) {
        render_rc(&k->r, k->p[q], c, spacing, tol, recast, k->other);
        ck_assert_msg(memcmp(k->img, k->other, (size_t)W * H * 3) == 0,
                      "view %d spacing %g tol %d re-cast %d: %d workers differ", view, spacing,
                      tol, recast, q + 1);
    }
    return st;
}

START_TEST(spacing_deterministic_and_close)
{
    knob_fix kf;
    fix_make(&kf);
    spacing_rig *rp = &kf.r;
    uint8_t *base = kf.base, *img = kf.img;
    size_t fb = (size_t)W * H * 3;
    static const float sp[] = {1.0f, 2.0f, 3.0f};
    for (int vi = 0; vi < 3; vi++) {
        camera c;
        view_cam(vi, &c);
        render_at(rp, NULL, &c, 1.0f, base);
        for (int k = 0; k < 3; k++) {
            same_on_pools(&kf, &c, sp[k], 0, 0, vi);
            double ps_db = render_psnr(base, img, W, H, (size_t)W * 3);
            if (k == 0) {
                ck_assert_msg(isinf(ps_db), "view %d: spacing 1 is not the default", vi);
                continue;
            }
            /* the knob acts, and only blurs across the lines */
            ck_assert_msg(isfinite(ps_db), "view %d spacing %g: same image as 1 px", vi, sp[k]);
            ck_assert_msg(ps_db > 27.0, "view %d spacing %g: %.2f dB from the 1 px frame", vi,
                          sp[k], ps_db);
        }
        /* 0 is the default (1 px) */
        render_at(rp, NULL, &c, 0.0f, img);
        ck_assert_int_eq(memcmp(img, base, fb), 0);
    }
    fix_done(&kf);
}
END_TEST

START_TEST(refine_deterministic_and_close)
{
    knob_fix kf;
    fix_make(&kf);
    static const int tol[] = {1, 8, 32};
    for (int vi = 0; vi < 3; vi++) {
        camera c;
        view_cam(vi, &c);
        render_stats s0 = render_with(&kf.r, NULL, &c, 1.0f, 0, kf.base);
        uint64_t prev_cells = s0.steps, prev_sky = s0.misses;
        for (int k = 0; k < 3; k++) {
            render_stats st = same_on_pools(&kf, &c, 1.0f, tol[k], 0, vi);
            /* fewer walks as the tolerance grows */
            ck_assert_msg(st.steps <= prev_cells && st.misses <= prev_sky,
                          "view %d tol %d: %llu cells %llu sky after %llu %llu", vi, tol[k],
                          (unsigned long long)st.steps, (unsigned long long)st.misses,
                          (unsigned long long)prev_cells, (unsigned long long)prev_sky);
            prev_cells = st.steps;
            prev_sky = st.misses;
            double ps_db = render_psnr(kf.base, kf.img, W, H, (size_t)W * 3);
            if (tol[k] == 8)
                ck_assert_msg(ps_db > 40.0, "view %d tol 8: %.2f dB from every line walked", vi,
                              ps_db);
        }
        ck_assert_msg(prev_cells + prev_sky < s0.steps + s0.misses,
                      "view %d: tolerance 32 walked as much as 0", vi);
    }
    fix_done(&kf);
}
END_TEST

START_TEST(recast_deterministic_and_closer)
{
    knob_fix kf;
    fix_make(&kf);
    size_t fb = (size_t)W * H * 3;
    uint8_t *ray = kf.base, *plain = arena_push(&A, fb, 64), *rc = arena_push(&A, fb, 64);
    ck_assert_ptr_nonnull(rc);
    vf_err e;
    double gain = 0;
    for (int vi = 0; vi < 3; vi++) {
        camera c;
        view_cam(vi, &c);
        render_opts o;
        render_opts_preset(&o, VF_QUALITY_REFERENCE); /* the volume ray path */
        ck_assert_int_eq(
            render_frame(kf.r.rc, kf.p[1], &kf.r.s, &c, &o, ray, W, H, (size_t)W * 3, NULL, &e),
            VF_OK);
        render_rc(&kf.r, NULL, &c, 1.0f, 0, 0, plain);
        same_on_pools(&kf, &c, 1.0f, 0, 2, vi);
        memcpy(rc, kf.img, fb);
        double a = render_psnr(ray, plain, W, H, (size_t)W * 3);
        double b = render_psnr(ray, rc, W, H, (size_t)W * 3);
        /* measured: +9 to +10 dB on each view */
        ck_assert_msg(b >= a + 3.0, "view %d: re-cast %.2f dB, plain %.2f dB against reference",
                      vi, b, a);
        gain += b - a;
        same_on_pools(&kf, &c, 1.0f, 8, 2, vi); /* with refinement too */
    }
    ck_assert_msg(gain > 15.0, "re-cast gained %.2f dB over 3 views", gain);
    fix_done(&kf);
}
END_TEST

START_TEST(spacing_presets)
{
    render_opts o;
    render_opts_preset(&o, VF_QUALITY_FAST);
    ck_assert(o.sweep_spacing == 2.5f);
    ck_assert_int_eq(o.sweep_tol, 12);
    render_opts_preset(&o, VF_QUALITY_BALANCED);
    ck_assert(o.sweep_spacing == 1.5f);
    ck_assert_int_eq(o.sweep_tol, 8);
    ck_assert_int_eq(o.sweep_recast, 0);
    ck_assert_int_eq(o.sweep_vsub, 2);
    for (int q = VF_QUALITY_HIGH; q <= VF_QUALITY_REFERENCE; q++) {
        render_opts_preset(&o, (vf_quality)q);
        ck_assert(o.sweep_spacing == 0.0f);
        ck_assert_int_eq(o.sweep_tol, 0);
        ck_assert_int_eq(o.sweep_recast, 2);
    }
}
END_TEST

/* render_frame refuses o with VF_ERR_INVALID naming `what`, img untouched. */
static void refused(spacing_rig *r, const camera *c, const render_opts *o, uint8_t *img,
                    const char *what)
{
    size_t fb = (size_t)W * H * 3;
    memset(img, 0xA5, fb);
    vf_err e;
    ck_assert_int_eq(render_frame(r->rc, NULL, &r->s, c, o, img, W, H, (size_t)W * 3, NULL, &e),
                     VF_ERR_INVALID);
    ck_assert_msg(strstr(e.msg, what) != NULL, "want '%s': %s", what, e.msg);
    for (size_t k = 0; k < fb; k++)
        ck_assert_int_eq(img[k], 0xA5);
}

START_TEST(spacing_bad_values)
{
    spacing_rig r;
    rig_make(&r);
    uint8_t *img = arena_push(&A, (size_t)W * H * 3, 64);
    ck_assert_ptr_nonnull(img);
    camera c;
    view_cam(0, &c);
    render_opts base;
    render_opts_preset(&base, VF_QUALITY_BALANCED);
    base.surface = r.hf;
    base.sweep = r.sw;
    static const float bad[] = {0.5f, -1.0f, 4.5f, 100.0f, NAN, INFINITY};
    for (int i = 0; i < 6; i++) {
        render_opts o = base;
        o.sweep_spacing = bad[i];
        refused(&r, &c, &o, img, "sweep spacing");
    }
    static const int badint[] = {-1, 256, 1000};
    for (int i = 0; i < 3; i++) {
        render_opts o = base;
        o.sweep_tol = badint[i];
        refused(&r, &c, &o, img, "sweep tolerance");
        o = base;
        o.sweep_recast = badint[i];
        refused(&r, &c, &o, img, "sweep re-cast");
    }
}
END_TEST

int cmd_render(int argc, char **argv);

/* `vfly render ...` (argv NULL-terminated, argv[0] "render") in-process,
 * stdout and stderr into out; its status. */
static int run_render(char **argv, char *out, size_t cap)
{
    int argc = 0;
    while (argv[argc])
        argc++;
    int rc = test_run_captured(cmd_render, argc, argv, 1, out, cap);
    ck_assert_int_ge(rc, 0);
    return rc;
}

START_TEST(spacing_command_line)
{
    char img[512], out[8192];
    const char *b = getenv("VF_BUILD");
    snprintf(img, sizeof img, "%s/test_sweep_knobs.ppm", b && *b ? b : "build");
    char *ok[] = {"render", "assets/jacksboro_elev_403x344_s16le.raw", "--size", "64x36",
                  "--path", "sweep", "--sweep-spacing", "2.5", "--sweep-tol", "12",
                  "--sweep-recast", "3", "--threads", "1", "--out", img, NULL};
    ck_assert_msg(run_render(ok, out, sizeof out) == 0, "%s", out);
    ck_assert_msg(strstr(out, "path: sweep") != NULL, "%s", out);
    ck_assert_int_eq(access(img, F_OK), 0);
    unlink(img);
    static const char *bad[] = {"0.5", "5", "x", "nan", ""};
    for (int i = 0; i < 5; i++) {
        char *argv[] = {"render", "assets/jacksboro_elev_403x344_s16le.raw", "--size",
                        "64x36", "--sweep-spacing", (char *)bad[i], "--out", img, NULL};
        ck_assert_int_ne(run_render(argv, out, sizeof out), 0);
        ck_assert_msg(strstr(out, "vfly: --sweep-spacing: expected pixels 1..4") != NULL,
                      "'%s': %s", bad[i], out);
        ck_assert_int_ne(access(img, F_OK), 0);
    }
    static const char *badtol[] = {"-1", "256", "2.5", "x"};
    for (int i = 0; i < 4; i++) {
        char *argv[] = {"render", "assets/jacksboro_elev_403x344_s16le.raw", "--size",
                        "64x36", "--sweep-tol", (char *)badtol[i], "--out", img, NULL};
        ck_assert_int_ne(run_render(argv, out, sizeof out), 0);
        ck_assert_msg(strstr(out, "vfly: --sweep-tol: expected 0..255") != NULL, "'%s': %s",
                      badtol[i], out);
        ck_assert_int_ne(access(img, F_OK), 0);
        argv[4] = "--sweep-recast";
        ck_assert_int_ne(run_render(argv, out, sizeof out), 0);
        ck_assert_msg(strstr(out, "vfly: --sweep-recast: expected depth codes 0..255") != NULL,
                      "'%s': %s", badtol[i], out);
        ck_assert_int_ne(access(img, F_OK), 0);
    }
}
END_TEST

int main(void)
{
    Suite *s = suite_create("sweep_knobs");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 120);
    tcase_add_checked_fixture(tc, setup, NULL);
    tcase_add_test(tc, spacing_deterministic_and_close);
    tcase_add_test(tc, refine_deterministic_and_close);
    tcase_add_test(tc, recast_deterministic_and_closer);
    tcase_add_test(tc, spacing_presets);
    tcase_add_test(tc, spacing_bad_values);
    tcase_add_test(tc, spacing_command_line);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
