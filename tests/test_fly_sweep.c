/* Suite: fly_sweep — resident mode (docs/streaming.md): a pack whose finest
 * level fits the ring is pinned at load and every frame is rendered by the
 * terrain line sweep. The resident flight uses the sweep on every frame,
 * allocates nothing and keeps the arena's high-water mark, gives the same
 * bytes on 1 and 2 threads, stays close to the streamed path's frames
 * (PSNR), works at a smaller frame than the maximum (the budget's
 * resolution scale); a pack too large for the ring, a pack with a void
 * tile (the sweep refuses the hole) and resident = -1 fly on the streamed
 * path. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "arena.h"
#include "engine_internal.h"
#include "fly_rig.h"
#include "pack.h"
#include "packer.h"
#include "testutil.h"
#include "upscale.h"
#include "vfly.h"

#define W 160
#define H 90

typedef struct flight {
    int resident;     /* vf_terrain_info.resident */
    char why[160];
    uint64_t allocs;  /* counted during the measured pass */
    int swept;        /* frames of the measured pass the sweep rendered */
    int steps;        /* frames not at ladder step 0 */
    size_t high_load, high_end;
    uint64_t loaded;
} flight;

/* The camera of frame f of n: low across the terrain (side_m metres),
 * looking ahead and down, turning. */
static void pose(int f, int n, double side_m, double eye[3], double fwd[3])
{
    double s = (double)f / n, a = 0.6 + 1.2 * s;
    eye[0] = side_m * (0.15 + 0.6 * s);
    eye[1] = side_m * (0.10 + 0.5 * s);
    eye[2] = 650;
    fwd[0] = cos(a);
    fwd[1] = sin(a);
    fwd[2] = -0.45;
}

/* Flies `frames` frames (loaders = 0, a budget of 1 s: full quality, the
 * paths are compared, not the ladder) at fw x fh (<= W x H) over m into
 * out (frames * fw * fh * 3, may be NULL); resident < 0 = VF_PACK_NO_RESIDENT.
 * A first pass over the same poses warms the streamed path's tiles; the
 * second is measured. */
static int tile_sweep; /* < 0: VF_PACK_NO_TILE_SWEEP for the next fly() */

static void fly(packer_mem *m, int resident, int threads, size_t arena_bytes, int frames, int fw,
                int fh, uint8_t *out, flight *r)
{
    void *mem;
    vf_engine *e = fly_rig_engine(&mem, arena_bytes, threads, VF_QUALITY_BALANCED);
    vf_pack_desc pd = {.read = packer_mem_reader, .user = m, .loaders = 0, .max_width = W,
                       .max_height = H, .max_loads = 8,
                       .flags = (resident < 0 ? VF_PACK_NO_RESIDENT : 0u) |
                                (tile_sweep < 0 ? VF_PACK_NO_TILE_SWEEP : 0u)};
    ck_assert_msg(vf_engine_load_pack(e, &pd) == VF_OK, "%s", vf_engine_error(e));
    vf_terrain_info ti;
    ck_assert_int_eq(vf_engine_terrain(e, &ti), VF_OK);
    memset(r, 0, sizeof *r);
    r->resident = ti.resident;
    memcpy(r->why, ti.resident_why, sizeof r->why);
    r->high_load = vf_engine_arena_high(e);
    uint8_t *tmp = malloc((size_t)fw * fh * 3);
    vf_frame_stats st;
    int bad = 0;
    for (int pass = 0; pass < 2; pass++) {
        uint64_t a0 = test_alloc_count();
        for (int f = 0; f < frames; f++) {
            double eye[3], fwd[3], up[3] = {0, 0, 1}, vel[3] = {300, 250, 0};
            pose(f, frames, ti.width_m, eye, fwd);
            uint8_t *dst = pass && out ? out + (size_t)f * fw * fh * 3 : tmp;
            vf_framebuffer fb = {dst, fw, fh, (size_t)fw * 3};
            bad |= vf_engine_set_camera(e, eye, fwd, up, 60, vel) != VF_OK;
            bad |= vf_engine_frame(e, &fb, 1000, &st) != VF_OK;
            if (pass) {
                r->swept += st.swept;
                r->steps += st.quality_step != 0;
            }
        }
        if (pass)
            r->allocs = test_alloc_count() - a0;
    }
    ck_assert_msg(!bad, "%s", vf_engine_error(e));
    ck_assert_uint_eq(st.load_errors, 0);
    ck_assert_uint_gt(st.tiles_drawn, 0);
    r->loaded = st.tiles_loaded;
    r->high_end = vf_engine_arena_high(e);
    ck_assert_uint_eq(st.arena_high, r->high_end);
    vf_engine_destroy(e);
    free(mem);
    free(tmp);
}

