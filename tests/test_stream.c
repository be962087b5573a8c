/* Suite: stream — scheduler decisions on scripted cameras over a generated
 * pack, with inline (deterministic) loads: which tiles, in which order,
 * what is evicted, the coarser fallback, look-ahead, culling, and a
 * fault-injected read that keeps the view at the coarser level. */
#include <check.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "pack.h"
#include "packer.h"
#include "stream.h"
#include "testutil.h"

#define MEM (192u << 20)
static unsigned char *mem;
static arena a;
static pack_info pi;
static pack_entry *ix;
static packer_mem pk;

static void synth(void *user, const pack_info *p, unsigned l, uint32_t tx, uint32_t ty, float *h,
                  uint8_t *rgb)
{
    (void)user;
    uint32_t T = p->tile;
    for (uint32_t r = 0; r < T; r++)
        for (uint32_t c = 0; c < T; c++) {
            uint64_t js = (uint64_t)ty * T + (T - 1 - r), i = (uint64_t)tx * T + c;
            size_t o = (size_t)r * T + c;
            double x = ((double)i + 0.5) * (1 << l), y = ((double)js + 0.5) * (1 << l);
            h[o] = js >= p->lh[l] || i >= p->lw[l]
                       ? NAN
                       : (float)(200 + 60 * sin(x * 0.03) * cos(y * 0.021));
            rgb[3 * o] = 90;
            rgb[3 * o + 1] = (uint8_t)(100 + l * 20);
            rgb[3 * o + 2] = 60;
        }
}

/* 512 x 512 posts of 10 m, tiles of 32: levels 16x16, 8x8, 4x4, 2x2, 1x1 */
static void setup(void)
{
    mem = malloc(MEM);
    arena_init(&a, mem, MEM, "t");
    vf_err e;
    ck_assert_int_eq(pack_plan(&pi, 512, 512, 32, 1, 10, 10, &e), VF_OK);
    pk.size = pi.file_bytes;
    pk.buf = arena_push(&a, pk.size, 64);
    ck_assert_int_eq(packer_build(&pi, synth, NULL, packer_mem_write, &pk, &a, 0, &e), VF_OK);
    ck_assert_int_eq(pack_read_header(pk.buf, pk.size, pk.size, &pi, &e), VF_OK);
    ix = arena_push_array(&a, pi.tile_count, sizeof *ix, 64);
    ck_assert_int_eq(pack_read_index(&pi, pk.buf + pi.index_offset, pk.size - pi.index_offset, ix,
                                     &e),
                     VF_OK);
}

static void teardown(void) { free(mem); }

static int fail_tile = -1; /* tile id whose read fails */
static int short_tile = -1;
static vf_status rd(void *user, uint64_t off, void *buf, size_t len, vf_err *e)
{
    (void)user;
    if (fail_tile >= 0 && off == ix[fail_tile].offset)
        return err_set(e, VF_ERR_IO, "injected read failure");
    if (short_tile >= 0 && off == ix[short_tile].offset)
        len /= 2; /* returns short: the decoder must see the damage */
    return packer_mem_read(&pk, off, buf, len, e);
}

static stream *make(uint32_t slots, double lookahead)
{
    stream_desc d = {.pi = &pi, .index = ix, .read = rd, .slots = slots, .loaders = 0,
                     .max_requests = 512, .lookahead_s = lookahead};
    stream *s;
    vf_err e;
    ck_assert_int_eq(stream_create(&a, &d, &s, &e), VF_OK);
    ck_assert_int_eq(stream_prime(s, &e), VF_OK);
    return s;
}

static stream_view view_at(double x, double y, double z, double yaw, double pitch)
{
    stream_view v = {.w = 320, .h = 180};
    vf_err e;
    double eye[3] = {x, y, z};
    if (camera_from_angles(&v.cam, eye, yaw, pitch, 0, 60, &e) != VF_OK)
        abort(); /* not ck_assert: used inside allocation-counted loops */
    return v;
}

static unsigned key_level(uint64_t k) { return (unsigned)(k >> 48); }

