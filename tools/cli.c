/* cli — the vfly command table and dispatch, and the argument parsing and
 * error printing the commands share. */
#include "cli.h"

#include "arena.h"
#include "fmt_raw.h"
#include "gdal_in.h"
#include "load.h"
#include "pack.h"
#include "plat.h"

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

/* Subcommands: add one line per tools/cmd_NAME.c. */
int cmd_version(int argc, char **argv);
int cmd_info(int argc, char **argv);
int cmd_probe(int argc, char **argv);
int cmd_format(int argc, char **argv);
int cmd_model(int argc, char **argv);
int cmd_bench(int argc, char **argv);
int cmd_voxelize_grid(int argc, char **argv);
int cmd_media_pack(int argc, char **argv);
int cmd_voxelize(int argc, char **argv);
int cmd_render(int argc, char **argv);
int cmd_pack(int argc, char **argv);
int cmd_fly(int argc, char **argv);
int cmd_movie(int argc, char **argv);

const cli_command cli_commands[] = {
    {"version", cmd_version, "print the version"},
    {"pack", cmd_pack, "build a streamable terrain pack (.vfp): tiles at every LOD + index"},
    {"fly", cmd_fly, "fixed-rate flythrough: streaming, frame budget, window or --dump"},
    {"movie", cmd_movie, "offline movie: every frame complete (Y4M or PNG frames; mpirun splits frames)"},
    {"info", cmd_info, "describe a terrain file: size, type, statistics, georeference"},
    {"probe", cmd_probe, "print samples at COL ROW points of a terrain file"},
    {"format", cmd_format, "split terrain into elev/r/g/b SGI RGB components"},
    {"model", cmd_model, "fit Green/Tom/Amdahl/Gustafson models to a bench CSV"},
    {"bench", cmd_bench, "re-measure the report's Tables 2.1-2.3 (VTM, VTR, CVA vs threads)"},
    {"voxelize", cmd_voxelize, "voxelize terrain (+ colour) into SLC/TEX tiles and a scene (vtm)"},
    {"voxelize-grid", cmd_voxelize_grid, "voxelize a VTK unstructured grid into an SLC (cva)"},
    {"media-pack", cmd_media_pack, "voxelize a sequence of VTK grids once into a media pack (.vmp)"},
    {"render", cmd_render, "render one frame of a terrain or scene file (vtr)"},
    {NULL, NULL, NULL},
};

const cli_command *cli_find_command(const char *name)
{
    for (const cli_command *c = cli_commands; c->name; c++)
        if (!strcmp(name, c->name))
            return c;
    return NULL;
}

static int is_help(const char *s)
{
    return !strcmp(s, "--help") || !strcmp(s, "-h");
}

int cli_help(int argc, char **argv, const char *usage)
{
    int asked = 0;
    for (int i = 1; i < argc && !asked; i++)
        asked = is_help(argv[i]);
    if (!asked)
        return 0;
    const cli_command *c = argc > 0 ? cli_find_command(argv[0]) : NULL;
    printf("%s\n", usage);
    if (c)
        printf("\n%s\n", c->summary);
    return 1;
}

static int usage(FILE *to)
{
    fputs("usage: vfly COMMAND [ARGS]\n\ncommands:\n", to);
    for (const cli_command *c = cli_commands; c->name; c++)
        fprintf(to, "  %-14s %s\n", c->name, c->summary);
    fputs("\nEvery command takes --threads N (threads in all, the caller included; default: every\n"
          "CPU). 'vfly help COMMAND' shows its options and their defaults. Usage errors exit 2,\n"
          "failures exit 1, each with one 'vfly: ...' line on stderr.\n",
          to);
    return to == stderr ? 2 : 0;
}

int cli_main(int argc, char **argv)
{
    if (argc < 2) {
        cli_fail("no COMMAND given");
        return usage(stderr);
    }
    if (is_help(argv[1]) || !strcmp(argv[1], "help")) {
        if (argc == 2 || is_help(argv[2]) || !strcmp(argv[2], "help"))
            return usage(stdout);
        if (argc > 3) {
            cli_fail("%s: one COMMAND at most, got '%s' and '%s'", argv[1], argv[2], argv[3]);
            return usage(stderr);
        }
        const cli_command *c = cli_find_command(argv[2]);
        if (!c) {
            cli_fail("%s: unknown command '%s'", argv[1], argv[2]);
            return usage(stderr);
        }
        char *args[] = {(char *)c->name, (char *)"--help", NULL};
        return c->fn(2, args);
    }
    const cli_command *c = cli_find_command(argv[1]);
    if (c)
        return c->fn(argc - 1, argv + 1);
    cli_fail("unknown command '%s'", argv[1]);
    return usage(stderr);
}

int cli_parse_tile(const char *cmd, const char *s, unsigned *out)
{
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (end == s || *end || errno || v < PACK_MIN_TILE || v > PACK_MAX_TILE || (v & (v - 1))) {
        cli_fail("%s: --tile expects a power of two in %d..%d, got '%s'", cmd, PACK_MIN_TILE,
                 PACK_MAX_TILE, s);
        return 2;
    }
    *out = (unsigned)v;
    return 0;
}

