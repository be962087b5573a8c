/* cmd_fly — `vfly fly`: the fixed-rate flythrough (contract in DESIGN.md).
 *
 * INPUT is a .vfp pack (streamed from the file with positioned reads) or
 * any terrain vfly reads (packed in memory first, then streamed from
 * there); without INPUT the bundled terrain in assets/ and
 * assets/default.path. Simulated time is frame_count / fps (path_frame_time:
 * counted, not accumulated, so long runs do not drift); the camera
 * follows the path (or the keyboard in a window once touched). Headless
 * runs go as fast as they can and every frame is measured against the
 * budget (while loader threads have tiles in flight a frame waits out the
 * rest of its tick, the time a fixed-rate loop leaves them); a window
 * paces to the wall clock.
 *
 * allocs_in_loop counts malloc/calloc/realloc calls made by vfly's code
 * between the first and the last frame (tools/alloc_count.h). */
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "alloc_count.h"
#include "arena.h"
#include "cli.h"
#include "flight_args.h"
#include "fly_media.h"
#include "georef.h"
#include "load.h"
#include "packer.h"
#include "path.h"
#include "plat.h"
#include "plat_dump.h"
#include "plat_sdl2.h"
#include "plat_thread.h"
#include "render.h"
#include "save.h"
#include "vfly.h"

int cmd_fly(int argc, char **argv);

#define DEFAULT_ELEV "assets/jacksboro_elev_403x344_s16le.raw"
#define DEFAULT_COLOR "assets/jacksboro_color_403x344_rgb_planar.raw"
#define DEFAULT_PATH "assets/default.path"
/* the default flight's scene: the bundled terrain (its `flight` line) and clouds on the path */
#define DEFAULT_SCENE "assets/clouds/flight.scene"

#define USAGE                                                                                      \
    "usage: vfly fly [INPUT (default: the bundled terrain and clouds)] [--color FILE] "             \
    "[--path FILE (default: the bundled default.path)] [--size WxH (default: 1280x720)] "          \
    "[--fps HZ (default: 60)] [--frames N (default: the whole path)] "                             \
    "[--budget-ms MS (default: 1000/HZ)] [--window] [--vsync] "                                    \
    "[--dump FILE.y4m|FILE.raw|FILE.png|- (default: none)] [--format y4m|raw|png (default: "       \
    "from the --dump name)] [--stats FILE.csv] [--png FILE] [--arena-mb MB (default: 512)] "       \
    "[--threads N (default: every CPU)] [--loaders N (default: one per CPU, up to 4)] "            \
    "[--quality fast|balanced|high|reference (default: balanced)] [--tile N (default: 64)] "       \
    "[--fov DEG (default: 60)] [--surface on|off] [--resident auto|off (default: auto)] "          \
    "[--tile-sweep on|off (default: on)] [--loader-priority background|normal (default: "          \
    "normal)] [--loader-gate on|off (default: on)] [--pin on|off (default: off)] "             \
    "[--warm on|off (default: on)] "                                                               \
    "[--media FILE.slc@X,Y,Z[,SCALE] or FILE.vmp@X,Y,Z[,SCALE][:RATE[:loop|once]] (repeatable; "  \
    "default: none; RATE default 30)]"

typedef struct fd_src {
    int fd;
} fd_src;

static vf_status fd_read(void *user, uint64_t off, void *buf, size_t len)
{
    vf_err e;
    return plat_read_at(((fd_src *)user)->fd, off, buf, len, &e);
}

/* the engine's read-ahead hint: the kernel starts reading the tile's bytes
 * as its load is queued (the loader then copies them in the frame's slack) */
static void fd_prefetch(void *user, uint64_t off, size_t len)
{
    (void)posix_fadvise(((fd_src *)user)->fd, (off_t)off, (off_t)len, POSIX_FADV_WILLNEED);
}

