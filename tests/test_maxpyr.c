/* Suite: maxpyr — the shared max-pyramid builder (shapes, arena pushes,
 * 2x2 reduction of uint16 and float levels against a brute-force block
 * maximum, tie and NaN order, row-split builds, dual-grid corners) and the
 * walk (every level-0 cell a ray dips below its bound is tested, in ray
 * order, and the walk ends). */
#include <check.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "maxpyr.h"

static unsigned char mem[4 << 20];

static uint32_t rng = 12345u;
static uint32_t next_rand(void)
{
    rng = rng * 1664525u + 1013904223u;
    return rng >> 8;
}

START_TEST(shapes)
{
    int w[MAXPYR_MAX_LEVELS], h[MAXPYR_MAX_LEVELS];
    ck_assert_int_eq(maxpyr_shape(1, 1, 16, w, h), 1);
    ck_assert_int_eq(maxpyr_shape(5, 3, 16, w, h), 4);
    int ew[] = {5, 3, 2, 1}, eh[] = {3, 2, 1, 1};
    for (int l = 0; l < 4; l++) {
        ck_assert_int_eq(w[l], ew[l]);
        ck_assert_int_eq(h[l], eh[l]);
    }
    /* stops at maxl: the top is then not 1 x 1 */
    ck_assert_int_eq(maxpyr_shape(1024, 3, 4, w, h), 4);
    ck_assert_int_eq(w[3], 128);
    ck_assert_int_eq(maxpyr_shape(32768, 32768, 16, w, h), 16);
    ck_assert_int_eq(w[15], 1);
    /* bytes: every level plus 64 of alignment slack */
    ck_assert_uint_eq(maxpyr_bytes(5, 3, 16, sizeof(float)),
                      (15 + 6 + 2 + 1) * sizeof(float) + 4 * 64);
}
END_TEST

START_TEST(alloc_levels)
{
    arena a;
    arena_init(&a, mem, sizeof mem, "t");
    int w[16], h[16];
    uint16_t *lv[16], base[6];
    lv[0] = base;
    int n = maxpyr_alloc_u16(&a, 3, 2, 16, 1, 1, w, h, lv);
    ck_assert_int_eq(n, 3);
    ck_assert_ptr_eq(lv[0], base); /* level 0 is the caller's */
    ck_assert_int_eq(lv[1][0] | lv[1][1] | lv[2][0], 0); /* zeroed */
    ck_assert_uint_eq((uintptr_t)lv[1] % 64, 0);
    size_t before = a.used;
    float *fl[16];
    ck_assert_int_eq(maxpyr_alloc_f32(&a, 100, 7, 16, 0, 0, w, h, fl), 8);
    ck_assert(a.used - before <= maxpyr_bytes(100, 7, 16, sizeof(float)));
    /* a push that fails: 0 */
    arena small;
    arena_init(&small, mem, 200, "small");
    ck_assert_int_eq(maxpyr_alloc_f32(&small, 100, 7, 16, 0, 0, w, h, fl), 0);
}
END_TEST

/* Max of level 0 over the 2^l x 2^l block under cell (x, y) of level l. */
static float block_max_f(const float *l0, int w0, int h0, int l, int x, int y)
{
    float m = -INFINITY;
    for (int yy = y << l; yy < ((y + 1) << l) && yy < h0; yy++)
        for (int xx = x << l; xx < ((x + 1) << l) && xx < w0; xx++)
            m = l0[yy * w0 + xx] > m ? l0[yy * w0 + xx] : m;
    return m;
}

