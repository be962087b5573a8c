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
                 np, test_build_dir());
    else
        snprintf(buf, cap, "%s %s/vfly", env, test_build_dir());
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
    snprintf(one, sizeof one, "%s/test_mpi_movie1_%d.y4m", test_build_dir(), _i);
    const char *opts = "movie --size 160x90 --frames 12 --quality balanced --threads 1";
    prefix(pre, sizeof pre, 0);
    snprintf(cmd, sizeof cmd, "%s %s --resident %s --out %s >/dev/null", pre, opts, res, one);
    ck_assert_int_eq(run(cmd), 0);
    for (int np = _i ? 3 : 2; np <= 3; np++) { /* resident: 3 ranks only (time) */
        snprintf(many, sizeof many, "%s/test_mpi_movie%d_%d.y4m", test_build_dir(), np, _i);
        prefix(pre, sizeof pre, np);
        snprintf(cmd, sizeof cmd, "%s %s --resident %s --out %s >/dev/null", pre, opts, res,
                 many);
        ck_assert_int_eq(run(cmd), 0);
        ck_assert_msg(test_same_file(one, many), "movie at %d ranks (resident %s) differs", np, res);
        unlink(many);
    }
    unlink(one);
}
END_TEST

/* A 256^2 pack at 2 and 3 ranks equals the one-process pack; with ready
 * records (_i 1) too, which the ranks split between them. */
START_TEST(mpi_pack_bytes)
{
    if (!mpi_ready())
        return;
    const char *ready = _i ? " --ready" : "";
    char in[512], one[512], many[512], cmd[2048], pre[512];
    snprintf(in, sizeof in, "%s/test_mpi_in.pgm", test_build_dir());
    snprintf(one, sizeof one, "%s/test_mpi_pack1.vfp", test_build_dir());
    ck_assert_int_eq(test_write_hills_pgm(in, 3), 0);
    prefix(pre, sizeof pre, 0);
    snprintf(cmd, sizeof cmd, "%s pack %s --tile 32 --threads 1%s --out %s >/dev/null", pre, in,
             ready, one);
    ck_assert_int_eq(run(cmd), 0);
    for (int np = 2; np <= 3; np++) {
        snprintf(many, sizeof many, "%s/test_mpi_pack%d.vfp", test_build_dir(), np);
        prefix(pre, sizeof pre, np);
        snprintf(cmd, sizeof cmd, "%s pack %s --tile 32 --threads 1%s --out %s >/dev/null", pre,
                 in, ready, many);
        ck_assert_int_eq(run(cmd), 0);
        ck_assert_msg(test_same_file(one, many), "pack%s at %d ranks differs", ready, np);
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
    snprintf(dir, sizeof dir, "%s/test_mpi_fail", test_build_dir());
    mkdir(dir, 0755);
    snprintf(in, sizeof in, "%s/in.pgm", dir);
    snprintf(pk, sizeof pk, "%s/in.vfp", dir);
    snprintf(out, sizeof out, "%s/bad.y4m", dir);
    snprintf(log, sizeof log, "%s/err.txt", dir);
    unlink(out);
    ck_assert_int_eq(test_write_hills_pgm(in, 3), 0);
    prefix(pre, sizeof pre, 0);
    snprintf(cmd, sizeof cmd, "%s pack %s --tile 32 --threads 1 --out %s >/dev/null", pre, in,
             pk);
    ck_assert_int_eq(run(cmd), 0);
    ck_assert_int_eq(test_corrupt_fine_levels(pk), 0);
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
    ck_assert(test_no_file_like(dir, "bad.y4m"));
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
    tcase_add_loop_test(tc, mpi_pack_bytes, 0, 2);
    tcase_add_test(tc, mpi_failure_leaves_nothing);
    suite_add_tcase(s, tc);
    return s;
}

int main(void) { return test_run_suite(suite()); }