static int is_pack(const char *fname)
{
    int fd = open(fname, O_RDONLY | O_CLOEXEC);
    if (fd < 0)
        return 0;
    char m[8];
    int ok = read(fd, m, 8) == 8 && !memcmp(m, PACK_MAGIC, 8);
    close(fd);
    return ok;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

typedef struct opts {
    const char *input, *color, *path, *dump, *stats, *png;
    int w, h, frames, window, vsync, loaders, threads, arena_mb, tile, loader_prio, pin, gate;
    int dump_kind; /* plat_dump_kind: from --format, else from the --dump name */
    int surface; /* --surface: 0 default, 1 on, -1 off (VF_PACK_VOLUME_PATH) */
    int resident; /* --resident: 0 auto, -1 off (VF_PACK_NO_RESIDENT) */
    int tile_sweep; /* --tile-sweep: 0 default (on), -1 off (VF_PACK_NO_TILE_SWEEP) */
    int no_warm;    /* --warm off: no vf_engine_warm before frame 0 */
    double fps, budget_ms, fov;
    vf_quality quality;
} opts;

static fly_media fly_med; /* --media and a scene INPUT's media (fly_media.h) */

/* *out = va for the word a, vb for b; -1 (*out untouched) for anything else. */
static int two_way(const char *v, const char *a, int va, const char *b, int vb, int *out)
{
    if (!strcmp(v, a))
        *out = va;
    else if (!strcmp(v, b))
        *out = vb;
    else
        return -1;
    return 0;
}

static int parse(int argc, char **argv, opts *o)
{
    memset(o, 0, sizeof *o);
    memset(&fly_med, 0, sizeof fly_med);
    o->w = 1280;
    o->h = 720;
    o->fps = 60;
    o->frames = -1;
    /* one gated loader per CPU, up to 4: they load in the tick's slack on
     * every core and wait while a frame renders (docs/streaming.md) */
    int cpus = plat_cpu_count(); /* at least 1 */
    o->loaders = cpus > 4 ? 4 : cpus;
    o->threads = cli_default_workers(); /* workers besides the caller */
    o->arena_mb = 512;
    o->fov = 60;
    o->tile = 64;
    o->quality = VF_QUALITY_BALANCED;
    o->dump_kind = -1;
    const flight_opts fl = {.input = &o->input, .fps = &o->fps, .fov = &o->fov,
                                .arena_mb = &o->arena_mb, .tile = &o->tile, .path = &o->path,
                                .color = &o->color};
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(a, "--window")) {
            o->window = 1;
            continue;
        }
        if (!strcmp(a, "--vsync")) {
            o->vsync = 1;
            continue;
        }
        int fr = flight_arg("fly", USAGE, argc, argv, &i, &fl);
        if (fr != 1) {
            if (fr)
                return fr;
            continue;
        }
        char *end = NULL;
        if (!strcmp(a, "--size")) {
            if (cli_parse_size(v, 8192, &o->w, &o->h))
                return cli_usage_error(USAGE, "fly: --size expects WxH, each 1..8192, got '%s'", v);
        } else if (!strcmp(a, "--budget-ms")) {
            o->budget_ms = strtod(v, &end);
            if (*end || !(o->budget_ms > 0 && o->budget_ms < 1e6))
                return cli_usage_error(USAGE,
                                       "fly: --budget-ms expects a positive number, got '%s'", v);
        } else if (!strcmp(a, "--frames")) {
            o->frames = (int)strtol(v, &end, 10);
            if (*end || o->frames < 1)
                return cli_usage_error(USAGE, "fly: --frames expects a positive count, got '%s'",
                                       v);
        } else if (!strcmp(a, "--loaders")) {
            o->loaders = (int)strtol(v, &end, 10);
            if (*end || o->loaders < 0 || o->loaders > 16)
                return cli_usage_error(USAGE, "fly: --loaders expects 0..16, got '%s'", v);
        } else if (!strcmp(a, "--loader-priority")) {
            if (two_way(v, "background", 1, "normal", 0, &o->loader_prio)) /* 1: background */
                return cli_usage_error(USAGE, "fly: --loader-priority expects background|normal");
        } else if (!strcmp(a, "--surface") || !strcmp(a, "--coherent")) { /* old spelling */
            if (two_way(v, "on", 1, "off", -1, &o->surface))
                return cli_usage_error(USAGE, "fly: %s expects on|off, got '%s'", a, v);
        } else if (!strcmp(a, "--resident")) {
            if (two_way(v, "auto", 0, "off", -1, &o->resident))
                return cli_usage_error(USAGE, "fly: --resident expects auto|off, got '%s'", v);
        } else if (!strcmp(a, "--tile-sweep")) {
            if (two_way(v, "on", 0, "off", -1, &o->tile_sweep))
                return cli_usage_error(USAGE, "fly: --tile-sweep expects on|off, got '%s'", v);
        } else if (!strcmp(a, "--loader-gate")) {
            if (two_way(v, "on", 0, "off", -1, &o->gate))
                return cli_usage_error(USAGE, "fly: --loader-gate expects on|off, got '%s'", v);
        } else if (!strcmp(a, "--warm")) {
            if (two_way(v, "on", 0, "off", 1, &o->no_warm))
                return cli_usage_error(USAGE, "fly: --warm expects on|off, got '%s'", v);
        } else if (!strcmp(a, "--pin")) {
            if (two_way(v, "on", 1, "off", 0, &o->pin))
                return cli_usage_error(USAGE, "fly: --pin expects on|off, got '%s'", v);
        } else if (!strcmp(a, "--threads")) {
            if (cli_threads_opt("fly", USAGE, v, &o->threads))
                return 2;
        } else if (!strcmp(a, "--quality")) {
            if (render_quality_parse(v, &o->quality))
                return cli_usage_error(USAGE,
                                       "fly: --quality expects fast|balanced|high|reference");
        } else if (!strcmp(a, "--dump")) {
            o->dump = v;
        } else if (!strcmp(a, "--format")) {
            o->dump_kind = plat_dump_kind_parse(v);
            if (o->dump_kind < 0)
                return cli_usage_error(USAGE, "fly: --format expects y4m|raw|png, got '%s'", v);
        } else if (!strcmp(a, "--stats")) {
            o->stats = v;
        } else if (!strcmp(a, "--png")) {
            o->png = v;
        } else if (!strcmp(a, "--media")) {
            if (fly_media_arg(&fly_med, v)) {
                fputs(USAGE "\n", stderr); /* after its "vfly: ..." line */
                return 2;
            }
        } else {
            return cli_usage_error(USAGE, "fly: unknown option '%s'", a);
        }
    }
    if (!o->budget_ms)
        o->budget_ms = 1000.0 / o->fps;
    if (o->dump && o->dump_kind < 0)
        o->dump_kind = plat_dump_kind_of(o->dump);
    if (o->dump && o->dump_kind < 0)
        return cli_usage_error(USAGE,
                               "fly: --dump %s: unknown frame format (name it .y4m, .raw or .png, "
                               "or give --format y4m|raw|png)",
                               o->dump);
    if (o->stats && o->dump && !strcmp(o->stats, "-") && !strcmp(o->dump, "-"))
        return cli_usage_error(USAGE, "fly: --stats - and --dump - both want stdout");
    if (o->dump && o->dump_kind == DUMP_PNG && !strcmp(o->dump, "-"))
        return cli_usage_error(USAGE, "fly: --dump -: PNG frames go one file each, not to stdout");
    return 0;
}