/* The last tool arena started and not released (its name, a static
 * string) and what it planned, for cli_fail's note. */
static const struct arena *tool_cur;
static const char *tool_name;
static size_t tool_planned;

int cli_fail(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    char msg[1024];
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    /* An arena ran out mid-way: say what the command had in all. */
    if (tool_cur && strstr(msg, " free of ") && !strstr(msg, "injected"))
        fprintf(stderr, "vfly: %s (%s needs more than its %zu MiB of memory; "
                "VF_TOOL_ARENA_MB=N gives it N MiB)\n", msg, tool_name,
                tool_planned >> 20);
    else
        fprintf(stderr, "vfly: %s\n", msg);
    return 1;
}

int cli_fail_err(const vf_err *e)
{
    return cli_fail("%s", e->msg[0] ? e->msg : vf_status_str(e->code));
}

int cli_usage_error(const char *usage, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fputs("vfly: ", stderr);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    if (usage)
        fprintf(stderr, "%s\n", usage);
    return 2;
}

int cli_parse_threads(const char *s)
{
    if (!s)
        return -1;
    if (strcmp(s, "auto") == 0)
        return plat_cpu_count();
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (errno || end == s || *end || v < 1 || v > 256)
        return -1;
    return (int)v;
}

int cli_threads_opt(const char *cmd, const char *usage, const char *s, int *workers)
{
    int n = cli_parse_threads(s);
    if (n < 1)
        return cli_usage_error(usage,
                               "%s: --threads expects N threads in all, 1..256 or auto, got '%s'",
                               cmd, s ? s : "");
    *workers = n - 1;
    return 0;
}

int cli_default_workers(void)
{
    return plat_cpu_count() - 1;
}

int cli_raw_opt(const char *cmd, const char *usage, const char *opt, const char *spec)
{
    fmt_raw_layout l;
    vf_err e;
    err_clear(&e);
    if (fmt_raw_parse_spec(spec, &l, &e) != VF_OK)
        return cli_usage_error(usage, "%s: %s: %s", cmd, opt, e.msg);
    return 0;
}

int cli_parse_size(const char *s, int max, int *w, int *h)
{
    char *end;
    errno = 0;
    long a = strtol(s, &end, 10);
    if (errno || end == s || (*end != 'x' && *end != 'X'))
        return -1;
    const char *p = end + 1;
    long b = strtol(p, &end, 10);
    if (errno || end == p || *end || a < 1 || b < 1 || a > max || b > max)
        return -1;
    *w = (int)a;
    *h = (int)b;
    return 0;
}

int cli_parse_vec3(const char *s, double out[3])
{
    const char *p = s;
    for (int i = 0; i < 3; i++) {
        char *end;
        errno = 0;
        out[i] = strtod(p, &end);
        if (errno || end == p || !isfinite(out[i]))
            return -1;
        if (i < 2) {
            if (*end != ',')
                return -1;
            p = end + 1;
        } else if (*end) {
            return -1;
        }
    }
    return 0;
}

#ifndef VF_DATADIR
#define VF_DATADIR "/usr/local/share"
#endif

static int readable(const char *p)
{
    return access(p, R_OK) == 0;
}

const char *cli_find_resource(const char *rel, char *buf, size_t cap)
{
    char exe[PATH_MAX];
    int have_exe = plat_exe_dir(exe, sizeof exe) == 0;
    const char *in_assets = strncmp(rel, "assets/", 7) == 0 ? rel + 7 : NULL;
    if (rel[0] == '/')
        return readable(rel) && snprintf(buf, cap, "%s", rel) < (int)cap ? buf : NULL;
    /* 1: the source tree, from build/vfly. */
    if (have_exe && snprintf(buf, cap, "%s/../%s", exe, rel) < (int)cap && readable(buf))
        return buf;
    /* 2: an installed tree, PREFIX/bin/vfly beside PREFIX/share/vfly, then
     * the datadir this binary was built for. */
    if (in_assets) {
        if (have_exe && snprintf(buf, cap, "%s/../share/vfly/%s", exe, in_assets) < (int)cap &&
            readable(buf))
            return buf;
        if (snprintf(buf, cap, "%s/vfly/%s", VF_DATADIR, in_assets) < (int)cap && readable(buf))
            return buf;
    }
    /* 3: deeper source-tree builds (build/tests/NAME, build/asan/tests/NAME). */
    if (have_exe) {
        if (snprintf(buf, cap, "%s/../../%s", exe, rel) < (int)cap && readable(buf))
            return buf;
        if (snprintf(buf, cap, "%s/../../../%s", exe, rel) < (int)cap && readable(buf))
            return buf;
    }
    /* 4: the working directory. */
    if (snprintf(buf, cap, "%s", rel) < (int)cap && readable(buf))
        return buf;
    return NULL;
}

const char *cli_bundled(const char *rel, char *buf)
{
    const char *p = cli_find_resource(rel, buf, PATH_MAX);
    return p ? p : rel;
}

