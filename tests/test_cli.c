/* Suite: cli — tools/cli.c: the command table, `vfly help` and each command's
 * --help.
 *
 * For every command in cli_commands (not a list written out here, so a new
 * command is covered when it is registered): `vfly CMD --help` and `-h`,
 * wherever they stand among the arguments, and `vfly help CMD` print the
 * command's usage on stdout, nothing on stderr, and exit 0. An unknown
 * command exits 2 with one `vfly: ...` line; usage errors stay on stderr
 * with exit 2: one `vfly: ...` line, then the usage. The convention in every
 * command (table-driven): malformed values are usage errors, --threads N
 * counts threads in all, outputs take --format and "-" or /dev/null, the
 * bundled assets are found from any directory, stale temporaries of a
 * killed writer are removed, commands run under a 1 GB address-space limit.
 * Commands run in-process, stdout and stderr captured apart. */
#include <check.h>
#include <math.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "cli.h"
#include "pack.h"
#include "plat.h"
#include "testutil.h"

typedef struct run_out {
    int rc;
    char out[16384], err[16384];
} run_out;

/* Runs fn(argc, argv) with stdout and stderr each captured into r. */
static void run(cli_cmd_fn fn, int argc, const char **args, run_out *r)
{
    char *argv[16];
    ck_assert_int_lt(argc, 16);
    for (int i = 0; i < argc; i++)
        argv[i] = (char *)args[i];
    argv[argc] = NULL;
    ck_assert_uint_eq(sizeof r->out, sizeof r->err);
    r->rc = test_run_split(fn, argc, argv, r->out, r->err, sizeof r->out);
}

static int count_lines(const char *s)
{
    int n = 0;
    for (; *s; s++)
        n += *s == '\n';
    return n;
}

/* The help of command name: exit 0, stdout opens with "usage: vfly NAME"
 * (then a space or the line's end: voxelize is a prefix of voxelize-grid)
 * and has at most a few lines, stderr is empty. */
static void assert_help(const run_out *r, const char *name, const char *how)
{
    char want[64];
    int n = snprintf(want, sizeof want, "usage: vfly %s", name);
    ck_assert_msg(r->rc == 0, "%s: exit %d, stderr: %s", how, r->rc, r->err);
    ck_assert_msg(!strncmp(r->out, want, (size_t)n) && (r->out[n] == ' ' || r->out[n] == '\n'),
                  "%s: stdout does not open with '%s': %s", how, want, r->out);
    int lines = count_lines(r->out);
    ck_assert_msg(lines >= 1 && lines <= 4 && r->out[strlen(r->out) - 1] == '\n',
                  "%s: %d lines: %s", how, lines, r->out);
    ck_assert_msg(r->err[0] == 0, "%s: stderr: %s", how, r->err);
}

/* A usage error: exit 2, nothing on stdout, on stderr exactly one `vfly: `
 * line that names what, then the usage ("usage: vfly ..."). */
static void assert_one_line_error(const run_out *r, const char *what, const char *how)
{
    ck_assert_msg(r->rc == 2, "%s: exit %d (stderr: %s)", how, r->rc, r->err);
    ck_assert_msg(r->out[0] == 0, "%s: stdout: %s", how, r->out);
    const char *nl = strchr(r->err, '\n');
    ck_assert_msg(!strncmp(r->err, "vfly: ", 6) && nl,
                  "%s: stderr does not open with a 'vfly: ' line: %s", how, r->err);
    ck_assert_msg(strstr(nl, "\nvfly: ") == NULL, "%s: more than one 'vfly: ' line: %s", how,
                  r->err);
    ck_assert_msg(!strncmp(nl + 1, "usage: vfly", 11), "%s: the usage does not follow: %s", how,
                  r->err);
    ck_assert_msg(r->err[strlen(r->err) - 1] == '\n', "%s: stderr ends mid-line", how);
    char first[4096];
    snprintf(first, sizeof first, "%.*s", (int)(nl - r->err), r->err);
    ck_assert_msg(strstr(first, what) != NULL, "%s: '%s' not named: %s", how, what, first);
}

/* A runtime failure: exit 1, exactly one `vfly: ` line that names what. */
static void assert_runtime_error(const run_out *r, const char *what, const char *how)
{
    ck_assert_msg(r->rc == 1, "%s: exit %d (stderr: %s)", how, r->rc, r->err);
    ck_assert_msg(!strncmp(r->err, "vfly: ", 6) && count_lines(r->err) == 1,
                  "%s: stderr is not one 'vfly: ' line: %s", how, r->err);
    ck_assert_msg(strstr(r->err, what) != NULL, "%s: '%s' not named: %s", how, what, r->err);
}

/* Arguments "@data/REL" name fixture REL (test_data_path: tests/data or
 * $VF_DATA), so the suite runs from any directory. */
static char fixture_args[16][2048];

/* The NULL-terminated argv with "@data/" arguments resolved into
 * fixture_args; returns argc. */
static int resolve_args(const char *const *argv, const char **out)
{
    int argc = 0;
    for (; argv[argc]; argc++) {
        ck_assert_int_lt(argc, 15);
        out[argc] = argv[argc];
        if (!strncmp(argv[argc], "@data/", 6)) {
            snprintf(fixture_args[argc], sizeof fixture_args[argc], "%s",
                     test_data_path(argv[argc] + 6));
            out[argc] = fixture_args[argc];
        }
    }
    out[argc] = NULL;
    return argc;
}

/* Runs the NULL-terminated argv (argv[0] a command name) in-process. */
static void run_cmd(const char *const *argv, run_out *r)
{
    const char *args[16];
    int argc = resolve_args(argv, args);
    const cli_command *c = cli_find_command(args[0]);
    ck_assert_msg(c != NULL, "no command %s", args[0]);
    run(c->fn, argc, args, r);
}

START_TEST(table_is_reachable)
{
    int n = 0;
    for (const cli_command *c = cli_commands; c->name; c++, n++) {
        ck_assert_ptr_nonnull(c->fn);
        ck_assert_ptr_nonnull(c->summary);
        ck_assert_ptr_eq(cli_find_command(c->name), c);
    }
    ck_assert_int_ge(n, 11); /* version ... render, as of this suite */
    ck_assert_ptr_null(cli_find_command("nosuch"));
    ck_assert_ptr_null(cli_find_command("help"));
}
END_TEST

/* --help and -h take precedence wherever they stand: first, after an
 * unknown option, after a file that does not exist, in an option's value
 * position (the rule is argv elements equal to "--help" or "-h"). */
START_TEST(every_command_help)
{
    for (const cli_command *c = cli_commands; c->name; c++) {
        const char *forms[][4] = {
            {c->name, "--help"},
            {c->name, "-h"},
            {c->name, "--no-such-option", "--help"},
            {c->name, "/nonexistent/input.dt1", "-h"},
            {c->name, "--threads", "--help"},
            {c->name, "-h", "--threads", "2"},
        };
        const int argc[] = {2, 2, 3, 3, 3, 4};
        run_out first, r;
        for (size_t f = 0; f < sizeof argc / sizeof argc[0]; f++) {
            char how[128];
            snprintf(how, sizeof how, "vfly %s (form %zu)", c->name, f);
            run(c->fn, argc[f], forms[f], f ? &r : &first);
            assert_help(f ? &r : &first, c->name, how);
            if (f)
                ck_assert_msg(!strcmp(r.out, first.out), "%s: a different text: %s", how, r.out);
        }
        /* the path is "surface"; its old spelling "coherent" is accepted but not shown */
        ck_assert_msg(!strstr(first.out, "coherent"), "vfly %s --help: %s", c->name, first.out);
        if (!strcmp(c->name, "render") || !strcmp(c->name, "fly"))
            ck_assert_msg(strstr(first.out, "surface") != NULL, "vfly %s --help: %s", c->name,
                          first.out);
    }
}
END_TEST