START_TEST(reduce_bruteforce)
{
    static const int sizes[][2] = {{1, 1}, {2, 2}, {1, 9}, {9, 1}, {37, 23}, {64, 33}};
    for (size_t s = 0; s < sizeof sizes / sizeof sizes[0]; s++) {
        arena a;
        arena_init(&a, mem, sizeof mem, "t");
        int W = sizes[s][0], H = sizes[s][1], w[16], h[16];
        float *fl[16];
        uint16_t *ul[16];
        int n = maxpyr_alloc_f32(&a, W, H, 16, 0, 0, w, h, fl);
        ck_assert_int_eq(maxpyr_alloc_u16(&a, W, H, 16, 0, 0, w, h, ul), n);
        for (int i = 0; i < W * H; i++) {
            ul[0][i] = (uint16_t)(next_rand() % 1000);
            fl[0][i] = (float)ul[0][i] - 500.25f;
        }
        maxpyr_build_f32(fl, w, h, n);
        maxpyr_build_u16(ul, w, h, n);
        ck_assert_int_eq(w[n - 1], 1);
        ck_assert_int_eq(h[n - 1], 1);
        for (int l = 0; l < n; l++)
            for (int y = 0; y < h[l]; y++)
                for (int x = 0; x < w[l]; x++) {
                    float m = block_max_f(fl[0], W, H, l, x, y);
                    ck_assert_float_eq(fl[l][y * w[l] + x], m);
                    ck_assert_int_eq(ul[l][y * w[l] + x], (int)(m + 500.25f));
                }
    }
}
END_TEST

START_TEST(reduce_order_and_rows)
{
    /* ties keep the first in (0,0), (1,0), (0,1), (1,1) order; NaN is never
     * taken (the level loop the renderers had) */
    float src[4] = {-0.0f, 0.0f, NAN, 1.0f}, dst[1];
    maxpyr_reduce_f32(src, 2, 2, dst, 0, 1);
    ck_assert_float_eq(dst[0], 1.0f);
    float z[4] = {-0.0f, 0.0f, 0.0f, -0.0f};
    maxpyr_reduce_f32(z, 2, 2, dst, 0, 1);
    ck_assert(signbit(dst[0]));
    float nn[2] = {NAN, NAN};
    maxpyr_reduce_f32(nn, 2, 1, dst, 0, 1);
    ck_assert(isinf(dst[0]) && dst[0] < 0);
    /* a level built in row bands equals the whole */
    enum { SW = 41, SH = 29 };
    static uint16_t lv0[SW * SH], whole[21 * 15], parts[21 * 15];
    for (int i = 0; i < SW * SH; i++)
        lv0[i] = (uint16_t)next_rand();
    maxpyr_reduce_u16(lv0, SW, SH, whole, 0, 15);
    for (int y0 = 0; y0 < 15; y0 += 4)
        maxpyr_reduce_u16(lv0, SW, SH, parts, y0, y0 + 4 < 15 ? y0 + 4 : 15);
    ck_assert_int_eq(memcmp(whole, parts, sizeof whole), 0);
}
END_TEST

START_TEST(corners)
{
    enum { NX = 7, NY = 4 };
    float src[NX * NY], dst[(NX + 1) * (NY + 1)];
    uint16_t us[NX * NY], ud[(NX + 1) * (NY + 1)];
    for (int i = 0; i < NX * NY; i++) {
        us[i] = (uint16_t)(next_rand() % 500);
        src[i] = (float)us[i];
    }
    maxpyr_corners_f32(src, NX, NY, dst);
    maxpyr_corners_u16(us, NX, NY, ud);
    for (int w = 0; w <= NY; w++)
        for (int u = 0; u <= NX; u++) {
            float m = -1;
            for (int j = w - 1; j <= w; j++)
                for (int i = u - 1; i <= u; i++) {
                    int ii = i < 0 ? 0 : (i > NX - 1 ? NX - 1 : i);
                    int jj = j < 0 ? 0 : (j > NY - 1 ? NY - 1 : j);
                    m = src[jj * NX + ii] > m ? src[jj * NX + ii] : m;
                }
            ck_assert_float_eq(dst[w * (NX + 1) + u], m);
            ck_assert_int_eq(ud[w * (NX + 1) + u], (int)m);
        }
}
END_TEST

/* The walk over a random height pyramid: every level-0 cell where a fine
 * march of the ray is below its height must be one the walk tests, the
 * tested cells come in ray order, and the walk ends. */
