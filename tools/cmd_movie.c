/* cmd_movie — `vfly movie`: an offline flythrough movie, every frame complete.
 *
 * The camera follows the path as `vfly fly` does (frame n at n / fps) but
 * each frame is rendered by vf_engine_frame_complete: every tile the view
 * wants is loaded to its level first, at the quality preset's full
 * settings, no budget and no fallback. So the bytes depend only on the
 * input, the path, the size, the fps and the quality, never on the thread
 * count or the ranks.
 *
 * Output: FILE.y4m (4:2:0, as plat_dump: the same header and planes;
 * written at each frame's offset into FILE.y4m.tmp.PID and renamed at the
 * end) or DIR/ (one PNG a frame, DIR/frame_000000.png ..., each written
 * atomically). Under mpirun (tools/mpi_job.h) rank r renders the contiguous
 * frames [r F / R, (r + 1) F / R) and writes them at their offsets with
 * MPI-IO; rank 0 writes the header and renames the file. */
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "arena.h"
#include "cli.h"
#include "flight_args.h"
#include "load.h"
#include "mpi_job.h"
#include "packer.h"
#include "path.h"
#include "plat.h"
#include "plat_dump.h"
#include "render.h"
#include "save.h"
#include "vfly.h"

int cmd_movie(int argc, char **argv);

#define DEFAULT_ELEV "assets/jacksboro_elev_403x344_s16le.raw"
#define DEFAULT_COLOR "assets/jacksboro_color_403x344_rgb_planar.raw"
#define DEFAULT_PATH "assets/default.path"

#define USAGE                                                                                      \
    "usage: vfly movie [INPUT (default: the bundled terrain)] [--color FILE] "                     \
    "[--path FILE (default: assets/default.path)] [--frames N (default: the path's)] "             \
    "[--size WxH (default: 1280x720)] [--fps F (default: 30)] "                                    \
    "[--quality fast|balanced|high|reference (default: high)] [--fov DEG (default: 60)] "          \
    "[--tile N (default: 64)] [--resident auto|off (default: auto)] "                              \
    "[--arena-mb MB (default: 1024)] [--threads N (default: every CPU)] --out FILE.y4m|DIR/"

typedef struct mopts {
    const char *input, *color, *path, *out;
    int w, h, frames, threads, arena_mb, tile, dir, resident;
    double fps, fov;
    vf_quality quality;
} mopts;

static int ends_with(const char *s, const char *suf)
{
    size_t n = strlen(s), m = strlen(suf);
    return n >= m && !strcmp(s + n - m, suf);
}

static int parse(int argc, char **argv, mopts *o)
{
    memset(o, 0, sizeof *o);
    o->w = 1280;
    o->h = 720;
    o->fps = 30;
    o->frames = -1;
    o->threads = plat_cpu_count();
    o->arena_mb = 1024;
    o->fov = 60;
    o->tile = 64;
    o->quality = VF_QUALITY_HIGH;
    const flight_opts fl = {.input = &o->input, .fps = &o->fps, .fov = &o->fov,
                                .arena_mb = &o->arena_mb, .tile = &o->tile, .path = &o->path,
                                .color = &o->color};
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        int fr = flight_arg("movie", USAGE, argc, argv, &i, &fl);
        if (fr != 1) {
            if (fr)
                return fr;
            continue;
        }
        char *end = NULL;
        if (!strcmp(a, "--size")) {
            if (cli_parse_size(v, 8192, &o->w, &o->h))
                return cli_usage_error(USAGE, "movie: --size expects WxH (1..8192), got '%s'", v);
        } else if (!strcmp(a, "--frames")) {
            long n = strtol(v, &end, 10);
            if (*end || n < 1 || n > 100000000)
                return cli_usage_error(USAGE, "movie: --frames expects a positive count, got '%s'", v);
            o->frames = (int)n;
        } else if (!strcmp(a, "--threads")) {
            int workers;
            if (cli_threads_opt("movie", USAGE, v, &workers))
                return 2;
            o->threads = workers + 1;
        } else if (!strcmp(a, "--quality")) {
            if (render_quality_parse(v, &o->quality))
                return cli_usage_error(USAGE, "movie: --quality expects fast|balanced|high|reference, got '%s'",
                                v);
        } else if (!strcmp(a, "--resident")) {
            if (!strcmp(v, "auto"))
                o->resident = 0;
            else if (!strcmp(v, "off"))
                o->resident = -1;
            else
                return cli_usage_error(USAGE, "movie: --resident expects auto|off, got '%s'", v);
        } else if (!strcmp(a, "--out")) {
            o->out = v;
        } else {
            return cli_usage_error(USAGE, "movie: unknown option '%s'", a);
        }
    }
    if (!o->out)
        return cli_usage_error(USAGE, "movie: --out FILE.y4m or --out DIR/ is required");
    struct stat sb;
    o->dir = ends_with(o->out, "/") || (stat(o->out, &sb) == 0 && S_ISDIR(sb.st_mode));
    if (!o->dir && !ends_with(o->out, ".y4m"))
        return cli_usage_error(USAGE, "movie: --out expects FILE.y4m or DIR/, got '%s'", o->out);
    return 0;
}