static size_t env_arena_bytes(void)
{
    const char *mb = getenv("VF_TOOL_ARENA_MB");
    if (mb && *mb) {
        long v = strtol(mb, NULL, 10);
        if (v > 0)
            return (size_t)v << 20;
    }
    return 0;
}

static size_t add_sat(size_t a, size_t b) { return a > SIZE_MAX - b ? SIZE_MAX : a + b; }
static size_t mul_sat(size_t a, size_t b) { return b && a > SIZE_MAX / b ? SIZE_MAX : a * b; }

size_t cli_input_posts(const char *path)
{
    struct stat st;
    if (!path || stat(path, &st) != 0 || !S_ISREG(st.st_mode))
        return 0;
    size_t posts = (size_t)st.st_size; /* at least a byte per post on disk */
    /* A compressed raster's posts come from its header: PNG's IHDR... */
    unsigned char h[26];
    FILE *f = fopen(path, "rb");
    if (f) {
        size_t n = fread(h, 1, sizeof h, f);
        fclose(f);
        if (n >= 8 && memcmp(h, PACK_MAGIC, 8) == 0)
            return 0; /* a pack is streamed by tiles, in the engine's own arena */
        if (n == sizeof h && memcmp(h, "\x89PNG\r\n\x1a\n", 8) == 0) {
            size_t w = ((size_t)h[16] << 24) | ((size_t)h[17] << 16) | ((size_t)h[18] << 8) | h[19];
            size_t ht = ((size_t)h[20] << 24) | ((size_t)h[21] << 16) | ((size_t)h[22] << 8) | h[23];
            static const unsigned char bands[7] = {1, 0, 3, 1, 2, 0, 4}; /* by colour type */
            size_t p = mul_sat(mul_sat(w, ht), h[25] < 7 && bands[h[25]] ? bands[h[25]] : 4);
            return p > posts ? p : posts;
        }
    }
    /* ...anything else GDAL reads (GeoTIFF, COG, VRT), from GDAL's header. */
    if (gdal_available() && !load_is_native(path, NULL)) {
        gdal_ds *ds = NULL;
        vf_err e;
        err_clear(&e);
        if (gdal_open(&path, 1, &ds, &e) == VF_OK) {
            const gdal_desc *d = gdal_describe(ds);
            size_t p = mul_sat(mul_sat((size_t)d->width, (size_t)d->height),
                               (size_t)(d->channels > 0 ? d->channels : 1));
            gdal_close(ds);
            return p > posts ? p : posts;
        }
    }
    return posts;
}

size_t cli_arena_plan(const char *const *paths, int n, size_t per_post, size_t extra)
{
    size_t posts = 0;
    for (int i = 0; i < n; i++)
        posts = add_sat(posts, cli_input_posts(paths[i]));
    return add_sat(add_sat(CLI_ARENA_BASE, mul_sat(posts, per_post)), extra);
}

size_t cli_pack_scratch_bytes(unsigned tile, int threads)
{
    size_t side = (size_t)tile + 16; /* the tile and its apron */
    return mul_sat(mul_sat(side * side, CLI_ARENA_PACK_PER_POST), threads > 0 ? (size_t)threads : 1);
}

static struct arena_fault *tool_fault;
void cli_arena_fault(struct arena_fault *f) { tool_fault = f; }

int cli_arena_init(struct arena *a, size_t bytes, const char *name)
{
    /* The reservation is address space only (pages are committed when
     * touched), sized by the command's plan for its input; $VF_TOOL_ARENA_MB
     * replaces the plan. */
    size_t env = env_arena_bytes();
    if (env)
        bytes = env;
    bytes = (bytes + ((size_t)1 << 20) - 1) & ~(((size_t)1 << 20) - 1);
    void *mem = plat_mem_reserve(bytes);
    if (!mem) {
        /* Say what could be had: the largest power-of-two share of the
         * request that can be reserved now. */
        size_t got = bytes / 2;
        void *m = NULL;
        while (got >= ((size_t)1 << 20) && !(m = plat_mem_reserve(got)))
            got /= 2;
        if (m)
            plat_mem_release(m, got);
        else
            got = 0;
        arena_init(a, NULL, 0, name);
        return cli_fail("%s: needs %zu MiB of memory, could reserve %zu MiB (ulimit -v?%s)",
                        name, bytes >> 20, got >> 20,
                        env ? " VF_TOOL_ARENA_MB sets it" : "");
    }
    arena_init(a, mem, bytes, name);
    a->fault = tool_fault;
    tool_cur = a;
    tool_name = a->name;
    tool_planned = bytes;
    return 0;
}

void cli_arena_release(struct arena *a)
{
    if (getenv("VF_ARENA_REPORT") && a->base)
        fprintf(stderr, "memory: %s planned %zu MiB, used %zu KiB\n", a->name, a->cap >> 20,
                (a->high + 1023) >> 10);
    if (tool_cur == a)
        tool_cur = NULL;
    /* base was aligned up from the mapping by < 64 bytes; recover it. */
    if (a->base) {
        uintptr_t base = (uintptr_t)a->base & ~(uintptr_t)4095u;
        plat_mem_release((void *)base, a->cap + (size_t)((uintptr_t)a->base - base));
    }
    a->base = NULL;
}
