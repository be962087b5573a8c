/* bench_fly — frame-time distribution of the default flythrough.
 *
 * Runs at 1280x720, 60 Hz budget (16.7 ms), 2 threads (caller + 1
 * worker), quality balanced, the bundled default path:
 *   resident:  the bundled terrain, every tile loaded before timing
 *              (no streaming during the measured lap): in resident mode
 *              (the default: the finest level pinned, frames by the line
 *              sweep) and with resident mode off (the streamed path: the
 *              drawn tiles swept through their own grids);
 *   streaming: a generated SIDE x SIDE pack (default 16384, 10 m posts)
 *              written to out/bench/fly_SIDE.vfp (reused when present),
 *              streamed from the file with the read-ahead hint
 *              (posix_fadvise WILLNEED, as vfly fly): one loader thread at
 *              background and at normal priority (the engine's default; and
 *              that with the tile sweep off: the per-ray surface-map path),
 *              loads inline after each frame, the default with an arena of
 *              1/50 of the pack, the default with the loader gate off (loads
 *              run through frames), two gated loader threads, the default
 *              with the ready-to-draw records off, and the default and that
 *              with a warm start (vf_engine_warm for the first camera before
 *              frame 0, as vfly fly does); then the default and the warm
 *              start without the hint, and background priority + warm start.
 * machine floor: no engine; the same two threads (a pool of one worker)
 *              run a fixed amount of work per tick, calibrated to take about
 *              the resident flight's median, a read from a 64 MB table and
 *              a fixed amount of arithmetic per pixel: its p99/median is the
 *              tail this machine gives any 2-thread frame, the floor under
 *              every other row.
 * Frames start on 60 Hz ticks (a fixed-rate loop: the rest of a tick is
 * idle, which a background loader needs).
 * Every run is repeated (VF_BENCH_REPS, default 3), the repetitions
 * interleaved so a shared machine's drift falls on all runs alike.
 * Prints and writes out/bench/fly.md (medians over the repetitions: median,
 * p99, each repetition's p99/median; max; every repetition's misses; final
 * quality step, fallback frames, tiles loaded) and out/bench/fly.csv (one
 * line per repetition).
 * Environment: VF_BENCH_SIDE (pack side), VF_BENCH_FRAMES (default 600),
 * VF_BENCH_SIZE (WxH, default 1280x720), VF_BENCH_REPS (1..15),
 * VF_BENCH_RESIDENT_ONLY=1 (only the two resident runs and the floor), VF_BENCH_RUNS (the
 * runs to time, by index from 0 in the table's order, e.g. "1,3"),
 * VF_BENCH_PIN=1 (pinned threads, vfly fly --pin on), VF_BENCH_TRACE=1
 * (per-frame CSVs out/bench/fly_trace_RUN.csv, the last repetition's). */
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "arena.h"
#include "load.h"
#include "pack.h"
#include "packer.h"
#include "path.h"
#include "plat.h"
#include "plat_thread.h"
#include "pool.h"
#include "testutil.h"
#include "vfly.h"

typedef struct run_result {
    const char *name;
    int frames;
    double median, p99, max;
    uint64_t missed, loaded, errors, swept, fallback;
    uint64_t requested;   /* slots the scheduler claimed over the timed frames */
    uint64_t fallback_deep; /* fallback frames with a stand-in 2 or more levels coarser */
    uint64_t wanted;      /* vf_stream_counters.wanted over the timed frames */
    uint64_t wanted_frames; /* vf_stream_counters.wanted_frames over the timed frames */
    uint64_t loaded0;     /* tiles loaded when the timed frames began (after frame 0) */
    double warm_ms;       /* vf_engine_warm before frame 0 (-1: none) */
    uint32_t warm_loaded;
    int step;
    size_t arena_high, mem;
    uint32_t slots;
} run_result;

