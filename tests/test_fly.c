/* Suite: fly — the flythrough end to end: `vfly fly` Y4M output decodes to
 * the expected frames and size; a flight over a generated pack several
 * times larger than the engine arena keeps the arena's high-water mark and
 * the allocation count constant; a fault-injected pack keeps flying and
 * reports the error; two engines in one process; the example simulator
 * loop runs N ticks; the SDL window under Xvfb shows the terrain; the
 * surface path flight stays within 40 dB of the volume path. */
#define _GNU_SOURCE /* SCHED_IDLE */
#include <check.h>
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <signal.h>
#include <stdatomic.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "fly_rig.h"
#include "pack.h"
#include "packer.h"
#include "plat.h"
#include "plat_dump.h"
#include "plat_sdl2.h"
#include "testutil.h"
#include "vfly.h"

int cmd_fly(int argc, char **argv);
int cmd_pack(int argc, char **argv);

/* LeakSanitizer (make sanitize): SDL's X11/D-Bus back ends keep process-wide
 * allocations after SDL_Quit; they are not vfly's. */
const char *__lsan_default_suppressions(void);
const char *__lsan_default_suppressions(void)
{
    return "leak:libdbus-1.so\nleak:libSDL2\nleak:libX11\nleak:libxcb\nleak:libubsan\n";
}

/* Mesa's GL driver, which SDL's renderer loads under Xvfb, keeps a few
 * allocations and is unloaded by SDL_Quit, so its frames have no module
 * name left for the suppressions above to match: the window's life is left
 * out of leak checking (LeakSanitizer's own switch; weak, so absent outside
 * ASan builds). */
void __lsan_disable(void) __attribute__((weak));
void __lsan_enable(void) __attribute__((weak));

typedef struct faulty {
    packer_mem *m;
    uint64_t bad_lo, bad_hi; /* reads starting in [lo, hi) fail */
    int shorten;             /* 1: return VF_ERR_IO as a short read would */
} faulty;

static vf_status faulty_read(void *user, uint64_t off, void *buf, size_t len)
{
    faulty *f = user;
    if (off >= f->bad_lo && off < f->bad_hi)
        return VF_ERR_IO;
    vf_err e;
    return packer_mem_read(f->m, off, buf, len, &e);
}

START_TEST(y4m_dump_decodes)
{
    char out[512];
    snprintf(out, sizeof out, "%s/test_fly.y4m", test_build_dir());
    char *argv[] = {"fly", "--frames", "5", "--size", "96x54", "--dump", out,
                    "--threads", "1", NULL};
    ck_assert_int_eq(cmd_fly(9, argv), 0);
    size_t n;
    uint8_t *d = test_read_file(out, &n);
    ck_assert_ptr_nonnull(d);
    int w = 0, h = 0, fps = 0;
    ck_assert_int_eq(sscanf((const char *)d, "YUV4MPEG2 W%d H%d F%d:1", &w, &h, &fps), 3);
    ck_assert_int_eq(w, 96);
    ck_assert_int_eq(h, 54);
    ck_assert_int_eq(fps, 60);
    const uint8_t *p = memchr(d, '\n', n);
    ck_assert_ptr_nonnull(p);
    size_t hdr = (size_t)(p + 1 - d), frame = 6 + 96 * 54 + 2 * 48 * 27;
    ck_assert_uint_eq((n - hdr) % frame, 0);
    ck_assert_uint_eq((n - hdr) / frame, 5);
    /* every frame starts with FRAME and its luma is neither black nor flat */
    for (int f = 0; f < 5; f++) {
        const uint8_t *fr = d + hdr + (size_t)f * frame;
        ck_assert_int_eq(memcmp(fr, "FRAME\n", 6), 0);
        double mean, var;
        test_luma_stats(fr + 6, 96 * 54, &mean, &var);
        ck_assert_msg(mean > 40 && mean < 235, "frame %d luma mean %g", f, mean);
        ck_assert_msg(var > 20, "frame %d is flat (variance %g)", f, var);
    }
    free(d);
    unlink(out);
}
END_TEST

/* --pin on binds the worker and the caller to CPUs; the frames must be the
 * same bytes (inline loads, and a budget no frame reaches, so the
 * controller never changes step: the flight is deterministic). The new options
 * refuse bad values with the option's own message. */
