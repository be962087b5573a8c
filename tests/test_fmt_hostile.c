/* Suite: fmt_hostile — hostile input for every reader. For each shared
 * fixture (and each ENVI header): every truncation length, and thousands of
 * seeded random byte flips, must give a clean error or a valid result:
 * never a crash, a hang, or a read out of bounds. `make sanitize` runs this
 * under ASan+UBSan, where the bytes past each truncation are poisoned (a
 * 4 KiB window), so an over-read of the cut is caught exactly.
 *
 * Cost bounds (see next_cut): files up to 64 KiB are cut at every length;
 * larger ones at every length of their first and last 16 KiB plus 5000
 * evenly spread cuts (PNG: its first 1 KiB and 80 spread cuts, since
 * libpng inflates up to each cut). Flips: 2000 per fixture up to 64 KiB, 400 up to 1 MiB, 100 above
 * (one decode of a 2.9 MB DTED or HGT takes milliseconds); a tenth of that
 * under TSan. Every ENVI header is cut at every length and flipped 3000
 * times. */
#include <check.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "arena.h"
#include "fmt.h"
#include "fmt_raw.h"
#include "load.h"
#include "plat.h"
#include "testutil.h"

#if defined(__SANITIZE_ADDRESS__)
#define HAVE_ASAN 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define HAVE_ASAN 1
#endif
#endif
#ifdef HAVE_ASAN
#include <sanitizer/asan_interface.h>
#define POISON(p, n) ASAN_POISON_MEMORY_REGION(p, n)
#define UNPOISON(p, n) ASAN_UNPOISON_MEMORY_REGION(p, n)
#else
#define POISON(p, n) ((void)(p), (void)(n))
#define UNPOISON(p, n) ((void)(p), (void)(n))
#endif

static const char *const fixtures[] = {
    "dted/S37E174_volcano_l0.dt0",
    "dted/N49E005_luxembourg_voids_l0.dt0",
    "dted/S08W035_olinda_l0.dt0",
    "dted/N36W085_jacksboro_l1.dt1",
    "dted/N40W105_fractal_l1.dt1",
    "hgt/N36W085.hgt",
    "sgi/volcano_elev_gray8_gdal_rle.sgi",
    "sgi/volcano_elev_gray16_netpbm_rle.sgi",
    "sgi/volcano_color_rgb8_gdal_rle.rgb",
    "sgi/jacksboro_elev_gray8_im_verbatim.sgi",
    "sgi/jacksboro_elev_gray8_im_rle.sgi",
    "sgi/jacksboro_elev_gray16_im_verbatim.sgi",
    "sgi/jacksboro_color_rgb8_im_verbatim.rgb",
    "sgi/jacksboro_color_rgb8_im_rle.rgb",
    "sgi/jacksboro_color_rgb8_gdal_rle.rgb",
    "sgi/olinda_color_rgb16_im_verbatim.rgb",
    "sgi/olinda_elev_gray8_pillow_verbatim.sgi",
    "sgi/luxembourg_color_rgb8_pillow_verbatim.rgb",
    "png16/volcano_elev_u16_gdal.png",
    "png16/jacksboro_elev_u16_im.png",
    "png16/fractal_elev_u16_gdal.png",
    "raw/volcano_elev_61x87_s16le.raw",
    "raw/volcano_color_61x87_rgb_planar.raw",
    "raw/jacksboro_elev_403x344_s16le.raw",
    "raw/jacksboro_color_403x344_rgb_planar.raw",
    "raw/olinda_elev_111x111_f32le.raw",
    "raw/olinda_color_111x111_rgb_planar.raw",
    "raw/luxembourg_elev_95x90_s16le.raw",
    "raw/luxembourg_color_95x90_rgb_planar.raw",
};
#define NFIX (int)(sizeof fixtures / sizeof fixtures[0])

static arena A;
static void *amem;
static const size_t ASIZE = (size_t)1 << 30;