/* `vfly help CMD`, `vfly --help CMD` and `vfly -h CMD` print what the
 * command's own --help prints, and so do `vfly CMD --help` and `vfly CMD -h`
 * through the dispatcher. */
START_TEST(help_command)
{
    for (const cli_command *c = cli_commands; c->name; c++) {
        const char *own[] = {c->name, "--help"};
        const char *forms[][3] = {
            {"vfly", "help", c->name},   {"vfly", "--help", c->name}, {"vfly", "-h", c->name},
            {"vfly", c->name, "--help"}, {"vfly", c->name, "-h"},
        };
        run_out want, r;
        run(c->fn, 2, own, &want);
        for (size_t f = 0; f < sizeof forms / sizeof forms[0]; f++) {
            char how[128];
            snprintf(how, sizeof how, "%s %s %s", forms[f][0], forms[f][1], forms[f][2]);
            run(cli_main, 3, forms[f], &r);
            assert_help(&r, c->name, how);
            ck_assert_msg(!strcmp(r.out, want.out), "%s: not the command's --help: %s", how, r.out);
        }
    }
}
END_TEST

/* `vfly help`, `vfly --help`, `vfly -h`: the command list on stdout. */
START_TEST(help_lists_commands)
{
    const char *helps[] = {"help", "--help", "-h"};
    for (size_t h = 0; h < sizeof helps / sizeof helps[0]; h++) {
        const char *args[] = {"vfly", helps[h]};
        run_out r;
        run(cli_main, 2, args, &r);
        ck_assert_msg(r.rc == 0, "vfly %s: exit %d", helps[h], r.rc);
        ck_assert_msg(!strncmp(r.out, "usage: vfly COMMAND", 19), "vfly %s: %s", helps[h], r.out);
        ck_assert_str_eq(r.err, "");
        for (const cli_command *c = cli_commands; c->name; c++) {
            char line[64];
            snprintf(line, sizeof line, "\n  %s ", c->name);
            ck_assert_msg(strstr(r.out, line) != NULL, "vfly %s: %s not listed", helps[h], c->name);
        }
    }
    /* no command at all is a usage error: the same list, on stderr */
    const char *none[] = {"vfly"};
    run_out r;
    run(cli_main, 1, none, &r);
    assert_one_line_error(&r, "no COMMAND", "vfly");
    ck_assert(strstr(r.err, "\nusage: vfly COMMAND") != NULL);
}
END_TEST

START_TEST(help_unknown_command)
{
    run_out r;
    const char *help[] = {"vfly", "help", "nosuch"};
    run(cli_main, 3, help, &r);
    assert_one_line_error(&r, "nosuch", "vfly help nosuch");
    const char *two[] = {"vfly", "help", "info", "probe"};
    run(cli_main, 4, two, &r);
    assert_one_line_error(&r, "probe", "vfly help info probe");
    const char *cmd[] = {"vfly", "nosuch", "--help"};
    run(cli_main, 3, cmd, &r);
    assert_one_line_error(&r, "nosuch", "vfly nosuch --help");
}
END_TEST

/* An unknown option: exit 2, one `vfly: ` line naming it, then the usage. */
START_TEST(usage_errors_stay_on_stderr)
{
    for (const cli_command *c = cli_commands; c->name; c++) {
        const char *args[] = {c->name, "--no-such-option", "x"};
        run_out r;
        run(c->fn, 3, args, &r);
        char how[64], want[64];
        snprintf(how, sizeof how, "vfly %s --no-such-option", c->name);
        assert_one_line_error(&r, "--no-such-option", how);
        snprintf(want, sizeof want, "\nusage: vfly %s", c->name);
        ck_assert_msg(strstr(r.err, want) != NULL, "%s: not its usage: %s", how, r.err);
    }
}
END_TEST

#define VOLCANO "@data/raw/volcano_elev_61x87_s16le.raw"
#define OLINDA "@data/raw/olinda_elev_111x111_f32le.raw"

/* Every malformed value or missing argument is a usage error in every
 * command: exit 2, one `vfly: ` line naming the option (or what is
 * missing), then the usage; nothing is read or written first. */