START_TEST(pin_and_gate_options)
{
    char out[2][512];
    for (int k = 0; k < 2; k++) {
        snprintf(out[k], sizeof out[k], "%s/test_fly_pin%d.y4m", test_build_dir(), k);
        char *argv[] = {"fly", "--frames", "4", "--size", "96x54", "--dump", out[k],
                        "--threads", "1", "--loaders", "0", "--budget-ms", "1000",
                        "--pin", k ? "on" : "off", NULL};
        ck_assert_int_eq(cmd_fly(15, argv), 0);
    }
    size_t n0, n1;
    uint8_t *d0 = test_read_file(out[0], &n0), *d1 = test_read_file(out[1], &n1);
    ck_assert_ptr_nonnull(d0);
    ck_assert_ptr_nonnull(d1);
    ck_assert_uint_eq(n0, n1);
    ck_assert_msg(memcmp(d0, d1, n0) == 0, "pinned frames differ");
    free(d0);
    free(d1);
    unlink(out[0]);
    unlink(out[1]);
    static const char *bad[][3] = {{"--pin", "2", "--pin expects on|off"},
                                   {"--loader-gate", "maybe", "--loader-gate expects on|off"}};
    for (int k = 0; k < 2; k++) {
        char *argv[] = {"fly", "--frames", "1", (char *)bad[k][0], (char *)bad[k][1], NULL};
        char msg[4096];
        int rc = test_run_captured(cmd_fly, 5, argv, 1, msg, sizeof msg);
        ck_assert_int_ne(rc, 0);
        ck_assert_msg(strstr(msg, bad[k][2]) != NULL, "message: %s", msg);
    }
}
END_TEST

START_TEST(rgb_to_i420_values)
{
    /* BT.601 studio range: white 235, black 16, red Y 81 Cr 240 */
    uint8_t rgb[4 * 3] = {255, 255, 255, 255, 255, 255, 255, 255, 255, 255, 255, 255};
    uint8_t y[4], u, v;
    plat_rgb_to_i420(rgb, 2, 2, y, &u, &v);
    ck_assert_uint_eq(y[0], 235);
    ck_assert_uint_eq(u, 128);
    memset(rgb, 0, sizeof rgb);
    plat_rgb_to_i420(rgb, 2, 2, y, &u, &v);
    ck_assert_uint_eq(y[3], 16);
    for (int i = 0; i < 4; i++) {
        rgb[3 * i] = 255;
        rgb[3 * i + 1] = rgb[3 * i + 2] = 0;
    }
    plat_rgb_to_i420(rgb, 2, 2, y, &u, &v);
    ck_assert_uint_eq(y[0], 81); /* 16 + 0.2568 * 255 = 81.5, rounded down in 16.16 */
    ck_assert_uint_eq(v, 240);
}
END_TEST

START_TEST(flight_over_pack_larger_than_arena)
{
    pack_info pi;
    packer_mem m = fly_rig_pack(2048, 32, 0, &pi); /* ~28 MB of tiles */
    void *mem;
    size_t arena_bytes = 3u << 20;
    vf_engine *e = fly_rig_engine(&mem, arena_bytes, 1, VF_QUALITY_FAST);
    faulty src = {&m, 0, 0, 0};
    vf_pack_desc pd = {.read = faulty_read, .user = &src, .loaders = 0, .max_width = 160,
                       .max_height = 90, .max_loads = 4};
    ck_assert_msg(vf_engine_load_pack(e, &pd) == VF_OK, "%s", vf_engine_error(e));
    ck_assert_uint_gt(m.size, 8 * arena_bytes);
    vf_terrain_info ti;
    ck_assert_int_eq(vf_engine_terrain(e, &ti), VF_OK);
    ck_assert_double_eq_tol(ti.width_m, 20480, 1e-9);
    uint8_t *px = malloc(160 * 90 * 3);
    vf_framebuffer fb = {px, 160, 90, 160 * 3};
    size_t high0 = vf_engine_arena_high(e);
    vf_frame_stats st;
    int frames = test_under_tsan() ? 60 : 240, bad = 0;
    uint64_t allocs = test_alloc_count();
    for (int f = 0; f < frames; f++) {
        /* fly diagonally across the whole terrain, low */
        double s = (double)f / frames;
        double eye[3] = {1000 + 18000 * s, 1000 + 18000 * s, 700};
        double fwd[3] = {1, 1, -0.5}, up[3] = {0, 0, 1}, vel[3] = {1000, 1000, 0};
        bad |= vf_engine_set_camera(e, eye, fwd, up, 60, vel) != VF_OK;
        bad |= vf_engine_frame(e, &fb, 1000, &st) != VF_OK;
    }
    uint64_t allocs_after = test_alloc_count();
    ck_assert_int_eq(bad, 0);
    ck_assert_uint_eq(allocs_after, allocs);
    ck_assert_uint_eq(vf_engine_arena_high(e), high0);
    ck_assert_uint_le(high0, arena_bytes);
    /* streaming really happened: more tiles loaded than the ring holds */
    ck_assert_uint_gt(st.tiles_loaded, ti.slots);
    ck_assert_uint_eq(st.load_errors, 0);
    ck_assert_uint_gt(st.tiles_drawn, 0);
    vf_engine_destroy(e);
    free(mem);
    free(px);
    free(m.buf);
}
END_TEST