static void setup(void)
{
    amem = plat_mem_reserve(ASIZE);
    ck_assert_ptr_nonnull(amem);
    arena_init(&A, amem, ASIZE, "test");
}
static void teardown(void) { plat_mem_release(amem, ASIZE); }

typedef struct fixture {
    uint8_t *buf;
    size_t len;
    char name[512];
    int is_raw;
    fmt_raw_layout layout;
    fmt_kind kind;
} fixture;

static void open_fixture(int i, fixture *f)
{
    snprintf(f->name, sizeof f->name, "%s", test_data_path(fixtures[i]));
    f->buf = test_read_file(f->name, &f->len);
    ck_assert_msg(f->buf != NULL, "cannot read %s", f->name);
    f->is_raw = !strncmp(fixtures[i], "raw/", 4);
    if (f->is_raw) {
        char hdr[600];
        size_t hl;
        snprintf(hdr, sizeof hdr, "%s.hdr", f->name);
        uint8_t *h = test_read_file(hdr, &hl);
        ck_assert_ptr_nonnull(h);
        vf_err e;
        ck_assert_int_eq(fmt_raw_parse_envi((const char *)h, hl, &f->layout, &e), VF_OK);
        free(h);
    }
    f->kind = f->is_raw ? FMT_RAW : fmt_detect(f->buf, f->len);
}

/* One decode of buf[0..n); any status is fine, a crash or over-read is not.
 * A success must describe a consistent raster. Returns the status. */
static vf_status try_decode(const fixture *f, const uint8_t *buf, size_t n)
{
    arena_mark m = arena_get_mark(&A);
    load_result res;
    vf_err e;
    e.msg[0] = 0;
    vf_status st = load_mem(buf, n, f->name, f->is_raw ? &f->layout : NULL, &A, &res, &e);
    if (st == VF_OK && !res.is_volume) {
        ck_assert(res.r.width >= 1 && res.r.height >= 1);
        ck_assert(res.r.channels >= 1 && res.r.channels <= 4);
        /* touch every sample: a short decode would read garbage or fault */
        fmt_stats s;
        fmt_stats_compute(&res.r, &s);
        ck_assert_uint_eq(s.voids + s.valid,
                          (size_t)res.r.width * res.r.height * (size_t)res.r.channels);
    } else if (st != VF_OK) {
        ck_assert_msg(e.msg[0] != 0, "%s: status %d without a reason at %zu bytes", f->name,
                      (int)st, n);
    }
    arena_rewind(&A, m);
    return st;
}

/* Lengths to cut at: every one for files up to 64 KiB; above, every length
 * of the first and last 16 KiB (headers, tables, first and last records)
 * and 5000 evenly spread between (PNG: the first 1 KiB and 80 spread).
 * Returns the next length after n. */
static size_t next_cut(const fixture *f, size_t n)
{
    if (f->len <= 65536)
        return n + 1;
    int png = f->kind == FMT_PNG;
    size_t head = png ? 1024 : 16384, tail = png ? 0 : 16384, spread = png ? 80 : 5000;
    if (n < head || n + tail >= f->len)
        return n + 1;
    size_t next = n + (f->len - head - tail) / spread + 1;
    return next + tail > f->len ? f->len - tail : next;
}

static void truncations(const fixture *f)
{
    size_t ok = 0, tried = 0;
    for (size_t n = 0; n < f->len; n = next_cut(f, n)) {
        size_t win = f->len - n < 4096 ? f->len - n : 4096;
        POISON(f->buf + n, win);
        vf_status st = try_decode(f, f->buf, n);
        UNPOISON(f->buf + n, win);
        ok += st == VF_OK;
        tried++;
    }
    /* exact formats accept no truncation of their data */
    if (f->kind == FMT_DTED || f->kind == FMT_HGT || f->kind == FMT_RAW)
        ck_assert_msg(ok == 0, "%s: %zu truncations accepted", f->name, ok);
    ck_assert(tried > 0);
    ck_assert_int_eq(try_decode(f, f->buf, f->len), VF_OK);
}

