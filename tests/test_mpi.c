/* test_mpi — `mpirun -np N vfly movie|pack` against one process: the same
 * bytes at 2 and 3 ranks (a small movie, streamed and resident; a 256^2
 * pack), and a failing job (a corrupt pack) exits non-zero with a `vfly:`
 * line and leaves nothing at the destination.
 *
 * Runs $VF_BUILD/vfly (tools/run_tests.sh exports VF_BUILD) under
 * `mpirun --allow-run-as-root --oversubscribe`. Where the build has no MPI
 * (tools/mpi_job.h) or mpirun is missing, the checks only assert that
 * `vfly movie` refuses to run as several MPI processes (the environment
 * mpirun sets) rather than have every process write the whole movie. */
#include <check.h>
#include <dirent.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "mpi_job.h"
#include "pack.h"
#include "testutil.h"

int cmd_movie(int argc, char **argv);

static const char *build_dir(void)
{
    const char *b = getenv("VF_BUILD");
    return b && *b ? b : "build";
}

static int have_mpirun(void)
{
    return system("command -v mpirun >/dev/null 2>&1") == 0;
}

static int mpi_ready(void)
{
    return mpi_job_built() && have_mpirun() && !test_under_tsan();
}

/* Runs a shell command line; its exit status (or -1). */
static int run(const char *cmd)
{
    int st = system(cmd);
    if (st == -1 || !WIFEXITED(st))
        return -1;
    return WEXITSTATUS(st);
}

/* "mpirun ... -np N BUILD/vfly" prefix (np 0: no mpirun). Sanitizer builds
 * run the ranks without leak checks (the MPI runtime keeps its memory). */
static void prefix(char *buf, size_t cap, int np)
{
    const char *env = "ASAN_OPTIONS=detect_leaks=0 OMPI_MCA_rmaps_base_oversubscribe=1";
    if (np > 0)
        snprintf(buf, cap, "%s mpirun --allow-run-as-root --oversubscribe -np %d %s/vfly", env,
                 np, build_dir());
    else
        snprintf(buf, cap, "%s %s/vfly", env, build_dir());
}

static int same_file(const char *a, const char *b)
{
    size_t na, nb;
    uint8_t *da = test_read_file(a, &na), *db = test_read_file(b, &nb);
    int same = da && db && na == nb && !memcmp(da, db, na);
    free(da);
    free(db);
    return same;
}

static int no_file_like(const char *dir, const char *prefix_)
{
    DIR *d = opendir(dir);
    if (!d)
        return 1;
    struct dirent *de;
    int none = 1;
    while ((de = readdir(d)))
        if (!strncmp(de->d_name, prefix_, strlen(prefix_)))
            none = 0;
    closedir(d);
    return none;
}

/* A 256^2 16-bit PGM of rolling hills. */
static void write_pgm(const char *path)
{
    FILE *f = fopen(path, "wb");
    ck_assert_ptr_nonnull(f);
    fprintf(f, "P5\n256 256\n65535\n");
    for (int y = 0; y < 256; y++)
        for (int x = 0; x < 256; x++) {
            unsigned v = (unsigned)(1000 + 20 * sin(x / 17.0) * cos(y / 23.0) + x / 10.0 +
                                    3 * sin(x / 3.0 + y / 5.0));
            fputc((int)(v >> 8), f);
            fputc((int)(v & 255), f);
        }
    fclose(f);
}

/* A movie at 2 and 3 ranks equals the one-process movie (streamed, and the
 * resident sweep). */
START_TEST(mpi_movie_bytes)
{
    if (!mpi_ready()) {
        /* without MPI: under mpirun's environment the movie refuses */
        setenv("OMPI_COMM_WORLD_SIZE", "3", 1);
        char *argv[] = {"movie", "--frames", "1", "--out", "x.y4m", NULL};
        char so[1024], se[1024];
        int rc = test_run_split(cmd_movie, 5, argv, so, se, sizeof so);
        unsetenv("OMPI_COMM_WORLD_SIZE");
        if (!mpi_job_built()) {
            ck_assert_int_eq(rc, 1);
            ck_assert(strstr(se, "without MPI") != NULL);
        }
        return;
    }
    const char *res = _i ? "auto" : "off";
    char one[512], many[512], cmd[2048], pre[512];
    snprintf(one, sizeof one, "%s/test_mpi_movie1_%d.y4m", build_dir(), _i);
    const char *opts = "movie --size 160x90 --frames 12 --quality balanced --threads 1";
    prefix(pre, sizeof pre, 0);
    snprintf(cmd, sizeof cmd, "%s %s --resident %s --out %s >/dev/null", pre, opts, res, one);
    ck_assert_int_eq(run(cmd), 0);
    for (int np = _i ? 3 : 2; np <= 3; np++) { /* resident: 3 ranks only (time) */
        snprintf(many, sizeof many, "%s/test_mpi_movie%d_%d.y4m", build_dir(), np, _i);
        prefix(pre, sizeof pre, np);
        snprintf(cmd, sizeof cmd, "%s %s --resident %s --out %s >/dev/null", pre, opts, res,
                 many);
        ck_assert_int_eq(run(cmd), 0);
        ck_assert_msg(same_file(one, many), "movie at %d ranks (resident %s) differs", np, res);
        unlink(many);
    }
    unlink(one);
}
END_TEST