START_TEST(flight_over_pack_fifty_times_the_arena)
{
    /* 3584^2 posts in tiles of 32 (~16700 records, 135 MB) through a 2.5 MB
     * engine arena (the tiles' sweep grids make slots ~1.5x larger): the
     * high-water mark is set by load_pack and never moves, nothing is
     * allocated, tiles stream through a ring of a few slots */
    pack_info pi;
    packer_mem m = fly_rig_pack(3584, 32, 0, &pi);
    void *mem;
    size_t arena_bytes = 2560u << 10;
    vf_engine *e = fly_rig_engine(&mem, arena_bytes, 1, VF_QUALITY_FAST);
    faulty src = {&m, 0, 0, 0};
    vf_pack_desc pd = {.read = faulty_read, .user = &src, .loaders = 0, .max_width = 96,
                       .max_height = 54, .max_loads = 2};
    ck_assert_msg(vf_engine_load_pack(e, &pd) == VF_OK, "%s", vf_engine_error(e));
    ck_assert_uint_ge(m.size, 50 * (uint64_t)arena_bytes);
    vf_terrain_info ti;
    ck_assert_int_eq(vf_engine_terrain(e, &ti), VF_OK);
    uint8_t *px = malloc(96 * 54 * 3);
    vf_framebuffer fb = {px, 96, 54, 96 * 3};
    size_t high0 = vf_engine_arena_high(e);
    vf_frame_stats st;
    int frames = test_under_tsan() ? 40 : 200, bad = 0;
    size_t high_max = 0, high_min = SIZE_MAX;
    uint64_t allocs = test_alloc_count();
    for (int f = 0; f < frames; f++) {
        /* across most of the 36 km terrain, low, looking ahead and down */
        double s = (double)f / frames;
        double eye[3] = {1500 + 28000 * s, 2000 + 27000 * s, 900};
        double fwd[3] = {1, 1, -0.6}, up[3] = {0, 0, 1}, vel[3] = {1900, 1800, 0};
        bad |= vf_engine_set_camera(e, eye, fwd, up, 60, vel) != VF_OK;
        bad |= vf_engine_frame(e, &fb, 1000, &st) != VF_OK;
        size_t hi = vf_engine_arena_high(e);
        high_max = hi > high_max ? hi : high_max;
        high_min = hi < high_min ? hi : high_min;
    }
    uint64_t allocs_after = test_alloc_count();
    ck_assert_int_eq(bad, 0);
    ck_assert_uint_eq(allocs_after, allocs); /* allocs_in_loop: 0 */
    ck_assert_uint_eq(high_min, high0);      /* arena_bytes constant across the flight */
    ck_assert_uint_eq(high_max, high0);
    ck_assert_uint_le(high0, arena_bytes);
    ck_assert_uint_eq(st.arena_high, high0);
    ck_assert_uint_gt(st.tiles_loaded, 3 * (uint64_t)ti.slots); /* the ring turned over */
    ck_assert_uint_eq(st.load_errors, 0);
    ck_assert_uint_gt(st.tiles_drawn, 0);
    vf_engine_destroy(e);
    free(mem);
    free(px);
    free(m.buf);
}
END_TEST

