/* test_movie — `vfly movie`: complete frames, the same bytes on every run
 * and thread count (resident and streamed), Y4M layout, PNG frames, usage
 * errors (exit 2, one `vfly:` line), failures (exit 1, nothing left at the
 * destination: no file, no temporary). */
#include <check.h>
#include <dirent.h>
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "pack.h"
#include "testutil.h"

int cmd_movie(int argc, char **argv);
int cmd_pack(int argc, char **argv);

/* Runs `vfly movie` in-process with the given options and --out out. */
static int movie(const char *out, const char *threads, const char *resident, const char *input,
                 char *err, size_t cap)
{
    char *argv[24];
    int n = 0;
    argv[n++] = "movie";
    if (input)
        argv[n++] = (char *)input;
    /* under TSan, fewer frames (the suite's time; the same paths run) */
    char *rest[] = {"--size", "160x90", "--frames", test_under_tsan() ? "3" : "12", "--quality",
                    "balanced", "--threads",
                    (char *)threads, "--resident", (char *)resident, "--out", (char *)out};
    for (size_t i = 0; i < sizeof rest / sizeof rest[0]; i++)
        argv[n++] = rest[i];
    argv[n] = NULL;
    static char so[8192];
    static char se[8192];
    int rc = test_run_split(cmd_movie, n, argv, so, se, sizeof so);
    if (err && cap) {
        size_t k = strlen(se) < cap - 1 ? strlen(se) : cap - 1;
        memcpy(err, se, k);
        err[k] = 0;
    }
    return rc;
}

static void check_y4m(const uint8_t *d, size_t n, int frames)
{
    int w = 0, h = 0, fn = 0, fd = 0;
    ck_assert_int_eq(sscanf((const char *)d, "YUV4MPEG2 W%d H%d F%d:%d", &w, &h, &fn, &fd), 4);
    ck_assert_int_eq(w, 160);
    ck_assert_int_eq(h, 90);
    ck_assert_int_eq(fn, 30);
    ck_assert_int_eq(fd, 1);
    const uint8_t *p = memchr(d, '\n', n);
    ck_assert_ptr_nonnull(p);
    size_t hdr = (size_t)(p + 1 - d), rec = 6 + 160 * 90 + 2 * 80 * 45;
    ck_assert_uint_eq(n, hdr + (size_t)frames * rec);
    for (int f = 0; f < frames; f++) {
        const uint8_t *fr = d + hdr + (size_t)f * rec;
        ck_assert_int_eq(memcmp(fr, "FRAME\n", 6), 0);
        double mean, var;
        test_luma_stats(fr + 6, 160 * 90, &mean, &var);
        ck_assert_msg(mean > 30 && mean < 235 && var > 20, "frame %d: mean %g var %g", f, mean,
                      var);
    }
    /* the camera moves: the first and the last frame differ */
    ck_assert_int_ne(memcmp(d + hdr, d + hdr + (size_t)(frames - 1) * rec, rec), 0);
}

/* The same bytes at 1 and 2 threads and across two runs, for the resident
 * sweep and the streamed path (whose loads the complete frame waits for). */
START_TEST(movie_bytes_identical)
{
    const char *res = _i == 0 ? "auto" : "off";
    char out[3][512];
    const char *thr[3] = {"1", "2", "1"};
    uint8_t *d[3];
    size_t n[3];
    char err[512];
    for (int k = 0; k < 3; k++) {
        snprintf(out[k], sizeof out[k], "%s/test_movie_%d_%d.y4m", test_build_dir(), _i, k);
        ck_assert_msg(movie(out[k], thr[k], res, NULL, err, sizeof err) == 0, "%s", err);
        d[k] = test_read_file(out[k], &n[k]);
        ck_assert_ptr_nonnull(d[k]);
    }
    check_y4m(d[0], n[0], test_under_tsan() ? 3 : 12);
    for (int k = 1; k < 3; k++) {
        ck_assert_uint_eq(n[k], n[0]);
        ck_assert_msg(!memcmp(d[k], d[0], n[0]), "resident %s: run %d (threads %s) differs", res,
                      k, thr[k]);
    }
    for (int k = 0; k < 3; k++) {
        free(d[k]);
        unlink(out[k]);
    }
}
END_TEST

/* DIR/ writes one PNG a frame, numbered from 0. */
START_TEST(movie_png_frames)
{
    char dir[512], f[600];
    snprintf(dir, sizeof dir, "%s/test_movie_frames/", test_build_dir());
    char *argv[] = {"movie", "--size", "64x36", "--frames", "3", "--threads", "1",
                    "--out", dir, NULL};
    char so[4096], se[4096];
    ck_assert_int_eq(test_run_split(cmd_movie, 9, argv, so, se, sizeof so), 0);
    for (int i = 0; i < 4; i++) {
        snprintf(f, sizeof f, "%sframe_%06d.png", dir, i);
        size_t n = 0;
        uint8_t *d = test_read_file(f, &n);
        if (i < 3) {
            ck_assert_msg(d && n > 8 && !memcmp(d + 1, "PNG", 3), "%s", f);
            unlink(f);
        } else {
            ck_assert_ptr_null(d);
        }
        free(d);
    }
    ck_assert(strstr(so, "frames: 3") != NULL);
    rmdir(dir);
}
END_TEST