static vf_status fd_read(void *user, uint64_t off, void *buf, size_t len)
{
    vf_err e;
    return plat_read_at(*(int *)user, off, buf, len, &e);
}
/* the read-ahead hint (vfly fly's): the kernel starts reading the bytes */
static void fd_prefetch(void *user, uint64_t off, size_t len)
{
    posix_fadvise(*(int *)user, (off_t)off, (off_t)len, POSIX_FADV_WILLNEED);
}
/* VF_BENCH_RUNS: a comma list of run indices; unset or empty: every run */
static int run_wanted(int i)
{
    const char *l = getenv("VF_BENCH_RUNS");
    if (!l || !*l)
        return 1;
    for (const char *p = l; *p;) {
        char *end;
        long v = strtol(p, &end, 10);
        if (end == p)
            return 0;
        if (v == i)
            return 1;
        p = *end == ',' ? end + 1 : end;
        if (*end && *end != ',')
            return 0;
    }
    return 0;
}

/* runs 0 and 1: resident; 2..14: the cases below; 15: the machine floor */
enum { NRES = 2, NCASE = 13, FLOOR = NRES + NCASE, NRUN = FLOOR + 1, MAXREP = 15 };

/* Run i is timed: VF_BENCH_RUNS names it, and VF_BENCH_RESIDENT_ONLY does
 * not leave it out (it keeps the resident runs and the floor). */
static int timed(int i, int resident_only)
{
    return run_wanted(i) && (!resident_only || i < NRES || i == FLOOR);
}

static vf_status fd_write(void *user, uint64_t off, const void *buf, size_t len, vf_err *e)
{
    if (pwrite(*(int *)user, buf, len, (off_t)off) != (ssize_t)len)
        return err_set(e, VF_ERR_IO, "write: %s", strerror(errno));
    return VF_OK;
}

static int pack_is_current(const char *name)
{
    uint8_t hdr[PACK_HEADER_BYTES];
    int fd = open(name, O_RDONLY);
    if (fd < 0)
        return 0;
    int ok = read(fd, hdr, sizeof hdr) == (ssize_t)sizeof hdr;
    close(fd);
    pack_info pi;
    vf_err e;
    return ok && pack_read_header(hdr, sizeof hdr, 0, &pi, &e) == VF_OK && pi.ready;
}

/* A fixed-rate loop's wait: until the next tick, or on at once when late
 * (the next tick counts from now). */
static void next_tick(uint64_t *tick, uint64_t dt_ns)
{
    *tick += dt_ns;
    uint64_t now = plat_now_ns();
    if (now < *tick)
        plat_sleep_until(*tick);
    else
        *tick = now;
}

/* Sorts the frame times t and fills out's distribution. */
static void distribution(double *t, int frames, run_result *out)
{
    qsort(t, (size_t)frames, sizeof *t, test_cmp_double);
    out->frames = frames;
    out->median = t[frames / 2];
    out->p99 = t[(int)((frames - 1) * 0.99)];
    out->max = t[frames - 1];
}