START_TEST(fault_injected_pack_keeps_flying)
{
    pack_info pi;
    packer_mem m = fly_rig_pack(512, 32, 0, &pi);
    /* every level-0 and level-1 tile read fails; coarser levels work */
    faulty src = {&m, pi.data_offset, pi.data_offset + (uint64_t)pi.first[2] * pi.record_bytes, 0};
    void *mem;
    vf_engine *e = fly_rig_engine(&mem, 32u << 20, 1, VF_QUALITY_FAST);
    vf_pack_desc pd = {.read = faulty_read, .user = &src, .loaders = 1, .max_width = 96,
                       .max_height = 64};
    ck_assert_int_eq(vf_engine_load_pack(e, &pd), VF_OK);
    uint8_t *px = malloc(96 * 64 * 3);
    vf_framebuffer fb = {px, 96, 64, 96 * 3};
    vf_frame_stats st;
    /* 30 frames at least, then on until the failed reads show: the loader
     * runs at background priority (test_hang_deadline) */
    uint64_t until = test_hang_deadline();
    for (int f = 0; f < 30 || ((st.load_errors == 0 || st.tiles_fallback + st.tiles_missing == 0) &&
                               plat_now_ns() < until);
         f++) {
        double eye[3] = {2560, 200, 500}, fwd[3] = {0, 1, -0.5}, up[3] = {0, 0, 1};
        ck_assert_int_eq(vf_engine_set_camera(e, eye, fwd, up, 60, NULL), VF_OK);
        ck_assert_int_eq(vf_engine_frame(e, &fb, 1000, &st), VF_OK);
        usleep(2000);
    }
    ck_assert_uint_gt(st.load_errors, 0);
    ck_assert(strstr(st.last_error, "read") != NULL);
    ck_assert_uint_gt(st.tiles_drawn, 0);
    ck_assert_uint_gt(st.tiles_fallback + st.tiles_missing, 0);
    /* the frame still shows terrain, not just sky */
    double g = 0;
    for (int i = 0; i < 96 * 64; i++)
        g += px[3 * i + 1] - px[3 * i + 2]; /* green terrain vs blue sky */
    ck_assert_msg(g > 0, "no terrain visible (green - blue = %g)", g);
    vf_engine_destroy(e);
    free(mem);
    /* a pack whose coarsest level cannot be read refuses to load, cleanly */
    e = fly_rig_engine(&mem, 32u << 20, 0, VF_QUALITY_FAST);
    faulty all = {&m, pi.data_offset, pi.file_bytes, 0};
    pd.user = &all;
    ck_assert_int_eq(vf_engine_load_pack(e, &pd), VF_ERR_IO);
    ck_assert(strstr(vf_engine_error(e), "coarsest") != NULL);
    vf_engine_destroy(e);
    free(mem);
    free(px);
    free(m.buf);
}
END_TEST

/* A read callback that sorts the loader threads' reads by the thread's
 * priority at the time (background: SCHED_IDLE, or the nice-19 fallback),
 * and by phase: 0 while vf_engine_load_pack runs, 1 during the flight.
 * Niceness counts against the test's own (base_nice), so the suite means
 * the same under `nice -n 19` as at the default priority. */
typedef struct prio_probe {
    packer_mem *m;
    pthread_t caller;
    int base_nice;
    atomic_int phase;
    atomic_uint low[2], normal[2];
} prio_probe;

static vf_status probe_read(void *user, uint64_t off, void *buf, size_t len)
{
    prio_probe *p = user;
    if (!pthread_equal(pthread_self(), p->caller)) {
        int low = sched_getscheduler(0) == SCHED_IDLE ||
                  getpriority(PRIO_PROCESS, (id_t)syscall(SYS_gettid)) > p->base_nice;
        int ph = atomic_load(&p->phase);
        atomic_fetch_add(low ? &p->low[ph] : &p->normal[ph], 1);
    }
    vf_err e;
    return packer_mem_read(p->m, off, buf, len, &e);
}

/* The loads vf_engine_load_pack waits for run at normal priority (a
 * waiting caller must not depend on threads that get only idle time: on a
 * busy host that took minutes); the flight's loads run at background
 * priority (VF_PACK_LOADERS_BACKGROUND). */