static double psnr(const uint8_t *a, const uint8_t *b, size_t n)
{
    double se = 0;
    for (size_t i = 0; i < n; i++) {
        double d = (double)a[i] - b[i];
        se += d * d;
    }
    return se > 0 ? 10 * log10(255.0 * 255.0 / (se / (double)n)) : 99;
}

/* 384^2 posts in tiles of 64: 36 level-0 tiles, 3 levels. */
START_TEST(resident_flight_uses_the_sweep)
{
    pack_info pi;
    packer_mem m = fly_rig_pack(384, 64, 0, &pi);
    int frames = test_under_tsan() ? 4 : 16;
    size_t fb = (size_t)W * H * 3, n = (size_t)frames * fb;
    uint8_t *one = malloc(n), *two = malloc(n), *str = malloc(n), *ts1 = malloc(n),
            *ts2 = malloc(n);
    flight a, b, c, d1, d2;
    fly(&m, 0, 0, 64u << 20, frames, W, H, one, &a);
    fly(&m, 0, 1, 64u << 20, frames, W, H, two, &b);
    tile_sweep = -1;
    fly(&m, -1, 1, 64u << 20, frames, W, H, str, &c);
    tile_sweep = 0;
    fly(&m, -1, 0, 64u << 20, frames, W, H, ts1, &d1);
    fly(&m, -1, 1, 64u << 20, frames, W, H, ts2, &d2);
    /* resident mode: on, every frame swept, full quality, nothing allocated, arena constant */
    ck_assert_msg(a.resident && b.resident, "resident mode refused: %s", a.why);
    ck_assert_str_eq(a.why, "");
    ck_assert_int_eq(a.swept, frames);
    ck_assert_int_eq(b.swept, frames);
    ck_assert_int_eq(a.steps, 0);
    ck_assert_uint_eq(a.allocs, 0);
    ck_assert_uint_eq(b.allocs, 0);
    ck_assert_uint_eq(a.high_end, a.high_load);
    ck_assert_uint_eq(b.high_end, b.high_load);
    /* every level-0 tile plus the top level, loaded at load_pack, none after */
    ck_assert_uint_eq(a.loaded, 36 + 1);
    /* the same bytes on 1 and 2 threads */
    ck_assert_int_eq(memcmp(one, two, n), 0);
    /* resident = -1, tile_sweep = -1: the streamed per-ray path, never swept */
    ck_assert_int_eq(c.resident, 0);
    ck_assert_int_eq(c.swept, 0);
    ck_assert_uint_eq(c.allocs, 0);
    /* resident = -1 with the tiles' own grids (the default): every frame
     * swept through the drawn tiles, the same bytes on 1 and 2 threads,
     * nothing allocated, close to the resident sweep */
    ck_assert_int_eq(d1.resident, 0);
    ck_assert_int_eq(d1.swept, frames);
    ck_assert_int_eq(d2.swept, frames);
    ck_assert_uint_eq(d1.allocs, 0);
    ck_assert_uint_eq(d2.allocs, 0);
    ck_assert_uint_eq(d1.high_end, d1.high_load);
    ck_assert_int_eq(memcmp(ts1, ts2, n), 0);
    {
        double tw = 99, tsum = 0;
        for (int f = 0; f < frames; f++) {
            double p = psnr(one + (size_t)f * fb, ts1 + (size_t)f * fb, fb);
            tw = p < tw ? p : tw;
            tsum += p;
        }
        fprintf(stderr, "fly_sweep: resident sweep vs tile sweep: worst frame %.2f dB, mean "
                        "%.2f dB\n", tw, tsum / frames);
        ck_assert_msg(tw >= 28, "tile sweep vs resident sweep: worst frame %.2f dB", tw);
    }
    free(ts1);
    free(ts2);
    /* close to the streamed path's frames (LOD and surface maps), not identical */
    double worst = 99, sum = 0;
    for (int f = 0; f < frames; f++) {
        double p = psnr(one + (size_t)f * fb, str + (size_t)f * fb, fb);
        worst = p < worst ? p : worst;
        sum += p;
    }
    fprintf(stderr, "fly_sweep: resident sweep vs streamed path: worst frame %.2f dB, mean %.2f dB\n",
            worst, sum / frames);
    ck_assert_msg(worst >= 30, "sweep vs streamed path: worst frame %.2f dB", worst);
    ck_assert_msg(worst < 99, "sweep frames are identical to the streamed path's");
    free(one);
    free(two);
    free(str);
    free(m.buf);
}
END_TEST

/* The budget's resolution scale: frames smaller than max_width x max_height
 * are swept too. */
