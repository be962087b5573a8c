/* Suite: cli — tools/cli.c: the command table, `vfly help` and each command's
 * --help.
 *
 * For every command in cli_commands (not a list written out here, so a new
 * command is covered when it is registered): `vfly CMD --help` and `-h`,
 * wherever they stand among the arguments, and `vfly help CMD` print the
 * command's usage on stdout, nothing on stderr, and exit 0. An unknown
 * command exits 2 with one `vfly: ...` line; usage errors stay on stderr
 * with exit 2. Commands run in-process, stdout and stderr captured apart. */
#include <check.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "cli.h"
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

/* A failure of vfly itself: exit 2, nothing on stdout, one `vfly: ` line
 * on stderr that names what. */
static void assert_one_line_error(const run_out *r, const char *what, const char *how)
{
    ck_assert_msg(r->rc == 2, "%s: exit %d", how, r->rc);
    ck_assert_msg(r->out[0] == 0, "%s: stdout: %s", how, r->out);
    ck_assert_msg(!strncmp(r->err, "vfly: ", 6) && count_lines(r->err) == 1 &&
                      r->err[strlen(r->err) - 1] == '\n',
                  "%s: stderr is not one 'vfly: ' line: %s", how, r->err);
    ck_assert_msg(strstr(r->err, what) != NULL, "%s: '%s' not named: %s", how, what, r->err);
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
    ck_assert_int_eq(r.rc, 2);
    ck_assert_str_eq(r.out, "");
    ck_assert(!strncmp(r.err, "usage: vfly COMMAND", 19));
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

/* Usage errors still go to stderr with exit 2 and nothing on stdout: a
 * `vfly: ` line, or (for the commands that print it there) the usage. */
START_TEST(usage_errors_stay_on_stderr)
{
    for (const cli_command *c = cli_commands; c->name; c++) {
        const char *args[] = {c->name, "--no-such-option", "x"};
        run_out r;
        run(c->fn, 3, args, &r);
        char want[64];
        int n = snprintf(want, sizeof want, "usage: vfly %s", c->name);
        ck_assert_msg(r.rc == 2, "vfly %s --no-such-option: exit %d", c->name, r.rc);
        ck_assert_msg(r.out[0] == 0, "vfly %s --no-such-option: stdout: %s", c->name, r.out);
        ck_assert_msg(!strncmp(r.err, "vfly: ", 6) || !strncmp(r.err, want, (size_t)n),
                      "vfly %s --no-such-option: stderr: %s", c->name, r.err);
    }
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
    tcase_add_test(tc, every_command_help);
    tcase_add_test(tc, help_command);
    tcase_add_test(tc, help_lists_commands);
    tcase_add_test(tc, help_unknown_command);
    tcase_add_test(tc, usage_errors_stay_on_stderr);
    tcase_add_test(tc, numeric_options_are_checked_whole);
    suite_add_tcase(s, tc);
    SRunner *r = srunner_create(s);
    srunner_run_all(r, CK_NORMAL);
    int failed = srunner_ntests_failed(r);
    srunner_free(r);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