START_TEST(usage_errors_table)
{
    static const struct {
        const char *what;
        const char *argv[12];
    } cases[] = {
        {"--size", {"render", VOLCANO, "--size", "0x0", "--out", "x.png", NULL}},
        {"--size", {"render", VOLCANO, "--size", "10", "--out", "x.png", NULL}},
        {"--eye",
         {"render", VOLCANO, "--size", "8x8", "--eye", "nan,0,0", "--look", "1,1,1", "--out",
          "x.png", NULL}},
        {"--look", {"render", VOLCANO, "--size", "8x8", "--look", "1,2", "--out", "x.png", NULL}},
        {"--up", {"render", VOLCANO, "--size", "8x8", "--up", "inf,0,1", "--out", "x.png", NULL}},
        {"--fov", {"render", VOLCANO, "--size", "8x8", "--fov", "180", "--out", "x.png", NULL}},
        {"--fov", {"render", VOLCANO, "--size", "8x8", "--fov", "0", "--out", "x.png", NULL}},
        {"--quality",
         {"render", VOLCANO, "--size", "8x8", "--quality", "bogus", "--out", "x.png", NULL}},
        {"--step", {"render", VOLCANO, "--size", "8x8", "--step", "0", "--out", "x.png", NULL}},
        {"--ssaa", {"render", VOLCANO, "--size", "8x8", "--ssaa", "1.5", "--out", "x.png", NULL}},
        {"--sun", {"render", VOLCANO, "--size", "8x8", "--sun", "10,91", "--out", "x.png", NULL}},
        {"--fog", {"render", VOLCANO, "--size", "8x8", "--fog", "-1", "--out", "x.png", NULL}},
        {"--path",
         {"render", VOLCANO, "--size", "8x8", "--path", "zigzag", "--out", "x.png", NULL}},
        {"--posts",
         {"render", VOLCANO, "--size", "8x8", "--posts", "cubic", "--out", "x.png", NULL}},
        {"--interp",
         {"render", VOLCANO, "--size", "8x8", "--interp", "cubic", "--out", "x.png", NULL}},
        {"--format", {"render", VOLCANO, "--size", "8x8", "--format", "gif", "--out", "-", NULL}},
        {"--out -", {"render", VOLCANO, "--size", "8x8", "--out", "-", NULL}},
        {".png or .ppm", {"render", VOLCANO, "--size", "8x8", "--out", "x.gif", NULL}},
        {"--threads",
         {"render", VOLCANO, "--size", "8x8", "--threads", "0", "--out", "x.png", NULL}},
        {"--threads",
         {"render", VOLCANO, "--size", "8x8", "--threads", "two", "--out", "x.png", NULL}},
        {"--eye and --look",
         {"render", VOLCANO, "--size", "8x8", "--eye", "1,1,1", "--out", "x.png", NULL}},
        {"--out", {"render", VOLCANO, "--size", "8x8", NULL}},
        {"--size", {"render", VOLCANO, "--out", "x.png", NULL}},
        {"INPUT", {"render", "--size", "8x8", "--out", "x.png", NULL}},
        {"--raw", {"info", VOLCANO, "--raw", "10x10:bogus", NULL}},
        {"--raw", {"info", VOLCANO, "--raw", "0x10:u8", NULL}},
        {"--threads", {"info", VOLCANO, "--threads", "-1", NULL}},
        {"FILE", {"info", NULL}},
        {"one FILE", {"info", VOLCANO, VOLCANO, NULL}},
        {"--raw", {"probe", VOLCANO, "0", "0", "--raw", "10x10:bogus", NULL}},
        {"'x'", {"probe", VOLCANO, "x", "0", NULL}},
        {"COL ROW", {"probe", VOLCANO, NULL}},
        {"--elev-offset", {"format", "--elev", VOLCANO, "--out", "d", "--elev-offset", "1m", NULL}},
        {"--color-raw",
         {"format", "--elev", VOLCANO, "--out", "d", "--color-raw", "3x3:rgb:sideways", NULL}},
        {"--out", {"format", "--elev", VOLCANO, NULL}},
        {"--elev", {"format", "--out", "d", NULL}},
        {"--threads", {"format", "--elev", VOLCANO, "--out", "d", "--threads", "0", NULL}},
        {"--tiles", {"voxelize", "--elev", VOLCANO, "--tiles", "0x2", "--out", "d", NULL}},
        {"--lod-filter", {"voxelize", "--elev", VOLCANO, "--lod-filter", "x", "--out", "d", NULL}},
        {"--zscale", {"voxelize", "--elev", VOLCANO, "--zscale", "0", "--out", "d", NULL}},
        {"--threads", {"voxelize", "--elev", VOLCANO, "--threads", "300", "--out", "d", NULL}},
        {"--out", {"voxelize", "--elev", VOLCANO, NULL}},
        {"--dims", {"voxelize-grid", "g.vtk", "--dims", "0x4x4", "--out", "c.slc", NULL}},
        {"--dims", {"voxelize-grid", "g.vtk", "--out", "c.slc", NULL}},
        {"--bounds",
         {"voxelize-grid", "g.vtk", "--dims", "4x4x4", "--bounds", "1,0,0,1,0,1", "--out", "c.slc",
          NULL}},
        {"--threads",
         {"voxelize-grid", "g.vtk", "--dims", "4x4x4", "--threads", "0", "--out", "c.slc", NULL}},
        {"--media",
         {"voxelize-grid", "g.vtk", "--dims", "4x4x4", "--tex", "t.tex", "--out", "c.slc", NULL}},
        {"--out", {"pack", VOLCANO, NULL}},
        {"INPUT", {"pack", "--out", "x.vfp", NULL}},
        {"--splat", {"pack", VOLCANO, "--splat", "-1", "--out", "x.vfp", NULL}},
        {"--threads", {"pack", VOLCANO, "--threads", "0", "--out", "x.vfp", NULL}},
        {"--out", {"pack", VOLCANO, "--out", NULL}},
        {"positioned writes", {"pack", VOLCANO, "--out", "-", NULL}},
        {"both want stdout", {"fly", "--dump", "-", "--stats", "-", NULL}},
        {"--size", {"fly", "--size", "0x0", NULL}},
        {"--fps", {"fly", "--fps", "0", NULL}},
        {"--frames", {"fly", "--frames", "0", NULL}},
        {"--quality", {"fly", "--quality", "bogus", NULL}},
        {"--threads", {"fly", "--threads", "0", NULL}},
        {"--surface expects on|off", {"fly", "--surface", "maybe", NULL}},
        {"--coherent expects on|off", {"fly", "--coherent", "maybe", NULL}}, /* old spelling */
        {"--format", {"fly", "--dump", "-", "--format", "gif", NULL}},
        {"unknown frame format", {"fly", "--dump", "/dev/null", NULL}},
        {"PNG", {"fly", "--dump", "-", "--format", "png", NULL}},
        {"needs a value", {"fly", "--dump", NULL}},
        {"--threads", {"bench", "--threads", "0,1", NULL}},
        {"--repeat", {"bench", "--repeat", "0", NULL}},
        {"--only", {"bench", "--only", "vtm,bogus", NULL}},
        {"'bogus'", {"bench", "bogus", NULL}},
        {"--fit", {"model", "x.csv", "--fit", "bogus", NULL}},
        {"--threads", {"model", "x.csv", "--threads", "0", NULL}},
        {"FILE.csv", {"model", NULL}},
        {"'x'", {"version", "x", NULL}},
    };
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        char how[256] = "vfly";
        for (int i = 0; cases[k].argv[i]; i++)
            snprintf(how + strlen(how), sizeof how - strlen(how), " %s", cases[k].argv[i]);
        run_out r;
        run_cmd(cases[k].argv, &r);
        assert_one_line_error(&r, cases[k].what, how);
        char want[64];
        snprintf(want, sizeof want, "\nusage: vfly %s", cases[k].argv[0]);
        ck_assert_msg(strstr(r.err, want) != NULL, "%s: not its usage: %s", how, r.err);
    }
}
END_TEST

/* A file that cannot be read is a runtime error: exit 1, one line naming it. */
START_TEST(runtime_errors_name_the_file)
{
    static const char *const cases[][8] = {
        {"info", "/nonexistent/a.dt1", NULL},
        {"probe", "/nonexistent/a.dt1", "0", "0", NULL},
        {"render", "/nonexistent/a.dt1", "--size", "8x8", "--out", "/tmp/x.png", NULL},
        {"pack", "/nonexistent/a.dt1", "--out", "/tmp/x.vfp", NULL},
        {"fly", "/nonexistent/a.dt1", "--frames", "1", NULL},
        {"format", "--elev", "/nonexistent/a.dt1", "--out", "/tmp/vfly_fmt_never", NULL},
        {"voxelize", "--elev", "/nonexistent/a.dt1", "--out", "/tmp/vfly_vox_never", NULL},
        {"model", "/nonexistent/a.csv", NULL},
    };
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        run_out r;
        run_cmd(cases[k], &r);
        char how[128];
        snprintf(how, sizeof how, "vfly %s on a missing file", cases[k][0]);
        assert_runtime_error(&r, "/nonexistent/a.", how);
    }
}
END_TEST

/* A pack given where a raster is read says what it is and which commands
 * read it, in one line (not "unrecognised format"). */
START_TEST(packs_are_not_rasters)
{
    static const char *const magic[2] = {"VFLYPAK1", "VFLYVMP"}; /* the VMP magic ends in NUL */
    char path[64]; /* per process: suites of two checkouts may run at once */
    snprintf(path, sizeof path, "/tmp/vfly_cli_pack_as_raster_%ld.bin", (long)getpid());
    for (int k = 0; k < 2; k++) {
        FILE *f = fopen(path, "wb");
        ck_assert_ptr_nonnull(f);
        char b[64] = {0};
        memcpy(b, magic[k], strlen(magic[k]));
        ck_assert_uint_eq(fwrite(b, 1, sizeof b, f), sizeof b);
        fclose(f);
        const char *const cases[][8] = {
            {"render", path, "--size", "8x8", "--out", "/tmp/vfly_cli_never.png", NULL},
            {"probe", path, "0", "0", NULL},
            {"voxelize", "--elev", path, "--out", "/tmp/vfly_vox_never", NULL},
        };
        for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
            run_out r;
            run_cmd(cases[c], &r);
            char how[128];
            snprintf(how, sizeof how, "vfly %s on a %s pack", cases[c][0], k ? "media" : "terrain");
            assert_runtime_error(&r, k ? "a media pack, not a raster" : "a terrain pack, not a raster",
                                 how);
        }
    }
    remove(path);
}
END_TEST