START_TEST(first_frame_falls_back_then_refines)
{
    stream *s = make(64, -1);
    arena_mark m = arena_get_mark(&a);
    stream_view v = view_at(2560, -800, 1200, 0, -25); /* south of the terrain, looking north */
    scene sc;
    stream_stats st;
    vf_err e;
    ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
    /* only the primed coarsest tile is resident: it stands in for the view */
    ck_assert_uint_eq(st.drawn, 1);
    ck_assert_uint_eq(st.fallback, 1);
    ck_assert_uint_gt(st.needed, 4);
    uint64_t req[64];
    uint32_t nr = stream_last_requests(s, req, 64);
    ck_assert_uint_eq(nr, st.needed);
    /* nearest first: the first request is a level-0 tile on the south row */
    ck_assert_uint_eq(key_level(req[0]), 0);
    ck_assert_uint_eq(req[0] & 0xffffff, 0); /* ty = 0 */
    /* requested levels never get finer with distance: the last is coarse */
    ck_assert_uint_ge(key_level(req[nr - 1]), key_level(req[0]));
    stream_end_frame(s);
    ck_assert_uint_eq(stream_service(s, 1000), nr);
    arena_rewind(&a, m);
    ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
    ck_assert_uint_eq(st.fallback, 0);
    ck_assert_uint_eq(st.missing, 0);
    ck_assert_uint_eq(st.drawn, st.needed);
    ck_assert_uint_eq(st.requested, 0); /* steady: nothing new to load */
    ck_assert_int_eq(sc.count, (int)st.drawn);
    /* instances sit where their tiles are */
    for (int i = 0; i < sc.count; i++) {
        ck_assert(sc.inst[i].lo[0] >= -1e-6 && sc.inst[i].hi[0] <= 5120 + 1e-6);
        ck_assert(sc.inst[i].lo[2] >= 100 && sc.inst[i].hi[2] <= 300);
    }
    stream_end_frame(s);
    arena_rewind(&a, m);
    stream_destroy(s);
}
END_TEST

START_TEST(culls_what_is_not_in_view)
{
    stream *s = make(64, -1);
    stream_view v = view_at(2560, -800, 1200, 180, 0); /* looking south, away */
    scene sc;
    stream_stats st;
    vf_err e;
    arena_mark m = arena_get_mark(&a);
    ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
    ck_assert_uint_eq(st.needed, 0);
    ck_assert_uint_eq(st.requested, 0);
    stream_end_frame(s);
    arena_rewind(&a, m);
    stream_destroy(s);
}
END_TEST

START_TEST(evicts_least_recent_along_a_path)
{
    /* a ring far smaller than the pack: flying north evicts the south */
    stream *s = make(24, -1);
    scene sc;
    stream_stats st;
    vf_err e;
    arena fr;
    ck_assert_int_eq(arena_sub(&a, &fr, 64 * sizeof(scene_inst) + 4096, "frame", &e), VF_OK);
    uint64_t allocs = test_alloc_count();
    size_t high = a.high;
    uint32_t total_evicted = 0;
    int bad_status = 0, evicted_drawn = 0, evicted_top = 0;
    /* no ck_assert inside the measured loop: Check allocates per assertion */
    for (int f = 0; f < 40; f++) {
        stream_view v = view_at(2560, 200 + f * 120.0, 400, 0, -30);
        arena_rewind(&fr, 0);
        bad_status |= stream_begin_frame(s, &v, &fr, &sc, &st, &e) != VF_OK;
        uint64_t drawn[64], ev[64];
        uint32_t nd = stream_last_drawn(s, drawn, 64);
        uint32_t ne = stream_last_evicted(s, ev, 64);
        total_evicted += ne;
        /* nothing drawn this frame was evicted by this frame's claims */
        for (uint32_t i = 0; i < ne && i < 64; i++)
            for (uint32_t j = 0; j < nd && j < 64; j++)
                evicted_drawn |= ev[i] == drawn[j];
        /* the coarsest level is never evicted */
        for (uint32_t i = 0; i < ne && i < 64; i++)
            evicted_top |= key_level(ev[i]) == pi.levels - 1;
        stream_end_frame(s);
        stream_service(s, 64);
    }
    uint64_t allocs_after = test_alloc_count();
    ck_assert_int_eq(bad_status, 0);
    ck_assert_int_eq(evicted_drawn, 0);
    ck_assert_int_eq(evicted_top, 0);
    ck_assert_uint_eq(allocs_after, allocs);
    ck_assert_uint_gt(total_evicted, 0);
    ck_assert_uint_eq(a.high, high); /* fixed memory: nothing pushed while flying */
    stream_destroy(s);
}
END_TEST