/* Free-flight camera for the window once the user takes over. */
typedef struct freecam {
    double eye[3], yaw, pitch, roll;
} freecam;

int cmd_fly(int argc, char **argv)
{
    if (cli_help(argc, argv, USAGE))
        return 0;
    opts o;
    int rc = parse(argc, argv, &o);
    if (rc)
        return rc;
    /* the engine's block first: under an address-space limit the tool
     * arena then takes what its plan for the input says (cli_arena_plan) */
    size_t mem_bytes = (size_t)o.arena_mb << 20;
    void *mem = plat_mem_reserve(mem_bytes);
    if (!mem)
        return cli_fail("fly: needs %d MiB of memory for the engine (--arena-mb), could not "
                        "reserve it (ulimit -v?)",
                        o.arena_mb);
    /* the bundled terrain, path and scene: beside the executable, in the
     * install prefix or in the working directory (cli_find_resource) */
    char def_elev[PATH_MAX], def_color[PATH_MAX], def_path[PATH_MAX], def_scene[PATH_MAX];
    const char *input = o.input ? o.input : cli_bundled(DEFAULT_ELEV, def_elev);
    const char *color = o.color ? o.color : (o.input ? NULL : cli_bundled(DEFAULT_COLOR, def_color));
    /* the tool arena: the terrain's and colour's posts (read whole, then
     * packed in memory) and the frame's pixels (cli_arena_plan) */
    arena ta;
    if (cli_arena_init(&ta,
                       cli_arena_plan((const char *const[]){input, color}, color ? 2 : 1, CLI_ARENA_PER_POST,
                                      (size_t)o.w * (size_t)o.h * CLI_ARENA_PER_PIXEL +
                                          cli_pack_scratch_bytes((unsigned)o.tile, o.threads + 1)),
                       "fly")) {
        plat_mem_release(mem, mem_bytes);
        return 1;
    }
    vf_err e;
    err_clear(&e);
    /* a scene (the default flight's, or INPUT): its `flight` terrain, its media */
    const char *scene_in = o.input ? o.input : cli_bundled(DEFAULT_SCENE, def_scene);
    if ((o.input || !o.color) && fly_media_is_scene(scene_in)) {
        if (fly_media_scene(&fly_med, scene_in, &ta)) {
            cli_arena_release(&ta);
            plat_mem_release(mem, mem_bytes);
            return 1;
        }
        input = fly_med.terrain;
        color = o.color ? o.color : fly_med.color;
    }
    fd_src fsrc = {-1};
    packer_mem msrc = {0};
    vf_pack_desc pd = {.loaders = o.loaders, .max_width = o.w, .max_height = o.h,
                       .flags = (o.loader_prio ? VF_PACK_LOADERS_BACKGROUND : 0u) |
                                (o.gate < 0 ? VF_PACK_NO_LOADER_GATE : 0u) |
                                (o.surface < 0 ? VF_PACK_VOLUME_PATH : 0u) |
                                (o.resident < 0 ? VF_PACK_NO_RESIDENT : 0u) |
                                (o.tile_sweep < 0 ? VF_PACK_NO_TILE_SWEEP : 0u)};
    if (is_pack(input)) {
        fsrc.fd = open(input, O_RDONLY | O_CLOEXEC);
        if (fsrc.fd < 0) {
            cli_arena_release(&ta);
            plat_mem_release(mem, mem_bytes);
            return cli_fail("%s: %s", input, strerror(errno));
        }
        pd.read = fd_read;
        pd.prefetch = fd_prefetch;
        pd.user = &fsrc;
    } else {
        raster elev, col;
        if (load_raster(input, NULL, &ta, &elev, &e) != VF_OK ||
            (color && load_color(color, NULL, &elev, &ta, &col, &e) != VF_OK)) {
            cli_arena_release(&ta);
            plat_mem_release(mem, mem_bytes);
            return cli_fail_err(&e);
        }
        if (packer_build_mem(&elev, color ? &col : NULL, (uint32_t)o.tile, &ta, &msrc, &e) !=
            VF_OK) {
            cli_arena_release(&ta);
            plat_mem_release(mem, mem_bytes);
            return cli_fail("%s: %s", input, e.msg);
        }
        pd.read = packer_mem_reader;
        pd.user = &msrc;
    }
    vf_engine *eng = NULL;
    vf_config cfg = {.memory = mem, .memory_size = mem_bytes, .threads = o.threads,
                     .quality = o.quality, .pin_threads = o.pin,
                     .max_media = fly_med.count > 16 ? fly_med.count : 0};
    vf_status s = mem ? vf_engine_create(&cfg, &eng) : VF_ERR_NOMEM;
    if (s != VF_OK) {
        rc = cli_fail("fly: cannot create the engine: %s", vf_status_str(s));
        goto done;
    }
    if (o.pin) /* the worker took CPU slots 1.., this thread renders on slot 0 */
        plat_thread_pin_self(0);
    if (fly_media_volumes(&fly_med, eng, &ta)) {
        rc = 1;
        goto done;
    }
    if (vf_engine_load_pack(eng, &pd) != VF_OK) {
        rc = cli_fail("%s: %s", input, vf_engine_error(eng));
        goto done;
    }
    if (fly_media_add(&fly_med, eng)) {
        rc = 1;
        goto done;
    }
    vf_terrain_info ti;
    vf_engine_terrain(eng, &ti);
    int seq_vol = -1; /* the first media sequence (media_frame, media_seq:) */
    for (int i = 0; i < fly_med.count && seq_vol < 0; i++)
        if (fly_med.item[i].fd >= 0)
            seq_vol = fly_med.item[i].d.volume;
    /* the camera path */
    const char *path_name = o.path ? o.path : cli_bundled(DEFAULT_PATH, def_path);
    path cp;
    if (flight_path_load(path_name, &ta, ti.width_m, ti.height_m, ti.hmax, &cp)) {
        rc = 1;
        goto done;
    }
    int frames = o.frames;
    if (frames < 0)
        frames = o.window ? 1 << 30 : (int)ceil(cp.length / cp.speed * o.fps);
    if (frames < 1)
        frames = 1;
    /* sinks, buffers: everything before the loop */
    size_t fb_bytes = (size_t)o.w * (size_t)o.h * 3;
    uint8_t *fbmem = arena_push(&ta, fb_bytes, 64);
    uint8_t *keep = o.png ? arena_push(&ta, fb_bytes, 64) : NULL;
    int cap = frames < (1 << 20) ? frames : (1 << 20);
    double *times = arena_push_array(&ta, (size_t)cap, sizeof(double), 8);
    if (!fbmem || !times || (o.png && !keep)) {
        rc = cli_fail("fly: %s", ta.error);
        goto done;
    }
    /* written once now, so the first frames do not pay the page faults of
     * the tool arena's lazily committed pages */
    memset(fbmem, 0, fb_bytes);
    memset(times, 0, (size_t)cap * sizeof(double));
    plat_dump dump = {.fd = -1};
    if (o.dump &&
        plat_dump_open_as(&dump, o.dump, o.dump_kind, o.w, o.h, (int)lround(o.fps), &e) != VF_OK) {
        rc = cli_fail_err(&e);
        goto done;
    }
    FILE *csv = NULL;
    static char csv_buf[1 << 16];
    if (o.stats) {
        /* "-" is stdout, unless the frames go there */
        csv = strcmp(o.stats, "-") ? fopen(o.stats, "w") : fdopen(dup(STDOUT_FILENO), "w");
        if (!csv) {
            rc = cli_fail("%s: %s", o.stats, strerror(errno));
            goto done_dump;
        }
        setvbuf(csv, csv_buf, _IOFBF, sizeof csv_buf); /* no lazy buffer malloc in the loop */
        fputs("frame,t_s,ms,render_ms,missed,quality_step,res_scale,tiles_drawn,tiles_needed,"
              "tiles_fallback,fallback_depth,tiles_missing,tiles_requested,tiles_resident,"
              "tiles_loaded,load_errors,rays,media_frame\n",
              csv);
    }
    /* warm start: the path's first view loaded before frame 0 (at most 10 s) */
    vf_warm_stats ws = {0};
    if (!o.no_warm) {
        path_pose p0, p1;
        path_at_time(&cp, 0, &p0);
        path_at_time(&cp, 1.0 / o.fps, &p1);
        double vel[3];
        for (int c = 0; c < 3; c++)
            vel[c] = (p1.eye[c] - p0.eye[c]) * o.fps;
        if (vf_engine_set_camera(eng, p0.eye, p0.fwd, p0.up, o.fov, vel) != VF_OK ||
            vf_engine_warm(eng, o.w, o.h, 10000.0, &ws) != VF_OK) {
            rc = cli_fail("fly: warm start: %s", vf_engine_error(eng));
            goto done_csv;
        }
    }
    plat_window *win = NULL;
    if (o.window && plat_window_open(&win, "vfly", o.w, o.h, o.vsync, &e) != VF_OK) {
        rc = cli_fail_err(&e);
        goto done_csv;
    }
    vf_framebuffer fb = {fbmem, o.w, o.h, (size_t)o.w * 3};
    vf_frame_stats st = {0};
    double t = 0, dt = 1.0 / o.fps;
    unsigned long long tick = 0; /* frames of simulated time (paused frames do not count) */
    int paused = 0, hud = 1, free_fly = 0, n = 0;
    freecam fc = {{0}, 0, 0, 0};
    uint64_t max_loaded = 0, errors = 0, fallback_frames = 0, swept_frames = 0;
    uint64_t allocs0 = alloc_count_now();
    uint64_t wall0 = plat_now_ns();
    for (n = 0; n < frames; n++) {
        path_pose p, q;
        if (win) {
            plat_input in;
            plat_window_poll(win, &in);
            if (in.quit)
                break;
            paused ^= in.pause_toggled;
            hud ^= in.hud_toggled;
            if (in.interacted && !free_fly) {
                path_at_time(&cp, t, &p);
                memcpy(fc.eye, p.eye, sizeof fc.eye);
                fc.yaw = atan2(p.fwd[0], p.fwd[1]) * 180 / M_PI;
                fc.pitch = asin(p.fwd[2]) * 180 / M_PI;
                free_fly = 1;
            }
            if (free_fly) {
                double speed = cp.speed * (in.fast ? 4 : 1) * dt;
                fc.yaw += in.look[0] * 0.15;
                fc.pitch -= in.look[1] * 0.15;
                fc.pitch = fc.pitch > 89 ? 89 : fc.pitch < -89 ? -89 : fc.pitch;
                fc.roll += in.roll * 60 * dt;
                path_frame_from_angles(fc.yaw, fc.pitch, fc.roll, &p);
                for (int c = 0; c < 3; c++)
                    fc.eye[c] += speed * (in.move[0] * p.right[c] + in.move[1] * p.fwd[c] +
                                          in.move[2] * (c == 2));
            }
        }
        if (free_fly) {
            path_frame_from_angles(fc.yaw, fc.pitch, fc.roll, &p);
            memcpy(p.eye, fc.eye, sizeof p.eye);
            q = p;
        } else {
            path_at_time(&cp, t, &p);
            path_at_time(&cp, t + dt, &q);
        }
        double vel[3];
        for (int c = 0; c < 3; c++)
            vel[c] = (q.eye[c] - p.eye[c]) / dt;
        if (vf_engine_set_time(eng, t) != VF_OK || /* media sequences follow the frame clock */
            vf_engine_set_camera(eng, p.eye, p.fwd, p.up, o.fov, vel) != VF_OK ||
            vf_engine_frame(eng, &fb, o.budget_ms, &st) != VF_OK) {
            rc = cli_fail("fly: frame %d: %s", n, vf_engine_error(eng));
            break;
        }
        if (n < cap)
            times[n] = st.ms;
        max_loaded = st.tiles_loaded;
        errors = st.load_errors;
        fallback_frames += st.tiles_fallback > 0;
        swept_frames += st.swept != 0;
        if (keep && n == frames / 2)
            memcpy(keep, fbmem, fb_bytes);
        vf_media_seq_stats sq = {.shown = -1};
        if (seq_vol >= 0)
            vf_engine_media_seq_stats(eng, seq_vol, &sq);
        if (csv)
            fprintf(csv, "%d,%.4f,%.3f,%.3f,%d,%d,%.3f,%u,%u,%u,%u,%u,%u,%u,%llu,%llu,%llu,%d\n", n,
                    t, st.ms, st.render_ms, st.missed, st.quality_step, (double)st.res_scale,
                    st.tiles_drawn, st.tiles_needed, st.tiles_fallback, st.fallback_depth,
                    st.tiles_missing,
                    st.tiles_requested, st.tiles_resident, (unsigned long long)st.tiles_loaded,
                    (unsigned long long)st.load_errors, (unsigned long long)st.rays, sq.shown);
        if (o.dump && plat_dump_frame(&dump, fbmem, &e) != VF_OK) {
            rc = cli_fail_err(&e);
            break;
        }
        if (win) {
            if (hud) {
                char line[96];
                snprintf(line, sizeof line, "FPS %.0f MS %.1f TILES %u Q %d%s", 1000.0 / st.ms,
                         st.ms, st.tiles_resident, st.quality_step, paused ? " PAUSED" : "");
                plat_hud_text(fbmem, o.w, o.h, fb.stride, 8, 8, 2, line);
            }
            if (plat_window_present(win, fbmem, o.w, o.h, fb.stride, &e) != VF_OK) {
                rc = cli_fail_err(&e);
                break;
            }
            plat_sleep_until(wall0 + (uint64_t)((n + 1) * dt * 1e9));
        } else if (o.loaders > 0 && st.tiles_loading > 0 && st.ms < dt * 1e3) {
            /* headless with loads in flight: the rest of the tick, as a
             * fixed-rate loop leaves it, is the loader threads' (at
             * background priority they get no other time) */
            plat_sleep_until(plat_now_ns() + (uint64_t)((dt * 1e3 - st.ms) * 1e6));
        }
        if (!paused)
            t = path_frame_time(++tick, o.fps);
    }
    uint64_t allocs1 = alloc_count_now();
    if (rc == 0) {
        int m = n < cap ? n : cap;
        qsort(times, (size_t)m, sizeof *times, cmp_double);
        double med = m ? times[m / 2] : 0, p99 = m ? times[(size_t)((m - 1) * 0.99)] : 0;
        double mx = m ? times[m - 1] : 0;
        /* the report goes to stderr when the frames go to stdout */
        FILE *rep = o.dump && !strcmp(o.dump, "-") ? stderr : stdout;
        fprintf(rep, "frames: %d\n", n);
        fprintf(rep, "median_ms: %.3f\n", med);
        fprintf(rep, "p99_ms: %.3f\n", p99);
        fprintf(rep, "max_ms: %.3f\n", mx);
        fprintf(rep, "missed: %llu\n", (unsigned long long)st.frames_missed);
        fprintf(rep, "arena_bytes: %zu\n", vf_engine_arena_high(eng));
        if (allocs0 == UINT64_MAX || allocs1 == UINT64_MAX)
            fprintf(rep, "allocs_in_loop: unmeasured\n");
        else
            fprintf(rep, "allocs_in_loop: %llu\n", (unsigned long long)(allocs1 - allocs0));
        fprintf(rep, "budget_ms: %.3f\n", o.budget_ms);
        fprintf(rep, "tiles_loaded: %llu\n", (unsigned long long)max_loaded);
        fprintf(rep, "load_errors: %llu\n", (unsigned long long)errors);
        if (errors)
            fprintf(rep, "last_load_error: %s\n", st.last_error);
        fprintf(rep, "fallback_frames: %llu\n", (unsigned long long)fallback_frames);
        if (o.no_warm)
            fprintf(rep, "warm: off\n");
        else
            fprintf(rep, "warm: %.1f ms, %u tiles wanted, %u resident, %u ancestors, %u loaded, "
                         "%u ready, %u skipped, %u failed%s\n",
                    ws.ms, ws.wanted, ws.resident, ws.ancestors, ws.loaded, ws.ready, ws.skipped,
                    ws.failed, ws.timed_out ? ", timed out" : "");
        vf_stream_counters sc;
        if (vf_engine_stream_counters(eng, &sc) == VF_OK) /* what the view asked of the loaders */
            fprintf(rep, "tiles_wanted: %llu (missed tile-frames %llu, hinted %llu)\n",
                    (unsigned long long)sc.wanted, (unsigned long long)sc.wanted_frames,
                    (unsigned long long)sc.prefetched);
        fprintf(rep, "ring_slots: %u\n", ti.slots);
        fprintf(rep, "slot_bytes: %zu\n", ti.slot_bytes);
        fprintf(rep, "final_quality_step: %d\n", st.quality_step);
        /* which renderer ran: the resident line sweep or the streamed ray path */
        fprintf(rep, "path: %s\n", ti.resident ? "resident-sweep" : "streamed");
        if (!ti.resident && ti.resident_why[0])
            fprintf(rep, "resident_refused: %s\n", ti.resident_why);
        fprintf(rep, "swept_frames: %llu\n", (unsigned long long)swept_frames);
        fprintf(rep, "media: %d\n", st.media);
        vf_media_seq_stats sq;
        if (seq_vol >= 0 && vf_engine_media_seq_stats(eng, seq_vol, &sq) == VF_OK)
            fprintf(rep, "media_seq: frames %u, shown %d, loads %llu, inline %llu, slots %d\n",
                    sq.frames, sq.shown, (unsigned long long)sq.loads,
                    (unsigned long long)sq.loads_inline, sq.slots);
        if (keep && save_image_as(o.png, "png", keep, o.w, o.h, 3, &e) != VF_OK)
            rc = cli_fail_err(&e);
    }
    plat_window_close(win);
done_csv:
    if (csv && fclose(csv) != 0 && rc == 0)
        rc = cli_fail("%s: write failed", o.stats);
done_dump:
    if (plat_dump_close(&dump, &e) != VF_OK && rc == 0)
        rc = cli_fail_err(&e);
done:
    vf_engine_destroy(eng);
    fly_media_close(&fly_med);
    if (mem)
        plat_mem_release(mem, mem_bytes);
    if (fsrc.fd >= 0)
        close(fsrc.fd);
    cli_arena_release(&ta);
    return rc;
}