/* The "threads: N" line a command prints. */
static int threads_line(const char *out)
{
    const char *t = strstr(out, "threads: ");
    return t ? atoi(t + 9) : -1;
}

/* --threads N counts threads in all, the caller included: render and
 * voxelize report N for N = 1 and 2 (the engine gets N - 1 workers), the
 * default is every CPU, and the images are the same for every N. */
START_TEST(threads_count_the_caller)
{
    char dir[] = "/tmp/vfly_cli_thr_XXXXXX";
    ck_assert_ptr_nonnull(mkdtemp(dir));
    char img[2][256], vox[256];
    long cpus = sysconf(_SC_NPROCESSORS_ONLN);
    for (int n = 1; n <= 3; n++) {
        char nt[8];
        snprintf(nt, sizeof nt, "%d", n);
        snprintf(img[n > 1], sizeof img[0], "%s/r%d.ppm", dir, n);
        const char *rend[] = {"render", VOLCANO, "--size",   "24x16", "--threads",
                              nt,       "--out", img[n > 1], NULL};
        const char *dflt[] = {"render", VOLCANO, "--size", "24x16", "--out", img[n > 1], NULL};
        run_out r;
        run_cmd(n == 3 ? dflt : rend, &r);
        ck_assert_msg(r.rc == 0, "render --threads %d: %s", n, r.err);
        ck_assert_int_eq(threads_line(r.out), n == 3 ? (int)cpus : n);
        snprintf(vox, sizeof vox, "%s/v%d", dir, n);
        const char *vx[] = {"voxelize", "--elev", VOLCANO, "--threads", nt, "--out", vox, NULL};
        const char *vxd[] = {"voxelize", "--elev", VOLCANO, "--out", vox, NULL};
        run_cmd(n == 3 ? vxd : vx, &r);
        ck_assert_msg(r.rc == 0, "voxelize --threads %d: %s", n, r.err);
        ck_assert_int_eq(threads_line(r.out), n == 3 ? (int)cpus : n);
        char cmd[600];
        snprintf(cmd, sizeof cmd, "rm -rf '%s'", vox);
        ck_assert_int_eq(system(cmd), 0);
        if (n == 2) {
            size_t la, lb;
            uint8_t *a = test_read_file(img[0], &la), *b = test_read_file(img[1], &lb);
            ck_assert(a && b && la == lb && !memcmp(a, b, la));
            free(a);
            free(b);
        }
    }
    const char *auto_[] = {"render", VOLCANO, "--size", "8x8", "--threads",
                           "auto",   "--out", img[0],   NULL};
    run_out r;
    run_cmd(auto_, &r);
    ck_assert_int_eq(threads_line(r.out), (int)cpus);
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    ck_assert_int_eq(system(cmd), 0);
}
END_TEST

/* render's first_frame_ms: is the process's age when its first frame is
 * complete (here the suite's process: between its age before and after
 * the command), and the age follows the monotonic clock. */
START_TEST(render_prints_first_frame_age)
{
    char dir[] = "/tmp/vfly_cli_ff_XXXXXX";
    ck_assert_ptr_nonnull(mkdtemp(dir));
    char img[300];
    snprintf(img, sizeof img, "%s/f.ppm", dir);
    const char *rend[] = {"render", VOLCANO, "--size", "24x16", "--threads", "2",
                          "--repeat", "3", "--out", img, NULL};
    double a0 = plat_process_age_s();
    ck_assert(a0 > 0);
    run_out r;
    run_cmd(rend, &r);
    double a1 = plat_process_age_s();
    ck_assert_msg(r.rc == 0, "render: %s", r.err);
    const char *f = strstr(r.out, "first_frame_ms: ");
    ck_assert_msg(f != NULL, "no first_frame_ms line in %s", r.out);
    double ms = atof(f + 16);
    ck_assert_msg(ms >= a0 * 1e3 - 0.5 && ms <= a1 * 1e3 + 0.5, "first_frame_ms %g outside [%g, %g]",
                  ms, a0 * 1e3, a1 * 1e3);
    uint64_t t0 = plat_now_ns();
    double b0 = plat_process_age_s();
    usleep(30000);
    double b1 = plat_process_age_s(), dt = (double)(plat_now_ns() - t0) / 1e9;
    ck_assert_msg(fabs((b1 - b0) - dt) < 0.005, "age moved %g s in %g s", b1 - b0, dt);
    char cmd[400];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    ck_assert_int_eq(system(cmd), 0);
}
END_TEST

/* --format names the output's format when the name has none: "-" is
 * stdout (the report then goes to stderr), /dev/null and pipes are written
 * in place. */
START_TEST(outputs_take_format_and_special_files)
{
    run_out r;
    const char *to_stdout[] = {"render", VOLCANO,    "--size", "24x16", "--out",
                               "-",      "--format", "ppm",    NULL};
    run_cmd(to_stdout, &r);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    ck_assert_msg(!strncmp(r.out, "P6\n24 16\n255\n", 13), "stdout: %.20s", r.out);
    ck_assert_msg(strstr(r.err, "size: 24x16") != NULL, "report not on stderr: %s", r.err);
    const char *devnull[] = {"render",    VOLCANO,    "--size", "24x16", "--out",
                             "/dev/null", "--format", "png",    NULL};
    run_cmd(devnull, &r);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    struct stat st;
    ck_assert_int_eq(stat("/dev/null", &st), 0);
    ck_assert(S_ISCHR(st.st_mode)); /* written in place, not replaced */
    const char *fly[] = {"fly",    "--frames",  "2",        "--size", "32x18",
                         "--dump", "/dev/null", "--format", "y4m",    NULL};
    run_cmd(fly, &r);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    ck_assert_msg(strstr(r.out, "frames: 2") != NULL, "%s", r.out);
    const char *pack[] = {"pack", VOLCANO, "--tile", "32", "--out", "/dev/null", NULL};
    run_cmd(pack, &r);
    ck_assert_msg(r.rc == 0, "pack --out /dev/null: %s", r.err);
    const char *png[] = {"fly", "--frames", "1", "--size", "32x18", "--png", "/dev/null", NULL};
    run_cmd(png, &r);
    ck_assert_msg(r.rc == 0, "fly --png /dev/null: %s", r.err);
    ck_assert_int_eq(stat("/dev/null", &st), 0);
    ck_assert(S_ISCHR(st.st_mode));
    const char *fly_out[] = {"fly", "--frames", "1", "--size", "32x18", "--dump", "-", NULL};
    run_cmd(fly_out, &r);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    ck_assert_msg(!strncmp(r.out, "YUV4MPEG2 W32 H18", 17), "stdout: %.40s", r.out);
    ck_assert_msg(strstr(r.out, "frames:") == NULL, "report mixed into the frames");
    ck_assert_msg(strstr(r.err, "frames: 1") != NULL, "report not on stderr: %s", r.err);
    /* a FIFO: a reader in a child, the render writes into the pipe */
    char fifo[] = "/tmp/vfly_cli_fifo_XXXXXX";
    ck_assert_ptr_nonnull(mkdtemp(fifo));
    char pipe_path[64];
    snprintf(pipe_path, sizeof pipe_path, "%s/p", fifo);
    ck_assert_int_eq(mkfifo(pipe_path, 0600), 0);
    pid_t pid = fork();
    if (pid == 0) {
        FILE *f = fopen(pipe_path, "rb");
        char head[16] = {0};
        size_t n = f ? fread(head, 1, 13, f) : 0;
        while (f && fgetc(f) != EOF)
            ;
        _exit(n == 13 && !memcmp(head, "P6\n24 16\n255\n", 13) ? 0 : 3);
    }
    const char *to_fifo[] = {"render",  VOLCANO,    "--size", "24x16", "--out",
                             pipe_path, "--format", "ppm",    NULL};
    run_cmd(to_fifo, &r);
    int status = 0;
    ck_assert_int_eq(waitpid(pid, &status, 0), pid);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    ck_assert_msg(WIFEXITED(status) && WEXITSTATUS(status) == 0, "the FIFO reader saw no PPM");
    unlink(pipe_path);
    rmdir(fifo);
}
END_TEST

