/* Suite: stream — scheduler decisions on scripted cameras over a generated
 * pack, with inline (deterministic) loads: which tiles, in which order,
 * what is evicted, the coarser fallback, look-ahead, culling, and a
 * fault-injected read that keeps the view at the coarser level. */
#include <check.h>
#include <math.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "pack.h"
#include "packer.h"
#include "plat.h"
#include "render_sweep.h"
#include "stream.h"
#include "testutil.h"
#include "vtm.h"
#include "fly_rig.h"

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
    uint32_t S = p->side;
    for (uint32_t r = 0; r < S; r++)
        for (uint32_t c = 0; c < S; c++) {
            int64_t i, js;
            int in = pack_rec_post(p, l, tx, ty, r, c, &i, &js);
            size_t o = (size_t)r * S + c;
            double x = ((double)i + 0.5) * (1 << l), y = ((double)js + 0.5) * (1 << l);
            h[o] = !in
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
    ck_assert_int_eq(pack_plan(&pi, 512, 512, 32, 1, 10, 10, PACK_DEFAULT_SIGMA, &e), VF_OK);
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
    vf_status ps = stream_prime(s, &e);
    ck_assert_msg(ps == VF_OK, "prime: %s", e.msg);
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


START_TEST(first_frame_falls_back_then_refines)
{
    stream *s = make(128, -1);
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
    ck_assert_uint_eq(st.fallback_depth, pi.levels - 1); /* the top stands in for level 0 */
    uint64_t req[128];
    uint32_t nr = stream_last_requests(s, req, 128);
    /* the wanted tiles and the intermediate levels above them, each once */
    ck_assert_uint_gt(st.ancestors, 0);
    ck_assert_uint_eq(nr, st.needed + st.ancestors);
    for (uint32_t i = 0; i < nr; i++)
        for (uint32_t j = i + 1; j < nr; j++)
            ck_assert(req[i] != req[j]);
    /* the fallback chain first (coarsest level first): levels 3, 2, 1
     * come before the first level-0 tile, which is on the south row */
    ck_assert_uint_eq(tile_key_level(req[0]), pi.levels - 2);
    ck_assert_uint_eq(req[0] & 0xffffff, 0); /* ty = 0 */
    uint32_t first0 = 0;
    while (first0 < nr && tile_key_level(req[first0]) != 0)
        first0++;
    ck_assert_uint_lt(first0, nr);
    ck_assert_uint_eq(req[first0] & 0xffffff, 0);
    for (unsigned l = 1; l + 1 < pi.levels; l++) {
        int seen = 0;
        for (uint32_t i = 0; i < first0; i++)
            seen |= tile_key_level(req[i]) == l;
        ck_assert_msg(seen, "level %u is not requested before the first level-0 tile", l);
    }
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
        /* heights 140..260 m; the splat reaches a few of the level's voxels
         * past them, dz * 2^l high (the level from the tile's width: no
         * tile of this 512^2 grid is cut) */
        double wl = (sc.inst[i].hi[0] - sc.inst[i].lo[0]) / (pi.tile * pi.spacing_x);
        double mz = (pi.apron + 1) * pi.dz * wl;
        ck_assert(sc.inst[i].lo[2] >= 140 - mz && sc.inst[i].hi[2] <= 260 + mz);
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
            evicted_top |= tile_key_level(ev[i]) == pi.levels - 1;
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
    ck_assert_uint_gt(nr, st.needed + st.ancestors); /* look-ahead tiles come after the view's */
    stream_end_frame(s);
    arena_rewind(&a, m);
    stream_destroy(s);
    /* without look-ahead: exactly the view's tiles */
    s = make(200, -1);
    ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
    ck_assert_uint_eq(stream_last_requests(s, req, 256), st.needed + st.ancestors);
    stream_end_frame(s);
    stream_destroy(s); /* before the rewind: this stream lives above m */
    arena_rewind(&a, m);
}
END_TEST

START_TEST(failed_or_short_reads_keep_the_coarser_level)
{
    stream *s = make(128, -1); /* the view: ~50 wanted tiles + their fallback chain */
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
    /* normal priority: what is tested is the publishing, and a background
     * loader on a busy host (CI) can take minutes to drain */
    stream_desc d = {.pi = &pi, .index = ix, .read = rd, .slots = 128, .loaders = 2,
                     .loader_priority = 1, .lookahead_s = -1};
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

static uint64_t loads_of(stream *s)
{
    stream_stats st;
    stream_counts(s, &st);
    return st.loads;
}

/* The loader gate: while a frame renders (closed) a threaded load stops
 * at its next phase boundary, so no tile can finish however long the frame
 * takes; each opening lets a loader start one phase, so frames back to back
 * with no slack still load; with the gate off, loads finish through a
 * closed frame. */
START_TEST(loader_gate_holds_loads_during_frames)
{
    for (int gate = 0; gate >= -1; gate--) {
        stream_desc d = {.pi = &pi, .index = ix, .read = rd, .slots = 128, .loaders = 1,
                         .lookahead_s = -1, .loader_gate = gate};
        stream *s;
        vf_err e;
        ck_assert_int_eq(stream_create(&a, &d, &s, &e), VF_OK);
        ck_assert_int_eq(stream_prime(s, &e), VF_OK);
        uint64_t primed = loads_of(s);
        stream_view v = view_at(2560, -800, 1200, 0, -25);
        scene sc;
        stream_stats st;
        arena_mark m = arena_get_mark(&a);
        stream_frame_gate(s, 1);
        ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
        ck_assert_uint_gt(st.requested, 0);
        stream_end_frame(s);
        arena_rewind(&a, m);
        uint64_t got = primed;
        if (gate == 0) {
            plat_sleep_until(plat_now_ns() + 200000000u); /* a long frame: nothing may finish */
            ck_assert_uint_eq(loads_of(s), primed);
            /* frames back to back: the gate is open for no time at all */
            uint64_t until = test_hang_deadline();
            while (got == primed && plat_now_ns() < until) {
                stream_frame_gate(s, 0);
                stream_frame_gate(s, 1);
                got = loads_of(s);
            }
            ck_assert_msg(got > primed, "no load finished over back-to-back frames");
        } else {
            uint64_t until = test_hang_deadline();
            while (got == primed && plat_now_ns() < until) {
                plat_sleep_until(plat_now_ns() + 10000000u);
                got = loads_of(s);
            }
            ck_assert_msg(got > primed, "gate off: no load finished in a closed frame");
        }
        stream_frame_gate(s, 0);
        stream_drain(s);
        stream_destroy(s);
    }
}
END_TEST

/* What each loader thread adds to the stream's fixed memory: its record
 * buffer, the decoded posts, the voxelizer's scratch and a tile's column
 * tables; the voxels stage in the slot itself, so a small arena (a pack 50x
 * larger) keeps its slots. */
START_TEST(loader_memory_is_bounded)
{
    stream_desc d = {.pi = &pi, .index = ix, .read = rd, .slots = 64, .loaders = 1};
    size_t one = stream_fixed_bytes(&d);
    d.loaders = 2;
    size_t two = stream_fixed_bytes(&d);
    size_t side2 = (size_t)pi.side * pi.side, tile2 = (size_t)pi.tile * pi.tile;
    /* + 16 KB for the loader's own state (its job, vtm's band table) */
    size_t bound = pi.record_bytes + side2 * 7 + stream_model_scratch_bytes(&pi) + tile2 * 14 +
                   16384;
    ck_assert_uint_gt(pi.max_volume_bytes, 16384); /* a voxel staging would not fit in it */
    ck_assert_uint_gt(two, one);
    ck_assert_uint_le(two - one, bound);
}
END_TEST

/* Loader threads wait at the gate before every chunk of a load, so a frame
 * that closes it mid-load shares its cores with the chunk the loader is in,
 * and no more, once the loader has spent its allowance of
 * STREAM_GATE_CHUNKS for the opening; each opening grants it afresh, even
 * when the gate closes again at once (frames back to back).
 *
 * While the gate is open a loader runs freely, and the test thread can be
 * preempted between an opening and the next closing (the loader it woke
 * takes its core; 28 ms, 58 chunks, seen beside busy loops), so every bound
 * counts from the chunks seen once the gate is closed again: after an
 * opening at most STREAM_GATE_CHUNKS start in all, and at least that many
 * (there is work left). */
static void wait_chunks(stream *s, uint64_t n)
{
    uint64_t until = test_hang_deadline();
    while (stream_chunks_run(s) < n && plat_now_ns() < until)
        plat_sleep_until(plat_now_ns() + 100000u);
}

/* Opens and at once closes the gate (a frame's end and the next frame's
 * start), then checks that its allowance, and no more, runs: between
 * `before` + STREAM_GATE_CHUNKS and the chunks seen at the closing +
 * STREAM_GATE_CHUNKS (a chunk that passed the gate while it was open but
 * was not counted yet is one of the opening's). Returns the chunks after. */
static uint64_t one_opening(stream *s, uint64_t before)
{
    stream_frame_gate(s, 0);
    stream_frame_gate(s, 1);
    uint64_t at_close = stream_chunks_run(s);
    wait_chunks(s, before + STREAM_GATE_CHUNKS);
    plat_sleep_until(plat_now_ns() + 100000000u);
    uint64_t now = stream_chunks_run(s);
    ck_assert_uint_ge(now, before + STREAM_GATE_CHUNKS);
    ck_assert_msg(now <= at_close + STREAM_GATE_CHUNKS,
                  "%llu chunks after an opening closed at %llu (at most %d)",
                  (unsigned long long)(now - before), (unsigned long long)(at_close - before),
                  STREAM_GATE_CHUNKS);
    return now;
}

START_TEST(closed_gate_stops_loaders_within_a_chunk)
{
    stream_desc d = {.pi = &pi, .index = ix, .read = rd, .slots = 128, .loaders = 1,
                     .loader_priority = 1, .max_requests = 512, .lookahead_s = -1,
                     .slice_rows = 4};
    stream *s;
    vf_err e;
    ck_assert_int_eq(stream_create(&a, &d, &s, &e), VF_OK);
    ck_assert_int_eq(stream_prime(s, &e), VF_OK);
    uint64_t primed = loads_of(s), c0 = stream_chunks_run(s);
    ck_assert_uint_gt(c0, 0); /* the prime's loads ran in chunks too */
    /* an opening while idle, then a frame: its requests wait for its end */
    stream_frame_gate(s, 0);
    stream_frame_gate(s, 1);
    stream_view v = view_at(2560, -800, 1200, 0, -25);
    scene sc;
    stream_stats st;
    arena_mark m = arena_get_mark(&a);
    ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
    stream_end_frame(s);
    arena_rewind(&a, m);
    ck_assert_uint_gt(st.requested, 8);
    plat_sleep_until(plat_now_ns() + 200000000u);
    ck_assert_msg(stream_chunks_run(s) == c0, "%llu chunks started in a closed frame (0)",
                  (unsigned long long)(stream_chunks_run(s) - c0));
    /* frames back to back: each opening lets exactly its allowance run */
    uint64_t after = one_opening(s, c0);
    after = one_opening(s, after);
    /* a long open gate, closed mid-load: the chunk in flight at most (loads
     * of 8 bands take ~27 chunks, so the view's are still running unless the
     * openings above were stretched by a preemption) */
    stream_frame_gate(s, 0);
    wait_chunks(s, after + STREAM_GATE_CHUNKS + 2);
    stream_frame_gate(s, 1);
    uint64_t at = stream_chunks_run(s);
    plat_sleep_until(plat_now_ns() + 200000000u);
    after = stream_chunks_run(s);
    ck_assert_msg(after - at <= 1, "%llu chunks started in a closed frame (at most 1)",
                  (unsigned long long)(after - at));
    if (loads_of(s) - primed == st.requested)
        fprintf(stderr, "closed_gate_stops_loaders_within_a_chunk: every load ended before "
                        "the gate closed mid-load (a preempted test thread)\n");
    stream_frame_gate(s, 0);
    stream_drain(s);
    ck_assert_uint_eq(loads_of(s) - primed, st.requested);
    stream_destroy(s);
}
END_TEST

/* The untiled level l (every record's own posts, decoded) voxelized as one
 * vtm tile with the stream's parameters, into a. */
static void untiled_level(unsigned l, raster *er, raster *cr, vtm_plan *plan, volume *v)
{
    uint32_t W = pi.lw[l], H = pi.lh[l], T = pi.tile, S = pi.side;
    float *gh = arena_push_array(&a, (size_t)W * H, sizeof(float), 64);
    float *gc = arena_push_array(&a, (size_t)W * H * 3, sizeof(float), 64);
    float *h = arena_push_array(&a, (size_t)S * S, sizeof(float), 64);
    uint8_t *rgb = arena_push_array(&a, (size_t)S * S, 3, 64);
    ck_assert(gh && gc && h && rgb);
    vf_err e;
    for (uint32_t ty = 0; ty < pi.ty[l]; ty++)
        for (uint32_t tx = 0; tx < pi.tx[l]; tx++) {
            const pack_entry *en = &ix[pack_tile_id(&pi, l, tx, ty)];
            ck_assert_int_eq(pack_decode_tile(&pi, en, pk.buf + en->offset, en->bytes, h, rgb, &e),
                             VF_OK);
            for (uint32_t r = 0; r < S; r++)
                for (uint32_t c = 0; c < S; c++) {
                    int64_t i, js;
                    if (!pack_rec_post(&pi, l, tx, ty, r, c, &i, &js) || i < (int64_t)(tx * T) ||
                        i >= (int64_t)(tx * T + T) || js < (int64_t)(ty * T) ||
                        js >= (int64_t)(ty * T + T))
                        continue; /* only the tile's own posts */
                    size_t o = (size_t)(H - 1 - js) * W + (size_t)i, q = (size_t)r * S + c;
                    gh[o] = h[q];
                    for (int k = 0; k < 3; k++)
                        gc[o * 3 + (size_t)k] = rgb[q * 3 + (size_t)k];
                }
        }
    *er = (raster){.width = (int)W, .height = (int)H, .channels = 1, .type = VF_TYPE_F32,
                   .data = gh};
    *cr = (raster){.width = (int)W, .height = (int)H, .channels = 3, .type = VF_TYPE_U8,
                   .data = gc};
    vtm_params prm;
    stream_tile_params(&pi, l, &prm);
    ck_assert_double_eq(prm.splat_sigma, 1.0); /* the splat is on for streamed tiles */
    vtm_tile t;
    ck_assert_int_eq(vtm_plan_init(plan, er, cr, &prm, &e), VF_OK);
    ck_assert_int_eq(vtm_tile_measure(plan, 0, 0, &a, NULL, &t, &e), VF_OK);
    ck_assert_int_eq(vtm_voxelize_tile(plan, &t, &a, NULL, v, &e), VF_OK);
}

START_TEST(fallback_is_the_nearest_resident_ancestor)
{
    /* a scripted view refined one load per frame: the first claims are the
     * intermediate levels (coarse first), so the stand-ins get finer level
     * by level (depth 4 -> 3 -> 2 -> 1 -> 0) instead of the top level
     * standing in until every level-0 tile has arrived */
    stream_desc d = {.pi = &pi, .index = ix, .read = rd, .slots = 300, .loaders = 0,
                     .max_requests = 1, .lookahead_s = -1};
    stream *s;
    vf_err e;
    ck_assert_int_eq(stream_create(&a, &d, &s, &e), VF_OK);
    ck_assert_int_eq(stream_prime(s, &e), VF_OK);
    stream_view v = view_at(2500, -300, 500, 0, -20);
    scene sc;
    stream_stats st;
    arena_mark m = arena_get_mark(&a);
    uint64_t drawn[512], req[4];
    uint32_t prev_depth = 99, top_last = 0, frames = 0, wanted = 0;
    int depth_seen[8] = {0};
    for (uint32_t f = 0; f < 400; f++) {
        ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
        if (f == 0) {
            ck_assert_uint_eq(st.fallback_depth, pi.levels - 1);
            ck_assert_uint_eq(stream_last_requests(s, req, 4), 1);
            ck_assert_uint_eq(tile_key_level(req[0]), pi.levels - 2); /* an intermediate level first */
            wanted = st.needed;
        }
        ck_assert_uint_le(st.fallback_depth, prev_depth); /* never coarser than the last frame */
        prev_depth = st.fallback_depth;
        depth_seen[st.fallback_depth < 8 ? st.fallback_depth : 7] = 1;
        uint32_t nd = stream_last_drawn(s, drawn, 512);
        for (uint32_t i = 0; i < nd && i < 512; i++)
            if (tile_key_level(drawn[i]) == pi.levels - 1)
                top_last = f;
        frames = f;
        stream_end_frame(s);
        if (st.fallback == 0 && st.missing == 0)
            break;
        ck_assert_uint_eq(stream_service(s, 8), 1);
        arena_rewind(&a, m);
    }
    ck_assert_uint_eq(st.fallback, 0);
    ck_assert_uint_eq(st.drawn, st.needed);
    for (unsigned l = 1; l < pi.levels; l++)
        ck_assert_msg(depth_seen[l], "no frame fell back exactly %u level(s)", l);
    /* the top level stops standing in after the few level-3 tiles in view */
    ck_assert_uint_le(top_last, 4);
    ck_assert_uint_lt(top_last * 10, frames);
    ck_assert_uint_gt(frames, wanted / 2);
    arena_rewind(&a, m);
    stream_destroy(s);
}
END_TEST

START_TEST(streamed_tile_voxels_equal_the_untiled_level)
{
    /* corner, edge and interior tiles at levels 0 and 1 */
    static const uint32_t cases[][3] = {{0, 0, 0}, {0, 7, 5}, {0, 15, 9}, {0, 6, 15},
                                        {1, 3, 4}, {1, 0, 7}, {2, 1, 2}};
    arena_mark m0 = arena_get_mark(&a);
    unsigned cur = 99;
    raster er, cr;
    vtm_plan plan;
    volume ref = {0};
    uint32_t S = pi.side, T = pi.tile;
    float *h = arena_push_array(&a, (size_t)S * S, sizeof(float), 64);
    uint8_t *rgb = arena_push_array(&a, (size_t)S * S, 3, 64);
    arena scratch, slot;
    vf_err e;
    ck_assert_int_eq(arena_sub(&a, &scratch, stream_model_scratch_bytes(&pi), "scratch", &e),
                     VF_OK);
    ck_assert_int_eq(arena_sub(&a, &slot, stream_slot_bytes(&pi, 0), "slot", &e), VF_OK);
    arena_mark m1 = arena_get_mark(&a);
    for (size_t n = 0; n < sizeof cases / sizeof cases[0]; n++) {
        unsigned l = cases[n][0];
        uint32_t tx = cases[n][1], ty = cases[n][2];
        if (l != cur) {
            arena_rewind(&a, m1);
            untiled_level(l, &er, &cr, &plan, &ref);
            cur = l;
        }
        const pack_entry *en = &ix[pack_tile_id(&pi, l, tx, ty)];
        ck_assert_int_eq(pack_decode_tile(&pi, en, pk.buf + en->offset, en->bytes, h, rgb, &e),
                         VF_OK);
        arena_rewind(&slot, 0);
        volume v;
        scene_inst inst;
        size_t bytes = 0;
        vf_status st = stream_model_tile(&pi, l, tx, ty, h, rgb, &scratch, &slot, &v, &inst,
                                         &bytes, NULL, &e);
        ck_assert_msg(st == VF_OK, "%s", e.msg);
        arena_rewind(&scratch, 0);
        ck_assert_uint_le(bytes, pi.max_volume_bytes); /* the header sizes slots exactly */
        /* placed on the untiled lattice */
        ck_assert_double_eq_tol(v.origin[0], ref.origin[0] + (double)tx * T * ref.spacing[0],
                                1e-6);
        ck_assert_double_eq_tol(v.origin[1], ref.origin[1] + (double)ty * T * ref.spacing[1],
                                1e-6);
        double dz = ref.spacing[2];
        int kv = (int)lround(v.origin[2] / dz), kr = (int)lround(ref.origin[2] / dz);
        ck_assert_double_eq_tol(v.origin[2], kv * dz, 1e-6);
        long diffs = 0, solid = 0, partial = 0;
        for (int j = 0; j < v.ny; j++)
            for (int i = 0; i < v.nx; i++) {
                int I = (int)(tx * T) + i, J = (int)(ty * T) + j;
                int top = kv + v.nz + 2, bot = kv - 3;
                for (int kg = bot; kg < top; kg++) {
                    uint32_t a1 = volume_get(&v, i, j, kg - kv);
                    uint32_t a2 = volume_get(&ref, I, J, kg - kr);
                    diffs += a1 != a2;
                    unsigned d = vox_density(a1);
                    solid += d == 255;
                    partial += d > 0 && d < 255;
                }
            }
        ck_assert_msg(diffs == 0, "tile %u/%u/%u: %ld voxels differ from the untiled level", l,
                      tx, ty, diffs);
        ck_assert_int_gt(partial, v.nx * v.ny); /* the splat made fractional densities */
        ck_assert_int_gt(solid, 0);
    }
    arena_rewind(&a, m0);
}
END_TEST

START_TEST(without_the_apron_a_tile_differs)
{
    /* the control: voxelizing only the tile's own posts (no neighbours)
     * changes the border columns, which is what the apron is for */
    arena_mark m0 = arena_get_mark(&a);
    raster er, cr;
    vtm_plan plan;
    volume ref;
    untiled_level(0, &er, &cr, &plan, &ref);
    uint32_t T = pi.tile, tx = 7, ty = 5;
    float *th = arena_push_array(&a, (size_t)T * T, sizeof(float), 64);
    float *tc = arena_push_array(&a, (size_t)T * T * 3, sizeof(float), 64);
    for (uint32_t r = 0; r < T; r++)
        for (uint32_t c = 0; c < T; c++) {
            size_t src = (size_t)(er.height - 1 - (int)(ty * T + T - 1 - r)) * (size_t)er.width +
                         tx * T + c;
            th[r * T + c] = er.data[src];
            for (int k = 0; k < 3; k++)
                tc[(r * T + c) * 3 + (size_t)k] = cr.data[src * 3 + (size_t)k];
        }
    raster ter = {.width = (int)T, .height = (int)T, .channels = 1, .data = th};
    raster tcr = {.width = (int)T, .height = (int)T, .channels = 3, .type = VF_TYPE_U8, .data = tc};
    vtm_params prm;
    stream_tile_params(&pi, 0, &prm);
    vtm_plan tp;
    vtm_tile t;
    volume v;
    vf_err e;
    ck_assert_int_eq(vtm_plan_init(&tp, &ter, &tcr, &prm, &e), VF_OK);
    ck_assert_int_eq(vtm_tile_measure(&tp, 0, 0, &a, NULL, &t, &e), VF_OK);
    ck_assert_int_eq(vtm_voxelize_tile(&tp, &t, &a, NULL, &v, &e), VF_OK);
    int kv = (int)lround(v.origin[2] / ref.spacing[2]), kr = (int)lround(ref.origin[2] / ref.spacing[2]);
    long border = 0, inner = 0;
    for (int j = 0; j < v.ny; j++)
        for (int i = 0; i < v.nx; i++)
            for (int k = 0; k < v.nz; k++) {
                int d = volume_get(&v, i, j, k) != volume_get(&ref, (int)(tx * T) + i,
                                                              (int)(ty * T) + j, k + kv - kr);
                int edge = i < 3 || j < 3 || i >= v.nx - 3 || j >= v.ny - 3;
                border += edge ? d : 0;
                inner += edge ? 0 : d;
            }
    ck_assert_int_gt(border, 0);
    ck_assert_int_eq(inner, 0);
    arena_rewind(&a, m0);
}
END_TEST

/* The loaders build each tile's surface map into its slot (hf_threshold):
 * the frame's maps equal a fresh surface_map_build over the frame's scene,
 * bit for bit; without a threshold there are no maps; a bad one is refused. */
START_TEST(slot_surface_maps_equal_a_fresh_build)
{
    stream_desc d = {.pi = &pi, .index = ix, .read = rd, .slots = 128, .loaders = 0,
                     .max_requests = 512, .lookahead_s = -1, .hf_threshold = 127.5f};
    stream *s;
    vf_err e;
    ck_assert_int_eq(stream_create(&a, &d, &s, &e), VF_OK);
    ck_assert_int_eq(stream_prime(s, &e), VF_OK);
    stream_view v = view_at(2560, -800, 1200, 0, -25);
    scene sc;
    stream_stats st;
    ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
    stream_end_frame(s);
    stream_drain(s);
    ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
    ck_assert_int_gt(sc.count, 4);
    surface_map *hf, *ref;
    ck_assert_int_eq(stream_frame_hf(s, &a, &sc, &hf, &e), VF_OK);
    ck_assert_ptr_nonnull(hf);
    ck_assert_int_eq(surface_map_build(&a, &sc, 127.5f, &ref, &e), VF_OK);
    for (int k = 0; k < sc.count; k++) {
        const surface_map_inst *h = surface_map_find(hf, &sc.inst[k], 127.5f);
        const surface_map_inst *r = surface_map_find(ref, &sc.inst[k], 127.5f);
        ck_assert_ptr_nonnull(h);
        ck_assert_ptr_nonnull(r);
        ck_assert_int_eq(h->nx, r->nx);
        ck_assert_int_eq(h->ny, r->ny);
        ck_assert_int_eq(h->levels, r->levels);
        ck_assert_int_eq(memcmp(h->zs, r->zs, (size_t)h->nx * h->ny * sizeof(float)), 0);
        for (int l = 0; l < h->levels; l++)
            ck_assert_int_eq(memcmp(h->mx[l], r->mx[l], (size_t)h->w[l] * h->h[l] * 4), 0);
        /* a plausible surface: inside the volume's z range */
        ck_assert_float_ge(h->zs[0], -1.0f);
        ck_assert_float_le(h->zs[0], (float)sc.inst[k].vol->nz);
    }
    ck_assert_ptr_null(surface_map_find(hf, &sc.inst[0], 100.0f));
    /* the slot has room for the voxels and a full tile's map */
    size_t map = surface_map_inst_bytes((int)pi.tile, (int)pi.tile);
    ck_assert_uint_gt(map, 0);
    ck_assert_uint_ge(stream_slot_bytes(&pi, 0), (size_t)pi.max_volume_bytes + map);
    stream_end_frame(s);
    stream_destroy(s);
    d.hf_threshold = 0;
    ck_assert_int_eq(stream_create(&a, &d, &s, &e), VF_OK);
    ck_assert_int_eq(stream_prime(s, &e), VF_OK);
    ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
    hf = ref;
    ck_assert_int_eq(stream_frame_hf(s, &a, &sc, &hf, &e), VF_OK);
    ck_assert_ptr_null(hf);
    stream_end_frame(s);
    stream_destroy(s);
    d.hf_threshold = 300;
    ck_assert_int_eq(stream_create(&a, &d, &s, &e), VF_ERR_INVALID);
    /* sweep grids need the maps */
    d.hf_threshold = 0;
    d.tile_sweep = 1;
    ck_assert_int_eq(stream_create(&a, &d, &s, &e), VF_ERR_INVALID);
    ck_assert(strstr(e.msg, "surface maps") != NULL);
    /* with them: the frame's set holds every drawn tile's grid, and the
     * lookup names a drawn tile wherever one is */
    d.hf_threshold = 127.5f;
    ck_assert_int_eq(stream_create(&a, &d, &s, &e), VF_OK);
    ck_assert_int_eq(stream_prime(s, &e), VF_OK);
    ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
    stream_end_frame(s);
    stream_drain(s);
    ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
    ck_assert_int_gt(sc.count, 1);
    render_sweep_set *set = NULL;
    ck_assert_int_eq(stream_frame_sweep(s, &a, &sc, &set, &e), VF_OK);
    ck_assert_ptr_nonnull(set);
    ck_assert_int_eq(set->count, sc.count);
    ck_assert_int_eq(set->cx, (int)pi.tx[0]);
    ck_assert_int_eq(set->cy, (int)pi.ty[0]);
    int covered = 0, used[64] = {0};
    for (int c = 0; c < set->cx * set->cy; c++) {
        ck_assert_int_ge(set->cell[c], -1);
        ck_assert_int_lt(set->cell[c], set->count);
        if (set->cell[c] >= 0) {
            covered++;
            if (set->cell[c] < 64)
                used[set->cell[c]] = 1;
        }
    }
    ck_assert_int_gt(covered, 0);
    for (int k = 0; k < set->count && k < 64; k++) {
        ck_assert_msg(used[k], "drawn tile %d has no lookup cell", k);
        ck_assert_ptr_nonnull(set->grid[k]);
        ck_assert_ptr_null(set->grid[k]->s);
        ck_assert_double_le(set->grid[k]->gz0 + set->grid[k]->zmax, set->zmax);
    }
    stream_end_frame(s);
    stream_destroy(s);
}
END_TEST

/* Sliced inline loads (loaders = 0, slice_rows 4: 8 bands per 32-post tile)
 * fill their slots byte for byte as a loader thread's load of the window in
 * one band (slice_rows = side: vtm's whole-window voxelization): the same
 * view on two streams carved at the same arena place (so the same slot
 * addresses), every slot compared. The one-band slots' voxels are in turn
 * stream_model_tile's (the packer's model of a tile, which
 * streamed_tile_voxels_equal_the_untiled_level checks against the level). */
static uint32_t slice_until_idle(stream *s, uint32_t per_call, uint32_t *loads)
{
    uint32_t chunks = 0, n, done;
    *loads = 0;
    while ((n = stream_slice(s, per_call, &done)) > 0) {
        ck_assert_uint_le(n, per_call); /* the quota holds */
        chunks += n;
        *loads += done;
    }
    return chunks;
}

/* Every tile the view draws from s holds stream_model_tile's voxels. */
static void model_matches_slots(stream *s, const stream_view *v)
{
    arena_mark m = arena_get_mark(&a);
    uint32_t S = pi.side;
    float *h = arena_push_array(&a, (size_t)S * S, sizeof(float), 64);
    uint8_t *rgb = arena_push_array(&a, (size_t)S * S, 3, 64);
    arena scratch, slot, fr;
    vf_err e;
    ck_assert(h && rgb);
    ck_assert_int_eq(arena_sub(&a, &scratch, stream_model_scratch_bytes(&pi), "scratch", &e),
                     VF_OK);
    ck_assert_int_eq(arena_sub(&a, &slot, stream_slot_bytes(&pi, 0), "slot", &e), VF_OK);
    ck_assert_int_eq(arena_sub(&a, &fr, 1 << 20, "frame", &e), VF_OK);
    scene sc;
    stream_stats st;
    ck_assert_int_eq(stream_begin_frame(s, v, &fr, &sc, &st, &e), VF_OK);
    uint64_t keys[96];
    uint32_t n = stream_last_drawn(s, keys, 96);
    ck_assert_uint_eq(n, (uint32_t)sc.count);
    ck_assert_uint_gt(n, 8);
    for (uint32_t k = 0; k < n; k++) {
        unsigned l = tile_key_level(keys[k]);
        uint32_t tx = tile_key_x(keys[k]), ty = tile_key_y(keys[k]);
        const pack_entry *en = &ix[pack_tile_id(&pi, l, tx, ty)];
        ck_assert_int_eq(pack_decode_tile(&pi, en, pk.buf + en->offset, en->bytes, h, rgb, &e),
                         VF_OK);
        arena_rewind(&scratch, 0);
        arena_rewind(&slot, 0);
        volume ref;
        scene_inst inst;
        ck_assert_int_eq(stream_model_tile(&pi, l, tx, ty, h, rgb, &scratch, &slot, &ref, &inst,
                                           NULL, NULL, &e),
                         VF_OK);
        const volume *got = sc.inst[k].vol;
        ck_assert_int_eq(got->nx, ref.nx);
        ck_assert_int_eq(got->ny, ref.ny);
        ck_assert_int_eq(got->nz, ref.nz);
        for (int c = 0; c < 3; c++)
            ck_assert_double_eq(got->origin[c], ref.origin[c]);
        long diffs = 0;
        for (int j = 0; j < ref.ny; j++)
            for (int i = 0; i < ref.nx; i++)
                for (int z = 0; z < ref.nz; z++)
                    diffs += volume_get(got, i, j, z) != volume_get(&ref, i, j, z);
        ck_assert_msg(diffs == 0, "tile %u/%u/%u: %ld voxels differ from stream_model_tile", l,
                      tx, ty, diffs);
    }
    stream_end_frame(s);
    arena_rewind(&a, m);
}

START_TEST(sliced_load_is_byte_identical)
{
    stream_desc d = {.pi = &pi, .index = ix, .read = rd, .slots = 96, .loaders = 1,
                     .loader_priority = 1, /* the reference pass drains it: see above */
                     .max_requests = 512, .lookahead_s = -1, .hf_threshold = 127.5f,
                     .slice_rows = 4, .tile_sweep = 1}; /* the slot's sweep grid too */
    stream_view v = view_at(2560, -800, 1200, 0, -25);
    arena_mark m = arena_get_mark(&a);
    size_t sb = stream_slot_bytes(&pi, 1), region = arena_free_bytes(&a);
    ck_assert_uint_ge(sb, stream_slot_bytes(&pi, 0) + render_sweep_tile_bytes((int)pi.tile,
                                                                              (int)pi.tile));
    uint8_t *ref = arena_push(&a, (size_t)96 * sb, 64);
    uint64_t keys[96];
    arena_mark m2 = arena_get_mark(&a);
    region -= m2 - m;
    uint32_t nres = 0;
    for (int pass = 0; pass < 2; pass++) {
        arena_rewind(&a, m2);
        memset(a.base + m2, 0x5A, region); /* no leftovers from the other pass */
        d.loaders = pass == 0 ? 1 : 0;
        d.slice_rows = pass == 0 ? pi.side : 4;
        stream *s;
        vf_err e;
        ck_assert_int_eq(stream_create(&a, &d, &s, &e), VF_OK);
        ck_assert_int_eq(stream_prime(s, &e), VF_OK);
        scene sc;
        stream_stats st;
        arena fr;
        ck_assert_int_eq(arena_sub(&a, &fr, 1 << 20, "frame", &e), VF_OK);
        ck_assert_int_eq(stream_begin_frame(s, &v, &fr, &sc, &st, &e), VF_OK);
        stream_end_frame(s);
        ck_assert_int_gt(st.requested, 8);
        if (pass == 0) {
            stream_drain(s);
        } else {
            uint32_t loads, chunks = slice_until_idle(s, 1, &loads);
            ck_assert_uint_eq(loads, st.requested);
            /* read + measures + bands + finish + map + grid rows; windows of <= 40
             * rows: <= 10 bands; the grid's 32 post rows, 4 a chunk: 8 */
            ck_assert_uint_ge(chunks, loads * (5 + 8));
            ck_assert_uint_le(chunks, loads * (2 * 10 + 3 + 8));
            ck_assert_uint_eq(stream_next_chunk(s), STREAM_CHUNK_NONE);
        }
        uint64_t got[96];
        uint32_t n = stream_last_requests(s, got, 96);
        if (pass == 0) {
            nres = n;
            memcpy(keys, got, n * sizeof *keys);
        } else {
            ck_assert_uint_eq(n, nres);
        }
        for (uint32_t k = 0; k < n; k++) {
            tile_ref r;
            ck_assert_uint_eq(got[k], keys[k]);
            ck_assert(tile_ring_acquire(stream_ring(s), got[k], &r));
            if (pass == 0)
                memcpy(ref + (size_t)k * sb, r.data, sb);
            else
                ck_assert_msg(memcmp(ref + (size_t)k * sb, r.data, sb) == 0,
                              "tile %u/%u/%u: the sliced slot differs", tile_key_level(got[k]),
                              tile_key_x(got[k]), tile_key_y(got[k]));
            tile_ring_release(stream_ring(s), &r);
        }
        if (pass == 0)
            model_matches_slots(s, &v);
        stream_destroy(s);
    }
    ck_assert_uint_gt(nres, 8);
    arena_rewind(&a, m);
}
END_TEST

/* ---- ready-to-draw records ----------------------------------------------- */

static vf_status rd_mem(void *user, uint64_t off, void *buf, size_t len, vf_err *e)
{
    return packer_mem_read(user, off, buf, len, e);
}

/* The setup's terrain packed with ready-to-draw records on `threads` threads. */
static void build_ready(packer_mem *out, pack_info *rpi, pack_entry **rix, int threads)
{
    vf_err e;
    ck_assert_int_eq(pack_plan(rpi, 512, 512, 32, 1, 10, 10, PACK_DEFAULT_SIGMA, &e), VF_OK);
    out->size = 48u << 20; /* capacity; the file is shorter */
    out->buf = arena_push(&a, out->size, 64);
    ck_assert_ptr_nonnull(out->buf);
    packer_split sp = {.threads = threads, .ready = 1};
    vf_status st = packer_build_split(rpi, synth, NULL, packer_mem_write, out, &a, 0, &sp, &e);
    ck_assert_msg(st == VF_OK, "%s", e.msg);
    out->size = rpi->file_bytes;
    ck_assert_int_eq(pack_read_header(out->buf, out->size, out->size, rpi, &e), VF_OK);
    ck_assert_uint_eq(rpi->ready, PACK_READY);
    *rix = arena_push_array(&a, rpi->tile_count, sizeof **rix, 64);
    st = pack_read_index(rpi, out->buf + rpi->index_offset, out->size - rpi->index_offset, *rix,
                         &e);
    ck_assert_msg(st == VF_OK, "%s", e.msg);
}

/* Slot bytes equal. Debug builds (VF_POISON) fill pushed memory with 0xCD,
 * the ring's too, where a ready slot has the record's zeros: the bytes no
 * one writes (alignment gaps) may differ that way there, and only there. */
static int same_slot(const uint8_t *want, const uint8_t *got, size_t n)
{
#ifdef VF_POISON
    for (size_t i = 0; i < n; i++)
        if (want[i] != got[i] && !(want[i] == 0xCD && got[i] == 0))
            return 0;
    return 1;
#else
    return memcmp(want, got, n) == 0;
#endif
}

/* A slot loaded from its ready-to-draw record equals, byte for byte, the
 * slot the loader's chunks build from the tile record (same ring place);
 * the records do not depend on the packer's thread count (every pointer
 * was relocated: two workers build at different addresses); a ready load
 * is one chunk. */
START_TEST(ready_slot_is_byte_identical)
{
    arena_mark m = arena_get_mark(&a);
    packer_mem p1, p2;
    pack_info r1, r2;
    pack_entry *x1, *x2;
    build_ready(&p2, &r2, &x2, 2);
    build_ready(&p1, &r1, &x1, 1);
    ck_assert_uint_eq(p1.size, p2.size);
    ck_assert(memcmp(p1.buf, p2.buf, p1.size) == 0);
    ck_assert_uint_gt(r1.ready_total, 0);
    ck_assert_uint_eq(r1.file_bytes, r1.data_end + r1.ready_total);
    uint32_t nready = 0;
    for (uint32_t i = 0; i < r1.tile_count; i++)
        nready += x1[i].ready_bytes != 0;
    ck_assert_uint_eq(nready, r1.tile_count); /* no void tile in this terrain */
    stream_desc d = {.pi = &r1, .index = x1, .read = rd_mem, .read_user = &p1, .slots = 96,
                     .loaders = 0, .loader_priority = 1, .max_requests = 512, .lookahead_s = -1,
                     .hf_threshold = 127.5f, .tile_sweep = 1};
    stream_view v = view_at(2560, -800, 1200, 0, -25);
    size_t sb = stream_slot_bytes(&r1, 1);
    uint8_t *ref = arena_push(&a, (size_t)96 * sb, 64);
    uint64_t keys[96];
    arena_mark m2 = arena_get_mark(&a);
    size_t region = arena_free_bytes(&a);
    uint32_t nres = 0;
    for (int pass = 0; pass < 3; pass++) { /* chunks; ready inline; ready on a loader thread */
        arena_rewind(&a, m2);
        memset(a.base + m2, 0, region);
        d.no_ready = pass == 0;
        d.loaders = pass == 2 ? 1 : 0;
        stream *s;
        vf_err e;
        ck_assert_int_eq(stream_create(&a, &d, &s, &e), VF_OK);
        ck_assert_int_eq(stream_uses_ready(s), pass > 0);
        ck_assert_int_eq(stream_prime(s, &e), VF_OK);
        scene sc;
        stream_stats st;
        arena fr;
        ck_assert_int_eq(arena_sub(&a, &fr, 1 << 20, "frame", &e), VF_OK);
        /* counted before the frame queues its loads: a loader thread may run
         * the first chunk before begin_frame returns */
        uint64_t c0 = stream_chunks_run(s);
        ck_assert_int_eq(stream_begin_frame(s, &v, &fr, &sc, &st, &e), VF_OK);
        stream_end_frame(s);
        ck_assert_int_gt(st.requested, 8);
        uint32_t loads, chunks;
        if (pass == 2) {
            stream_drain(s);
            chunks = (uint32_t)(stream_chunks_run(s) - c0);
            loads = st.requested;
        } else {
            chunks = slice_until_idle(s, 1, &loads);
        }
        ck_assert_uint_eq(loads, st.requested);
        if (pass > 0)
            ck_assert_uint_eq(chunks, loads); /* read, check, fix up: one chunk */
        else
            ck_assert_uint_gt(chunks, 5 * loads);
        stream_stats cs;
        stream_counts(s, &cs);
        ck_assert_uint_eq(cs.load_errors, 0);
        uint64_t got[96];
        uint32_t n = stream_last_requests(s, got, 96);
        if (pass == 0) {
            nres = n;
            memcpy(keys, got, n * sizeof *keys);
        } else {
            ck_assert_uint_eq(n, nres);
        }
        for (uint32_t k = 0; k < n; k++) {
            tile_ref r;
            ck_assert_uint_eq(got[k], keys[k]);
            ck_assert(tile_ring_acquire(stream_ring(s), got[k], &r));
            uint32_t id = pack_tile_id(&r1, tile_key_level(got[k]), tile_key_x(got[k]),
                                       tile_key_y(got[k]));
            const uint8_t *t = p1.buf + x1[id].ready_offset + x1[id].ready_bytes - 64;
            size_t image = (size_t)t[8] | (size_t)t[9] << 8 | (size_t)t[10] << 16 |
                           (size_t)t[11] << 24;
            ck_assert_uint_gt(image, 4096);
            if (pass == 0)
                memcpy(ref + (size_t)k * sb, r.data, sb);
            else
                ck_assert_msg(same_slot(ref + (size_t)k * sb, r.data, image),
                              "tile %u/%u/%u: the ready slot differs", tile_key_level(got[k]),
                              tile_key_x(got[k]), tile_key_y(got[k]));
            tile_ring_release(stream_ring(s), &r);
        }
        if (pass > 0)
            model_matches_slots(s, &v);
        stream_destroy(s);
    }
    ck_assert_uint_gt(nres, 8);
    arena_rewind(&a, m);
}
END_TEST

/* A ready record whose CRC does not match fails its tile with a message
 * (the coarser level stays drawn); other tiles still load. */
START_TEST(ready_record_crc_is_checked)
{
    arena_mark m = arena_get_mark(&a);
    packer_mem p1;
    pack_info r1;
    pack_entry *x1;
    build_ready(&p1, &r1, &x1, 1);
    uint32_t bad = pack_tile_id(&r1, r1.levels - 2, 0, 0);
    p1.buf[x1[bad].ready_offset + 100] ^= 1;
    stream_desc d = {.pi = &r1, .index = x1, .read = rd_mem, .read_user = &p1, .slots = 96,
                     .loaders = 0, .max_requests = 512, .lookahead_s = -1,
                     .hf_threshold = 127.5f, .tile_sweep = 1};
    stream *s;
    vf_err e;
    ck_assert_int_eq(stream_create(&a, &d, &s, &e), VF_OK);
    ck_assert_int_eq(stream_prime(s, &e), VF_OK);
    stream_view v = view_at(2560, -800, 1200, 0, -25);
    scene sc;
    stream_stats st;
    arena fr;
    ck_assert_int_eq(arena_sub(&a, &fr, 1 << 20, "frame", &e), VF_OK);
    ck_assert_int_eq(stream_begin_frame(s, &v, &fr, &sc, &st, &e), VF_OK);
    stream_end_frame(s);
    uint32_t loads;
    slice_until_idle(s, 1, &loads);
    stream_stats cs;
    stream_counts(s, &cs);
    ck_assert_uint_eq(cs.load_errors, 1);
    ck_assert_msg(strstr(cs.last_error, "ready record") && strstr(cs.last_error, "checksum"),
                  "%s", cs.last_error);
    stream_destroy(s);
    arena_rewind(&a, m);
}
END_TEST

/* A load in progress is never drawn (the coarser level stands in), each
 * stream_slice call runs at most its quota of chunks, a full tile takes
 * read + tile/slice_rows bands + finish + map, and a flight that slices two
 * chunks per frame allocates nothing and keeps the arena's high-water mark. */
START_TEST(slices_respect_the_quota_and_allocate_nothing)
{
    stream_desc d = {.pi = &pi, .index = ix, .read = rd, .slots = 160, .loaders = 0,
                     .max_requests = 4, .lookahead_s = 1, .hf_threshold = 127.5f,
                     .slice_rows = 8};
    stream *s;
    vf_err e;
    ck_assert_int_eq(stream_create(&a, &d, &s, &e), VF_OK);
    ck_assert_int_eq(stream_prime(s, &e), VF_OK);
    arena fr;
    ck_assert_int_eq(arena_sub(&a, &fr, 1 << 20, "frame", &e), VF_OK);
    scene sc;
    stream_stats st;
    stream_view v = view_at(2560, -800, 1200, 0, -25);
    ck_assert_int_eq(stream_begin_frame(s, &v, &fr, &sc, &st, &e), VF_OK);
    stream_end_frame(s);
    ck_assert_uint_eq(st.requested, 4); /* max_requests outstanding */
    uint32_t drawn0 = st.drawn, done;
    /* the first load, one chunk at a time: read, measures, bands, finish, map */
    stream_chunk seq[64];
    uint32_t n = 0;
    do {
        seq[n++] = stream_next_chunk(s);
        ck_assert_uint_eq(stream_slice(s, 1, &done), 1);
        if (n == 4) { /* mid-load: the next frame claims nothing and draws what it drew */
            arena_rewind(&fr, 0);
            ck_assert_int_eq(stream_begin_frame(s, &v, &fr, &sc, &st, &e), VF_OK);
            stream_end_frame(s);
            ck_assert_uint_eq(st.requested, 0);
            ck_assert_uint_eq(st.drawn, drawn0);
            ck_assert_uint_eq(st.loading, 4);
        }
    } while (!done && n < 64);
    ck_assert_uint_eq(done, 1);
    ck_assert_uint_eq(n, stream_last_load_chunks(s));
    uint32_t bands = (n - 3) / 2;
    ck_assert_uint_ge(bands, 4); /* a window of 36..40 rows, 8 a band */
    ck_assert_uint_le(bands, 5);
    ck_assert_uint_eq(n, 2 * bands + 3);
    ck_assert_uint_eq(seq[0], STREAM_CHUNK_READ);
    for (uint32_t k = 0; k < bands; k++) {
        ck_assert_uint_eq(seq[1 + k], STREAM_CHUNK_MEASURE);
        ck_assert_uint_eq(seq[1 + bands + k], STREAM_CHUNK_BAND);
    }
    ck_assert_uint_eq(seq[n - 2], STREAM_CHUNK_FINISH);
    ck_assert_uint_eq(seq[n - 1], STREAM_CHUNK_MAP);
    ck_assert_uint_eq(stream_slice(s, 3, &done), 3); /* the quota holds */
    ck_assert_uint_eq(done, 0);
    /* a flight: two chunks a frame, no allocation, constant high-water mark */
    size_t high = a.high;
    uint64_t allocs = test_alloc_count();
    uint64_t loads0 = st.loads;
    for (int f = 0; f < 300; f++) {
        stream_view fv = view_at(500 + 12 * f, 300 + 9 * f, 700, 0.6, -20);
        fv.vel[0] = 720;
        fv.vel[1] = 540;
        arena_rewind(&fr, 0);
        if (stream_begin_frame(s, &fv, &fr, &sc, &st, &e) != VF_OK)
            abort();
        stream_end_frame(s);
        stream_slice(s, 2, NULL);
    }
    ck_assert_uint_eq(test_alloc_count() - allocs, 0);
    ck_assert_uint_eq(a.high, high);
    ck_assert_uint_gt(st.loads - loads0, 20);
    ck_assert_uint_eq(st.load_errors, 0);
    stream_destroy(s);
}
END_TEST


/* Warm start: the view's tiles loaded before its first frame, the calling
 * thread loading beside background loaders (or alone, inline); then the
 * frame's plan draws every wanted tile with no stand-in. A view that needs
 * more tiles than the ring holds gets what fits (skipped counts the rest)
 * and returns; a deadline that has passed returns at once. */
static void warm_then_frame(stream *s, const stream_view *v, stream_warm_stats *w)
{
    vf_err e;
    ck_assert_int_eq(stream_warm(s, v, plat_now_ns() + 60000000000ull, w, &e), VF_OK);
    ck_assert_int_eq(w->timed_out, 0);
    ck_assert_uint_eq(w->failed, 0);
    ck_assert_uint_eq(w->ready + w->skipped, w->wanted);
}

START_TEST(warm_start_draws_the_first_view_without_fallback)
{
    for (int loaders = 0; loaders <= 1; loaders++) {
        arena_mark m0 = arena_get_mark(&a);
        /* the engine's defaults: 8 loads outstanding, background loaders */
        stream_desc d = {.pi = &pi, .index = ix, .read = rd, .slots = 128, .loaders = loaders,
                         .lookahead_s = -1};
        stream *s;
        vf_err e;
        ck_assert_int_eq(stream_create(&a, &d, &s, &e), VF_OK);
        ck_assert_int_eq(stream_prime(s, &e), VF_OK);
        stream_loaders_to_background(s);
        stream_view v = view_at(2560, -800, 1200, 0, -25);
        stream_warm_stats w;
        uint64_t loads0 = loads_of(s);
        warm_then_frame(s, &v, &w);
        ck_assert_uint_gt(w.wanted, 8); /* more than one frame's max_requests */
        ck_assert_uint_eq(w.skipped, 0);
        ck_assert_uint_eq(w.ready, w.wanted);
        ck_assert_uint_eq(w.resident, 0);
        ck_assert_uint_eq(w.loads, loads_of(s) - loads0);
        ck_assert_uint_gt(w.ancestors, 0); /* the fallback chain came too */
        ck_assert_uint_eq(w.loads, w.wanted + w.ancestors);
        scene sc;
        stream_stats st;
        arena_mark m = arena_get_mark(&a);
        ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
        ck_assert_uint_eq(st.fallback, 0);
        ck_assert_uint_eq(st.missing, 0);
        ck_assert_uint_eq(st.needed, w.wanted);
        ck_assert_uint_eq(st.requested, 0);
        stream_end_frame(s);
        arena_rewind(&a, m);
        /* again: everything is resident, nothing to load */
        warm_then_frame(s, &v, &w);
        ck_assert_uint_eq(w.resident, w.wanted);
        ck_assert_uint_eq(w.loads, 0);
        /* the budget makes the view coarser (a LOD bias): its tiles are the
         * chain's, resident */
        stream_view vc = v;
        vc.lod_bias = 2;
        ck_assert_int_eq(stream_begin_frame(s, &vc, &a, &sc, &st, &e), VF_OK);
        ck_assert_uint_eq(st.fallback, 0);
        ck_assert_uint_eq(st.missing, 0);
        ck_assert_uint_eq(st.finer, 0);
        stream_end_frame(s);
        arena_rewind(&a, m);
        stream_destroy(s);
        arena_rewind(&a, m0);
    }
}
END_TEST

START_TEST(warm_start_with_a_ring_too_small_returns)
{
    uint32_t top = pi.tx[pi.levels - 1] * pi.ty[pi.levels - 1];
    for (int loaders = 0; loaders <= 1; loaders++) {
        arena_mark m0 = arena_get_mark(&a);
        stream_desc d = {.pi = &pi, .index = ix, .read = rd, .slots = top + 6,
                         .loaders = loaders, .lookahead_s = -1};
        stream *s;
        vf_err e;
        ck_assert_int_eq(stream_create(&a, &d, &s, &e), VF_OK);
        ck_assert_int_eq(stream_prime(s, &e), VF_OK);
        stream_view v = view_at(2560, -800, 1200, 0, -25);
        stream_warm_stats w;
        warm_then_frame(s, &v, &w);
        ck_assert_uint_gt(w.wanted, top + 6);
        ck_assert_uint_gt(w.skipped, 0);
        stream_stats cs;
        stream_counts(s, &cs);
        ck_assert_uint_eq(cs.resident, top + 6); /* every slot full, the chain first */
        ck_assert_uint_le(w.ready, 6);
        ck_assert_uint_gt(w.ancestors, 0);
        /* the frames go on: a plan, then a warm start of a view away */
        scene sc;
        stream_stats st;
        arena_mark m = arena_get_mark(&a);
        ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
        ck_assert_uint_gt(st.drawn, 0);
        stream_end_frame(s);
        arena_rewind(&a, m);
        /* a deadline already passed: at once, the loads left to the frames */
        stream_view v2 = view_at(2560, 5900, 1200, 180, -25);
        ck_assert_int_eq(stream_warm(s, &v2, plat_now_ns(), &w, &e), VF_OK);
        ck_assert_int_eq(w.timed_out, 1);
        stream_drain(s);
        ck_assert_uint_eq(loads_of(s) > 0, 1);
        /* inside a frame: refused */
        ck_assert_int_eq(stream_begin_frame(s, &v, &a, &sc, &st, &e), VF_OK);
        ck_assert_int_eq(stream_warm(s, &v, plat_now_ns() + 1000000000ull, &w, &e),
                         VF_ERR_INVALID);
        stream_end_frame(s);
        arena_rewind(&a, m);
        stream_destroy(s);
        arena_rewind(&a, m0);
    }
}
END_TEST

/* vf_engine_warm: bad arguments are refused with a message; after it the
 * first vf_engine_frame draws every wanted tile (no fallback). */
START_TEST(engine_warm_start_then_a_frame_without_fallback)
{
    pack_info rp;
    packer_mem m = fly_rig_pack(1024, 64, 0, &rp);
    void *emem;
    vf_engine *eng = fly_rig_engine(&emem, 96u << 20, 1, VF_QUALITY_BALANCED);
    vf_warm_stats w;
    ck_assert_int_eq(vf_engine_warm(eng, 320, 180, 1000, &w), VF_ERR_INVALID); /* no pack */
    vf_pack_desc pd = {.read = packer_mem_reader, .user = &m, .loaders = 1, .max_width = 320,
                       .max_height = 180, .flags = VF_PACK_NO_RESIDENT};
    ck_assert_int_eq(vf_engine_load_pack(eng, &pd), VF_OK);
    ck_assert_int_eq(vf_engine_warm(eng, 320, 180, 1000, &w), VF_ERR_INVALID); /* no camera */
    ck_assert_ptr_nonnull(strstr(vf_engine_error(eng), "camera"));
    double eye[3] = {5120, -1500, 1500}, fwd[3] = {0, 0.9, -0.42}, up[3] = {0, 0, 1};
    ck_assert_int_eq(vf_engine_set_camera(eng, eye, fwd, up, 60, NULL), VF_OK);
    ck_assert_int_eq(vf_engine_warm(eng, 640, 180, 1000, &w), VF_ERR_INVALID); /* too wide */
    ck_assert_int_eq(vf_engine_warm(eng, 0, 180, 1000, &w), VF_ERR_INVALID);
    ck_assert_int_eq(vf_engine_warm(eng, 320, 180, 0, &w), VF_ERR_INVALID);
    ck_assert_int_eq(vf_engine_warm(eng, 320, 180, NAN, &w), VF_ERR_INVALID);
    ck_assert_ptr_nonnull(strstr(vf_engine_error(eng), "timeout"));
    ck_assert_int_eq(vf_engine_warm(eng, 320, 180, 60000, &w), VF_OK);
    ck_assert_uint_gt(w.wanted, 4);
    ck_assert_uint_eq(w.ready, w.wanted);
    ck_assert_uint_eq(w.loaded, w.wanted + w.ancestors);
    ck_assert_int_eq(w.timed_out, 0);
    ck_assert(w.ms > 0);
    uint8_t *px = malloc(320 * 180 * 3);
    ck_assert_ptr_nonnull(px);
    vf_framebuffer fb = {px, 320, 180, 320 * 3};
    vf_frame_stats st;
    ck_assert_int_eq(vf_engine_frame(eng, &fb, 1000.0, &st), VF_OK);
    ck_assert_uint_eq(st.tiles_fallback, 0);
    ck_assert_uint_eq(st.tiles_missing, 0);
    ck_assert_uint_eq(st.tiles_needed, w.wanted);
    ck_assert_int_eq(vf_engine_warm(eng, 320, 180, 60000, NULL), VF_OK); /* st may be NULL */
    vf_engine_destroy(eng);
    free(emem);
    free(px);
    free(m.buf);
}
END_TEST


/* Finer stand-ins: a wanted tile that is not resident (here: its read
 * fails) is drawn by the resident tiles below it, not by an ancestor. */
START_TEST(finer_tiles_stand_in_for_a_missing_coarser_one)
{
    stream_view v = view_at(2560, -800, 1200, 0, -25), vc = v;
    vc.lod_bias = 2; /* coarser: the budget's LOD bias */
    uint64_t key = TILE_KEY_NONE;
    for (int pass = 0; pass < 2; pass++) {
        arena_mark m0 = arena_get_mark(&a);
        stream *s = make(200, -1);
        stream_warm_stats w;
        warm_then_frame(s, &v, &w);
        scene sc;
        stream_stats st;
        vf_err e;
        arena_mark m = arena_get_mark(&a);
        ck_assert_int_eq(stream_begin_frame(s, &vc, &a, &sc, &st, &e), VF_OK);
        if (pass == 0) { /* a drawn tile of the coarser view, below the top level */
            uint64_t keys[256];
            uint32_t n = stream_last_drawn(s, keys, 256);
            for (uint32_t i = 0; i < n && key == TILE_KEY_NONE; i++)
                if (tile_key_level(keys[i]) >= 1 && tile_key_level(keys[i]) + 1 < pi.levels)
                    key = keys[i];
            ck_assert(key != TILE_KEY_NONE);
            ck_assert_uint_eq(st.finer, 0);
            fail_tile = (int)pack_tile_id(&pi, tile_key_level(key), tile_key_x(key),
                                          tile_key_y(key));
        } else { /* that tile failed; its children, resident, stand in */
            ck_assert_uint_eq(tile_ring_state(stream_ring(s), key), TILE_FREE);
            ck_assert_uint_ge(st.finer, 1);
            ck_assert_uint_eq(st.fallback, 0);
            ck_assert_uint_eq(st.missing, 0);
            ck_assert_uint_gt(st.drawn, st.needed);
        }
        stream_end_frame(s);
        arena_rewind(&a, m);
        stream_destroy(s);
        arena_rewind(&a, m0);
    }
    fail_tile = -1;
}
END_TEST


/* A view's own needs go into the queue ahead of older look-ahead requests
 * (and do not wait for their share of max_requests): a tile that came
 * into view is loaded before the tiles the camera may reach in a second. */
START_TEST(view_needs_go_ahead_of_older_look_ahead)
{
    stream_desc d = {.pi = &pi, .index = ix, .read = rd, .slots = 300, .loaders = 0,
                     .max_requests = 8, .lookahead_s = 1};
    stream *s;
    vf_err e;
    ck_assert_int_eq(stream_create(&a, &d, &s, &e), VF_OK);
    ck_assert_int_eq(stream_prime(s, &e), VF_OK);
    scene sc;
    stream_stats st;
    arena_mark m = arena_get_mark(&a);
    stream_view v1 = view_at(2560, -800, 1200, 0, -25);
    for (int f = 0; f < 400; f++) { /* v1's own tiles, resident */
        ck_assert_int_eq(stream_begin_frame(s, &v1, &a, &sc, &st, &e), VF_OK);
        stream_end_frame(s);
        arena_rewind(&a, m);
        if (st.fallback == 0 && st.missing == 0 && st.requested == 0 && st.loading == 0)
            break;
        stream_service(s, UINT32_MAX);
    }
    ck_assert_uint_eq(st.fallback + st.missing, 0);
    v1.vel[1] = 3000; /* fast north: look-ahead requests, left queued */
    ck_assert_int_eq(stream_begin_frame(s, &v1, &a, &sc, &st, &e), VF_OK);
    stream_end_frame(s);
    arena_rewind(&a, m);
    uint64_t la[8], own[8];
    uint32_t nla = stream_last_requests(s, la, 8);
    ck_assert_uint_eq(nla, 8); /* max_requests: all look-ahead */
    stream_view v2 = view_at(500, 5500, 900, 90, -30); /* elsewhere, still */
    ck_assert_int_eq(stream_begin_frame(s, &v2, &a, &sc, &st, &e), VF_OK);
    stream_end_frame(s);
    arena_rewind(&a, m);
    uint32_t nown = stream_last_requests(s, own, 8);
    ck_assert_uint_gt(nown, 0); /* beyond the 8 look-ahead loads outstanding */
    ck_assert_uint_eq(stream_service(s, 1), 1);
    ck_assert_int_eq(tile_ring_state(stream_ring(s), own[0]), TILE_READY);
    for (uint32_t i = 0; i < nla; i++)
        ck_assert_int_eq(tile_ring_state(stream_ring(s), la[i]), TILE_LOADING);
    stream_service(s, UINT32_MAX);
    /* a look-ahead request still queued moves ahead when a view needs it:
     * new look-ahead requests, then a camera over the last one's tile */
    v1.vel[0] = -1500; /* north-west this time */
    v1.vel[1] = 1500;
    ck_assert_int_eq(stream_begin_frame(s, &v1, &a, &sc, &st, &e), VF_OK);
    stream_end_frame(s);
    arena_rewind(&a, m);
    nla = stream_last_requests(s, la, 8);
    ck_assert_uint_gt(nla, 1);
    int k = -1;
    for (uint32_t i = 1; i < nla; i++)
        if (tile_key_level(la[i]) == 0)
            k = (int)i;
    ck_assert_int_ge(k, 1);
    double cx = (tile_key_x(la[k]) + 0.5) * pi.tile * 10, cy = (tile_key_y(la[k]) + 0.5) * pi.tile * 10;
    stream_view v3 = view_at(cx, cy, 420, 0, -89.5); /* straight down onto it */
    ck_assert_int_eq(stream_begin_frame(s, &v3, &a, &sc, &st, &e), VF_OK);
    stream_end_frame(s);
    arena_rewind(&a, m);
    ck_assert_uint_eq(stream_service(s, 1), 1);
    ck_assert_int_eq(tile_ring_state(stream_ring(s), la[k]), TILE_READY);
    ck_assert_int_eq(tile_ring_state(stream_ring(s), la[0]), TILE_LOADING);
    stream_drain(s);
    stream_destroy(s);
}
END_TEST

/* ---- read-ahead hints and the view's demand ------------------------------ */

typedef struct hint_log {
    packer_mem *pm;
    _Atomic unsigned reads; /* loader threads read */
    unsigned n;             /* hints, from the owner thread */
    uint64_t off[128];
    size_t len[128];
} hint_log;

static vf_status rd_count(void *user, uint64_t off, void *buf, size_t len, vf_err *e)
{
    hint_log *h = user;
    atomic_fetch_add(&h->reads, 1);
    return packer_mem_read(h->pm, off, buf, len, e);
}

static void hint(void *user, uint64_t off, size_t len)
{
    hint_log *h = user;
    if (h->n < 128) {
        h->off[h->n] = off;
        h->len[h->n] = len;
    }
    h->n++;
}

/* With a prefetch callback every queued load is hinted once, as it is
 * queued, with its ready record's bytes; a gated loader thread then reads
 * only in its first chunk (a closed gate: no read at all; without the hint
 * the read runs at once), and the slots equal those loaded without hints.
 * The demand counters: the first frame's wanted tiles are all new and not
 * resident (wanted = missing + finer, wanted_frames = missing); once loaded,
 * the same view adds nothing. */
START_TEST(prefetch_hints_each_load_and_reads_in_the_slack)
{
    arena_mark m = arena_get_mark(&a);
    packer_mem p1;
    pack_info r1;
    pack_entry *x1;
    build_ready(&p1, &r1, &x1, 1);
    stream_view v = view_at(2560, -800, 1200, 0, -25);
    size_t sb = stream_slot_bytes(&r1, 1);
    uint8_t *ref = arena_push(&a, (size_t)96 * sb, 64);
    uint64_t keys[96];
    uint32_t nref = 0;
    arena_mark m2 = arena_get_mark(&a);
    size_t region = arena_free_bytes(&a);
    for (int pass = 0; pass < 2; pass++) { /* no hint; hints */
        arena_rewind(&a, m2);
        memset(a.base + m2, 0, region);
        static hint_log h;
        memset(&h, 0, sizeof h);
        h.pm = &p1;
        stream_desc d = {.pi = &r1, .index = x1, .read = rd_count, .read_user = &h, .slots = 96,
                         .loaders = 1, .loader_priority = 1, .max_requests = 512,
                         .lookahead_s = -1, .hf_threshold = 127.5f, .tile_sweep = 1,
                         .prefetch = pass ? hint : NULL};
        stream *s;
        vf_err e;
        ck_assert_int_eq(stream_create(&a, &d, &s, &e), VF_OK);
        ck_assert_int_eq(stream_prime(s, &e), VF_OK);
        h.n = 0; /* the priming's own hints (its loads are waited for) */
        stream_stats c0;
        stream_counts(s, &c0);
        unsigned reads0 = atomic_load(&h.reads);
        scene sc;
        stream_stats st, cs;
        arena fr;
        ck_assert_int_eq(arena_sub(&a, &fr, 1 << 20, "frame", &e), VF_OK);
        stream_frame_gate(s, 0); /* an opening while idle, then a frame: its loads wait */
        stream_frame_gate(s, 1);
        ck_assert_int_eq(stream_begin_frame(s, &v, &fr, &sc, &st, &e), VF_OK);
        stream_end_frame(s);
        ck_assert_uint_gt(st.requested, 8);
        ck_assert_uint_lt(st.requested, 96);
        stream_counts(s, &cs);
        ck_assert_uint_eq(cs.wanted, st.missing + st.finer);
        ck_assert_uint_eq(cs.wanted_frames, st.missing);
        ck_assert_uint_gt(cs.wanted, 8);
        if (pass) {
            uint64_t req[96];
            uint32_t nr = stream_last_requests(s, req, 96);
            ck_assert_uint_eq(h.n, nr);
            ck_assert_uint_eq(cs.prefetched - c0.prefetched, nr);
            for (uint32_t k = 0; k < nr; k++) {
                uint32_t id = pack_tile_id(&r1, tile_key_level(req[k]), tile_key_x(req[k]),
                                           tile_key_y(req[k]));
                ck_assert_uint_eq(h.off[k], x1[id].ready_offset);
                ck_assert_uint_eq(h.len[k], x1[id].ready_bytes);
            }
            plat_sleep_until(plat_now_ns() + 100000000u); /* the gate holds the read too */
            ck_assert_uint_eq(atomic_load(&h.reads), reads0);
        } else { /* the read goes on through the closed gate */
            for (int t = 0; t < 400 && atomic_load(&h.reads) == reads0; t++)
                plat_sleep_until(plat_now_ns() + 5000000u);
            ck_assert_uint_gt(atomic_load(&h.reads), reads0);
            ck_assert_uint_eq(cs.prefetched, 0);
        }
        stream_drain(s); /* opens the gate, waits for every load */
        stream_counts(s, &cs);
        ck_assert_uint_eq(cs.load_errors, 0);
        ck_assert_uint_eq(atomic_load(&h.reads) - reads0, st.requested);
        uint64_t w0 = cs.wanted, f0 = cs.wanted_frames;
        ck_assert_int_eq(stream_begin_frame(s, &v, &fr, &sc, &st, &e), VF_OK);
        stream_end_frame(s);
        ck_assert_uint_eq(st.missing, 0);
        stream_counts(s, &cs);
        ck_assert_uint_eq(cs.wanted, w0);
        ck_assert_uint_eq(cs.wanted_frames, f0);
        uint64_t got[96];
        uint32_t n = stream_last_drawn(s, got, 96);
        if (!pass) {
            nref = n;
            memcpy(keys, got, n * sizeof *keys);
        } else {
            ck_assert_uint_eq(n, nref);
        }
        for (uint32_t k = 0; k < n; k++) {
            tile_ref r;
            ck_assert_uint_eq(got[k], keys[k]);
            ck_assert(tile_ring_acquire(stream_ring(s), got[k], &r));
            uint32_t id = pack_tile_id(&r1, tile_key_level(got[k]), tile_key_x(got[k]),
                                       tile_key_y(got[k]));
            const uint8_t *t = p1.buf + x1[id].ready_offset + x1[id].ready_bytes - 64;
            size_t image = (size_t)t[8] | (size_t)t[9] << 8 | (size_t)t[10] << 16 |
                           (size_t)t[11] << 24;
            if (!pass)
                memcpy(ref + (size_t)k * sb, r.data, sb);
            else
                ck_assert(same_slot(ref + (size_t)k * sb, r.data, image));
            tile_ring_release(stream_ring(s), &r);
        }
        stream_destroy(s);
    }
    arena_rewind(&a, m);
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
    tcase_add_test(tc, loader_gate_holds_loads_during_frames);
    tcase_add_test(tc, closed_gate_stops_loaders_within_a_chunk);
    tcase_add_test(tc, loader_memory_is_bounded);
    tcase_add_test(tc, fallback_is_the_nearest_resident_ancestor);
    tcase_add_test(tc, streamed_tile_voxels_equal_the_untiled_level);
    tcase_add_test(tc, without_the_apron_a_tile_differs);
    tcase_add_test(tc, slot_surface_maps_equal_a_fresh_build);
    tcase_add_test(tc, sliced_load_is_byte_identical);
    tcase_add_test(tc, slices_respect_the_quota_and_allocate_nothing);
    tcase_add_test(tc, ready_slot_is_byte_identical);
    tcase_add_test(tc, ready_record_crc_is_checked);
    tcase_add_test(tc, warm_start_draws_the_first_view_without_fallback);
    tcase_add_test(tc, warm_start_with_a_ring_too_small_returns);
    tcase_add_test(tc, engine_warm_start_then_a_frame_without_fallback);
    tcase_add_test(tc, finer_tiles_stand_in_for_a_missing_coarser_one);
    tcase_add_test(tc, view_needs_go_ahead_of_older_look_ahead);
    tcase_add_test(tc, prefetch_hints_each_load_and_reads_in_the_slack);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