static int run(int run_no, const char *name, vf_pack_desc *pd, int w, int h, int frames,
               int warm_lap, int warm_start, size_t mem_bytes, run_result *out)
{
    void *mem = plat_mem_reserve(mem_bytes);
    /* VF_BENCH_PIN=1: the worker on CPU slot 1, this thread on slot 0
     * (vfly fly --pin on); default: the OS places them, as vfly fly does */
    int pin = getenv("VF_BENCH_PIN") && atoi(getenv("VF_BENCH_PIN"));
    vf_config cfg = {.memory = mem, .memory_size = mem_bytes, .threads = 1,
                     .quality = VF_QUALITY_BALANCED, .pin_threads = pin};
    vf_engine *e;
    if (vf_engine_create(&cfg, &e) != VF_OK || vf_engine_load_pack(e, pd) != VF_OK) {
        fprintf(stderr, "bench_fly: %s: %s\n", name, e ? vf_engine_error(e) : "engine");
        return 1;
    }
    if (pin)
        plat_thread_pin_self(0);
    vf_terrain_info ti;
    vf_engine_terrain(e, &ti);
    static unsigned char pmem[1 << 20];
    arena pa;
    arena_init(&pa, pmem, sizeof pmem, "path");
    size_t n;
    vf_err err;
    path p;
    if (test_default_path(&pa, ti.width_m, ti.height_m, ti.hmax, &p, &err) != VF_OK) {
        fprintf(stderr, "bench_fly: path: %s\n", err.msg);
        return 1;
    }
    (void)n;
    uint8_t *px = malloc((size_t)w * h * 3);
    double *t = malloc(sizeof(double) * (size_t)frames);
    /* the host's buffer, written once before the first frame, as a host's
     * would have been: its first-touch page faults (~340 on the caller's
     * rows at 1280x720) are not the engine's. Not 0: malloc + memset 0 may
     * become calloc, which leaves the pages untouched. */
    if (px)
        memset(px, 0x40, (size_t)w * h * 3);
    vf_framebuffer fb = {px, w, h, (size_t)w * 3};
    vf_frame_stats st = {0};
    double dt = 1.0 / 60;
    FILE *trace = NULL;
    if (getenv("VF_BENCH_TRACE")) {
        char tn[64];
        snprintf(tn, sizeof tn, "out/bench/fly_trace_%d.csv", run_no);
        trace = fopen(tn, "w");
        if (trace)
            fprintf(trace, "frame,ms,render_ms,step,res,drawn,needed,fallback,depth,missing,"
                           "requested,loading,loaded\n");
    }
    int lap = (int)ceil(p.length / p.speed * 60);
    /* a fixed-rate loop: each frame starts on its 60 Hz tick (a late frame
     * starts the next at once); the idle rest of a tick is what a loader
     * thread at background priority gets, as in vfly fly's window */
    out->warm_ms = -1;
    if (warm_start) { /* the first view's tiles before frame 0 (vfly fly's default) */
        path_pose a, b;
        path_at_time(&p, 0, &a);
        path_at_time(&p, path_frame_time(1, 60), &b);
        double vel[3] = {(b.eye[0] - a.eye[0]) * 60, (b.eye[1] - a.eye[1]) * 60,
                         (b.eye[2] - a.eye[2]) * 60};
        vf_warm_stats ws;
        if (vf_engine_set_camera(e, a.eye, a.fwd, a.up, 60, vel) != VF_OK ||
            vf_engine_warm(e, w, h, 30000, &ws) != VF_OK) {
            fprintf(stderr, "bench_fly: warm start: %s\n", vf_engine_error(e));
            return 1;
        }
        out->warm_ms = ws.ms;
        out->warm_loaded = ws.loaded;
    }
    uint64_t tick = plat_now_ns(), dt_ns = 1000000000ull / 60;
    for (int pass = warm_lap ? 0 : 1; pass < 2; pass++) {
        int count = pass == 0 ? lap : frames;
        uint64_t miss0 = st.frames_missed;
        out->swept = out->fallback = out->requested = out->fallback_deep = 0;
        vf_stream_counters c0 = {0};
        for (int f = 0; f < count; f++) {
            path_pose a, b;
            path_at_time(&p, path_frame_time((unsigned long long)f, 60), &a);
            path_at_time(&p, path_frame_time((unsigned long long)f + 1, 60), &b);
            double vel[3] = {(b.eye[0] - a.eye[0]) / dt, (b.eye[1] - a.eye[1]) / dt,
                             (b.eye[2] - a.eye[2]) / dt};
            vf_engine_set_camera(e, a.eye, a.fwd, a.up, 60, vel);
            if (vf_engine_frame(e, &fb, 1000.0 / 60, &st) != VF_OK) {
                fprintf(stderr, "bench_fly: %s\n", vf_engine_error(e));
                return 1;
            }
            if (pass == 1) {
                t[f] = st.ms;
                out->swept += st.swept != 0;
                out->fallback += st.tiles_fallback > 0 || st.tiles_missing > 0;
                out->fallback_deep += st.fallback_depth > 1;
                out->requested += st.tiles_requested;
                if (f == 0) { /* the rates count from here, as tiles/s loaded */
                    out->loaded0 = st.tiles_loaded;
                    vf_engine_stream_counters(e, &c0);
                    c0.wanted_frames = 0; /* of every timed frame */
                }
            }
            next_tick(&tick, dt_ns);
            if (pass == 1 && trace)
                fprintf(trace, "%d,%.3f,%.3f,%d,%.2f,%u,%u,%u,%u,%u,%u,%u,%llu\n", f, st.ms,
                        st.render_ms, st.quality_step, st.res_scale, st.tiles_drawn,
                        st.tiles_needed, st.tiles_fallback, st.fallback_depth, st.tiles_missing,
                        st.tiles_requested, st.tiles_loading, (unsigned long long)st.tiles_loaded);
        }
        if (pass == 1) {
            out->missed = st.frames_missed - miss0;
            vf_stream_counters c1;
            vf_engine_stream_counters(e, &c1);
            out->wanted = c1.wanted - c0.wanted;
            out->wanted_frames = c1.wanted_frames - c0.wanted_frames;
        }
    }
    if (trace)
        fclose(trace);
    distribution(t, frames, out);
    out->name = name;
    out->loaded = st.tiles_loaded;
    out->errors = st.load_errors;
    out->step = st.quality_step;
    out->arena_high = vf_engine_arena_high(e);
    out->slots = ti.slots;
    out->mem = mem_bytes;
    vf_engine_destroy(e);
    plat_mem_release(mem, mem_bytes);
    free(px);
    free(t);
    return 0;
}