/* format: heights below zero choose the offset by default, print it and
 * record it in elev.rgb's SGI image name; --elev-offset 0 still refuses. */
START_TEST(format_shifts_heights_below_zero)
{
    char dir[] = "/tmp/vfly_cli_fmt_XXXXXX";
    ck_assert_ptr_nonnull(mkdtemp(dir));
    const char *args[] = {"format", "--elev", OLINDA, "--out", dir, NULL};
    run_out r;
    run_cmd(args, &r);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    ck_assert_msg(strstr(r.out, " offset 1 ") != NULL, "%s", r.out); /* olinda's lowest is -1 m */
    char path[128];
    snprintf(path, sizeof path, "%s/elev.rgb", dir);
    size_t n;
    uint8_t *b = test_read_file(path, &n);
    ck_assert(b && n > 104);
    ck_assert_str_eq((const char *)b + 24, "vfly elev-offset 1");
    free(b);
    unlink(path);
    const char *zero[] = {"format", "--elev", OLINDA, "--out", dir, "--elev-offset", "0", NULL};
    run_cmd(zero, &r);
    assert_runtime_error(&r, "--elev-offset", "format --elev-offset 0 on heights below 0");
    rmdir(dir);
}
END_TEST

/* The bundled terrain and path are found beside the executable, so `vfly
 * fly` runs from any directory. */
START_TEST(fly_runs_from_any_directory)
{
    char cwd[2048];
    ck_assert_ptr_nonnull(getcwd(cwd, sizeof cwd));
    char dir[] = "/tmp/vfly_cli_cwd_XXXXXX";
    ck_assert_ptr_nonnull(mkdtemp(dir));
    ck_assert_int_eq(chdir(dir), 0);
    const char *fly[] = {"fly",    "--frames",  "2",        "--size", "32x18",
                         "--dump", "/dev/null", "--format", "raw",    NULL};
    run_out r;
    run_cmd(fly, &r);
    ck_assert_int_eq(chdir(cwd), 0);
    rmdir(dir);
    ck_assert_msg(r.rc == 0, "fly from %s: %s", dir, r.err);
    ck_assert_msg(strstr(r.out, "frames: 2") != NULL, "%s", r.out);
}
END_TEST

/* A writer killed mid-write leaves PATH.tmp.PID; the next write to the same
 * output removes it (its PID no longer runs); a live writer's is kept. The
 * pack writer reuses OUT.tmp, which the rename then takes away. */
START_TEST(stale_temporaries_are_removed)
{
    char dir[] = "/tmp/vfly_cli_tmp_XXXXXX";
    ck_assert_ptr_nonnull(mkdtemp(dir));
    pid_t dead = fork();
    if (dead == 0)
        _exit(0);
    ck_assert_int_eq(waitpid(dead, NULL, 0), dead);
    char vox[128], stale[256], live[256], cmd[300];
    snprintf(vox, sizeof vox, "%s/v", dir);
    ck_assert_int_eq(mkdir(vox, 0755), 0);
    snprintf(stale, sizeof stale, "%s/terrain.scene.tmp.%ld", vox, (long)dead);
    snprintf(live, sizeof live, "%s/terrain.scene.tmp.%ld", vox, (long)getppid());
    FILE *f = fopen(stale, "w");
    ck_assert_ptr_nonnull(f);
    fputs("half", f);
    fclose(f);
    f = fopen(live, "w");
    ck_assert_ptr_nonnull(f);
    fclose(f);
    const char *vx[] = {"voxelize", "--elev", VOLCANO, "--out", vox, NULL};
    run_out r;
    run_cmd(vx, &r);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    ck_assert_msg(access(stale, F_OK) != 0, "%s survived the rerun", stale);
    ck_assert_msg(access(live, F_OK) == 0, "a running writer's temporary was removed");
    unlink(live);
    char pack[128], ptmp[160];
    snprintf(pack, sizeof pack, "%s/t.vfp", dir);
    snprintf(ptmp, sizeof ptmp, "%s.tmp.%ld", pack, (long)dead); /* a killed pack's */
    f = fopen(ptmp, "w");
    ck_assert_ptr_nonnull(f);
    fputs("half a pack", f);
    fclose(f);
    const char *pk[] = {"pack", VOLCANO, "--tile", "32", "--out", pack, NULL};
    run_cmd(pk, &r);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    ck_assert_msg(access(ptmp, F_OK) != 0, "%s survived the rerun", ptmp);
    { /* ready-to-draw records only with --ready (header bytes 192..195: the ready flag);
         a ready pack flies */
        char rpack[160], f1[160], f2[160];
        snprintf(rpack, sizeof rpack, "%s/r.vfp", dir);
        snprintf(f1, sizeof f1, "%s/f1.y4m", dir);
        snprintf(f2, sizeof f2, "%s/f2.y4m", dir);
        const char *rk[] = {"pack", VOLCANO, "--tile", "32", "--ready", "--out", rpack, NULL};
        run_cmd(rk, &r);
        ck_assert_msg(r.rc == 0, "%s", r.err);
        const char *names[2] = {pack, rpack};
        for (int k = 0; k < 2; k++) {
            uint8_t hb[PACK_HEADER_BYTES];
            FILE *pf = fopen(names[k], "rb");
            ck_assert_ptr_nonnull(pf);
            ck_assert_uint_eq(fread(hb, 1, sizeof hb, pf), sizeof hb);
            fclose(pf);
            ck_assert_uint_eq(hb[192], k); /* 0 plain, 1 ready */
        }
        const char *fa[] = {"fly", pack, "--frames", "3", "--size", "64x36", "--dump", f1, NULL};
        const char *fb[] = {"fly", rpack, "--frames", "3", "--size", "64x36", "--dump", f2, NULL};
        run_cmd(fa, &r);
        ck_assert_msg(r.rc == 0, "%s", r.err);
        run_cmd(fb, &r);
        ck_assert_msg(r.rc == 0, "%s", r.err);
        /* vfly info reads a pack's header */
        const char *ia[] = {"info", pack, NULL}, *ib[] = {"info", rpack, NULL};
        run_cmd(ia, &r);
        ck_assert_msg(r.rc == 0, "%s", r.err);
        ck_assert_msg(strstr(r.out, "format: vfp\n") && strstr(r.out, "version: 3\n") &&
                          strstr(r.out, "tile: 32\n") && strstr(r.out, "ready: no\n") &&
                          strstr(r.out, "levels: "),
                      "%s", r.out);
        run_cmd(ib, &r);
        ck_assert_msg(r.rc == 0 && strstr(r.out, "ready: yes\n"), "%s%s", r.out, r.err);
        char cut[160];
        snprintf(cut, sizeof cut, "%s/cut.vfp", dir);
        FILE *pf = fopen(pack, "rb"), *cf = fopen(cut, "wb");
        ck_assert(pf && cf);
        uint8_t part[400];
        ck_assert_uint_eq(fread(part, 1, sizeof part, pf), sizeof part);
        ck_assert_uint_eq(fwrite(part, 1, sizeof part, cf), sizeof part);
        fclose(pf);
        fclose(cf);
        const char *ic[] = {"info", cut, NULL};
        run_cmd(ic, &r); /* truncated: one line naming the file */
        ck_assert_int_eq(r.rc, 1);
        char wantc[200];
        snprintf(wantc, sizeof wantc, "vfly: %s: ", cut);
        ck_assert_msg(!strncmp(r.err, wantc, strlen(wantc)) && !strchr(r.err, '\n')[1], "%s",
                      r.err);
        const char *bad[] = {"pack", VOLCANO, "--ready", "1", "--out", rpack, NULL};
        run_cmd(bad, &r); /* "1" is a second input, not a value: it does not exist */
        ck_assert_int_eq(r.rc, 1);
        ck_assert_msg(strstr(r.err, "vfly: "), "%s", r.err);
    }
    { /* the same pack as an older version (2): refused with a clear line */
        uint8_t hdr[PACK_HEADER_BYTES];
        FILE *pf = fopen(pack, "r+b");
        ck_assert_ptr_nonnull(pf);
        ck_assert_uint_eq(fread(hdr, 1, sizeof hdr, pf), sizeof hdr);
        hdr[8] = 2;
        uint32_t c = pack_crc32(hdr, 252);
        for (int k = 0; k < 4; k++)
            hdr[252 + k] = (uint8_t)(c >> (8 * k));
        ck_assert_int_eq(fseek(pf, 0, SEEK_SET), 0);
        ck_assert_uint_eq(fwrite(hdr, 1, sizeof hdr, pf), sizeof hdr);
        fclose(pf);
        const char *fl[] = {"fly", pack, "--frames", "1", "--size", "64x36", NULL};
        run_cmd(fl, &r);
        ck_assert_int_eq(r.rc, 1);
        char want[200];
        snprintf(want, sizeof want, "vfly: %s: pack version 2; this vfly reads version 3", pack);
        ck_assert_msg(strstr(r.err, want), "%s", r.err);
    }
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    ck_assert_int_eq(system(cmd), 0);
}
END_TEST