START_TEST(look_ahead_requests_follow_velocity)
{
    stream *s = make(200, 2.0);
    stream_view v = view_at(2560, 300, 400, 0, -30);
    v.vel[1] = 800; /* 1.6 km north in 2 s */
    scene sc;
    stream_stats st;
    vf_err e;
    arena_mark m = arena_get_mark(&a);
    ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
    uint64_t req[256];
    uint32_t nr = stream_last_requests(s, req, 256);
    ck_assert_uint_gt(nr, st.needed); /* look-ahead tiles come after the view's */
    stream_end_frame(s);
    arena_rewind(&a, m);
    stream_destroy(s);
    /* without look-ahead: exactly the view's tiles */
    s = make(200, -1);
    ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
    ck_assert_uint_eq(stream_last_requests(s, req, 256), st.needed);
    stream_end_frame(s);
    arena_rewind(&a, m);
    stream_destroy(s);
}
END_TEST

START_TEST(failed_or_short_reads_keep_the_coarser_level)
{
    stream *s = make(64, -1);
    stream_view v = view_at(2560, -800, 1200, 0, -25);
    scene sc;
    stream_stats st;
    vf_err e;
    arena_mark m = arena_get_mark(&a);
    fail_tile = (int)pack_tile_id(&pi, 0, 8, 0);
    short_tile = (int)pack_tile_id(&pi, 0, 7, 0);
    for (int f = 0; f < 4; f++) {
        ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
        stream_end_frame(s);
        stream_service(s, 1000);
        arena_rewind(&a, m);
    }
    ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
    ck_assert_uint_eq(st.load_errors, 2); /* each failed once, and is not retried */
    ck_assert_uint_ge(st.fallback, 1);    /* their parent stands in */
    ck_assert(strstr(st.last_error, "tile 0/") != NULL);
    ck_assert_uint_eq(st.requested, 0);
    ck_assert_uint_gt(st.drawn, 0);
    stream_end_frame(s);
    arena_rewind(&a, m);
    fail_tile = short_tile = -1;
    stream_destroy(s);
}
END_TEST

START_TEST(threaded_loaders_publish)
{
    stream_desc d = {.pi = &pi, .index = ix, .read = rd, .slots = 128, .loaders = 2,
                     .lookahead_s = -1};
    stream *s;
    vf_err e;
    ck_assert_int_eq(stream_create(&a, &d, &s, &e), VF_OK);
    ck_assert_int_eq(stream_prime(s, &e), VF_OK);
    stream_view v = view_at(2560, -800, 1200, 0, -25);
    scene sc;
    stream_stats st;
    arena_mark m = arena_get_mark(&a);
    for (int f = 0; f < 20; f++) {
        ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
        stream_end_frame(s);
        arena_rewind(&a, m);
        stream_drain(s);
    }
    ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
    ck_assert_uint_eq(st.missing, 0);
    ck_assert_uint_eq(st.drawn, st.needed);
    stream_end_frame(s);
    arena_rewind(&a, m);
    stream_destroy(s);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("stream");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 120);
    tcase_add_checked_fixture(tc, setup, teardown);
    tcase_add_test(tc, first_frame_falls_back_then_refines);
    tcase_add_test(tc, culls_what_is_not_in_view);
    tcase_add_test(tc, evicts_least_recent_along_a_path);
    tcase_add_test(tc, look_ahead_requests_follow_velocity);
    tcase_add_test(tc, failed_or_short_reads_keep_the_coarser_level);
    tcase_add_test(tc, threaded_loaders_publish);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