/* The machine floor: fixed work per 60 Hz tick on the caller and one
 * worker: rows of `w` pixels, each one read from a 64 MB table and `iters`
 * rounds of arithmetic; no engine, no loads. */
typedef struct floor_ctx {
    const uint32_t *table;
    uint32_t mask, w, iters;
    uint32_t sink[4096];
} floor_ctx;

static void floor_row(void *ctx, uint32_t row, uint32_t worker)
{
    (void)worker;
    floor_ctx *c = ctx;
    uint32_t acc = row * 2654435761u;
    for (uint32_t x = 0; x < c->w; x++) {
        /* one read a pixel, 52 bytes apart: a frame streams through the table */
        uint32_t v = c->table[((row * c->w + x) * 13u) & c->mask];
        for (uint32_t k = 0; k < c->iters; k++) /* then the pixel's arithmetic */
            acc = acc * 1664525u + (v ^ k);
    }
    c->sink[row & 4095] = acc;
}

static int run_floor(const char *name, int w, int h, int frames, double target_ms,
                     run_result *out)
{
    size_t ab = (size_t)1 << 20, tn = (size_t)1 << 24; /* 16M entries: 64 MB */
    void *amem = malloc(ab);
    floor_ctx *c = malloc(sizeof *c);
    uint32_t *table = malloc(tn * sizeof *table);
    double *t = malloc(sizeof(double) * (size_t)frames);
    arena a;
    arena_init(&a, amem, ab, "floor");
    pool *p;
    vf_err e;
    if (!amem || !c || !table || !t || pool_create(&a, 1, &p, &e) != VF_OK) {
        fprintf(stderr, "bench_fly: floor: no memory or no worker\n");
        return 1;
    }
    for (size_t i = 0; i < tn; i++)
        table[i] = (uint32_t)(i * 2246822519u) >> 7;
    *c = (floor_ctx){.table = table, .mask = (uint32_t)(tn - 1), .w = (uint32_t)w, .iters = 64};
    /* calibrate: scale the arithmetic per pixel until a frame takes ~target_ms */
    for (int k = 0; k < 6; k++) {
        uint64_t t0 = plat_now_ns();
        pool_run(p, floor_row, c, (uint32_t)h);
        double ms = (double)(plat_now_ns() - t0) / 1e6;
        double it = c->iters * target_ms / (ms > 0.01 ? ms : 0.01);
        c->iters = it < 1 ? 1 : it > 4096 ? 4096 : (uint32_t)(it + 0.5);
    }
    uint64_t tick = plat_now_ns(), dt_ns = 1000000000ull / 60, missed = 0;
    for (int f = -60; f < frames; f++) { /* one warm second, then the timed frames */
        uint64_t t0 = plat_now_ns();
        pool_run(p, floor_row, c, (uint32_t)h);
        double ms = (double)(plat_now_ns() - t0) / 1e6;
        if (f >= 0) {
            t[f] = ms;
            missed += ms > 1000.0 / 60;
        }
        next_tick(&tick, dt_ns);
    }
    pool_destroy(p);
    *out = (run_result){.name = name, .missed = missed};
    distribution(t, frames, out);
    free(t);
    free(table);
    free(c);
    free(amem);
    return 0;
}