/* Every command runs under a 1 GB address-space limit (ulimit -v 1000000)
 * on the bundled and fixture terrain: each runs in a child process with
 * RLIMIT_AS set. */
START_TEST(commands_run_under_1gb_address_space)
{
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
    return; /* the sanitizers' shadow memory needs terabytes of address space */
#endif
#if defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
    return;
#endif
#endif
    char dir[] = "/tmp/vfly_cli_as_XXXXXX";
    ck_assert_ptr_nonnull(mkdtemp(dir));
    char o1[128], o2[128], o3[128], o4[128], o5[128], o6[128];
    snprintf(o6, sizeof o6, "%s/m.y4m", dir);
    snprintf(o1, sizeof o1, "%s/r.png", dir);
    snprintf(o2, sizeof o2, "%s/p.vfp", dir);
    snprintf(o3, sizeof o3, "%s/v", dir);
    snprintf(o4, sizeof o4, "%s/f", dir);
    snprintf(o5, sizeof o5, "%s/c.slc", dir);
    const char *hgt = "@data/raw/jacksboro_elev_403x344_s16le.raw";
    const char *const cases[][12] = {
        {"info", hgt, NULL},
        {"probe", hgt, "0", "0", NULL},
        {"render", hgt, "--size", "64x36", "--out", o1, NULL},
        {"pack", hgt, "--out", o2, NULL},
        {"fly", o2, "--frames", "2", "--size", "64x36", NULL},
        {"fly", "--frames", "2", "--size", "64x36", NULL},
        {"voxelize", "--elev", hgt, "--tiles", "2x2", "--out", o3, NULL},
        {"format", "--elev", hgt, "--out", o4, NULL},
        {"voxelize-grid", "@data/ugrid/blob_density_v51_binary.vtk", "--dims", "64x64x64",
         "--out", o5, NULL},
        {"render", "@data/hgt/N36W085.hgt", "--size", "64x36", "--out", o1, NULL},
        {"movie", "--frames", "2", "--size", "64x36", "--arena-mb", "512", "--out", o6, NULL},
    };
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        pid_t pid = fork();
        if (pid == 0) {
            struct rlimit rl = {1000000ull * 1024, 1000000ull * 1024};
            if (setrlimit(RLIMIT_AS, &rl) != 0)
                _exit(4);
            int devnull = open("/dev/null", O_WRONLY);
            dup2(devnull, 1);
            const char *args[16];
            int argc = resolve_args(cases[k], args);
            _exit(cli_find_command(args[0])->fn(argc, (char **)args));
        }
        int status = 0;
        ck_assert_int_eq(waitpid(pid, &status, 0), pid);
        ck_assert_msg(WIFEXITED(status) && WEXITSTATUS(status) == 0,
                      "vfly %s under ulimit -v 1000000: status %d", cases[k][0], status);
    }
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    ck_assert_int_eq(system(cmd), 0);
}
END_TEST

/* 1 in sanitizer builds, whose shadow memory needs terabytes of address space. */
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define CLI_SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define CLI_SANITIZED 1
#endif
#endif
#ifndef CLI_SANITIZED
#define CLI_SANITIZED 0
#endif

/* Runs argv in a child under a 1 GB address-space limit (none in sanitizer
 * builds) with env NAME=VALUE set (when name is not NULL); its stderr in
 * err. Returns the exit status. */
static int run_limited(const char *const *argv, const char *name, const char *value, char *err,
                       size_t cap)
{
    char ef[] = "/tmp/vfly_cli_err_XXXXXX";
    int fd = mkstemp(ef);
    ck_assert_int_ge(fd, 0);
    pid_t pid = fork();
    if (pid == 0) {
        struct rlimit rl = {1000000ull * 1024, 1000000ull * 1024};
        if (!CLI_SANITIZED && setrlimit(RLIMIT_AS, &rl) != 0)
            _exit(4);
        if (name)
            setenv(name, value, 1);
        int devnull = open("/dev/null", O_WRONLY);
        dup2(devnull, 1);
        dup2(fd, 2);
        const char *args[16];
        int argc = resolve_args(argv, args);
        _exit(cli_find_command(args[0])->fn(argc, (char **)args));
    }
    int status = 0;
    ck_assert_int_eq(waitpid(pid, &status, 0), pid);
    ssize_t n = pread(fd, err, cap - 1, 0);
    err[n > 0 ? n : 0] = 0;
    close(fd);
    unlink(ef);
    ck_assert_msg(WIFEXITED(status), "%s: killed (status %d)", argv[0], status);
    return WEXITSTATUS(status);
}