START_TEST(load_waits_at_normal_priority_then_loaders_yield)
{
    pack_info pi;
    packer_mem m = fly_rig_pack(512, 32, 0, &pi);
    prio_probe pr = {.m = &m,
                     .caller = pthread_self(),
                     .base_nice = getpriority(PRIO_PROCESS, (id_t)syscall(SYS_gettid))};
    void *mem;
    vf_engine *e = fly_rig_engine(&mem, 32u << 20, 1, VF_QUALITY_FAST);
    vf_pack_desc pd = {.read = probe_read, .user = &pr, .loaders = 1, .max_width = 96,
                       .max_height = 64, .flags = VF_PACK_NO_RESIDENT | VF_PACK_LOADERS_BACKGROUND};
    ck_assert_int_eq(vf_engine_load_pack(e, &pd), VF_OK);
    atomic_store(&pr.phase, 1);
    unsigned normal0 = atomic_load(&pr.normal[0]), low0 = atomic_load(&pr.low[0]);
    ck_assert_uint_gt(normal0, 0); /* the coarsest level, primed */
    ck_assert_uint_eq(low0, 0);
    uint8_t *px = malloc(96 * 64 * 3);
    vf_framebuffer fb = {px, 96, 64, 96 * 3};
    vf_frame_stats st;
    /* low and looking down: finer tiles are wanted; on until some are read */
    uint64_t until = test_hang_deadline();
    for (int f = 0; atomic_load(&pr.low[1]) < 4 && plat_now_ns() < until; f++) {
        double eye[3] = {600 + 40.0 * (f % 100), 800, 400}, fwd[3] = {0.3, 1, -0.6},
               up[3] = {0, 0, 1};
        ck_assert_int_eq(vf_engine_set_camera(e, eye, fwd, up, 60, NULL), VF_OK);
        ck_assert_int_eq(vf_engine_frame(e, &fb, 1000, &st), VF_OK);
        usleep(2000);
    }
    vf_engine_destroy(e);
    unsigned low1 = atomic_load(&pr.low[1]), normal1 = atomic_load(&pr.normal[1]);
    ck_assert_uint_ge(low1, 4);
    ck_assert_uint_eq(normal1, 0);
    free(mem);
    free(px);
    free(m.buf);
}
END_TEST

/* The memory every frame writes (the render context with the sweep's
 * sample buffer, the low-resolution frame, the frame arena) is committed at
 * load: a host that has written its own framebuffer once takes (almost) no
 * page faults in its first streamed frame. Jobs inline (threads 0), so the
 * caller's count is the frame's. Without arena_prefault in
 * vf_engine_load_pack: hundreds (the 640x360 sweep buffer alone is ~1 MB). */
static long thread_faults(void)
{
    struct rusage ru;
    ck_assert_int_eq(getrusage(RUSAGE_THREAD, &ru), 0);
    return ru.ru_minflt + ru.ru_majflt;
}

START_TEST(first_frame_takes_no_page_faults)
{
    pack_info pi;
    packer_mem m = fly_rig_pack(512, 64, 0, &pi);
    faulty src = {&m, 0, 0, 0};
    void *mem;
    vf_engine *e = fly_rig_engine(&mem, 96u << 20, 0, VF_QUALITY_BALANCED);
    enum { W = 640, H = 360 };
    vf_pack_desc pd = {.read = faulty_read, .user = &src, .loaders = 1, .max_width = W,
                       .max_height = H, .flags = VF_PACK_NO_RESIDENT}; /* streamed frames, swept */
    ck_assert_int_eq(vf_engine_load_pack(e, &pd), VF_OK);
    uint8_t *px = malloc((size_t)W * H * 3);
    ck_assert_ptr_nonnull(px);
    memset(px, 0x40, (size_t)W * H * 3); /* the host's buffer, written once (not 0: calloc) */
    vf_framebuffer fb = {px, W, H, (size_t)W * 3};
    double eye[3] = {2560, -600, 900}, fwd[3] = {0, 1, -0.3}, up[3] = {0, 0, 1};
    ck_assert_int_eq(vf_engine_set_camera(e, eye, fwd, up, 60, NULL), VF_OK);
    vf_frame_stats st;
    long f0 = thread_faults();
    ck_assert_int_eq(vf_engine_frame(e, &fb, 1e5, &st), VF_OK);
    long faults = thread_faults() - f0;
    ck_assert_int_eq(st.swept, 1);
    ck_assert_uint_gt(st.tiles_drawn, 0);
    /* TSan writes shadow memory for every word the frame first touches: its
     * pages fault whatever the engine committed */
    if (!test_under_tsan())
        ck_assert_msg(faults <= 32, "the first frame took %ld page faults", faults);
    vf_engine_destroy(e);
    free(px);
    free(mem);
    free(m.buf);
}
END_TEST