START_TEST(resident_sweeps_smaller_frames)
{
    pack_info pi;
    packer_mem m = fly_rig_pack(256, 64, 0, &pi);
    flight a;
    uint8_t *out = malloc((size_t)4 * 64 * 36 * 3);
    fly(&m, 0, 1, 48u << 20, 4, 64, 36, out, &a);
    ck_assert_int_eq(a.resident, 1);
    ck_assert_int_eq(a.swept, 4);
    ck_assert_uint_eq(a.allocs, 0);
    /* the frame shows terrain (green) and sky (blue) */
    double g = 0;
    for (int i = 0; i < 64 * 36; i++)
        g += out[3 * i + 1] - out[3 * i + 2];
    ck_assert_msg(g > 0, "no terrain visible (green - blue = %g)", g);
    free(out);
    free(m.buf);
}
END_TEST

/* Reduced-resolution frames are upscaled bilinearly: under a budget no
 * frame can meet, the ladder goes to its coarsest resolution (0.2). A
 * nearest upscale repeats each source row 5 times: 84% of the vertically
 * adjacent terrain pixels were equal with it; 51% with the bilinear one
 * (the smooth test terrain rounds many small steps to equal bytes). */
START_TEST(reduced_frames_upscale_bilinearly)
{
    pack_info pi;
    packer_mem m = fly_rig_pack(256, 64, 0, &pi);
    size_t bytes = 48u << 20;
    void *mem;
    vf_engine *e = fly_rig_engine(&mem, bytes, 1, VF_QUALITY_BALANCED);
    vf_pack_desc pd = {.read = packer_mem_reader, .user = &m, .loaders = 0, .max_width = W,
                       .max_height = H, .max_loads = 8};
    ck_assert_msg(vf_engine_load_pack(e, &pd) == VF_OK, "%s", vf_engine_error(e));
    vf_terrain_info ti;
    ck_assert_int_eq(vf_engine_terrain(e, &ti), VF_OK);
    uint8_t *img = malloc((size_t)W * H * 3);
    vf_framebuffer fb = {img, W, H, (size_t)W * 3};
    vf_frame_stats st;
    for (int f = 0; f < 40; f++) {
        double eye[3], fwd[3], up[3] = {0, 0, 1}, vel[3] = {0, 0, 0};
        pose(f, 40, ti.width_m, eye, fwd);
        ck_assert_int_eq(vf_engine_set_camera(e, eye, fwd, up, 60, vel), VF_OK);
        ck_assert_int_eq(vf_engine_frame(e, &fb, 0.001, &st), VF_OK);
    }
    ck_assert_msg(st.res_scale < 0.3f, "resolution %g", st.res_scale);
    size_t same = 0, pairs = 0;
    for (int y = H / 2; y + 1 < H; y++)
        for (int x = 0; x < W; x++) {
            const uint8_t *a = img + ((size_t)y * W + x) * 3, *b = a + (size_t)W * 3;
            same += a[0] == b[0] && a[1] == b[1] && a[2] == b[2];
            pairs++;
        }
    double frac = (double)same / (double)pairs;
    printf("res %.2f: %.1f%% of vertical pixel pairs equal\n", st.res_scale, 100 * frac);
    fflush(stdout);
    ck_assert_msg(frac < 0.65, "%.1f%% of vertical pixel pairs equal at res %.2f: not bilinear", 100 * frac, st.res_scale);
    vf_engine_destroy(e);
    free(img);
    free(mem);
    free(m.buf);
}
END_TEST

/* The upscale itself: every output byte is the exact bilinear blend
 * (sum of the four taps x their 8-bit weights, rounded once) of the
 * source, for random images, sizes (1-pixel sources, odd sizes, padded
 * output rows) and inline or on a pool of 2 workers; the padding is left
 * alone. */