static void flips(const fixture *f, int count, uint64_t seed)
{
    for (int t = 0; t < count; t++) {
        size_t pos[4];
        uint8_t old[4];
        int nf = 1 + (int)(test_rand(&seed) % 4);
        for (int k = 0; k < nf; k++) {
            uint64_t r = test_rand(&seed);
            size_t span = (r & 1) && f->len > 4096 ? 4096 : f->len;
            pos[k] = (size_t)((r >> 1) % span);
            old[k] = f->buf[pos[k]];
            uint64_t x = test_rand(&seed);
            f->buf[pos[k]] = (x & 3) == 0 ? (uint8_t)(old[k] ^ (1u << (x >> 2 & 7)))
                             : (x & 3) == 1 ? 0xFF
                             : (x & 3) == 2 ? 0x00
                                            : (uint8_t)(x >> 8);
        }
        try_decode(f, f->buf, f->len);
        for (int k = nf - 1; k >= 0; k--)
            f->buf[pos[k]] = old[k];
    }
}

START_TEST(every_truncation)
{
    fixture f;
    open_fixture(_i, &f);
    uint64_t t0 = plat_now_ns();
    truncations(&f);
    if (getenv("VF_TIMING"))
        fprintf(stderr, "trunc %s %.2fs\n", fixtures[_i], (double)(plat_now_ns() - t0) * 1e-9);
    free(f.buf);
}
END_TEST

START_TEST(seeded_byte_flips)
{
    fixture f;
    open_fixture(_i, &f);
    int count = f.len <= 65536 ? 2000 : f.len <= (1 << 20) ? 400 : 100;
    if (test_under_tsan())
        count /= 10;
    uint64_t t0 = plat_now_ns();
    flips(&f, count, 0x5eed0000u + (uint64_t)_i);
    if (getenv("VF_TIMING"))
        fprintf(stderr, "flips %s %.2fs\n", fixtures[_i], (double)(plat_now_ns() - t0) * 1e-9);
    ck_assert_int_eq(try_decode(&f, f.buf, f.len), VF_OK); /* restored exactly */
    free(f.buf);
}
END_TEST

START_TEST(envi_headers_truncated_and_flipped)
{
    for (int i = 0; i < NFIX; i++) {
        if (strncmp(fixtures[i], "raw/", 4))
            continue;
        char hdr[600];
        size_t hl;
        snprintf(hdr, sizeof hdr, "%s.hdr", test_data_path(fixtures[i]));
        uint8_t *h = test_read_file(hdr, &hl);
        ck_assert_ptr_nonnull(h);
        fmt_raw_layout l;
        vf_err e;
        for (size_t n = 0; n < hl; n++) {
            POISON(h + n, hl - n);
            vf_status st = fmt_raw_parse_envi((const char *)h, n, &l, &e);
            UNPOISON(h + n, hl - n);
            if (st)
                ck_assert(e.msg[0] != 0);
        }
        uint64_t seed = (uint64_t)i;
        for (int t = 0; t < 3000; t++) {
            size_t p = (size_t)(test_rand(&seed) % hl);
            uint8_t o = h[p];
            h[p] = (uint8_t)test_rand(&seed);
            if (fmt_raw_parse_envi((const char *)h, hl, &l, &e) == VF_OK) {
                ck_assert(l.width >= 1 && l.height >= 1 && l.bands >= 1 && l.bands <= 4);
                ck_assert(fmt_raw_type_size(l.type) > 0);
            }
            h[p] = o;
        }
        free(h);
    }
}
END_TEST

int main(void)
{
    Suite *s = suite_create("fmt_hostile");
    TCase *tc = tcase_create("hostile");
    tcase_add_checked_fixture(tc, setup, teardown);
    tcase_set_timeout(tc, 300);
    tcase_add_loop_test(tc, every_truncation, 0, NFIX);
    tcase_add_loop_test(tc, seeded_byte_flips, 0, NFIX);
    tcase_add_test(tc, envi_headers_truncated_and_flipped);
    suite_add_tcase(s, tc);
    SRunner *sr = srunner_create(s);
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
