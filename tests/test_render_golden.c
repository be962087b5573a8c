/* Suite: render_golden — golden images of a fixture terrain (the volcano
 * raw elevation + colour, voxelized by vtm into 2x2 tiles) for every
 * preset, compared by PSNR (not bytes: compilers may differ in the last
 * bit). References live in tests/golden/ and are regenerated only by
 * tools/golden_render.sh (VF_GOLDEN_UPDATE=1); review them in the diff. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "camera.h"
#include "load.h"
#include "pool.h"
#include "render.h"
#include "scene.h"
#include "testutil.h"
#include "vtm.h"

#define W 160
#define H 120
#define MEM ((size_t)256 << 20)

static int write_ppm(const char *path, const uint8_t *rgb)
{
    FILE *f = fopen(path, "wb");
    if (!f)
        return -1;
    fprintf(f, "P6\n%d %d\n255\n", W, H);
    size_t n = fwrite(rgb, 1, (size_t)W * H * 3, f);
    return fclose(f) == 0 && n == (size_t)W * H * 3 ? 0 : -1;
}

static int read_ppm(const char *path, uint8_t *rgb)
{
    size_t len;
    uint8_t *b = test_read_file(path, &len);
    if (!b)
        return -1;
    char hdr[32];
    int n = snprintf(hdr, sizeof hdr, "P6\n%d %d\n255\n", W, H);
    int ok = len == (size_t)n + (size_t)W * H * 3 && memcmp(b, hdr, (size_t)n) == 0;
    if (ok)
        memcpy(rgb, b + n, (size_t)W * H * 3);
    free(b);
    return ok ? 0 : -1;
}

START_TEST(golden_presets)
{
    unsigned char *mem = malloc(MEM);
    arena a;
    arena_init(&a, mem, MEM, "golden");
    vf_err e;
    raster elev, col;
    ck_assert_msg(load_raster(test_data_path("raw/volcano_elev_61x87_s16le.raw"), NULL, &a, &elev,
                              &e) == VF_OK, "%s", e.msg);
    ck_assert_msg(load_raster(test_data_path("raw/volcano_color_61x87_rgb_planar.raw"), NULL, &a,
                              &col, &e) == VF_OK, "%s", e.msg);
    vtm_params vp;
    memset(&vp, 0, sizeof vp);
    vp.tiles_x = vp.tiles_y = 2;
    vp.zscale = 2.5; /* finer than the 10 m posts: smoother slopes */
    vtm_plan plan;
    vtm_result res;
    ck_assert_msg(vtm_plan_init(&plan, &elev, &col, &vp, &e) == VF_OK, "%s", e.msg);
    ck_assert_msg(vtm_voxelize(&plan, &a, NULL, &res, &e) == VF_OK, "%s", e.msg);
    scene s;
    ck_assert_int_eq(scene_init(&s, &a, res.count, &e), VF_OK);
    for (int i = 0; i < res.count; i++) {
        scene_inst_desc d = {.kind = SCENE_TERRAIN, .vol = &res.vols[i]};
        ck_assert_int_eq(scene_add(&s, &d, &e), VF_OK);
    }
    s.fog = 0.0005;
    pool *p;
    ck_assert_int_eq(pool_create(&a, 1, &p, &e), VF_OK);
    render_desc rd = {.max_w = W, .max_h = H, .max_instances = res.count, .workers = 2};
    render_ctx *rc;
    ck_assert_int_eq(render_ctx_create(&a, &rd, &rc, &e), VF_OK);
    double lo[3], hi[3];
    scene_bounds(&s, lo, hi);
    double eye[3] = {0.5 * (lo[0] + hi[0]) - 150, lo[1] - 120, hi[2] + 160};
    double look[3] = {0.5 * (lo[0] + hi[0]), 0.55 * (lo[1] + hi[1]), 0.5 * (lo[2] + hi[2])};
    double up[3] = {0.1, 0, 1};
    camera c;
    ck_assert_int_eq(camera_look_at(&c, eye, look, up, 50, &e), VF_OK);
    uint8_t *img = malloc(W * H * 3), *ref = malloc(W * H * 3), *refq = malloc(W * H * 3);
    int update = getenv("VF_GOLDEN_UPDATE") != NULL;
    for (int q = VF_QUALITY_COUNT - 1; q >= 0; q--) {
        render_opts o;
        render_opts_preset(&o, (vf_quality)q);
        ck_assert_int_eq(render_frame(rc, p, &s, &c, &o, img, W, H, W * 3, NULL, &e), VF_OK);
        char path[256];
        snprintf(path, sizeof path, "tests/golden/volcano_%s.ppm",
                 render_quality_name((vf_quality)q));
        if (update) {
            ck_assert_msg(write_ppm(path, img) == 0, "cannot write %s", path);
            continue;
        }
        ck_assert_msg(read_ppm(path, ref) == 0, "%s missing (tools/golden_render.sh)", path);
        double ps = render_psnr(ref, img, W, H, W * 3);
        ck_assert_msg(ps >= 40.0, "%s: PSNR %.2f dB < 40", path, ps);
        if (q == VF_QUALITY_REFERENCE) {
            memcpy(refq, img, W * H * 3);
        } else {
            /* every preset stays near the reference (measured in docs/rendering.md) */
            double pr = render_psnr(refq, img, W, H, W * 3);
            double floor_db = q == VF_QUALITY_FAST ? 18.0 : 30.0;
            ck_assert_msg(pr >= floor_db, "%s vs reference: %.2f dB < %.0f",
                          render_quality_name((vf_quality)q), pr, floor_db);
        }
    }
    pool_destroy(p);
    free(img);
    free(ref);
    free(refq);
    free(mem);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("render_golden");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 120);
    tcase_add_test(tc, golden_presets);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