/* the spike study: where the loads run, and at which priority */
static const struct {
    const char *what;
    int loaders, bg; /* bg: background priority (VF_PACK_LOADERS_BACKGROUND) */
    uint32_t max_loads;
    int fifty, tile_sweep, gate, no_ready, warm, no_hint;
} cases[NCASE] = {
    {"1 loader thread, background priority, gated", 1, 1, 8, 0, 0, 0, 0, 0, 0},
    {"1 loader thread, normal priority, gated, read-ahead hint (the engine's defaults)", 1, 0, 8, 0, 0, 0, 0, 0, 0},
    {"the same, tile sweep off (per-ray surface maps)", 1, 0, 8, 0, -1, 0, 0, 0, 0},
    {"inline loads sliced into the frame's slack (loaders 0)", 0, 0, 8, 0, 0, 0, 0, 0, 0},
    {"1 loader thread, background, arena = pack / 50", 1, 0, 8, 1, 0, 0, 0, 0, 0},
    {"the default with the loader gate off (loads run through frames)", 1, 0, 8, 0, 0, -1, 0, 0, 0},
    {"2 loader threads, background, gated (vfly fly's default on 2 CPUs)", 2, 0, 8, 0, 0, 0, 0, 0, 0},
    {"the engine's defaults, ready-to-draw records off (the loader voxelizes)", 1, 0, 8, 0, 0, 0,
     1, 0, 0},
    {"the engine's defaults + warm start (vf_engine_warm before frame 0, as vfly fly)", 1, 0, 8,
     0, 0, 0, 0, 1, 0},
    {"ready-to-draw records off + warm start", 1, 0, 8, 0, 0, 0, 1, 1, 0},
    {"the engine's defaults, no read-ahead hint (the loader reads at once, ungated)", 1, 0, 8, 0,
     0, 0, 0, 0, 1},
    {"the engine's defaults + warm start, no read-ahead hint", 1, 0, 8, 0, 0, 0, 0, 1, 1},
    {"1 loader thread, background priority, gated + warm start", 1, 1, 8, 0, 0, 0, 0, 1, 0},
};