START_TEST(two_engines_one_process)
{
    pack_info pi;
    packer_mem m = fly_rig_pack(256, 32, 0, &pi);
    faulty src = {&m, 0, 0, 0};
    void *m1, *m2;
    vf_engine *a = fly_rig_engine(&m1, 16u << 20, 0, VF_QUALITY_FAST);
    vf_engine *b = fly_rig_engine(&m2, 16u << 20, 1, VF_QUALITY_FAST);
    vf_pack_desc pd = {.read = faulty_read, .user = &src, .max_width = 64, .max_height = 48};
    ck_assert_int_eq(vf_engine_load_pack(a, &pd), VF_OK);
    ck_assert_int_eq(vf_engine_load_pack(b, &pd), VF_OK);
    uint8_t pa[64 * 48 * 3], pb[64 * 48 * 3];
    vf_framebuffer fa = {pa, 64, 48, 192}, fbb = {pb, 64, 48, 192};
    vf_frame_stats st;
    double eye[3] = {1280, -300, 700}, fwd[3] = {0, 1, -0.4}, up[3] = {0, 0, 1};
    for (int f = 0; f < 10; f++) {
        ck_assert_int_eq(vf_engine_set_camera(a, eye, fwd, up, 60, NULL), VF_OK);
        ck_assert_int_eq(vf_engine_set_camera(b, eye, fwd, up, 60, NULL), VF_OK);
        ck_assert_int_eq(vf_engine_frame(a, &fa, 1e5, &st), VF_OK);
        ck_assert_int_eq(vf_engine_frame(b, &fbb, 1e5, &st), VF_OK);
    }
    /* same pack, same camera, everything loaded: the same picture from 0 and 1 workers */
    ck_assert_int_eq(memcmp(pa, pb, sizeof pa), 0);
    /* misuse is refused */
    ck_assert_int_eq(vf_engine_load_pack(a, &pd), VF_ERR_INVALID);
    vf_framebuffer big = {pa, 4096, 48, 4096 * 3};
    ck_assert_int_eq(vf_engine_frame(a, &big, 16, &st), VF_ERR_INVALID);
    ck_assert_int_eq(vf_engine_frame(a, &fa, 0, &st), VF_ERR_INVALID);
    vf_engine_destroy(a);
    vf_engine_destroy(b);
    free(m1);
    free(m2);
    free(m.buf);
}
END_TEST

START_TEST(pack_command_and_sim_loop)
{
    char out[512], badp[512], sim[512], cmd[1200];
    snprintf(out, sizeof out, "%s/test_fly.vfp", test_build_dir());
    snprintf(badp, sizeof badp, "%s/bad.vfp", test_build_dir());
    snprintf(sim, sizeof sim, "%s/examples/sim_loop", test_build_dir());
    char *argv[] = {"pack", "assets/jacksboro_elev_403x344_s16le.raw", "--color",
                    "assets/jacksboro_color_403x344_rgb_planar.raw", "--tile", "64", "--out",
                    out, NULL};
    ck_assert_int_eq(cmd_pack(8, argv), 0);
    struct stat sb;
    ck_assert_int_eq(stat(out, &sb), 0);
    /* bad input: one clean error, non-zero */
    char *bad[] = {"pack", "tests/test_fly.c", "--out", badp, NULL};
    ck_assert_int_ne(cmd_pack(4, bad), 0);
    ck_assert_int_ne(stat(badp, &sb), 0);
    ck_assert_msg(access(sim, X_OK) == 0, "%s is not built (make tests builds it)", sim);
    snprintf(cmd, sizeof cmd, "%s %s 90 64x36", sim, out);
    FILE *p = popen(cmd, "r");
    ck_assert_ptr_nonnull(p);
    char line[256];
    int ticks = -1;
    long errors = -1;
    while (fgets(line, sizeof line, p)) {
        sscanf(line, "ticks: %d", &ticks);
        sscanf(line, "load_errors: %ld", &errors);
    }
    ck_assert_int_eq(pclose(p), 0);
    ck_assert_int_eq(ticks, 90);
    ck_assert_int_eq(errors, 0);
    unlink(out);
}
END_TEST

