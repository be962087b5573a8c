/* cli — the vfly command table and dispatch, and the argument parsing and
 * error printing the commands share. */
#include "cli.h"

#include "arena.h"
#include "fmt_raw.h"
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
#include <unistd.h>

/* Subcommands: add one line per tools/cmd_NAME.c. */
int cmd_version(int argc, char **argv);
int cmd_info(int argc, char **argv);
int cmd_probe(int argc, char **argv);
int cmd_format(int argc, char **argv);
int cmd_model(int argc, char **argv);
int cmd_bench(int argc, char **argv);
int cmd_voxelize_grid(int argc, char **argv);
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

int cli_fail(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fputs("vfly: ", stderr);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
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

size_t cli_arena_default_bytes(void)
{
    const char *mb = getenv("VF_TOOL_ARENA_MB");
    if (mb && *mb) {
        long v = strtol(mb, NULL, 10);
        if (v > 0)
            return (size_t)v << 20;
    }
    return (size_t)16 << 30;
}

static struct arena_fault *tool_fault;
void cli_arena_fault(struct arena_fault *f) { tool_fault = f; }

int cli_arena_init(struct arena *a, size_t bytes, const char *name)
{
    /* The reservation is address space only (pages are committed when
     * touched). Under an address-space limit (ulimit -v, containers, batch
     * schedulers) the default does not fit: halve it down to 64 MiB, and
     * the command's own arena checks then say what does not fit. */
    void *mem = plat_mem_reserve(bytes);
    size_t floor_bytes = (size_t)64 << 20;
    while (!mem && bytes / 2 >= floor_bytes) {
        bytes /= 2;
        mem = plat_mem_reserve(bytes);
    }
    if (!mem) {
        arena_init(a, NULL, 0, name);
        return cli_fail("%s: cannot reserve %zu MiB of address space (ulimit -v?)", name,
                        bytes >> 20);
    }
    arena_init(a, mem, bytes, name);
    a->fault = tool_fault;
    return 0;
}

void cli_arena_release(struct arena *a)
{
    /* base was aligned up from the mapping by < 64 bytes; recover it. */
    if (a->base) {
        uintptr_t base = (uintptr_t)a->base & ~(uintptr_t)4095u;
        plat_mem_release((void *)base, a->cap + (size_t)((uintptr_t)a->base - base));
    }
    a->base = NULL;
}
