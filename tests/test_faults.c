/* Suite: faults — every arena request and every file operation along the
 * voxelize, render, pack and pack-load paths, made to fail one at a time.
 *
 * For N = 1, 2, ... the N-th request fails once (arena_fault_arm,
 * plat_fault_arm; SQLite's faultsim loop): the command must end in exit 1
 * with one `vfly: ` line and no output file, or, where it recovers, exit 0
 * with its output; the engine must return a status with a message and its
 * arena rewound to where it stood before the call. The loop ends at the
 * first N the path no longer reaches (nothing fired, the run succeeded).
 * A crash, a hang or a leak here is a path that went on after a failure;
 * the sanitize build runs this suite too (under TSan, whose runs are the
 * slowest and whose races these single-threaded loops barely reach, every
 * 7th N). Commands run in-process. */
#include <check.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "arena.h"
#include "cli.h"
#include "engine_internal.h"
#include "fly_rig.h"
#include "plat.h"
#include "testutil.h"

int cmd_voxelize(int argc, char **argv);
int cmd_render(int argc, char **argv);
int cmd_pack(int argc, char **argv);

/* No path here comes near this many requests; reaching it is a loop that
 * never ends, not a long path. */
#define MAX_N 20000

typedef struct run_out {
    int rc;
    char out[8192], err[8192];
} run_out;

static void run(cli_cmd_fn fn, int argc, const char **args, run_out *r)
{
    char *argv[32];
    ck_assert_int_lt(argc, 32);
    for (int i = 0; i < argc; i++)
        argv[i] = (char *)args[i];
    argv[argc] = NULL;
    r->rc = test_run_split(fn, argc, argv, r->out, r->err, sizeof r->out);
}

static int exists(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0;
}

/* A scratch folder under the build folder, emptied of out. */
static const char *scratch(const char *name)
{
    static char dir[512];
    const char *b = getenv("VF_BUILD");
    snprintf(dir, sizeof dir, "%s/faults-%s-%ld", b && *b ? b : "/tmp", name, (long)getpid());
    mkdir(dir, 0755);
    return dir;
}

/* One failed run's contract: exit 1 (a runtime error), exactly one line on
 * stderr, opening with "vfly: ", and `out` not written. */
static void assert_clean_failure(const run_out *r, const char *what, long n, const char *out)
{
    ck_assert_msg(r->rc == 1, "%s, fault %ld: exit %d, stderr: %s", what, n, r->rc, r->err);
    size_t len = strlen(r->err);
    ck_assert_msg(!strncmp(r->err, "vfly: ", 6) && len > 6 && r->err[len - 1] == '\n' &&
                      strchr(r->err, '\n') == r->err + len - 1,
                  "%s, fault %ld: not one vfly: line: %s", what, n, r->err);
    ck_assert_msg(!out || !exists(out), "%s, fault %ld: %s written after a failure", what, n, out);
}

/* A loop over every N must have met failures that end the run (a path
 * whose every fault is recovered from would test nothing); TSan's loop
 * takes every 7th N and may step over the few of a short path. */
static void assert_some_failed(long failed, const char *what)
{
    ck_assert_msg(failed > 0 || test_under_tsan(), "%s: no fault ended the run", what);
}

typedef enum { FAULT_ARENA, FAULT_FILE } fault_kind;

/* The loop over N for one command line; returns how many N failed. `out`
 * is the command's output (removed before every run). */