START_TEST(window_under_xvfb_shows_terrain)
{
    if (system("command -v Xvfb >/dev/null 2>&1") != 0) {
        fprintf(stderr, "fly: Xvfb not installed; window test skipped\n");
        return;
    }
    pid_t x = fork();
    if (x == 0) {
        execlp("Xvfb", "Xvfb", ":87", "-screen", "0", "320x240x24", "-nolisten", "tcp",
               (char *)NULL);
        _exit(127);
    }
    for (int i = 0; i < 100 && access("/tmp/.X11-unix/X87", F_OK) != 0; i++)
        usleep(50000);
    setenv("DISPLAY", ":87", 1);
    pack_info pi;
    packer_mem m = fly_rig_pack(256, 32, 0, &pi);
    faulty src = {&m, 0, 0, 0};
    void *mem;
    vf_engine *e = fly_rig_engine(&mem, 16u << 20, 0, VF_QUALITY_FAST);
    vf_pack_desc pd = {.read = faulty_read, .user = &src, .max_width = 160, .max_height = 90};
    ck_assert_int_eq(vf_engine_load_pack(e, &pd), VF_OK);
    static uint8_t px[160 * 90 * 3], back[160 * 90 * 3];
    vf_framebuffer fb = {px, 160, 90, 480};
    vf_frame_stats st;
    double eye[3] = {1280, -300, 700}, fwd[3] = {0, 1, -0.4}, up[3] = {0, 0, 1};
    for (int f = 0; f < 5; f++) {
        ck_assert_int_eq(vf_engine_set_camera(e, eye, fwd, up, 60, NULL), VF_OK);
        ck_assert_int_eq(vf_engine_frame(e, &fb, 1e5, &st), VF_OK);
    }
    plat_window *w;
    vf_err err;
    if (__lsan_disable)
        __lsan_disable();
    ck_assert_msg(plat_window_open(&w, "vfly test", 160, 90, 0, &err) == VF_OK, "%s", err.msg);
    plat_input in;
    for (int i = 0; i < 3; i++) {
        plat_window_poll(w, &in);
        ck_assert_int_eq(plat_window_present(w, px, 160, 90, 480, &err), VF_OK);
    }
    /* read back what is on screen: the frame, not black */
    ck_assert_int_eq(plat_window_present(w, px, 160, 90, 480, &err), VF_OK);
    ck_assert_int_eq(plat_window_read(w, back, 160, 90, &err), VF_OK);
    double mean = 0, diff = 0;
    for (size_t i = 0; i < sizeof back; i++) {
        mean += back[i];
        diff += abs((int)back[i] - (int)px[i]);
    }
    mean /= sizeof back;
    diff /= sizeof back;
    plat_window_close(w);
    if (__lsan_enable)
        __lsan_enable();
    kill(x, SIGTERM);
    waitpid(x, NULL, 0);
    ck_assert_msg(mean > 30, "window is black (mean %g)", mean);
    ck_assert_msg(diff < 8, "window differs from the frame by %g on average", diff);
    vf_engine_destroy(e);
    free(mem);
    free(m.buf);
}
END_TEST

/* One flight of `frames` frames (loaders = 0: deterministic) at 160x90 over
 * m, surface < 0 = VF_PACK_VOLUME_PATH; the frames go to out (frames * 160 *
 * 90 * 3). Returns the allocations counted during the loop. */