/* A 256^2 pack at 2 and 3 ranks equals the one-process pack. */
START_TEST(mpi_pack_bytes)
{
    if (!mpi_ready())
        return;
    char in[512], one[512], many[512], cmd[2048], pre[512];
    snprintf(in, sizeof in, "%s/test_mpi_in.pgm", build_dir());
    snprintf(one, sizeof one, "%s/test_mpi_pack1.vfp", build_dir());
    write_pgm(in);
    prefix(pre, sizeof pre, 0);
    snprintf(cmd, sizeof cmd, "%s pack %s --tile 32 --threads 1 --out %s >/dev/null", pre, in,
             one);
    ck_assert_int_eq(run(cmd), 0);
    for (int np = 2; np <= 3; np++) {
        snprintf(many, sizeof many, "%s/test_mpi_pack%d.vfp", build_dir(), np);
        prefix(pre, sizeof pre, np);
        snprintf(cmd, sizeof cmd, "%s pack %s --tile 32 --threads 1 --out %s >/dev/null", pre,
                 in, many);
        ck_assert_int_eq(run(cmd), 0);
        ck_assert_msg(same_file(one, many), "pack at %d ranks differs", np);
        unlink(many);
    }
    unlink(one);
    unlink(in);
}
END_TEST

/* A rank that fails (every fine tile of the pack corrupt: the complete
 * frame refuses to fall back) fails the job: non-zero exit, a `vfly:`
 * line, no output and no temporary file. */
START_TEST(mpi_failure_leaves_nothing)
{
    if (!mpi_ready())
        return;
    char dir[512], in[600], pk[600], out[600], log[600], cmd[3000], pre[512];
    snprintf(dir, sizeof dir, "%s/test_mpi_fail", build_dir());
    mkdir(dir, 0755);
    snprintf(in, sizeof in, "%s/in.pgm", dir);
    snprintf(pk, sizeof pk, "%s/in.vfp", dir);
    snprintf(out, sizeof out, "%s/bad.y4m", dir);
    snprintf(log, sizeof log, "%s/err.txt", dir);
    unlink(out);
    write_pgm(in);
    prefix(pre, sizeof pre, 0);
    snprintf(cmd, sizeof cmd, "%s pack %s --tile 32 --threads 1 --out %s >/dev/null", pre, in,
             pk);
    ck_assert_int_eq(run(cmd), 0);
    size_t n;
    uint8_t *d = test_read_file(pk, &n);
    ck_assert_ptr_nonnull(d);
    pack_info pi;
    vf_err e;
    ck_assert_int_eq(pack_read_header(d, n, n, &pi, &e), VF_OK);
    uint64_t end = pi.data_offset + (uint64_t)pi.first[pi.levels - 1] * pi.record_bytes;
    for (uint64_t o = pi.data_offset; o < end; o += 7)
        d[o] ^= 0x5a;
    FILE *f = fopen(pk, "wb");
    ck_assert_ptr_nonnull(f);
    ck_assert_uint_eq(fwrite(d, 1, n, f), n);
    fclose(f);
    free(d);
    prefix(pre, sizeof pre, 2);
    snprintf(cmd, sizeof cmd,
             "%s movie %s --size 160x90 --frames 4 --threads 1 --out %s >/dev/null 2>%s", pre,
             pk, out, log);
    ck_assert_int_ne(run(cmd), 0);
    size_t ln;
    char *txt = (char *)test_read_file(log, &ln);
    ck_assert_ptr_nonnull(txt);
    txt = realloc(txt, ln + 1);
    txt[ln] = 0;
    ck_assert_msg(strstr(txt, "vfly: movie: frame ") != NULL, "stderr: %.400s", txt);
    free(txt);
    ck_assert(no_file_like(dir, "bad.y4m"));
    unlink(in);
    unlink(pk);
    unlink(log);
    rmdir(dir);
}
END_TEST

static Suite *suite(void)
{
    Suite *s = suite_create("mpi");
    TCase *tc = tcase_create("mpi");
    tcase_set_timeout(tc, 120);
    tcase_add_loop_test(tc, mpi_movie_bytes, 0, 2);
    tcase_add_test(tc, mpi_pack_bytes);
    tcase_add_test(tc, mpi_failure_leaves_nothing);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? 1 : 0;
}