static long fault_loop(fault_kind kind, cli_cmd_fn fn, int argc, const char **args,
                       const char *what, const char *out)
{
    static arena_fault f;
    long failed = 0;
    for (long n = 1;; n += test_under_tsan() ? 7 : 1) {
        ck_assert_msg(n < MAX_N, "%s: still failing at fault %ld", what, n);
        if (out)
            remove(out);
        run_out r;
        if (kind == FAULT_ARENA) {
            arena_fault_arm(&f, n);
            cli_arena_fault(&f);
        } else {
            plat_fault_arm(n);
        }
        run(fn, argc, args, &r);
        long fired = kind == FAULT_ARENA ? atomic_load(&f.fired) : plat_fault_fired();
        cli_arena_fault(NULL);
        arena_fault_arm(&f, 0);
        plat_fault_arm(0);
        if (fired == 0) {
            printf("%s: faults 1..%ld, %ld failed cleanly\n", what, n - 1, failed);
            /* past the path's last request: the plain run must succeed */
            ck_assert_msg(r.rc == 0, "%s: unfaulted run: exit %d: %s", what, r.rc, r.err);
            ck_assert_msg(!out || exists(out), "%s: unfaulted run wrote no %s", what, out);
            return failed;
        }
        if (r.rc == 0) {
            /* a failure the command recovered from: its output is whole */
            ck_assert_msg(!out || exists(out), "%s, fault %ld: exit 0, no %s", what, n, out);
            continue;
        }
        assert_clean_failure(&r, what, n, out);
        failed++;
    }
}

static const char *volcano_elev(void)
{
    static char p[4096];
    snprintf(p, sizeof p, "%s", test_data_path("raw/volcano_elev_61x87_s16le.raw"));
    return p;
}

static const char *volcano_color(void)
{
    static char p[4096];
    snprintf(p, sizeof p, "%s", test_data_path("raw/volcano_color_61x87_rgb_planar.raw"));
    return p;
}

START_TEST(voxelize_fails_cleanly_at_every_request)
{
    const char *dir = scratch("vox");
    char out[600], scene[700];
    snprintf(out, sizeof out, "%s/tiles", dir);
    snprintf(scene, sizeof scene, "%s/terrain.scene", out);
    const char *args[] = {"voxelize", "--elev", volcano_elev(), "--color", volcano_color(),
                          "--tiles", "2x2",  "--threads", "1",  "--out",  out};
    int argc = (int)(sizeof args / sizeof *args);
    long a = fault_loop(FAULT_ARENA, cmd_voxelize, argc, args, "voxelize/arena", NULL);
    long f = fault_loop(FAULT_FILE, cmd_voxelize, argc, args, "voxelize/file", NULL);
    assert_some_failed(a, "voxelize/arena");
    assert_some_failed(f, "voxelize/file");
    ck_assert(exists(scene));
}
END_TEST

START_TEST(render_fails_cleanly_at_every_request)
{
    char out[600];
    snprintf(out, sizeof out, "%s/frame.png", scratch("render"));
    const char *paths[] = {"sweep", "volume"};
    for (int p = 0; p < 2; p++) {
        const char *args[] = {"render", volcano_elev(), "--color", volcano_color(),
                              "--size", "48x32",        "--quality", "fast",
                              "--path", paths[p],       "--threads", "1",
                              "--out",  out};
        int argc = (int)(sizeof args / sizeof *args);
        char what[64];
        snprintf(what, sizeof what, "render %s/arena", paths[p]);
        assert_some_failed(fault_loop(FAULT_ARENA, cmd_render, argc, args, what, out), what);
        snprintf(what, sizeof what, "render %s/file", paths[p]);
        assert_some_failed(fault_loop(FAULT_FILE, cmd_render, argc, args, what, out), what);
    }
}
END_TEST

START_TEST(pack_fails_cleanly_at_every_request)
{
    char out[600];
    snprintf(out, sizeof out, "%s/t.vfp", scratch("pack"));
    const char *args[] = {"pack",    volcano_elev(), "--color", volcano_color(), "--tile",
                          "32",      "--threads",    "1",       "--out",         out};
    int argc = (int)(sizeof args / sizeof *args);
    assert_some_failed(fault_loop(FAULT_ARENA, cmd_pack, argc, args, "pack/arena", out),
                       "pack/arena");
    assert_some_failed(fault_loop(FAULT_FILE, cmd_pack, argc, args, "pack/file", out), "pack/file");
}
END_TEST

/* The pack reader of the load loop: the read numbered fail_at fails. */
typedef struct counted_src {
    packer_mem *m;
    long reads, fail_at;
} counted_src;