static uint64_t fly_frames(packer_mem *m, int surface, int threads, int frames, uint8_t *out,
                           size_t *slot_bytes)
{
    void *mem;
    vf_engine *e = fly_rig_engine(&mem, 24u << 20, threads, VF_QUALITY_FAST);
    faulty src = {m, 0, 0, 0};
    vf_pack_desc pd = {.read = faulty_read, .user = &src, .loaders = 0, .max_width = 160,
                       .max_height = 90, .max_loads = 4,
                       .flags = (surface < 0 ? VF_PACK_VOLUME_PATH : 0u) |
                                VF_PACK_NO_TILE_SWEEP}; /* the per-ray map path, not the tiles' sweep */
    ck_assert_msg(vf_engine_load_pack(e, &pd) == VF_OK, "%s", vf_engine_error(e));
    vf_terrain_info ti;
    ck_assert_int_eq(vf_engine_terrain(e, &ti), VF_OK);
    *slot_bytes = ti.slot_bytes;
    vf_frame_stats st;
    int bad = 0;
    uint64_t allocs = test_alloc_count();
    for (int f = 0; f < frames; f++) {
        double s = (double)f / frames;
        double eye[3] = {600 + 3000 * s, 500 + 2500 * s, 650};
        double fwd[3] = {1, 0.8, -0.45}, up[3] = {0, 0, 1}, vel[3] = {300, 250, 0};
        vf_framebuffer fb = {out + (size_t)f * 160 * 90 * 3, 160, 90, 160 * 3};
        bad |= vf_engine_set_camera(e, eye, fwd, up, 60, vel) != VF_OK;
        bad |= vf_engine_frame(e, &fb, 1000, &st) != VF_OK;
        bad |= st.quality_step != 0; /* full quality: the paths are compared, not the ladder */
    }
    uint64_t n = test_alloc_count() - allocs;
    ck_assert_int_eq(bad, 0);
    ck_assert_uint_eq(st.load_errors, 0);
    vf_engine_destroy(e);
    free(mem);
    return n;
}

/* The flythrough through the tiles' surface maps (the default) against the
 * volume path: allocation-free, bit-identical for 1 and 2 threads, the
 * images within 40 dB PSNR of the volume path per frame (worst frame
 * measured 43.6 dB here), and really different from it (the maps are used). */
START_TEST(surface_flight_matches_volume_path)
{
    pack_info pi;
    packer_mem m = fly_rig_pack(512, 32, 0, &pi);
    int frames = test_under_tsan() ? 6 : 24;
    size_t fb = (size_t)160 * 90 * 3, n = (size_t)frames * fb, sb_on, sb_off, sb2;
    uint8_t *on = malloc(n), *on2 = malloc(n), *off = malloc(n);
    ck_assert_uint_eq(fly_frames(&m, 0, 1, frames, on, &sb_on), 0);
    ck_assert_uint_eq(fly_frames(&m, 1, 2, frames, on2, &sb2), 0);
    ck_assert_uint_eq(fly_frames(&m, -1, 1, frames, off, &sb_off), 0);
    ck_assert_uint_eq(sb_on, sb_off); /* the slot always has room for the map */
    ck_assert_int_eq(memcmp(on, on2, n), 0);
    double worst = 1e9;
    size_t differ = 0;
    for (int f = 0; f < frames; f++) {
        double se = 0;
        for (size_t i = 0; i < fb; i++) {
            double d = (double)on[(size_t)f * fb + i] - off[(size_t)f * fb + i];
            se += d * d;
            differ += d != 0;
        }
        double psnr = se > 0 ? 10 * log10(255.0 * 255.0 / (se / (double)fb)) : 99;
        worst = psnr < worst ? psnr : worst;
    }
    ck_assert_msg(worst >= 40, "surface vs volume path: worst frame %.2f dB", worst);
    ck_assert_msg(differ > 0, "surface path frames are identical to the volume path's");
    fprintf(stderr, "surface vs volume path: worst frame %.2f dB, %zu bytes differ\n", worst,
            differ);
    free(on);
    free(on2);
    free(off);
    free(m.buf);
}
END_TEST

int main(void)
{
    Suite *s = suite_create("fly");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 180);
    tcase_add_test(tc, rgb_to_i420_values);
    tcase_add_test(tc, y4m_dump_decodes);
    tcase_add_test(tc, pin_and_gate_options);
    tcase_add_test(tc, flight_over_pack_larger_than_arena);
    tcase_add_test(tc, flight_over_pack_fifty_times_the_arena);
    tcase_add_test(tc, surface_flight_matches_volume_path);
    tcase_add_test(tc, fault_injected_pack_keeps_flying);
    tcase_add_test(tc, load_waits_at_normal_priority_then_loaders_yield);
    tcase_add_test(tc, first_frame_takes_no_page_faults);
    tcase_add_test(tc, two_engines_one_process);
    tcase_add_test(tc, pack_command_and_sim_loop);
    tcase_add_test(tc, window_under_xvfb_shows_terrain);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