START_TEST(walk_is_conservative)
{
    enum { N = 48 };
    arena a;
    arena_init(&a, mem, sizeof mem, "t");
    int w[16], h[16];
    float *lv[16];
    int n = maxpyr_alloc_f32(&a, N, N, 16, 0, 0, w, h, lv);
    ck_assert_int_gt(n, 1);
    static unsigned char tested[N * N];
    for (int ray = 0; ray < 400; ray++) {
        for (int i = 0; i < N * N; i++)
            lv[0][i] = (float)(next_rand() % 1000) * 0.01f + ((ray & 3) == 0 ? 0.0f : -6.0f);
        maxpyr_build_f32(lv, w, h, n);
        float ox = (float)(next_rand() % (N * 100)) / 100.0f;
        float oy = (float)(next_rand() % (N * 100)) / 100.0f;
        float oz = 5.0f + (float)(next_rand() % 600) / 100.0f;
        float ang = (float)(next_rand() % 6283) / 1000.0f;
        float dz = -(float)(next_rand() % 100) / 400.0f;
        float dx = cosf(ang), dy = sinf(ang);
        if (ray % 17 == 0)
            dx = 0.0f; /* axis-parallel rays too */
        /* clip to the grid: t in [0, tb] */
        float tb = 1e9f;
        if (dx != 0.0f)
            tb = fminf(tb, ((dx > 0 ? (float)N : 0.0f) - ox) / dx);
        if (dy != 0.0f)
            tb = fminf(tb, ((dy > 0 ? (float)N : 0.0f) - oy) / dy);
        const maxpyr_ray r = {ox,  oy,  oz,  dx, dy, dz, dx != 0.0f ? 1.0f / dx : INFINITY,
                              dy != 0.0f ? 1.0f / dy : INFINITY,
                              1e-4f / (fabsf(dx) + fabsf(dy) + 1e-20f), dx > 0.0f, dy > 0.0f,
                              n - 1};
        memset(tested, 0, sizeof tested);
        int l = n - 1, iters = 0;
        float t = 0.0f, last = -1.0f;
        while (t < tb) {
            ck_assert_int_lt(++iters, 100000);
            maxpyr_cell c = maxpyr_cell_at(&r, l, w[l], h[l], t, tb);
            ck_assert(c.te > t);
            float H = lv[l][c.cy * w[l] + c.cx];
            if (maxpyr_skip(&r, &c, H, &l, &t))
                continue;
            ck_assert_int_eq(l, 0);
            ck_assert(t >= last);
            last = t;
            tested[c.cy * N + c.cx] = 1;
            maxpyr_leave(&c, &l, &t);
        }
        for (int k = 1; k < 4000; k++) {
            float s = tb * (float)k / 4000.0f;
            float px = ox + dx * s, py = oy + dy * s, pz = oz + dz * s;
            int cx = (int)floorf(px), cy = (int)floorf(py);
            if (cx < 0 || cy < 0 || cx >= N || cy >= N)
                continue;
            /* a margin keeps samples on a cell edge out of the check */
            float fx = px - (float)cx, fy = py - (float)cy;
            if (fx < 1e-3f || fx > 1 - 1e-3f || fy < 1e-3f || fy > 1 - 1e-3f)
                continue;
            if (pz < lv[0][cy * N + cx] - 1e-3f)
                ck_assert_msg(tested[cy * N + cx], "ray %d: cell %d,%d below its bound not tested",
                              ray, cx, cy);
        }
    }
}
END_TEST

int main(void)
{
    Suite *s = suite_create("maxpyr");
    TCase *tc = tcase_create("core");
    tcase_add_test(tc, shapes);
    tcase_add_test(tc, alloc_levels);
    tcase_add_test(tc, reduce_bruteforce);
    tcase_add_test(tc, reduce_order_and_rows);
    tcase_add_test(tc, corners);
    tcase_add_test(tc, walk_is_conservative);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