static vf_status counted_read(void *user, uint64_t off, void *buf, size_t len)
{
    counted_src *s = user;
    if (++s->reads == s->fail_at)
        return VF_ERR_IO;
    vf_err e;
    return packer_mem_read(s->m, off, buf, len, &e);
}

/* vf_engine_load_pack and the first frames, with loads inline (loaders 0,
 * one thread) so the N-th request is the same request every run: each
 * arena request and each read in turn fails. A failed load leaves a status,
 * a message and the arena where it was; a frame whose tile load failed
 * still returns VF_OK (it draws the coarser level) and counts the error. */
START_TEST(pack_load_fails_cleanly_at_every_request)
{
    pack_info pi;
    packer_mem m = fly_rig_pack(128, 32, 0, &pi);
    uint8_t *px = malloc(64 * 48 * 3);
    vf_framebuffer fb = {px, 64, 48, 64 * 3};
    for (int kind = 0; kind < 2; kind++) {
        long failed = 0, n;
        for (n = 1; n < MAX_N; n += test_under_tsan() ? 7 : 1) {
            void *mem;
            vf_engine *e = fly_rig_engine(&mem, 8u << 20, 0, VF_QUALITY_FAST);
            static arena_fault f;
            counted_src src = {&m, 0, kind == 1 ? n : 0};
            size_t before = vf_engine_arena_used(e);
            if (kind == 0) {
                arena_fault_arm(&f, n);
                e->root.fault = &f;
            }
            vf_pack_desc pd = {.read = counted_read, .user = &src, .max_width = 64,
                               .max_height = 48};
            vf_status s = vf_engine_load_pack(e, &pd);
            if (s != VF_OK) {
                ck_assert_msg(s == (kind == 0 ? VF_ERR_NOMEM : VF_ERR_IO),
                              "kind %d fault %ld: load_pack returned %s: %s", kind, n, vf_status_str(s), vf_engine_error(e));
                ck_assert_msg(vf_engine_error(e)[0] != 0, "fault %ld: no message", n);
                ck_assert_msg(vf_engine_arena_used(e) == before,
                              "fault %ld: arena at %zu after a failed load, %zu before", n,
                              vf_engine_arena_used(e), before);
                failed++;
            } else {
                vf_frame_stats st;
                for (int fr = 0; fr < 2; fr++) {
                    double eye[3] = {640, -100, 700}, fwd[3] = {0, 1, -0.6}, up[3] = {0, 0, 1};
                    ck_assert_int_eq(vf_engine_set_camera(e, eye, fwd, up, 60, NULL), VF_OK);
                    ck_assert_int_eq(vf_engine_frame(e, &fb, 1000, &st), VF_OK);
                }
            }
            long fired = kind == 0 ? atomic_load(&f.fired) : src.reads >= n;
            e->root.fault = NULL;
            arena_fault_arm(&f, 0);
            vf_engine_destroy(e);
            free(mem);
            if (!fired)
                break;
        }
        ck_assert_msg(n < MAX_N, "kind %d: still failing at %ld", kind, n);
        printf("pack load/%s: faults 1..%ld, %ld failed cleanly\n", kind ? "read" : "arena", n - 1,
               failed);
        assert_some_failed(failed, kind ? "pack load/read" : "pack load/arena");
    }
    free(px);
    free(m.buf);
}
END_TEST

static Suite *faults_suite(void)
{
    Suite *s = suite_create("faults");
    TCase *tc = tcase_create("core");
    tcase_set_timeout(tc, 600);
    tcase_add_test(tc, voxelize_fails_cleanly_at_every_request);
    tcase_add_test(tc, render_fails_cleanly_at_every_request);
    tcase_add_test(tc, pack_fails_cleanly_at_every_request);
    tcase_add_test(tc, pack_load_fails_cleanly_at_every_request);
    suite_add_tcase(s, tc);
    return s;
}

int main(void)
{
    SRunner *sr = srunner_create(faults_suite());
    srunner_run_all(sr, CK_NORMAL);
    int failed = srunner_ntests_failed(sr);
    srunner_free(sr);
    return failed ? EXIT_FAILURE : EXIT_SUCCESS;
}