static vf_status fd_read(void *user, uint64_t off, void *buf, size_t len)
{
    vf_err e;
    return plat_read_at(*(int *)user, off, buf, len, &e);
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

/* The Y4M header of the movie (the rate as an exact ratio). */
static int y4m_header(char *buf, size_t cap, int w, int h, double fps)
{
    long num = lround(fps), den = 1;
    if (fabs(fps - (double)num) > 1e-9) {
        num = lround(fps * 1000);
        den = 1000;
    }
    return snprintf(buf, cap, "YUV4MPEG2 W%d H%d F%ld:%ld Ip A1:1 C420jpeg\n", w, h, num, den);
}

int cmd_movie(int argc, char **argv)
{
    if (cli_help(argc, argv, USAGE))
        return 0;
    mopts o;
    int rc = parse(argc, argv, &o);
    if (rc)
        return rc;
    mpi_job job;
    if (mpi_job_begin(&job, "movie"))
        return 1;
    /* the bundled files wherever vfly is installed (cli_find_resource) */
    char def_elev[PATH_MAX], def_color[PATH_MAX], def_path[PATH_MAX];
    const char *input = o.input ? o.input : cli_bundled(DEFAULT_ELEV, def_elev);
    const char *color =
        o.color ? o.color : (o.input ? NULL : cli_bundled(DEFAULT_COLOR, def_color));
    arena ta;
    if (cli_arena_init(&ta,
                       cli_arena_plan((const char *const[]){input, color}, color ? 2 : 1, CLI_ARENA_PER_POST,
                                      (size_t)o.w * (size_t)o.h * CLI_ARENA_PER_PIXEL +
                                          cli_pack_scratch_bytes((unsigned)o.tile, o.threads)),
                       "movie"))
        return mpi_job_fail(&job, NULL, 1);
    vf_err e;
    err_clear(&e);
    const char *path_name = o.path ? o.path : cli_bundled(DEFAULT_PATH, def_path);
    int pfd = -1;
    packer_mem msrc = {0};
    void *mem = NULL;
    size_t mem_bytes = (size_t)o.arena_mb << 20;
    vf_engine *eng = NULL;
    mpi_out out = {.fd = -1};
    int out_open = 0;
    vf_pack_desc pd = {.loaders = o.threads, .max_width = o.w, .max_height = o.h,
                       .flags = VF_PACK_LOADERS_NORMAL | VF_PACK_NO_LOADER_GATE |
                                (o.resident < 0 ? VF_PACK_NO_RESIDENT : 0u)};
    if (is_pack(input)) {
        pfd = open(input, O_RDONLY | O_CLOEXEC);
        if (pfd < 0) {
            rc = cli_fail("%s: %s", input, strerror(errno));
            goto done;
        }
        pd.read = fd_read;
        pd.user = &pfd;
    } else {
        raster elev, col;
        if (load_raster(input, NULL, &ta, &elev, &e) != VF_OK ||
            (color && load_raster(color, NULL, &ta, &col, &e) != VF_OK)) {
            rc = cli_fail_err(&e);
            goto done;
        }
        if (packer_build_mem(&elev, color ? &col : NULL, (uint32_t)o.tile, &ta, &msrc, &e) !=
            VF_OK) {
            rc = cli_fail("%s: %s", input, e.msg);
            goto done;
        }
        pd.read = packer_mem_reader;
        pd.user = &msrc;
    }
    mem = plat_mem_reserve(mem_bytes);
    vf_config cfg = {.memory = mem, .memory_size = mem_bytes, .threads = o.threads - 1,
                     .quality = o.quality};
    vf_status s = mem ? vf_engine_create(&cfg, &eng) : VF_ERR_NOMEM;
    if (!mem) {
        rc = cli_fail("movie: needs %d MiB of memory for the engine (--arena-mb), could not "
                      "reserve it (ulimit -v?)",
                      o.arena_mb);
        goto done;
    }
    if (s != VF_OK) {
        rc = cli_fail("movie: cannot create the engine: %s", vf_status_str(s));
        goto done;
    }
    if (vf_engine_load_pack(eng, &pd) != VF_OK) {
        rc = cli_fail("%s: %s", input, vf_engine_error(eng));
        goto done;
    }
    vf_terrain_info ti;
    vf_engine_terrain(eng, &ti);
    path cp;
    if (flight_path_load(path_name, &ta, ti.width_m, ti.height_m, ti.hmax, &cp)) {
        rc = 1;
        goto done;
    }
    long frames = o.frames;
    if (frames < 0)
        frames = (long)ceil(cp.length / cp.speed * o.fps);
    if (frames < 1)
        frames = 1;
    /* this rank's frames */
    long f0 = frames * job.rank / job.size, f1 = frames * (job.rank + 1) / job.size;
    size_t npx = (size_t)o.w * (size_t)o.h;
    size_t cw = (size_t)(o.w + 1) / 2, chh = (size_t)(o.h + 1) / 2;
    size_t rec = 6 + npx + 2 * cw * chh; /* "FRAME\n" + Y + Cb + Cr */
    uint8_t *rgb = arena_push(&ta, npx * 3, 64);
    uint8_t *yuv = o.dir ? NULL : arena_push(&ta, rec, 64);
    if (!rgb || (!o.dir && !yuv)) {
        rc = cli_fail("movie: %s", ta.error);
        goto done;
    }
    char hdr[128];
    int hlen = y4m_header(hdr, sizeof hdr, o.w, o.h, o.fps);
    if (o.dir) {
        if (plat_mkdir_p(o.out, &e) != VF_OK) {
            rc = cli_fail_err(&e);
            goto done;
        }
    } else {
        if (mpi_out_open(&job, &out, o.out, &e) != VF_OK) {
            rc = cli_fail_err(&e);
            goto done;
        }
        out_open = 1;
        if (job.rank == 0 && mpi_out_write_at(&out, 0, hdr, (size_t)hlen, &e) != VF_OK) {
            rc = cli_fail_err(&e);
            goto done;
        }
    }
    vf_framebuffer fb = {rgb, o.w, o.h, (size_t)o.w * 3};
    uint64_t t0 = plat_now_ns();
    double slowest = 0;
    for (long n = f0; n < f1; n++) {
        path_pose p;
        path_at_time(&cp, path_frame_time((unsigned long long)n, o.fps), &p);
        vf_frame_stats st;
        if (vf_engine_set_camera(eng, p.eye, p.fwd, p.up, o.fov, NULL) != VF_OK ||
            vf_engine_frame_complete(eng, &fb, &st) != VF_OK) {
            rc = cli_fail("movie: frame %ld: %s", n, vf_engine_error(eng));
            goto done;
        }
        slowest = st.ms > slowest ? st.ms : slowest;
        if (o.dir) {
            char name[4300];
            snprintf(name, sizeof name, "%s%sframe_%06ld.png", o.out,
                     ends_with(o.out, "/") ? "" : "/", n);
            if (save_image(name, rgb, o.w, o.h, 3, &e) != VF_OK) {
                rc = cli_fail_err(&e);
                goto done;
            }
        } else {
            memcpy(yuv, "FRAME\n", 6);
            plat_rgb_to_i420(rgb, o.w, o.h, yuv + 6, yuv + 6 + npx, yuv + 6 + npx + cw * chh);
            if (mpi_out_write_at(&out, (uint64_t)hlen + (uint64_t)n * rec, yuv, rec, &e) !=
                VF_OK) {
                rc = cli_fail_err(&e);
                goto done;
            }
        }
    }
    double own_s = (double)(plat_now_ns() - t0) / 1e9;
    if (out_open) {
        out_open = 0;
        if (mpi_out_close(&out, 1, &e) != VF_OK) {
            rc = cli_fail_err(&e);
            goto done;
        }
    }
    mpi_job_barrier(&job);
    double wall_s = (double)(plat_now_ns() - t0) / 1e9;
    if (job.rank == 0) {
        printf("movie: %s\n", o.out);
        printf("frames: %ld\n", frames);
        printf("size: %dx%d\n", o.w, o.h);
        printf("fps: %g\n", o.fps);
        printf("quality: %s\n", render_quality_name(o.quality));
        printf("ranks: %d\n", job.size);
        printf("threads: %d\n", o.threads);
        printf("path: %s\n", ti.resident ? "resident-sweep" : "streamed");
        printf("render_s: %.3f\n", wall_s);
        long mine = f1 - f0 > 0 ? f1 - f0 : 1; /* rank 0's frames */
        printf("frame_ms: %.3f\n", 1e3 * own_s / (double)mine);
        printf("slowest_ms: %.3f\n", slowest);
    }
done:
    if (rc) { /* a failure after the open: nothing stays behind */
        if (out_open && !job.active)
            mpi_out_close(&out, 0, &e);
        mpi_job_fail(&job, out_open ? out.tmp : NULL, rc);
    }
    vf_engine_destroy(eng);
    if (mem)
        plat_mem_release(mem, mem_bytes);
    if (pfd >= 0)
        close(pfd);
    cli_arena_release(&ta);
    mpi_job_end(&job);
    return rc;
}