static void expect_usage(char **argv, int argc, const char *what)
{
    char so[4096], se[4096];
    int rc = test_run_split(cmd_movie, argc, argv, so, se, sizeof so);
    ck_assert_msg(rc == 2, "%s: exit %d", what, rc);
    /* one `vfly: ` line, then the usage (the CLI convention, tools/cli.h) */
    const char *nl = strchr(se, '\n');
    ck_assert_msg(!strncmp(se, "vfly: ", 6) && nl && !strncmp(nl + 1, "usage: vfly movie", 17) &&
                      !strstr(nl, "\nvfly: "),
                  "%s: stderr '%s'", what, se);
}

START_TEST(movie_usage_errors)
{
    char *a1[] = {"movie", "--size", "0x10", "--out", "x.y4m", NULL};
    expect_usage(a1, 5, "--size 0x10");
    char *a2[] = {"movie", "--quality", "superb", "--out", "x.y4m", NULL};
    expect_usage(a2, 5, "--quality superb");
    char *a3[] = {"movie", "--out", "x.mp4", NULL};
    expect_usage(a3, 3, "--out x.mp4");
    char *a4[] = {"movie", "--frames", "12", NULL};
    expect_usage(a4, 3, "no --out");
    char *a5[] = {"movie", "--frames", "0", "--out", "x.y4m", NULL};
    expect_usage(a5, 5, "--frames 0");
    char *a6[] = {"movie", "--fps", "abc", "--out", "x.y4m", NULL};
    expect_usage(a6, 5, "--fps abc");
    char *a7[] = {"movie", "--bogus", "1", "--out", "x.y4m", NULL};
    expect_usage(a7, 5, "--bogus");
    char *a8[] = {"movie", "--threads", "-3", "--out", "x.y4m", NULL};
    expect_usage(a8, 5, "--threads -3");
}
END_TEST

/* An --out that cannot be created: exit 1, one line, nothing written. */
START_TEST(movie_unwritable_out)
{
    char file[512], out[600];
    snprintf(file, sizeof file, "%s/test_movie_notadir", test_build_dir());
    FILE *f = fopen(file, "w");
    ck_assert_ptr_nonnull(f);
    fputs("x", f);
    fclose(f);
    snprintf(out, sizeof out, "%s/m.y4m", file); /* the parent is a file */
    char err[512];
    ck_assert_int_eq(movie(out, "1", "auto", NULL, err, sizeof err), 1);
    ck_assert_msg(!strncmp(err, "vfly: ", 6) && strstr(err, "m.y4m"), "'%s'", err);
    unlink(file);
}
END_TEST

/* A pack whose finer tiles are corrupt: the complete frame refuses to fall
 * back, the movie fails (exit 1) and neither the output nor its temporary
 * file is left in the folder. */
START_TEST(movie_failure_leaves_nothing)
{
    char dir[512], in[600], pk[600], out[600];
    snprintf(dir, sizeof dir, "%s/test_movie_fail", test_build_dir());
    mkdir(dir, 0755);
    snprintf(in, sizeof in, "%s/in.pgm", dir);
    snprintf(pk, sizeof pk, "%s/in.vfp", dir);
    snprintf(out, sizeof out, "%s/bad.y4m", dir);
    unlink(out);
    ck_assert_int_eq(test_write_hills_pgm(in, 0), 0);
    char *pa[] = {"pack", in, "--tile", "32", "--threads", "1", "--out", pk, NULL};
    char so[4096], se[4096];
    ck_assert_msg(test_run_split(cmd_pack, 8, pa, so, se, sizeof so) == 0, "%s", se);
    ck_assert_int_eq(test_corrupt_fine_levels(pk), 0); /* all but the coarsest level */
    char err[512];
    ck_assert_int_eq(movie(out, "1", "auto", pk, err, sizeof err), 1);
    ck_assert_msg(!strncmp(err, "vfly: ", 6) && strstr(err, "failed to load"), "'%s'", err);
    ck_assert(test_no_file_like(dir, "bad.y4m"));
    unlink(in);
    unlink(pk);
    rmdir(dir);
}
END_TEST

static Suite *suite(void)
{
    Suite *s = suite_create("movie");
    TCase *tc = tcase_create("movie");
    tcase_set_timeout(tc, 120);
    tcase_add_loop_test(tc, movie_bytes_identical, 0, 2);
    tcase_add_test(tc, movie_png_frames);
    tcase_add_test(tc, movie_usage_errors);
    tcase_add_test(tc, movie_unwritable_out);
    tcase_add_test(tc, movie_failure_leaves_nothing);
    suite_add_tcase(s, tc);
    return s;
}

int main(void) { return test_run_suite(suite()); }