int main(void)
{
    const char *s_side = getenv("VF_BENCH_SIDE"), *s_frames = getenv("VF_BENCH_FRAMES"),
               *s_size = getenv("VF_BENCH_SIZE"), *s_reps = getenv("VF_BENCH_REPS");
    uint32_t side = s_side ? (uint32_t)atoi(s_side) : 16384;
    int frames = s_frames ? atoi(s_frames) : 600, w = 1280, h = 720;
    int reps = s_reps ? atoi(s_reps) : 3;
    reps = reps < 1 ? 1 : (reps > MAXREP ? MAXREP : reps);
    if (s_size)
        sscanf(s_size, "%dx%d", &w, &h);
    mkdir("out", 0755);
    mkdir("out/bench", 0755);
    static run_result res[NRUN][MAXREP];
    static char labels[NRUN][160];
    /* resident: the bundled terrain, packed in memory */
    size_t ab = (size_t)1 << 30;
    void *amem = plat_mem_reserve(ab);
    arena a;
    arena_init(&a, amem, ab, "bench");
    raster el, co;
    vf_err e;
    packer_mem pm;
    if (load_raster("assets/jacksboro_elev_403x344_s16le.raw", NULL, &a, &el, &e) != VF_OK ||
        load_raster("assets/jacksboro_color_403x344_rgb_planar.raw", NULL, &a, &co, &e) != VF_OK ||
        packer_build_mem(&el, &co, 64, &a, &pm, &e) != VF_OK) {
        fprintf(stderr, "bench_fly: %s\n", e.msg);
        return 1;
    }
    snprintf(labels[0], sizeof labels[0], "resident (bundled terrain, warm): resident mode, line sweep");
    snprintf(labels[1], sizeof labels[1],
             "resident (bundled terrain, warm): resident mode off, streamed path");
    snprintf(labels[FLOOR], sizeof labels[FLOOR],
             "machine floor: no engine, the same 2 threads, fixed work per tick");
    int fd = -1, resident_only = 0;
    struct stat sb = {0};
    if (getenv("VF_BENCH_RESIDENT_ONLY") && atoi(getenv("VF_BENCH_RESIDENT_ONLY"))) {
        resident_only = 1;
    } else {
        /* streaming: a generated pack on disk */
        char name[256];
        snprintf(name, sizeof name, "out/bench/fly_%u.vfp", side);
        if (!pack_is_current(name)) { /* absent, or an older pack version: rebuild */
            pack_info pi;
            if (pack_plan(&pi, side, side, 128, 1, 10, 10, PACK_DEFAULT_SIGMA, &e) != VF_OK)
                return 1;
            fprintf(stderr, "bench_fly: generating %s (%.1f GB)\n", name, pi.file_bytes / 1e9);
            char tmp[300];
            snprintf(tmp, sizeof tmp, "%s.tmp", name);
            int wfd = open(tmp, O_WRONLY | O_CREAT | O_TRUNC, 0644);
            /* with the ready-to-draw records (as vfly pack --ready writes it), on 2 threads */
            double ready_s = 0;
            uint64_t g0 = plat_now_ns();
            packer_split sp = {.threads = 2, .ready = 1, .ready_s = &ready_s};
            if (wfd < 0 ||
                packer_build_split(&pi, test_rolling_tile, NULL, fd_write, &wfd, &a, 1, &sp, &e) !=
                    VF_OK ||
                close(wfd) != 0 || rename(tmp, name) != 0) {
                fprintf(stderr, "bench_fly: %s: %s\n", name, e.msg);
                return 1;
            }
            double all_s = (double)(plat_now_ns() - g0) / 1e9;
            fprintf(stderr,
                    "bench_fly: packed in %.1f s: tile records %.1f s, ready records %.1f s; "
                    "%.2f GB tile records + %.2f GB ready records (%u tiles, largest %u B)\n",
                    all_s, all_s - ready_s, ready_s, pi.data_end / 1e9, pi.ready_total / 1e9,
                    pi.tile_count, pi.ready_max);
        }
        fd = open(name, O_RDONLY);
        if (fd < 0 || fstat(fd, &sb) != 0)
            return 1;
        for (int c = 0; c < NCASE; c++)
            snprintf(labels[c + NRES], sizeof labels[c + NRES], "streaming %ux%u (%.2f GB): %s",
                     side, side, sb.st_size / 1e9, cases[c].what);
    }
    /* repetitions interleaved (every run once, then again), so the VM's
     * drift falls on every configuration alike; the table gives medians */
    for (int rep = 0; rep < reps; rep++)
        for (int i = 0; i < NRUN; i++) {
            if (!timed(i, resident_only))
                continue;
            run_result *r = &res[i][rep];
            if (i == FLOOR) {
                /* as long as this repetition's resident flight took, or 7 ms */
                double target = res[0][rep].frames ? res[0][rep].median : 7.0;
                if (run_floor(labels[i], w, h, frames, target, r))
                    return 1;
                continue;
            }
            if (i < NRES) {
                vf_pack_desc pd = {.read = packer_mem_reader, .user = &pm, .loaders = 1, .max_width = w,
                                   .max_height = h,
                                   .flags = i == 0 ? 0u : VF_PACK_NO_RESIDENT};
                if (run(i, labels[i], &pd, w, h, frames, 1, 0, (size_t)1 << 30, r))
                    return 1;
                continue;
            }
            int c = i - NRES;
            vf_pack_desc ps = {.read = fd_read, .user = &fd,
                               .prefetch = cases[c].no_hint ? NULL : fd_prefetch,
                               .loaders = cases[c].loaders,
                               .max_loads = cases[c].max_loads, .max_width = w, .max_height = h,
                               .flags = (cases[c].bg ? VF_PACK_LOADERS_BACKGROUND : 0u) |
                                        (cases[c].tile_sweep < 0 ? VF_PACK_NO_TILE_SWEEP : 0u) |
                                        (cases[c].gate < 0 ? VF_PACK_NO_LOADER_GATE : 0u) |
                                        (cases[c].no_ready ? VF_PACK_NO_READY : 0u)};
            size_t mb = cases[c].fifty ? (size_t)sb.st_size / 50 : (size_t)1 << 30;
            posix_fadvise(fd, 0, 0, POSIX_FADV_DONTNEED); /* cold cache where the OS allows */
            if (run(i, labels[i], &ps, w, h, frames, 0, cases[c].warm, mb, r)) {
                if (!cases[c].fifty)
                    return 1;
                /* a small pack's 1/50 does not hold the 5 slots a flight needs */
                snprintf(labels[i], sizeof labels[i],
                         "streaming %ux%u: arena = pack / 50 does not fit 5 slots (skipped)", side,
                         side);
                *r = (run_result){.name = labels[i], .mem = mb};
            }
        }
    if (fd >= 0)
        close(fd);
    FILE *md = fopen("out/bench/fly.md", "w"), *csv = fopen("out/bench/fly.csv", "w");
    if (!md || !csv)
        return 1;
    fprintf(md, "# bench_fly: default flythrough, %dx%d, 60 Hz budget (16.67 ms), 2 threads, balanced\n\n", w, h);
    fprintf(md, "Frames paced to 60 Hz ticks. %d repetitions of %d frames, interleaved; medians over the repetitions, "
                "except max (the largest) and missed (every repetition's count). p99/median is each "
                "repetition's own ratio, then the median; \"÷ resident's\" divides it by the resident flight's "
                "ratio in the same repetition (what streaming adds to the machine's own tail). Fallback frames: a drawn tile stands in for "
                "finer ones, or a wanted tile is missing. Tiles/s loaded: the loads that ended after frame 0, per "
                "second of flight; tiles/s wanted: after frame 0, the tiles the plans wanted at their levels that were not "
                "resident as they came into view (vf_stream_counters.wanted), per second; tiles/s claimed: the slots "
                "the scheduler claimed (its requests, capped by max_loads outstanding) per second; deep fallback: "
                "fallback frames with a stand-in 2 or more levels coarser; missed tile-frames: "
                "the frames' wanted tiles drawn by a stand-in (vf_stream_counters.wanted_frames); "
                "warm start: vf_engine_warm's time and loads before frame 0.\n\n", reps, frames);
    fprintf(md, "| run | median ms | p99 ms | max ms | missed | p99/median | ÷ resident's | final step | swept frames | fallback frames | deep fallback | missed tile-frames | tiles loaded | tiles/s loaded | tiles/s wanted | tiles/s claimed | warm start | ring slots | arena MB (high / block) |\n");
    fprintf(md, "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n");
    fprintf(csv, "run,rep,frames,median_ms,p99_ms,max_ms,missed,final_step,swept_frames,tiles_loaded,load_errors,arena_bytes\n");
    for (int i = 0; i < NRUN; i++) {
        if (!timed(i, resident_only))
            continue;
        double med[MAXREP], p99[MAXREP], ratio[MAXREP], step[MAXREP], swept[MAXREP],
            fb[MAXREP], loaded[MAXREP], rel[MAXREP], rate[MAXREP], want[MAXREP], wms[MAXREP],
            wn[MAXREP], claim[MAXREP], deep[MAXREP], wfr[MAXREP], mx = 0;
        int nrel = 0;
        char missed[128] = "";
        int n = 0;
        for (int k = 0; k < reps; k++) {
            run_result *r = &res[i][k];
            fprintf(csv, "\"%s\",%d,%d,%.3f,%.3f,%.3f,%llu,%d,%llu,%llu,%llu,%zu\n", labels[i], k,
                    r->frames, r->median, r->p99, r->max, (unsigned long long)r->missed, r->step,
                    (unsigned long long)r->swept, (unsigned long long)r->loaded,
                    (unsigned long long)r->errors, r->arena_high);
            if (!r->frames)
                continue;
            med[n] = r->median;
            p99[n] = r->p99;
            ratio[n] = r->p99 / r->median;
            const run_result *b = &res[0][k]; /* the resident flight of the same repetition */
            if (b->frames && b->median > 0)
                rel[nrel++] = ratio[n] / (b->p99 / b->median);
            step[n] = r->step;
            swept[n] = (double)r->swept;
            fb[n] = (double)r->fallback;
            loaded[n] = (double)r->loaded;
            double secs = r->frames > 1 ? (r->frames - 1) / 60.0 : 1.0 / 60;
            rate[n] = (double)(r->loaded - r->loaded0) / secs;
            claim[n] = (double)r->requested / (r->frames / 60.0);
            want[n] = (double)r->wanted / secs;
            deep[n] = (double)r->fallback_deep;
            wfr[n] = (double)r->wanted_frames;
            wms[n] = r->warm_ms;
            wn[n] = r->warm_loaded;
            mx = r->max > mx ? r->max : mx;
            size_t l = strlen(missed);
            snprintf(missed + l, sizeof missed - l, "%s%llu", n ? "/" : "",
                     (unsigned long long)r->missed);
            n++;
        }
        const run_result *r0 = &res[i][0];
        if (!n) {
            fprintf(md, "| %s | | | | | | | | | | | | | | | | | | |\n", labels[i]);
            continue;
        }
        char relc[16] = "";
        if (nrel)
            snprintf(relc, sizeof relc, "%.2f", test_median(rel, nrel));
        fprintf(md, "| %s | %.2f | %.2f | %.2f | %s | %.2f | %s |", labels[i], test_median(med, n),
                test_median(p99, n), mx, missed, test_median(ratio, n), relc);
        if (i == FLOOR) /* no engine: no step, tiles or arena */
            fprintf(md, " | | | | | | | | | | | |\n");
        else {
            char warm[64] = "";
            if (wms[0] >= 0)
                snprintf(warm, sizeof warm, "%.0f ms, %.0f tiles", test_median(wms, n),
                         test_median(wn, n));
            fprintf(md, " %.0f | %.0f | %.0f | %.0f | %.0f | %.0f | %.1f | %.1f | %.1f | %s | %u | %.1f / %.0f |\n",
                    test_median(step, n), test_median(swept, n), test_median(fb, n),
                    test_median(deep, n), test_median(wfr, n), test_median(loaded, n),
                    test_median(rate, n), test_median(want, n), test_median(claim, n), warm,
                    r0->slots, r0->arena_high / 1048576.0, r0->mem / 1048576.0);
        }
    }
    fclose(md);
    fclose(csv);
    test_print_file("out/bench/fly.md");
    return 0;
}