/* A command plans its memory from its input: the plan grows with the
 * input's posts (its size on disk, or its header's width x height), the
 * output image and the pack tiles; it does not depend on anything else. */
START_TEST(memory_plan_follows_the_input)
{
    char sm[2048], big[2048], png[2048]; /* test_data_path's buffer is reused */
    snprintf(sm, sizeof sm, "%s", test_data_path("raw/jacksboro_elev_403x344_s16le.raw"));
    snprintf(big, sizeof big, "%s", test_data_path("hgt/N36W085.hgt"));
    snprintf(png, sizeof png, "%s", test_data_path("png16/fractal_elev_u16_gdal.png"));
    const char *small = sm;
    ck_assert_uint_eq(cli_input_posts(small), 403u * 344 * 2);
    ck_assert_uint_eq(cli_input_posts(big), 1201u * 1201 * 2);
    ck_assert_uint_eq(cli_input_posts("/nonexistent/x.raw"), 0);
    struct stat st;
    ck_assert_int_eq(stat(png, &st), 0);
    ck_assert_uint_ge(cli_input_posts(png), 1201u * 1201);
    /* a compressed image counts its header's width x height x bands */
    char dir[] = "/tmp/vfly_cli_plan_XXXXXX", img[128];
    ck_assert_ptr_nonnull(mkdtemp(dir));
    snprintf(img, sizeof img, "%s/r.png", dir);
    const char *ra[] = {"render", "@data/raw/jacksboro_elev_403x344_s16le.raw", "--size",
                        "256x256", "--out", img, NULL};
    run_out r;
    run_cmd(ra, &r);
    ck_assert_msg(r.rc == 0, "%s", r.err);
    ck_assert_int_eq(stat(img, &st), 0);
    ck_assert_uint_lt((size_t)st.st_size, 256u * 256 * 3);
    ck_assert_uint_eq(cli_input_posts(img), 256u * 256 * 3);
    unlink(img);
    rmdir(dir);
    size_t ps = cli_arena_plan(&small, 1, CLI_ARENA_PER_POST, 0);
    size_t pb = cli_arena_plan((const char *const[]){big}, 1, CLI_ARENA_PER_POST, 0);
    ck_assert_uint_eq(ps, CLI_ARENA_BASE + 403u * 344 * 2 * CLI_ARENA_PER_POST);
    ck_assert_uint_gt(pb, ps);
    ck_assert_uint_eq(cli_arena_plan(NULL, 0, CLI_ARENA_PER_POST, 123), CLI_ARENA_BASE + 123);
    ck_assert_uint_gt(cli_pack_scratch_bytes(1024, 2), cli_pack_scratch_bytes(128, 2));
    ck_assert_uint_eq(cli_pack_scratch_bytes(128, 4), 4 * cli_pack_scratch_bytes(128, 1));

    /* the command reserves its plan: VF_ARENA_REPORT shows it */
    char err[4096], want[128];
    const char *info_small[] = {"info", "@data/raw/jacksboro_elev_403x344_s16le.raw", NULL};
    const char *info_big[] = {"info", "@data/hgt/N36W085.hgt", NULL};
    ck_assert_int_eq(run_limited(info_small, "VF_ARENA_REPORT", "1", err, sizeof err), 0);
    snprintf(want, sizeof want, "memory: info planned %zu MiB", (ps + (1u << 20) - 1) >> 20);
    ck_assert_msg(strstr(err, want), "wanted '%s' in: %s", want, err);
    ck_assert_int_eq(run_limited(info_big, "VF_ARENA_REPORT", "1", err, sizeof err), 0);
    snprintf(want, sizeof want, "memory: info planned %zu MiB", (pb + (1u << 20) - 1) >> 20);
    ck_assert_msg(strstr(err, want), "wanted '%s' in: %s", want, err);
    /* $VF_TOOL_ARENA_MB replaces the plan */
    const char *pr[] = {"probe", "@data/raw/jacksboro_elev_403x344_s16le.raw", "0", "0", NULL};
    setenv("VF_ARENA_REPORT", "1", 1);
    ck_assert_int_eq(run_limited(pr, "VF_TOOL_ARENA_MB", "7", err, sizeof err), 0);
    unsetenv("VF_ARENA_REPORT");
    ck_assert_msg(strstr(err, "memory: probe planned 7 MiB"), "%s", err);
}
END_TEST

/* A plan from the posts alone is too small for tall terrain (columns as
 * deep as the height range): `vfly render` measures the tiles and plans
 * again, so a 128x128 DEM with 1.5 km of relief on 1 m posts (a ~99 MB
 * volume) renders without $VF_TOOL_ARENA_MB, and its second plan covers
 * the volume. A fixed $VF_TOOL_ARENA_MB is kept, and too small fails. */
START_TEST(render_plans_again_for_tall_terrain)
{
    char dir[] = "/tmp/vfly_cli_tall_XXXXXX";
    ck_assert_ptr_nonnull(mkdtemp(dir));
    char raw[128], hdr[160], png[160];
    snprintf(raw, sizeof raw, "%s/tall.raw", dir);
    snprintf(hdr, sizeof hdr, "%s/tall.raw.hdr", dir);
    snprintf(png, sizeof png, "%s/r.png", dir);
    enum { N = 128 };
    static int16_t z[N * N];
    for (int j = 0; j < N; j++)
        for (int i = 0; i < N; i++)
            z[j * N + i] = (int16_t)(750 + 750 * sin(i * 0.07) * cos(j * 0.05));
    FILE *f = fopen(raw, "wb");
    ck_assert_ptr_nonnull(f);
    ck_assert_uint_eq(fwrite(z, sizeof z, 1, f), 1);
    fclose(f);
    f = fopen(hdr, "w");
    ck_assert_ptr_nonnull(f);
    fputs("ENVI\nsamples = 128\nlines = 128\nbands = 1\nheader offset = 0\n"
          "data type = 2\nbyte order = 0\ninterleave = bsq\n", f);
    fclose(f);
    const char *ra[] = {"render", raw,   "--size", "64x36",  "--threads", "1",
                        "--posts", "voxel", "--out", png,     NULL};
    const char *rp = raw;
    size_t first = cli_arena_plan(&rp, 1, CLI_ARENA_VOXEL_POST, (size_t)64 * 36 * CLI_ARENA_PER_PIXEL);
    char err[4096];
    ck_assert_int_eq(run_limited(ra, "VF_ARENA_REPORT", "1", err, sizeof err), 0);
    ck_assert_int_eq(access(png, F_OK), 0);
    /* two reports: the first plan, then the measured one, above the volume */
    const char *second = strstr(err, "memory: render planned ");
    ck_assert_ptr_nonnull(second);
    unsigned long mb1 = strtoul(second + 23, NULL, 10);
    ck_assert_uint_eq(mb1, (first + (1u << 20) - 1) >> 20);
    second = strstr(second + 1, "memory: render planned ");
    ck_assert_msg(second != NULL, "no second plan: %s", err);
    ck_assert_uint_gt(strtoul(second + 23, NULL, 10), 94);
    unlink(png);
    ck_assert_int_eq(run_limited(ra, "VF_TOOL_ARENA_MB", "48", err, sizeof err), 1);
    ck_assert_msg(count_lines(err) == 1 && strstr(err, "needs"), "%s", err);
    ck_assert_int_eq(access(png, F_OK), -1);
    /* the closed-form posts (the default) keep no volume: 48 MB do */
    ra[6] = "--posts";
    ra[7] = "closed";
    ck_assert_msg(run_limited(ra, "VF_TOOL_ARENA_MB", "48", err, sizeof err) == 0, "%s", err);
    ck_assert_int_eq(access(png, F_OK), 0);
    unlink(png);
    unlink(raw);
    unlink(hdr);
    rmdir(dir);
}
END_TEST