START_TEST(upscale_is_exact_bilinear)
{
    uint64_t rs = 7;
    vf_err e;
    unsigned char *pm = malloc(1 << 20);
    ck_assert_ptr_nonnull(pm);
    arena pa;
    arena_init(&pa, pm, 1 << 20, "pool");
    pool *p;
    ck_assert_int_eq(pool_create(&pa, 2, &p, &e), VF_OK);
    for (int t = 0; t < 60; t++) {
        int w = 8 + (int)(test_rand(&rs) % 200), h = 8 + (int)(test_rand(&rs) % 120);
        int lw = t == 0 ? 1 : 1 + (int)(test_rand(&rs) % (uint64_t)w);
        int lh = t == 1 ? 1 : 1 + (int)(test_rand(&rs) % (uint64_t)h);
        size_t stride = (size_t)w * 3 + (size_t)(t % 4);
        uint8_t *lo = malloc((size_t)lw * lh * 3), *out = malloc(stride * h);
        uint32_t *xmap = malloc((size_t)w * sizeof *xmap);
        uint16_t *hrows = malloc((size_t)3 * 2 * w * 3 * sizeof *hrows);
        ck_assert(lo && out && xmap && hrows);
        for (size_t i = 0; i < (size_t)lw * lh * 3; i++)
            lo[i] = (uint8_t)test_rand(&rs);
        for (int run = 0; run < 2; run++) {
            memset(out, 0x5A, stride * h);
            vf_framebuffer fb = {out, w, h, stride};
            frame_upscale(lo, lw, lh, &fb, xmap, hrows, run ? p : NULL);
            for (int y = 0; y < h; y++) {
                /* centre (o + 0.5) m / n - 0.5 in 1/256, clamped */
                int64_t qy = ((2 * (int64_t)y + 1) * lh * 256) / (2 * (int64_t)h) - 128;
                qy = qy < 0 ? 0 : qy;
                int sy = (int)(qy >> 8), wy = (int)(qy & 255);
                if (sy >= lh - 1)
                    sy = lh - 1, wy = 0;
                for (int x = 0; x < w; x++) {
                    int64_t qx = ((2 * (int64_t)x + 1) * lw * 256) / (2 * (int64_t)w) - 128;
                    qx = qx < 0 ? 0 : qx;
                    int sx = (int)(qx >> 8), wx = (int)(qx & 255);
                    if (sx >= lw - 1)
                        sx = lw - 1, wx = 0;
                    int sx1 = wx ? sx + 1 : sx, sy1 = wy ? sy + 1 : sy;
                    for (int c = 0; c < 3; c++) {
                        const uint8_t *r0 = lo + (size_t)sy * lw * 3;
                        const uint8_t *r1 = lo + (size_t)sy1 * lw * 3;
                        uint32_t v = (uint32_t)(r0[sx * 3 + c] * (256 - wx) * (256 - wy) +
                                                r0[sx1 * 3 + c] * wx * (256 - wy) +
                                                r1[sx * 3 + c] * (256 - wx) * wy +
                                                r1[sx1 * 3 + c] * wx * wy + 32768) >> 16;
                        ck_assert_msg(out[(size_t)y * stride + (size_t)x * 3 + c] == v,
                                      "%dx%d from %dx%d, %s: pixel %d,%d channel %d is %d, want %u",
                                      w, h, lw, lh, run ? "pool" : "inline", x, y, c,
                                      out[(size_t)y * stride + (size_t)x * 3 + c], v);
                    }
                }
                for (size_t k = (size_t)w * 3; k < stride; k++)
                    ck_assert_int_eq(out[(size_t)y * stride + k], 0x5A);
            }
        }
        free(lo);
        free(out);
        free(xmap);
        free(hrows);
    }
    pool_destroy(p);
    free(pm);
}
END_TEST

/* A pack whose finest level does not fit the ring (a 3 MB arena for 28 MB of
 * tiles) flies on the streamed path, swept through the tiles' own grids; so
 * does a pack with an all-void tile (the sweep refuses the hole in its
 * rectangle: VF_ERR_UNSUPPORTED), on the per-ray path (the stream was made
 * for resident mode, without tile grids). */
START_TEST(too_large_or_holed_packs_stream)
{
    pack_info pi;
    packer_mem m = fly_rig_pack(2048, 32, 0, &pi);
    flight a;
    int frames = test_under_tsan() ? 4 : 12;
    fly(&m, 0, 1, 3u << 20, frames, W, H, NULL, &a);
    ck_assert_int_eq(a.resident, 0);
    ck_assert_msg(strstr(a.why, "ring slots") != NULL, "why: %s", a.why);
    ck_assert_int_eq(a.swept, frames); /* refused at the ring's sizing: the tiles' own grids */
    ck_assert_uint_eq(a.allocs, 0);
    ck_assert_uint_eq(a.high_end, a.high_load);
    ck_assert_uint_gt(a.loaded, 1);
    free(m.buf);
    m = fly_rig_pack(256, 64, 1, &pi); /* the south-west tile void */
    fly(&m, 0, 1, 48u << 20, 4, W, H, NULL, &a);
    ck_assert_int_eq(a.resident, 0);
    ck_assert_msg(strstr(a.why, "hole") != NULL, "why: %s", a.why);
    fprintf(stderr, "fly_sweep: holed pack streams: %s\n", a.why);
    /* refused after the stream was made (without tile grids): the per-ray path */
    ck_assert_int_eq(a.swept, 0);
    free(m.buf);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("fly_sweep");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 180);
    tcase_add_test(tc, resident_flight_uses_the_sweep);
    tcase_add_test(tc, resident_sweeps_smaller_frames);
    tcase_add_test(tc, too_large_or_holed_packs_stream);
    tcase_add_test(tc, reduced_frames_upscale_bilinearly);
    tcase_add_test(tc, upscale_is_exact_bilinear);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