/* An input or an output that needs more memory than the process can have
 * fails with exit 1 and one line naming what the command needs in all: a
 * raw DEM of 8000x8000 posts (a sparse file with an ENVI header), an image
 * of 16384x16384 pixels, or an arena made too small for the job. */
START_TEST(commands_say_how_much_memory_they_need)
{
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
    return;
#endif
#if defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
    return;
#endif
#endif
    char dir[] = "/tmp/vfly_cli_need_XXXXXX";
    ck_assert_ptr_nonnull(mkdtemp(dir));
    char raw[128], hdr[160], png[160], vfp[160];
    snprintf(raw, sizeof raw, "%s/big.raw", dir);
    snprintf(hdr, sizeof hdr, "%s/big.raw.hdr", dir);
    snprintf(png, sizeof png, "%s/r.png", dir);
    snprintf(vfp, sizeof vfp, "%s/p.vfp", dir);
    int fd = open(raw, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ck_assert_int_ge(fd, 0);
    ck_assert_int_eq(ftruncate(fd, (off_t)8000 * 8000 * 2), 0);
    close(fd);
    FILE *h = fopen(hdr, "w");
    ck_assert_ptr_nonnull(h);
    fputs("ENVI\nsamples = 8000\nlines = 8000\nbands = 1\nheader offset = 0\n"
          "data type = 2\nbyte order = 0\ninterleave = bsq\n", h);
    fclose(h);
    const char *bigp = raw;
    char err[4096], want[160];
    const char *cases[][8] = {
        {"info", raw, NULL},
        {"render", raw, "--size", "64x36", "--out", png, NULL},
        {"pack", raw, "--out", vfp, NULL},
    };
    const size_t per[] = {CLI_ARENA_PER_POST, CLI_ARENA_VOXEL_POST, 0};
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        ck_assert_int_eq(run_limited(cases[k], NULL, NULL, err, sizeof err), 1);
        ck_assert_msg(count_lines(err) == 1, "%s: %s", cases[k][0], err);
        if (per[k]) {
            size_t need = cli_arena_plan(&bigp, 1, per[k],
                                         k == 1 ? (size_t)64 * 36 * CLI_ARENA_PER_PIXEL : 0);
            snprintf(want, sizeof want, "vfly: %s: needs %zu MiB of memory, could reserve ",
                     cases[k][0], (need + (1u << 20) - 1) >> 20);
        } else {
            snprintf(want, sizeof want, "vfly: %s: needs ", cases[k][0]);
        }
        ck_assert_msg(strstr(err, want) == err, "%s: wanted '%s', got %s", cases[k][0], want,
                      err);
    }
    const char *huge[] = {"render", "@data/raw/jacksboro_elev_403x344_s16le.raw", "--size",
                          "16384x16384", "--out", png, NULL};
    ck_assert_int_eq(run_limited(huge, NULL, NULL, err, sizeof err), 1);
    ck_assert_msg(count_lines(err) == 1 && strstr(err, "vfly: render: needs ") == err, "%s", err);
    ck_assert_int_eq(access(png, F_OK), -1);
    /* out of arena mid-way: the line says what the command had in all */
    const char *pk[] = {"pack", "@data/hgt/N36W085.hgt", "--out", vfp, NULL};
    ck_assert_int_eq(run_limited(pk, "VF_TOOL_ARENA_MB", "8", err, sizeof err), 1);
    ck_assert_msg(count_lines(err) == 1 && strstr(err, "pack needs more than its 8 MiB of memory"),
                  "%s", err);
    ck_assert_int_eq(access(vfp, F_OK), -1);
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
    ck_assert_int_eq(system(cmd), 0);
}
END_TEST

/* Numbers are read whole and checked: a tile that is not a power of two in
 * 8..1024, trailing junk, a field of view out of 1..170 degrees are usage
 * errors that name the option, before any file is opened. */
START_TEST(numeric_options_are_checked_whole)
{
    static struct {
        const char *opt, *value;
        const char *argv[8];
    } cases[] = {
        {"--tile", "abc", {"pack", "in.dem", "--tile", "abc", "--out", "x.vfp", NULL}},
        {"--tile", "96", {"pack", "in.dem", "--tile", "96", "--out", "x.vfp", NULL}},
        {"--tile", "-8", {"pack", "in.dem", "--tile", "-8", "--out", "x.vfp", NULL}},
        {"--tile", "2048", {"pack", "in.dem", "--tile", "2048", "--out", "x.vfp", NULL}},
        {"--tile", "64x", {"fly", "--tile", "64x", NULL}},
        {"--fov", "abc", {"fly", "--fov", "abc", NULL}},
        {"--fov", "0", {"fly", "--fov", "0", NULL}},
        {"--fov", "60deg", {"fly", "--fov", "60deg", NULL}},
    };
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        int argc = 0;
        while (cases[k].argv[argc])
            argc++;
        run_out r;
        run(cli_find_command(cases[k].argv[0])->fn, argc, cases[k].argv, &r);
        char how[64];
        snprintf(how, sizeof how, "vfly %s %s %s", cases[k].argv[0], cases[k].opt,
                 cases[k].value);
        assert_one_line_error(&r, cases[k].opt, how);
        ck_assert_msg(strstr(r.err, cases[k].value) != NULL, "%s: the value is not named", how);
    }
}
END_TEST

int main(void)
{
    Suite *s = suite_create("cli");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 60);
    tcase_add_test(tc, table_is_reachable);
    tcase_add_test(tc, render_prints_first_frame_age);
    tcase_add_test(tc, every_command_help);
    tcase_add_test(tc, help_command);
    tcase_add_test(tc, help_lists_commands);
    tcase_add_test(tc, help_unknown_command);
    tcase_add_test(tc, usage_errors_stay_on_stderr);
    tcase_add_test(tc, numeric_options_are_checked_whole);
    tcase_add_test(tc, usage_errors_table);
    tcase_add_test(tc, runtime_errors_name_the_file);
    tcase_add_test(tc, packs_are_not_rasters);
    tcase_add_test(tc, threads_count_the_caller);
    tcase_add_test(tc, outputs_take_format_and_special_files);
    tcase_add_test(tc, format_shifts_heights_below_zero);
    tcase_add_test(tc, fly_runs_from_any_directory);
    tcase_add_test(tc, stale_temporaries_are_removed);
    tcase_add_test(tc, commands_run_under_1gb_address_space);
    tcase_add_test(tc, memory_plan_follows_the_input);
    tcase_add_test(tc, render_plans_again_for_tall_terrain);
    tcase_add_test(tc, commands_say_how_much_memory_they_need);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
